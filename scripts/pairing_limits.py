"""How small a timing difference the pairing test sees (issue 31): each real video's own MIDI re-timed
by smooth rubato of growing amplitude and by clocks of growing rate difference, through the offset
search and the pairing test with no hint, as ``scripts/pairing_matrix.py`` runs them.

    .venv/bin/python scripts/pairing_limits.py [--synthetic N]

Prints, per video, the verdict for each rubato (amplitude x period) and, for each clock, whether it
was accepted, the drift the test fitted (ms over the piece) against the drift applied, and the
offset's error at the first note (frames).
"""

from __future__ import annotations

import argparse

import numpy as np

from pairing_matrix import run_pair, videos  # scripts/ is the script's own folder on sys.path

from apfd.synth.retime import rubato, tempo

AMPLITUDES_S = (0.15, 0.2, 0.3, 0.4, 0.5, 0.7)
PERIODS_S = (8.0, 15.0)
CLOCKS = (0.999, 0.998, 0.997, 1.001, 1.002, 1.003)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--synthetic", type=int, default=0, help="synthetic suite cases to include")
    args = ap.parse_args()
    for v in videos(True, args.synthetic):
        span = float(np.ptp(v.notes.onset))
        print(f"\n{v.name} ({len(v.notes)} notes over {span:.0f} s)")
        print("| rubato amplitude | " + " | ".join(f"period {p:.0f} s" for p in PERIODS_S) + " |")
        print("|---|" + "---|" * len(PERIODS_S))
        for a in AMPLITUDES_S:
            cells = ["refused" if not run_pair(v, rubato(a, p)(v.notes))["accepted"] else "**accepted**"
                     for p in PERIODS_S]
            print(f"| {a:.2f} s | " + " | ".join(cells) + " |", flush=True)
        print("\n| clock | applied drift (ms) | verdict | fitted drift (ms) | offset error at the first note (frames) |")
        print("|---|---|---|---|---|")
        for factor in CLOCKS:
            row = run_pair(v, tempo(factor)(v.notes))
            applied = 1000 * (1 - factor) * span * factor  # video seconds gained over the re-timed piece
            if row["accepted"]:
                err = (row["offset"] - v.offset) * v.info.fps
                print(f"| {100 * (factor - 1):+.1f} % | {applied:+.0f} | accepted | {row.get('drift_ms', 0.0):+.0f} | "
                      f"{err:+.1f} |", flush=True)
            else:
                print(f"| {100 * (factor - 1):+.1f} % | {applied:+.0f} | refused: {row['reason'][:80]} | | |", flush=True)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
