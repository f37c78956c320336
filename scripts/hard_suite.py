"""The hard synthetic suite (issue 20): per case, accuracy, precision / recall at c > 0.5, wrong and
sure, calibration error, for paper mode, the previous default and the current default.

Renders the cases once into data/hard/ (``apfd.synth.suite.HARD_SUITE``: adjacent fingers over
adjacent keys, hovering neighbours, the fingertip drawn on the nail away from the contact point),
tracks the hands once per video and tracker (data/hard/CASE/hands-KEY.npz), adds seeded landmark noise, then
scores each mode on the same landmarks with the true offset. Prints Markdown tables and writes
data/hard/report.json.

    .venv/bin/python scripts/hard_suite.py [--only CASE ...] [--search] [--tracker notes] [--set NAME=VALUE ...]

``--search`` also runs the offset search (no hint) and reports its error per case.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import polars as pl

from apfd.assignment.assigner import AssignParams  # noqa: E402
from apfd.assignment.evaluate import evaluate, load_fingering  # noqa: E402
from apfd.hands.params import TrackerParams, with_settings  # noqa: E402
from apfd.hands.result import HandTrack  # noqa: E402
from apfd.keyboard.geometry import KeyboardGeometry  # noqa: E402
from apfd.pipeline import stages  # noqa: E402
from apfd.synth.suite import HARD_SUITE, render_hard_case, track_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: landmark jitter added to the tracked hands, as a share of a white key (seeded per case)
LANDMARK_NOISE = 0.08
MODES = {
    "paper": AssignParams(mode="paper"),
    "previous default": AssignParams(mode="improved", sequence=False, self_calibrate=False, key_outline=False,
                                     hand_cues=False),
    "default without hand cues": AssignParams(hand_cues=False),
    "default without part 3's evidence": AssignParams(robust_weight=0.0, jitter_scale=0.0, disorder_scale=0.0,
                                                      output_depth_sigma=None),
    "default before issue 29": AssignParams(prior_weight=0.0, swap_max=0.0, dip_blend=0.0),
    "default": AssignParams(),
}


def noisy(track: HandTrack, keyboard, seed: int) -> HandTrack:
    rng = np.random.default_rng([seed, 0x4015E])
    px = keyboard.width_px / keyboard.layout.n_white * LANDMARK_NOISE
    lm = track.landmarks.copy()
    lm[..., :2] += rng.normal(0.0, px, lm[..., :2].shape).astype(np.float32)
    return HandTrack(lm, track.scores, track.frame_seen)


def metrics(table, truth: pl.DataFrame) -> dict:
    pred = pl.from_arrow(table).select("pitch", "onset_s", "hand", "finger", "confidence")
    r = evaluate(pred, truth)
    at5 = next(row for row in r["table"] if row["threshold"] == 0.5)
    from apfd.assignment.evaluate import match

    m = match(pred, truth)
    correct = ((m["hand_pred"] == m["hand"]) & (m["finger_pred"] == m["finger"])).fill_null(False).to_numpy()
    conf = m["confidence_pred"].fill_null(-1.0).to_numpy()
    wrong = ~correct
    sure_wrong = int((wrong & (conf >= 0.9)).sum())
    return {"notes": r["truth_notes"], "accuracy": r["accuracy"], "precision_05": at5["precision"],
            "recall_05": at5["recall"], "wrong_sure": sure_wrong, "errors": int(wrong.sum()),
            "wrong_sure_share_of_errors": sure_wrong / max(int(wrong.sum()), 1),
            "wrong_sure_share_of_notes": sure_wrong / max(len(m), 1), "ece": r["calibration_error"]}


def load_case(name: str, tracker: TrackerParams):
    """The case's inputs, its true keyboard (meta.json: the suite measures the assignment, not the
    keyboard detection), the tracked hands with landmark noise, the truth. The hands are cached per
    code, models and tracker parameters (``apfd.synth.suite.track_file``; note-planned frames
    planned at the true offset)."""
    seed = HARD_SUITE[name][0]
    d, offset = render_hard_case(ROOT / "data" / "hard", name)
    info, notes = stages.read_inputs(d / "video.mp4", d / "midi.mid")
    kb = KeyboardGeometry.from_json(json.loads((d / "meta.json").read_text())["keyboard"])
    cached = track_file(d, tracker)
    if not cached.is_file():
        stages.hands_and_alignment(info, kb, notes, tracker, offset=offset)[0].save(cached)
    track = HandTrack.load(cached)
    return info, notes, kb, noisy(track, kb, seed), offset, load_fingering(d / "truth.parquet")


def run_case(name: str, modes: dict[str, AssignParams], search: bool = False,
             tracker: TrackerParams = TrackerParams()) -> dict:
    info, notes, kb, track, offset, truth = load_case(name, tracker)
    out = {}
    for mode, params in modes.items():
        assigner = stages.build_assigner(info, kb, track, params)
        a = stages.assign_fingers(name, notes, assigner, stages.find_offset(info, notes, assigner, offset, None))
        out[mode] = metrics(a.table, truth)
        if search:
            found = stages.find_offset(info, notes, assigner, None, None).offset
            out[mode]["offset_error_ms"] = 1000 * (found - offset)
    return out


def table(report: dict, modes: list[str]) -> str:
    lines = ["| case | notes | " + " | ".join(modes) + " |", "|---|---|" + "---|" * len(modes)]
    cell = "{accuracy:.3f} / {precision_05:.3f} / {recall_05:.3f} / {wrong_sure} / {ece:.3f}"
    for name, row in report.items():
        n = next(iter(row.values()))["notes"]
        lines.append(f"| {name} | {n} | " + " | ".join(cell.format(**row[m]) for m in modes) + " |")
    agg = []
    for m in modes:
        rows = [report[c][m] for c in report]
        n = sum(r["notes"] for r in rows)
        agg.append(f"**{np.mean([r['accuracy'] for r in rows]):.3f}** / "
                   f"{np.mean([r['precision_05'] for r in rows]):.3f} / {np.mean([r['recall_05'] for r in rows]):.3f} / "
                   f"{sum(r['wrong_sure'] for r in rows)} ({100 * sum(r['wrong_sure'] for r in rows) / n:.1f} %) / "
                   f"{np.mean([r['ece'] for r in rows]):.3f}")
    lines.append(f"| mean (wrong-and-sure: total) | {sum(next(iter(r.values()))['notes'] for r in report.values())} | "
                 + " | ".join(agg) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--search", action="store_true")
    ap.add_argument("--tracker", choices=("motion", "notes"), default="motion",
                    help="the motion tracker (the default) or note-planned model frames")
    ap.add_argument("--press-frames", type=int, default=TrackerParams().press_frames)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a TrackerParams field, for a tracker variant (scripts/tracker_variant.py)")
    args = ap.parse_args()
    names = args.only or list(HARD_SUITE)
    try:
        tracker = with_settings(TrackerParams(model_frames=args.tracker, press_frames=args.press_frames), args.set)
    except ValueError as e:
        sys.exit(f"hard_suite: {e}")
    report = {}
    for name in names:
        report[name] = run_case(name, MODES, args.search, tracker)
        print(name, {m: round(r["accuracy"], 3) for m, r in report[name].items()}, file=sys.stderr)
    print("accuracy / precision at c>0.5 / recall at c>0.5 / wrong with c>=0.9 (notes) / ECE\n")
    print(table(report, list(MODES)))
    if args.search:
        print("\noffset error of the search, ms: " + ", ".join(
            f"{n}: {report[n]['default']['offset_error_ms']:+.0f}" for n in names))
    (ROOT / "data" / "hard").mkdir(parents=True, exist_ok=True)
    (ROOT / "data" / "hard" / "report.json").write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
