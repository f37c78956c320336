"""Issue 29: the musical prior's weight, the thumb / index swap and the finger's point, chosen
leave-one-video-out.

Every (``prior_weight``, ``swap_max``, ``dip_blend``) of a grid is scored on every video: the real
Bach and Fuer Elise (hand-checked fingering, hand-set offsets; keyboard and hands found once and
saved in data/variants/, as scripts/assignment_variants.py does), the hard synthetic suite through
the video (``scripts/hard_suite.py``'s cases, rendered into data/hard/ on first use) and two hard
cases on their drawn landmarks with the landmark model's real failure drawn in
(``apfd.synth.pose_faults.thumb_under_index``). For each video left out, the setting with the best
mean accuracy on the others (then fewer wrong notes with confidence >= 0.9, then the lower mean
ECE, then the smaller values) is chosen and the left-out video's figures at that setting reported.
Prints Markdown tables; writes data/prior_weight.json.

    .venv/bin/python scripts/prior_weight.py
"""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from assignment_variants import REAL, real  # noqa: E402
from hard_suite import load_case, metrics  # noqa: E402

from apfd.assignment.assigner import AssignParams, FingerAssigner, notes_table  # noqa: E402
from apfd.hands.params import TrackerParams  # noqa: E402
from apfd.synth.pose_faults import thumb_under_index  # noqa: E402
from apfd.synth.suite import HARD_SUITE, hard_landmarks  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WEIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0)
SWAPS = (0.0, 0.5, 1.0)
DIPS = (0.0, 0.25, 0.5)  # the finger's point: 0 the tip, 0.5 halfway to the joint below it
FAULTED = ("fuer elise", "broken chords, thumb on black")


def videos() -> dict:
    """name -> (landmarks, keyboard, fps, notes, offset, truth)."""
    out = {}
    tracker = TrackerParams()
    for name, (folder, offset, cache) in REAL.items():
        video = real(folder, offset, tracker, cache)
        if video is None:
            print(f"{name}: ../shared/data/{folder} absent, left out", file=sys.stderr)
            continue
        info, notes, kb, track, offset, truth = video
        out[name] = (track.landmarks, kb, info.fps, notes, offset, truth)
    for name in HARD_SUITE:
        info, notes, kb, track, offset, truth = load_case(name, tracker)
        out[f"hard: {name}"] = (track.landmarks, kb, info.fps, notes, offset, truth)
    for name in FAULTED:
        kb, lm, notes, truth, fps, offset = hard_landmarks(name)
        lm = thumb_under_index(lm, kb, truth["onset_s"].to_numpy() + offset, truth["hand"].to_numpy(),
                               truth["finger"].to_numpy(), "L", fps)
        out[f"drawn, thumb under index: {name}"] = (lm, kb, fps, notes, offset, truth)
    return out


def score(video, params: AssignParams) -> dict:
    lm, kb, fps, notes, offset, truth = video
    probs, n_frames, status = FingerAssigner(lm, kb, fps, params).distributions(notes, offset)
    return metrics(notes_table("x", notes, offset, probs, n_frames, status), truth)


def choose(results: dict, names: list[str]) -> tuple[float, float, float]:
    def key(setting):
        rows = [results[n][setting] for n in names]
        return (-np.mean([r["accuracy"] for r in rows]), sum(r["wrong_sure"] for r in rows),
                np.mean([r["ece"] for r in rows]), *setting)
    return min(next(iter(results.values())), key=key)


def main() -> None:
    vids = videos()
    grid = list(itertools.product(WEIGHTS, SWAPS, DIPS))
    results = {name: {s: score(v, AssignParams(prior_weight=s[0], swap_max=s[1], dip_blend=s[2])) for s in grid}
               for name, v in vids.items()}
    names = list(vids)
    cell = "{accuracy:.3f} / {precision_05:.3f} / {recall_05:.3f} / {wrong_sure} / {ece:.3f}"
    print("accuracy / precision at c>0.5 / recall at c>0.5 / wrong with c>=0.9 (notes) / ECE\n")
    print("| prior_weight, swap_max, dip_blend | " + " | ".join(names) + " | mean accuracy |")
    print("|---|" + "---|" * (len(names) + 1))
    for s in grid:
        print(f"| {s[0]:g}, {s[1]:g}, {s[2]:g} | " + " | ".join(cell.format(**results[n][s]) for n in names)
              + f" | {np.mean([results[n][s]['accuracy'] for n in names]):.3f} |")
    print("\nLeave one video out: the setting chosen on the others, and the left-out video at it\n")
    print("| left out | chosen (prior_weight, swap_max, dip_blend) | left out at the choice | left out at (0, 0, 0) |")
    print("|---|---|---|---|")
    loo = {}
    for n in names:
        s = choose(results, [m for m in names if m != n])
        loo[n] = s
        print(f"| {n} | {s[0]:g}, {s[1]:g}, {s[2]:g} | {cell.format(**results[n][s])} | "
              f"{cell.format(**results[n][(0.0, 0.0, 0.0)])} |")
    s = choose(results, names)
    print(f"\nchosen on all videos: prior_weight {s[0]:g}, swap_max {s[1]:g}, dip_blend {s[2]:g}")
    (ROOT / "data").mkdir(exist_ok=True)
    (ROOT / "data" / "prior_weight.json").write_text(json.dumps(
        {"results": {n: {",".join(f"{x:g}" for x in k): v for k, v in r.items()} for n, r in results.items()},
         "leave_one_out": {n: list(v) for n, v in loo.items()}, "all": list(s)}, indent=2))


if __name__ == "__main__":
    main()
