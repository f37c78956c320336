"""Audio -> notes (onset, offset, pitch, velocity, confidence) for videos that come without MIDI.

The model is Spotify's basic-pitch NMP network (ICASSP 2022, Apache-2.0; trained on GuitarSet,
iKala, MAESTRO, MedleyDB-Pitch and Slakh), pinned in ``models/transcription/`` and run with
onnxruntime on the CPU. Its front end (:mod:`.audio`, :mod:`.windows`) and its note decoding
(:mod:`.decode`, after basic-pitch's ``output_to_notes_polyphonic``) are numpy here:

- :mod:`apfd.transcribe.audio`: the sound track (or an audio file) decoded as mono 22050 Hz, in blocks;
- :mod:`apfd.transcribe.windows`: overlapping model windows and the posteriors stitched back;
- :mod:`apfd.transcribe.decode`: onset / frame posteriors -> notes, segment by segment;
- :mod:`apfd.transcribe.model`: the pinned model's verified session;
- :mod:`apfd.transcribe.run`: :func:`~apfd.transcribe.run.transcribe`, the whole stage (bounded
  memory, progress, the stop flag).
"""
