"""Issue 29: what the musical prior and the thumb / index swap add to a whole `apfd extract` on Bach.

Runs `apfd extract` once (no hint) into a temporary folder, then times the assigner's
``distributions`` on the saved track: first with the default (the fingering model loaded on that
first call, as in an extract), then the best of three as before issue 29 (no prior, no swap, the
fingertip itself). Prints the
extra time as a share of the extract's.

    .venv/bin/python scripts/prior_cost.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from apfd.assignment.assigner import AssignParams, FingerAssigner
from apfd.config import settings
from apfd.hands.result import HandTrack
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.midi import read_midi


def timed(track, keyboard, fps: float, notes, offset: float, params: AssignParams) -> float:
    assigner = FingerAssigner(track.landmarks, keyboard, fps, params)
    t0 = time.perf_counter()
    assigner.distributions(notes, offset)
    return time.perf_counter() - t0


def main() -> None:
    src = settings().shared_data_dir / "pianoray-bach"
    if not (src / "video.mp4").is_file():
        sys.exit(f"prior_cost: {src} not found (set APFD_SHARED_DATA)")
    apfd = Path(sys.executable).with_name("apfd")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bach"
        t0 = time.perf_counter()
        subprocess.run([str(apfd), "extract", str(src / "video.mp4"), "--midi", str(src / "midi.mid"), "--out",
                        str(out)], check=True, capture_output=True)
        total = time.perf_counter() - t0
        meta = json.loads((out / "video.json").read_text())
        track = HandTrack.load(out / "hands.npz")
    kb = KeyboardGeometry.from_json(meta["keyboard"])
    notes = read_midi(src / "midi.mid")
    args = (track, kb, meta["fps"], notes, meta["midi_to_video_offset_s"])
    now = timed(*args, AssignParams())
    before = min(timed(*args, AssignParams(prior_weight=0.0, swap_max=0.0, dip_blend=0.0)) for _ in range(3))
    print(f"whole extract {total:.2f} s; assignment {before:.3f} s without the prior and the swap, "
          f"{now:.3f} s with them (model load included): +{now - before:.3f} s = "
          f"{100 * (now - before) / total:.1f} % of the extract")


if __name__ == "__main__":
    main()
