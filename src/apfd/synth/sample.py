"""``render_sample``: a synthetic performance with known fingering, on disk.

Writes ``video.mp4``, ``midi.mid``, ``truth.parquet`` (the notes contract,
one-hot at the true finger), ``meta.json`` (keyboard corners, the MIDI to
video offset, the options) and ``landmarks.npz`` (the drawn 21 joints of
both hands per frame, for checking hand detection). The same seed gives the
same MIDI, truth and meta.
"""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa

from apfd.contract import FINGERS, NOTES_SCHEMA, atomic_write_bytes, write_notes
from apfd.synth.render import RenderOptions, write_video
from apfd.synth.score import Note, generate_score, hard_score

#: MIDI resolution: ticks per beat at 120 bpm, so a tick is 1/960 s.
TICKS_PER_BEAT = 480
TEMPO = 120.0
TICK_S = 60.0 / (TEMPO * TICKS_PER_BEAT)


def _quantise(t: float) -> float:
    """Round to the MIDI tick grid so the file and the truth agree exactly."""
    return round(t / TICK_S) * TICK_S


def plan_timing(seed: int, seconds: float) -> tuple[float, float, float]:
    """(MIDI->video offset, MIDI lead-in silence, MIDI end) for a seed."""
    rng = np.random.default_rng([seed, 0x71E])
    offset = round(float(rng.uniform(0.5, 3.0)), 3)
    lead_in = float(rng.uniform(0.3, 1.0))
    if offset + lead_in > 0.4 * seconds:  # short samples still get music
        offset = round(max(0.1, 0.2 * seconds), 3)
        lead_in = 0.1 * seconds
    end = seconds - offset - 0.5
    return offset, lead_in, end


def make_notes(seed: int, seconds: float, options: RenderOptions,
               score: str | None = None) -> tuple[list[Note], float]:
    """Quantised MIDI-time notes and the MIDI->video offset for a seed (``score``: one of
    ``apfd.synth.score.HARD_SCORES`` instead of the generated music, cut at the video's end)."""
    offset, lead_in, end = plan_timing(seed, seconds)
    if score is not None:
        raw = [n for n in hard_score(score, lead_in) if n.offset <= end]
    else:
        raw = generate_score(seed, end, lead_in, options.layout)
    notes = []
    for n in raw:
        on, off = _quantise(n.onset), _quantise(n.offset)
        if off > on:
            notes.append(Note(n.pitch, on, off, n.velocity, n.hand, n.finger))
    notes.sort(key=lambda n: (n.onset, n.pitch))
    return notes, offset


def midi_bytes(notes: list[Note]) -> bytes:
    import pretty_midi

    pm = pretty_midi.PrettyMIDI(resolution=TICKS_PER_BEAT, initial_tempo=TEMPO)
    piano = pretty_midi.Instrument(program=0, name="Piano")
    for n in notes:
        piano.notes.append(pretty_midi.Note(velocity=n.velocity, pitch=n.pitch, start=n.onset, end=n.offset))
    pm.instruments.append(piano)
    buf = io.BytesIO()
    pm.write(buf)
    return buf.getvalue()


def truth_table(notes: list[Note], offset: float, video_id: str) -> pa.Table:
    """The notes contract with the true hand and finger, probability one."""
    probs = []
    for n in notes:
        p = [0.0] * len(FINGERS)
        p[FINGERS.index(f"{n.hand}{n.finger}")] = 1.0
        probs.append(p)
    k = len(notes)
    return pa.table({
        "video_id": [video_id] * k,
        "note_index": list(range(k)),
        "pitch": [n.pitch for n in notes],
        "onset_s": [n.onset for n in notes],
        "offset_s": [n.offset for n in notes],
        "video_time_s": [n.onset + offset for n in notes],
        "velocity": [n.velocity for n in notes],
        "hand": [n.hand for n in notes],
        "finger": [n.finger for n in notes],
        "pig_finger": [n.pig_finger for n in notes],
        "confidence": [1.0] * k,
        "probs": probs,
        "n_frames": [1] * k,
        "status": ["ok"] * k,
        "transcription_confidence": [None] * k,
        "doubts": [[] for _ in range(k)],  # the truth is sure
    }, schema=NOTES_SCHEMA)


def render_sample(out_dir: Path, seed: int = 0, seconds: float = 20.0,
                  options: RenderOptions | None = None, score: str | None = None) -> dict:
    """Render a seeded synthetic performance into ``out_dir``; returns meta.json's content
    (``score``: a named hard passage instead of the seed's generated music)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    options = options or RenderOptions()
    notes, offset = make_notes(seed, seconds, options, score)
    video_id = out_dir.name or "sample"
    video_notes = [replace(n, onset=n.onset + offset, offset=n.offset + offset) for n in notes]
    result = write_video(out_dir / "video.mp4", video_notes, options, seed, seconds)
    atomic_write_bytes(out_dir / "midi.mid", midi_bytes(notes))
    write_notes(truth_table(notes, offset, video_id), out_dir / "truth.parquet")
    buf = io.BytesIO()
    np.savez_compressed(buf, landmarks=result.landmarks, hands=np.array(["L", "R"]),
                        fps=np.float64(options.fps))
    atomic_write_bytes(out_dir / "landmarks.npz", buf.getvalue())
    meta = {
        "video_id": video_id,
        "keyboard": result.camera.image.to_json(),
        "midi_to_video_offset_s": offset,
        "seed": seed,
        "score": score,
        "seconds": seconds,
        "fps": options.fps,
        "n_frames": result.n_frames,
        "size": [options.width, options.height],
        "n_notes": len(notes),
        "render_options": options.to_json(),
    }
    atomic_write_bytes(out_dir / "meta.json", (json.dumps(meta, indent=2) + "\n").encode())
    return meta
