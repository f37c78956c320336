"""The transcription stage: a file's sound -> :class:`Transcription` (notes + per-note confidence).

Memory is bounded: the sound is decoded 10 s at a time and either transcriber holds a few seconds
of it: Transkun one 16-s segment (:mod:`apfd.transcribe.transkun`), basic-pitch ``BATCH`` windows
and about 73 s of posteriors (:class:`~apfd.transcribe.decode.SegmentDecoder`), so the cost grows
with the length only through the notes kept. ``progress(done_s, total_s)`` is called after each
segment or batch; the stop flag (:mod:`apfd.stop`) is checked before each.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apfd import stop
from apfd.errors import InputError
from apfd.midi import Notes
from apfd.transcribe import audio, transkun, windows
from apfd.transcribe.decode import DecodedNote, DecodeParams, SegmentDecoder
from apfd.transcribe.model import INPUT, OUTPUTS, TRANSKUN, Transcriber, current, describe, load_session

BATCH = 4  # windows per model call (~7 s of sound)
#: progress(done seconds, total seconds)
TranscribeProgress = Callable[[float, float], None]


@dataclass
class Transcription:
    """The transcribed notes (in the sound's own time) and each one's confidence in [0, 1], in the
    notes' order (``Notes.from_arrays``'s: onset, then pitch)."""

    notes: Notes
    confidence: np.ndarray  # float32, one per note
    duration_s: float
    info: dict = field(default_factory=dict)  # model, parameters, timings (video.json's "transcription")

    def __len__(self) -> int:
        return len(self.notes)

    def fingerprint_parts(self) -> list:
        """What the later stages' cache keys read of it: the notes and confidences (not the timings)."""
        return [self.notes, self.confidence, self.duration_s,
                {k: v for k, v in self.info.items() if k not in ("wall_s", "cpu_s")}]


def posteriors(blocks: Iterator[np.ndarray], session, on_batch: Callable[[int], None] | None = None,
               batch: int = BATCH) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(frame, onset) posteriors ``[frames, 88]`` batch by batch, stitched (``windows.trim``); the
    trailing frames past the sound's end are kept (the caller knows the length)."""
    names = [OUTPUTS["note"], OUTPUTS["onset"]]
    pending: list[np.ndarray] = []

    def run(group: list[np.ndarray]):
        x = np.stack(group)[:, :, None]
        note, onset = session.run(names, {INPUT: x})
        return windows.trim(note), windows.trim(onset)

    for window in windows.iter_windows(blocks):
        pending.append(window)
        if len(pending) == batch:
            stop.check()
            yield run(pending)
            if on_batch:
                on_batch(len(pending))
            pending = []
    if pending:
        stop.check()
        yield run(pending)
        if on_batch:
            on_batch(len(pending))


def transcribe(path: Path, *, progress: TranscribeProgress | None = None, params: DecodeParams = DecodeParams(),
               threads: int = 2, transcriber: Transcriber | None = None) -> Transcription:
    """The notes of ``path``'s sound track (a video or an audio file) by ``transcriber`` (default:
    the one in use, ``apfd.transcribe.model.current``); InputError when it has none or it is empty.
    ``params`` are basic-pitch's decoding knobs (Transkun decodes without any)."""
    path = Path(path)
    if not audio.has_sound(path):
        raise InputError(f"no sound track to transcribe in {path}")
    t = transcriber or current()
    t0, cpu0 = time.perf_counter(), time.process_time()
    total = audio.duration_s(path) or 0.0
    session = load_session(t, threads)
    counted = {"samples": 0}

    def report(done: float) -> None:
        if progress:
            done = min(done, max(total, 1e-9))
            progress(done, max(total, done))

    def blocks(sr: int) -> Iterator[np.ndarray]:
        for block in audio.iter_blocks(path, sr=sr):
            counted["samples"] += len(block)
            yield block

    if t is TRANSKUN:
        result = _transkun(blocks(transkun.SAMPLE_RATE), session, t, report)
        sr, knobs = transkun.SAMPLE_RATE, {}
    else:
        result = _basic_pitch(blocks(audio.SAMPLE_RATE), session, params, report, lambda: counted["samples"])
        sr, knobs = audio.SAMPLE_RATE, {"params": {k: getattr(params, k) for k in params.__dataclass_fields__}}
    if counted["samples"] == 0:
        raise InputError(f"the sound track of {path} is empty")
    duration = counted["samples"] / sr
    result.duration_s = duration
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    result.info = {**describe(t), **knobs, "duration_s": round(duration, 3), "n_notes": len(result),
                   "wall_s": round(wall, 3), "cpu_s": round(cpu, 3)}
    if progress:
        progress(duration, duration)
    return result


