"""Would more looks at the landmark model tell a doubtful note's finger? (issue 29, part 2)

For every measured note of an extraction below a confidence (and, for comparison, as many sure
notes), the hand's region at the note's onset frame is shown to the landmark model again, seven
more ways: mirrored the other way, turned -15, -8, +8 and +15 degrees, scaled 0.8 and 1.2. Per note
it prints which of the hand's fingertips is nearest the key in each look and how far the looks
spread (the largest standard deviation of a fingertip's x, white keys). Looks that disagree are
evidence that could lower a confidence; looks that repeat the drawing (the model's error is stable)
are not.

    .venv/bin/python scripts/extra_looks.py VIDEO EXTRACTION_DIR [--below 0.9] [--truth fingering.jsonl]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import polars as pl

from apfd.assignment.evaluate import load_fingering, match
from apfd.hands.detect import default_runner
from apfd.hands.landmarks import LandmarkModel
from apfd.hands.result import HandTrack
from apfd.hands.roi import Roi, roi_from_landmarks
from apfd.hands.topology import TIPS
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.video import as_bgr, iter_lazy_frames

TURNS_DEG = (-15, -8, 8, 15)
SCALES = (0.8, 1.2)


def looks(roi: Roi) -> dict[str, Roi]:
    out = {"as drawn": roi}
    for d in TURNS_DEG:
        out[f"turned {d:+d}"] = Roi(roi.cx, roi.cy, roi.size, roi.angle + math.radians(d))
    for s in SCALES:
        out[f"scaled {s}"] = Roi(roi.cx, roi.cy, roi.size * s, roi.angle)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("video", type=Path)
    ap.add_argument("extraction", type=Path, help="the --out folder of apfd extract (notes.parquet, video.json, hands.npz)")
    ap.add_argument("--below", type=float, default=0.9)
    ap.add_argument("--truth", type=Path)
    args = ap.parse_args()
    meta = json.loads((args.extraction / "video.json").read_text())
    kb = KeyboardGeometry.from_json(meta["keyboard"])
    track = HandTrack.load(args.extraction / "hands.npz")
    notes = pl.read_parquet(args.extraction / "notes.parquet").filter(pl.col("status") == "ok")
    truth_of = {}
    if args.truth:
        m = match(notes.select("pitch", "onset_s", "hand", "finger", "note_index"), load_fingering(args.truth))
        truth_of = {int(r["note_index"]): f"{r['hand']}{r['finger']}" for r in m.iter_rows(named=True)
                    if r["note_index"] is not None}
    unsure = notes.filter(pl.col("confidence") < args.below)
    sure = notes.filter(pl.col("confidence") >= args.below).sample(min(len(unsure), len(notes)), seed=0) \
        if len(unsure) else notes.head(0)
    chosen = pl.concat([unsure.with_columns(group=pl.lit("unsure")), sure.with_columns(group=pl.lit("sure"))])
    fps = meta["fps"]
    frame_of = {int(r["note_index"]): int(round(r["video_time_s"] * fps)) for r in chosen.iter_rows(named=True)}
    wanted = set(frame_of.values())
    images = {}
    for i, frame in iter_lazy_frames(args.video, orientation=kb.orientation):
        if i in wanted:
            images[i] = as_bgr(frame)
        if len(images) == len(wanted):
            break
    drawn, other = LandmarkModel(default_runner("landmark"), mirror=True), LandmarkModel(default_runner("landmark"), mirror=False)
    layout = kb.layout
    disagree = {"unsure": 0, "sure": 0}
    counts = {"unsure": 0, "sure": 0}
    spreads = {"unsure": [], "sure": []}
    print("| note | group | pitch | confidence | answer | truth | nearest finger per look | spread (white keys) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in chosen.iter_rows(named=True):
        f = frame_of[int(r["note_index"])]
        h = 0 if r["hand"] == "L" else 1
        lm = track.landmarks[f, h]
        if f not in images or not np.isfinite(lm).all():
            continue
        rois = looks(roi_from_landmarks(lm))
        res = drawn(images[f], list(rois.values()))
        res2 = other(images[f], [rois["as drawn"]])
        all_lms = np.concatenate([res.landmarks, res2.landmarks])[:, list(TIPS), :2]
        x = np.stack([kb.to_rectified(t.astype(float))[:, 0] for t in all_lms])  # [looks, 5]
        key = layout.centre_x(int(r["pitch"]))
        nearest = np.argmin(np.abs(x - key), axis=1) + 1
        spread = float(np.nanmax(np.nanstd(x, axis=0)))
        g = r["group"]
        counts[g] += 1
        disagree[g] += int(len(set(nearest.tolist())) > 1)
        spreads[g].append(spread)
        truth = truth_of.get(int(r["note_index"]), "")
        print(f"| {r['note_index']} | {g} | {r['pitch']} | {r['confidence']:.2f} | {r['hand']}{r['finger']} | {truth} | "
              f"{' '.join(map(str, nearest.tolist()))} | {spread:.2f} |")
    for g in ("unsure", "sure"):
        if counts[g]:
            print(f"\n{g}: {counts[g]} notes, looks disagree on the nearest finger in {disagree[g]}; "
                  f"median spread {np.median(spreads[g]):.2f} white keys")


if __name__ == "__main__":
    main()
