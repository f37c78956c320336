"""Accuracy of each finger-assignment variant on a fixed synthetic suite (issue 5's table).

Renders (once, into data/variants/) performances with hard conditions, runs keyboard and
hand tracking once per video, then scores every variant on the same fingertips with the
true offset, so the table isolates the assignment. Prints a Markdown table and writes
data/variants/report.json.

    .venv/bin/python scripts/assignment_variants.py [SECONDS] [--tracker motion|notes] [--set NAME=VALUE ...]

``--tracker notes`` tracks the hands with note-planned model frames (``--model-frames notes``,
the presses planned at the true offset) instead of the motion tracker. The tracks are saved per
code, models and tracker parameters (``apfd.synth.suite.track_file``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import polars as pl

from apfd.config import settings
from apfd.pipeline import stages
from apfd.pipeline.params import KEYBOARD_FRAMES
from apfd.assignment.assigner import AssignParams
from apfd.assignment.evaluate import evaluate, load_fingering
from apfd.hands.result import HandTrack
from apfd.hands.params import TrackerParams, with_settings
from apfd.synth.suite import SUITE, render_case, track_file

ROOT = Path(__file__).resolve().parents[1]
#: issue 20 part 3's evidence (docs/assignment.md, "Landmarks that are wrong"), off
PART3_OFF = {"robust_weight": 0.0, "jitter_scale": 0.0, "disorder_scale": 0.0, "output_depth_sigma": None}
PAPER = AssignParams(mode="paper", window_frames=6)  # the paper's window: the press's frames, decaying
VARIANTS = {
    "paper (window 6)": PAPER,
    "+ rectified x": replace(PAPER, rectified=True),
    "+ per-key sigma": replace(PAPER, per_key_sigma=True),
    "+ depth cue": replace(PAPER, depth_cue=True),
    "all three (window 6)": AssignParams(mode="improved", window_frames=6),
    "all three, half-life 1": AssignParams(mode="improved", window_frames=6, half_life_frames=1.0),
    "all three, window 3 (issue 5's default)": AssignParams(mode="improved", sequence=False, self_calibrate=False,
                                                            key_outline=False, hand_cues=False),
    "+ key outline, self-calibration, sequence decode": AssignParams(mode="improved", hand_cues=False, **PART3_OFF),
    "+ hand cues": AssignParams(mode="improved", **PART3_OFF),
    "+ robust tips, jumping / disordered landmarks, output depth (default)": AssignParams(mode="improved"),
    "paper, window 3": AssignParams(mode="paper"),
    "all three, window 3, uncalibrated": AssignParams(mode="improved", calibration_scale=1.0),
    "default + one finger per chord note": AssignParams(mode="improved", chord_exclusive=True),
    "default, point at the tip": AssignParams(mode="improved", dip_blend=0.0),
    "default, point 1/4 of the way tip -> DIP": AssignParams(mode="improved", dip_blend=0.25),
    "default before issue 29 (no prior, no thumb / index swap, the tip)": AssignParams(prior_weight=0.0, swap_max=0.0,
                                                                                       dip_blend=0.0),
    "default without the thumb / index swap": AssignParams(swap_max=0.0),
    "default without the musical prior": AssignParams(prior_weight=0.0),
    "default, prior weight 1": AssignParams(prior_weight=1.0),
}


SIGMA_SCALES = (1.0, 0.75, 0.5, 0.35, 0.25)  # calibration_scale: the output Gaussian's width is its temperature


def prepared(name: str, seconds: float, tracker: TrackerParams):
    d, offset = render_case(ROOT / "data" / "variants", name, seconds)
    return (d, *tracked(d / "video.mp4", d / "midi.mid", track_file(d, tracker), offset, tracker), offset)


def tracked(video: Path, midi: Path, track_file: Path, offset: float, tracker: TrackerParams):
    """Inputs, keyboard and hands of a video (note-planned frames plan the presses at the true
    ``offset``; the hands saved once in ``track_file``)."""
    info, notes = stages.read_inputs(video, midi)
    kb = stages.find_keyboard(info, notes, KEYBOARD_FRAMES, 0)
    if not track_file.is_file():
        stages.hands_and_alignment(info, kb, notes, tracker, offset=offset)[0].save(track_file)
    return info, notes, kb, HandTrack.load(track_file)


def real(folder: str, offset: float, tracker: TrackerParams, cache: str):
    """A real video of ../shared/data (when present): hand-checked fingering, hand-set offset."""
    src = settings().shared_data_dir / folder
    if not (src / "video.mp4").is_file():
        return None
    d = ROOT / "data" / "variants" / cache
    d.mkdir(parents=True, exist_ok=True)
    return (*tracked(src / "video.mp4", src / "midi.mid", track_file(d, tracker), offset, tracker), offset,
            load_fingering(src / "fingering.jsonl"))


#: the real videos: column name -> (folder in ../shared/data, hand-set offset, cache folder)
REAL = {"Bach (real, 193 checked)": ("pianoray-bach", -6.089, "bach"),
        "Fuer Elise (real, 184 checked)": ("pianoray-furelise", -15.982, "pianoray-furelise")}


def assign(name, info, notes, kb, track, offset, params):
    assigner = stages.build_assigner(info, kb, track, params)
    return stages.assign_fingers(name, notes, assigner, stages.find_offset(info, notes, assigner, offset, None))


def main(seconds: float = 20.0, tracker: TrackerParams = TrackerParams()) -> None:
    results: dict[str, dict[str, float]] = {}
    cases = []
    for name in SUITE:
        d, info, notes, kb, track, offset = prepared(name, seconds, tracker)
        cases.append((name, info, notes, kb, track, offset, load_fingering(d / "truth.parquet")))
    for column, (folder, offset, cache) in REAL.items():
        video = real(folder, offset, tracker, cache)
        if video is not None:
            cases.append((column, *video))
    calibration: dict[float, dict[str, tuple[float, float, float]]] = {}
    for name, info, notes, kb, track, offset, truth in cases:
        for variant, params in VARIANTS.items():
            a = assign(name, info, notes, kb, track, offset, params)
            r = evaluate(pl.from_arrow(a.table).select("pitch", "onset_s", "hand", "finger", "confidence"), truth)
            results.setdefault(variant, {})[name] = r["accuracy"]
        for scale in SIGMA_SCALES:
            a = assign(name, info, notes, kb, track, offset, AssignParams(calibration_scale=scale))
            r = evaluate(pl.from_arrow(a.table).select("pitch", "onset_s", "hand", "finger", "confidence"), truth)
            mean_conf = float(np.nanmean(a.table.column("confidence").to_numpy(zero_copy_only=False)))
            calibration.setdefault(scale, {})[name] = (r["accuracy"], mean_conf, r["calibration_error"])
        print(f"{name}: {len(notes)} notes", file=sys.stderr)
    names = [c[0] for c in cases]
    print("| variant | " + " | ".join(names) + " | mean |")
    print("|---|" + "---|" * (len(names) + 1))
    for variant, row in results.items():
        vals = [row[n] for n in names]
        print(f"| {variant} | " + " | ".join(f"{v:.3f}" for v in vals) + f" | {np.mean(vals):.3f} |")
    print("\nCalibration of the default mode by the output sigma's scale (accuracy / mean confidence / ECE):\n")
    print("| calibration_scale | " + " | ".join(names) + " | mean ECE |")
    print("|---|" + "---|" * (len(names) + 1))
    for scale, row in calibration.items():
        cells = [f"{row[n][0]:.3f} / {row[n][1]:.2f} / {row[n][2]:.3f}" for n in names]
        print(f"| {scale:g} | " + " | ".join(cells) + f" | {np.mean([row[n][2] for n in names]):.3f} |")
    (ROOT / "data" / "variants" / "report.json").write_text(json.dumps(
        {"accuracy": results, "calibration": {str(k): v for k, v in calibration.items()}}, indent=2))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("seconds", nargs="?", type=float, default=20.0)
    ap.add_argument("--tracker", choices=("motion", "notes"), default="motion",
                    help="the motion tracker (the default) or note-planned model frames")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a TrackerParams field, for a tracker variant (scripts/tracker_variant.py)")
    args = ap.parse_args()
    try:
        tracker = with_settings(TrackerParams(model_frames=args.tracker), args.set)
    except ValueError as e:
        sys.exit(f"assignment_variants: {e}")
    main(args.seconds, tracker)
