"""Cost of a very long MIDI (issue 33): a 200,000-note MIDI fingered by ``apfd fingering predict`` and
searched against a 3-s video by ``apfd extract`` (no hint), each as a whole command; prints wall
time and peak memory (RSS of the child process) of each.

    .venv/bin/python bench/long_midi.py [--notes 200000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def long_midi(path: Path, n: int) -> None:
    import pretty_midi

    rng = np.random.default_rng(0)
    pm = pretty_midi.PrettyMIDI()
    for lo, hi in ((60, 90), (36, 60)):  # two tracks: two hands
        inst = pretty_midi.Instrument(0)
        t = np.arange(n // 2) * 0.1
        inst.notes = [pretty_midi.Note(80, int(p), float(s), float(s) + 0.08)
                      for p, s in zip(rng.integers(lo, hi, n // 2), t)]
        pm.instruments.append(inst)
    pm.write(str(path))


#: runs the command in a fresh process of its own and prints its exit code and its children's peak RSS
_WRAP = ("import resource, subprocess, sys; rc = subprocess.run(sys.argv[1:], capture_output=True).returncode; "
         "print(rc, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")


def timed(cmd: list[str]) -> tuple[float, float, int]:
    """(wall s, peak RSS MB of the command alone, exit code)."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _WRAP, *cmd], capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    rc, kb = out.split()
    return wall, int(kb) / 1024, int(rc)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--notes", type=int, default=200_000)
    args = ap.parse_args()
    apfd = [sys.executable, "-m", "apfd.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        long_midi(d / "long.mid", args.notes)
        subprocess.run([*apfd, "sample", "--out", str(d / "clip"), "--seconds", "3", "--seed", "5"], check=True,
                       capture_output=True)
        rows = [("fingering predict", timed([*apfd, "fingering", "predict", str(d / "long.mid"), "--out",
                                             str(d / "long.pig")])),
                ("extract on a 3-s video (refused: another MIDI)",
                 timed([*apfd, "extract", str(d / "clip" / "video.mp4"), "--midi", str(d / "long.mid"), "--out",
                        str(d / "out")]))]
    print(f"{args.notes} notes")
    for name, (wall, mb, rc) in rows:
        print(f"{name}: {wall:.1f} s, peak RSS {mb:.0f} MB, exit {rc}")


if __name__ == "__main__":
    main()
