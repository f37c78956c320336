"""The pairing matrix (issue 31): every (video, MIDI) pair of the real and synthetic material, and each
video's own MIDI re-timed as another take would play it (``apfd.synth.retime.VARIANTS``), through the
offset search and the pairing test with no hint. A pair is accepted when the pipeline would go on
(``apfd.pipeline.stages.check_alignment`` raises nothing). Prints a Markdown table (accepted or refused
against what it should be, the offset's error against the hand-set one, accuracy where there is a
truth) and the pairs that went the wrong way; exits 1 if any did.

    .venv/bin/python scripts/pairing_matrix.py [--no-shared] [--synthetic N] [--only-own]

Videos: Bach and Für Elise from ``APFD_SHARED_DATA`` (when present), the first N cases of the
synthetic suite (``apfd.synth.suite.SUITE``, rendered into data/suite/). Each video's hands are
tracked once (data/pairing/NAME/, keyed by code, models and tracker like the other experiments).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from apfd.assignment.assigner import AssignParams
from apfd.assignment.evaluate import evaluate, load_fingering
from apfd.config import settings
from apfd.errors import UnpairedMidiError
from apfd.hands.params import TrackerParams
from apfd.hands.result import HandTrack
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.midi import Notes
from apfd.pipeline import stages
from apfd.synth.retime import VARIANTS
from apfd.synth.suite import SUITE, render_case, track_file

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Video:
    name: str
    info: object
    notes: Notes
    keyboard: KeyboardGeometry
    track: HandTrack
    offset: float  # the hand-set or rendered offset
    truth: pl.DataFrame | None


def load_video(name: str, video: Path, midi: Path, offset: float, truth: Path | None) -> Video:
    """The video's inputs, its keyboard (detected, as the pipeline would) and its tracked hands (cached)."""
    info, notes = stages.read_inputs(video, midi)
    work = ROOT / "data" / "pairing" / name
    work.mkdir(parents=True, exist_ok=True)
    tracker = TrackerParams()
    cached = track_file(work, tracker)
    kb_file = cached.with_suffix(".keyboard.json")
    if not cached.is_file():
        kb = stages.find_keyboard(info, notes, 24, 0)
        stages.survey_hands(info, kb, 1, tracker).save(cached)
        kb_file.write_text(json.dumps(kb.to_json()))
    kb = KeyboardGeometry.from_json(json.loads(kb_file.read_text()))
    return Video(name, info, notes, kb, HandTrack.load(cached), offset,
                 load_fingering(truth) if truth is not None and truth.is_file() else None)


def videos(shared: bool, n_synthetic: int) -> list[Video]:
    out = []
    data = settings().shared_data_dir
    if shared and data.is_dir():
        for name in ("pianoray-bach", "pianoray-furelise"):
            d = data / name
            if d.is_dir():
                meta = json.loads((d / "meta.json").read_text())
                out.append(load_video(name, d / "video.mp4", d / "midi.mid", meta["alignment"]["midi_to_video_offset_s"],
                                      d / "fingering.jsonl"))
    for case in list(SUITE)[:n_synthetic]:
        d, offset = render_case(ROOT / "data" / "suite", case)
        out.append(load_video(d.name, d / "video.mp4", d / "midi.mid", offset, d / "truth.parquet"))
    return out


def run_pair(video: Video, notes: Notes) -> dict:
    """Offset search, pairing test and (when accepted) the assignment of ``notes`` on ``video``."""
    assigner = stages.build_assigner(video.info, video.keyboard, video.track, AssignParams())
    alignment = stages.find_offset(video.info, notes, assigner, None, None)
    row = {"offset": alignment.offset, "accepted": True, "reason": ""}
    try:
        pairing = stages.check_alignment(notes, assigner, alignment)
    except UnpairedMidiError as exc:
        row.update(accepted=False, reason=str(exc).split(": ", 1)[1].split(" (--allow")[0])
        return row
    row["drift_ms"] = 1000 * pairing.drift_s_per_s * pairing.span_s
    if pairing.drift_matters(video.info.fps):  # the line's offset at the first note, where the variants agree
        row["offset"] = float(pairing.offsets(notes)[0])
    row["table"] = stages.assign_fingers(video.name, notes, assigner, alignment, pairing).table
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-shared", action="store_true", help="synthetic videos only")
    ap.add_argument("--synthetic", type=int, default=3, help="synthetic suite cases to include")
    ap.add_argument("--only-own", action="store_true", help="each video with its own MIDI's variants only")
    args = ap.parse_args()
    vids = videos(not args.no_shared, args.synthetic)
    lines = ["| video | MIDI | should | got | offset error (frames) | drift (ms) | accuracy | evidence |",
             "|---|---|---|---|---|---|---|---|"]
    wrong = []
    for v in vids:
        pairs = [(f"own: {name}", variant(v.notes), accept, name == "recorded" or name.startswith("clock"))
                 for name, (variant, accept) in VARIANTS.items()]
        if not args.only_own:
            pairs += [(f"{o.name}'s", o.notes, False, False) for o in vids if o is not v]
        for label, notes, should, score in pairs:
            row = run_pair(v, notes)
            err = f"{(row['offset'] - v.offset) * v.info.fps:+.1f}" if should and row["accepted"] else ""
            acc = ""
            if score and row["accepted"] and v.truth is not None:
                r = evaluate(pl.from_arrow(row["table"]).select("pitch", "onset_s", "hand", "finger", "confidence"),
                             v.truth)
                acc = f"{r['accuracy']:.3f}"
            drift = f"{row['drift_ms']:+.0f}" if row.get("drift_ms") is not None and should else ""
            got = "accepted" if row["accepted"] else "refused"
            lines.append(f"| {v.name} | {label} | {'accept' if should else 'refuse'} | {got} | {err} | {drift} | "
                         f"{acc} | {row['reason'][:110]} |")
            if row["accepted"] != should or (should and abs(row["offset"] - v.offset) * v.info.fps > 1.0 + 1e-6):
                wrong.append(f"{v.name} + {label}: {got}, offset {row['offset']:+.3f} vs {v.offset:+.3f}")
            print(lines[-1], file=sys.stderr)
    print("\n".join(lines))
    n = len(lines) - 2
    print(f"\n{n - len(wrong)} of {n} pairs as they should be" + ("" if not wrong else ":\n  " + "\n  ".join(wrong)))
    sys.exit(1 if wrong else 0)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
