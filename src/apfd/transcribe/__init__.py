"""Audio -> notes (onset, offset, pitch, velocity, confidence) for videos that come without MIDI.

Two transcribers, both run with onnxruntime on the CPU from models pinned by sha256
(:mod:`.model`; ``APFD_TRANSCRIBER`` picks, Transkun by default):

- **Transkun 2.0** (Yan and Duan; MIT; trained on MAESTRO v3), the piano transcriber:
  :mod:`.transkun` (front end, interval scorer, heads, segments) and :mod:`.semicrf` (the
  semi-Markov CRF's decoding and onset marginals) in numpy around its ONNX backbone;
- **basic-pitch NMP** (Spotify, ICASSP 2022; Apache-2.0; GuitarSet, iKala, MAESTRO, MedleyDB-Pitch,
  Slakh), small and instrument-agnostic: :mod:`.windows` and :mod:`.decode` (after basic-pitch's
  ``output_to_notes_polyphonic``).

:mod:`.audio` decodes the sound track (or an audio file) block by block at the model's rate, and
:func:`apfd.transcribe.run.transcribe` is the whole stage (bounded memory, progress, the stop flag).
"""
