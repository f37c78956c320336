"""Does a confidence mean what it says on all the material together? The default assignment's
reliability diagram pooled over every video with a known fingering, and its temperature
(``AssignParams.calibration_scale``) chosen leave-one-video-out.

Videos: the real Bach and Für Elise (hand-checked notes, hand-set offsets), the hard synthetic
suite and the two cases with the landmark model's real failure drawn in (``scripts/prior_weight.py``'s
set; hands tracked once and cached). For each video left out, the scale of ``SCALES`` with the
lowest pooled calibration error on the others is chosen (ties: the smaller) and the left-out
video's error at it reported. Prints Markdown tables.

    .venv/bin/python scripts/reliability.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parent))
from prior_weight import videos  # noqa: E402

from apfd.assignment.assigner import AssignParams, FingerAssigner, notes_table  # noqa: E402
from apfd.assignment.evaluate import calibration_error, match, reliability  # noqa: E402

SCALES = (0.25, 0.35, 0.5)


def outcomes(video, params: AssignParams) -> tuple[np.ndarray, np.ndarray]:
    """(confidence, correct) of every truth note of ``video`` (unmatched: confidence 0, wrong)."""
    lm, kb, fps, notes, offset, truth = video
    probs, n_frames, status = FingerAssigner(lm, kb, fps, params).distributions(notes, offset)
    pred = pl.from_arrow(notes_table("x", notes, offset, probs, n_frames, status)).select(
        "pitch", "onset_s", "hand", "finger", "confidence")
    m = match(pred, truth)
    correct = ((m["hand_pred"] == m["hand"]) & (m["finger_pred"] == m["finger"])).fill_null(False).to_numpy()
    return m["confidence_pred"].fill_null(0.0).to_numpy(), correct


def pooled(rows: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([r[0] for r in rows]), np.concatenate([r[1] for r in rows])


def main() -> None:
    np.seterr(all="ignore")
    vids = videos()
    results = {s: {n: outcomes(v, AssignParams(calibration_scale=s)) for n, v in vids.items()} for s in SCALES}
    default = AssignParams().calibration_scale
    conf, correct = pooled(list(results[default].values()))
    print(f"Pooled over {len(vids)} videos, {len(conf)} notes, the default (calibration_scale {default:g}): "
          f"accuracy {correct.mean():.3f}, calibration error (ECE) {calibration_error(conf, correct):.3f}\n")
    print("| confidence bin | notes | mean confidence | accuracy |\n|---|---|---|---|")
    for b in reliability(conf, correct):
        print(f"| {b['lo']:.1f}-{b['hi']:.1f} | {b['notes']} | {b['mean_confidence']:.3f} | {b['accuracy']:.3f} |")
    print("\n| calibration_scale | accuracy | wrong with c >= 0.9 | precision / recall at c > 0.5 | ECE |\n|---|---|---|---|---|")
    for s in SCALES:
        c, k = pooled(list(results[s].values()))
        above = c > 0.5
        print(f"| {s:g} | {k.mean():.3f} | {int((~k & (c >= 0.9)).sum())} | {k[above].mean():.3f} / {above.mean():.3f} | "
              f"{calibration_error(c, k):.3f} |")
    print("\n| left out | notes | ECE at the default | scale chosen on the others | ECE at it |\n|---|---|---|---|---|")
    names = list(vids)
    for n in names:
        others = [m for m in names if m != n]
        best = min(SCALES, key=lambda s: (calibration_error(*pooled([results[s][m] for m in others])), s))
        print(f"| {n} | {len(results[default][n][0])} | {calibration_error(*results[default][n]):.3f} | {best:g} | "
              f"{calibration_error(*results[best][n]):.3f} |")


if __name__ == "__main__":
    main()
