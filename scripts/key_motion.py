"""Do the keys themselves show when they are pressed? (issue 31: timing finer than the fingertips give.)

    .venv/bin/python scripts/key_motion.py VIDEO MIDI --offset S --keyboard video.json

Each key's brightness at its far end is read from every frame as the pipeline reads it
(``apfd.keyboard.presses``) and turned into its motion; for the MIDI as recorded and re-timed as
another take would be (``apfd.synth.retime``), the script prints what the pairing test's keys' clock
(``apfd.pairing_keys.key_clock``) finds at ``--offset``: the lag (frames) where the notes' key motion
peaks in each 4-s window, the median window's peak, and the share of windows off one clock line. A
recorded MIDI's windows stay within a frame or two of one line; a rubato take's swing with its
tempo curve, a drifting clock's walk.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from apfd.keyboard.geometry import KeyboardGeometry
from apfd.keyboard.presses import KeyLightMeter, key_motion
from apfd.midi import read_midi
from apfd.pairing_keys import key_clock
from apfd.synth.retime import VARIANTS
from apfd.video import iter_lazy_frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("midi", type=Path)
    ap.add_argument("--offset", type=float, required=True, help="the MIDI-to-video offset (s)")
    ap.add_argument("--keyboard", type=Path, required=True, help="a video.json with the video's keyboard")
    args = ap.parse_args()
    meta = json.loads(args.keyboard.read_text())
    keyboard, fps = KeyboardGeometry.from_json(meta["keyboard"]), float(meta["fps"])
    meter = KeyLightMeter(keyboard)
    motion = key_motion(np.stack([meter(frame.grey()) for _, frame in
                                  iter_lazy_frames(args.video, orientation=keyboard.orientation)]))
    notes = read_midi(args.midi)
    print("| MIDI | median window's peak (z) | windows off the line | per-window peak lags (frames) |")
    print("|---|---|---|---|")
    for name, (variant, _) in VARIANTS.items():
        if name.startswith("transposed") or name == "first half":
            continue
        n = variant(notes)
        clock = key_clock(motion, n.pitch.astype(np.int64) - keyboard.lowest_pitch, n.onset, n.onset + args.offset, fps)
        lags = " ".join(f"{int(w[1]):+d}" for w in clock.windows)
        print(f"| {name} | {clock.peak:.2f} | {100 * clock.off_share:.0f} % | {lags} |", flush=True)


if __name__ == "__main__":
    main()