def _transkun(blocks: Iterator[np.ndarray], session, t: Transcriber,
              report: Callable[[float], None]) -> Transcription:
    weights = transkun.load_weights(t.directory() / t.others[0])

    def backbone(features: np.ndarray) -> np.ndarray:
        stop.check()
        return session.run(None, {"features": features})[0]

    events = transkun.transcribe_stream(blocks, backbone, weights, on_segment=report)
    if not events:
        empty = np.zeros(0)
        return Transcription(Notes.from_arrays(empty, empty, empty, empty), np.zeros(0, np.float32), 0.0)
    onset = np.array([e.start for e in events])
    pitch = np.array([e.pitch for e in events])
    conf = np.array([e.confidence for e in events], np.float32)
    notes = Notes.from_arrays(onset, np.array([e.end for e in events]), pitch,
                              np.clip([e.velocity for e in events], 1, 127))
    return Transcription(notes, conf[np.lexsort((pitch, onset))], 0.0)


def _basic_pitch(blocks: Iterator[np.ndarray], session, params: DecodeParams, report: Callable[[float], None],
                 n_samples: Callable[[], int]) -> Transcription:
    done = {"windows": 0}

    def on_batch(n: int) -> None:
        done["windows"] += n
        report(done["windows"] * windows.HOP / audio.SAMPLE_RATE)

    decoder = SegmentDecoder(params)
    found: list[DecodedNote] = []
    for frames, onsets in posteriors(blocks, session, on_batch):
        found.extend(decoder.feed(frames, onsets))
    found.extend(decoder.finish())
    last = windows.n_frames(n_samples())
    return from_decoded([n for n in found if n.start < last], n_samples() / audio.SAMPLE_RATE)


def from_decoded(found: list[DecodedNote], duration_s: float) -> Transcription:
    """Decoded notes (frame indices) -> a :class:`Transcription` in seconds."""
    if not found:
        empty = np.zeros(0)
        return Transcription(Notes.from_arrays(empty, empty, empty, empty), np.zeros(0, np.float32), duration_s)
    start = np.array([n.start for n in found])
    end = np.array([n.end for n in found])
    pitch = np.array([n.pitch for n in found])
    onset = windows.frame_times(start)
    offset = np.maximum(windows.frame_times(end), onset + 1.0 / windows.FRAME_RATE)
    velocity = np.clip(np.round(127 * np.array([n.amplitude for n in found])), 1, 127)
    conf = np.array([n.confidence for n in found], np.float32)
    order = np.lexsort((pitch, onset))  # the order Notes.from_arrays gives
    notes = Notes.from_arrays(onset, offset, pitch, velocity)
    return Transcription(notes, conf[order], duration_s)


def write_midi(result: Transcription, path: Path) -> None:
    """The transcription as a MIDI file (one piano track), written atomically."""
    import io

    import pretty_midi

    from apfd.contract import atomic_write_bytes

    pm = pretty_midi.PrettyMIDI(initial_tempo=120.0)
    inst = pretty_midi.Instrument(program=0, name="Piano (transcribed)")
    n = result.notes
    for on, off, p, v in zip(n.onset, n.offset, n.pitch, n.velocity):
        inst.notes.append(pretty_midi.Note(int(v), int(p), float(on), float(off)))
    pm.instruments.append(inst)
    buf = io.BytesIO()
    pm.write(buf)
    atomic_write_bytes(Path(path), buf.getvalue())
