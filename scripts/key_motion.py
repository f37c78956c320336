"""Do the keys themselves show when they are pressed? (issue 31: timing finer than the fingertips give.)

    .venv/bin/python scripts/key_motion.py VIDEO MIDI --offset S [--keyboard video.json]

Every frame's keyboard is warped to the rectified plane (16 px a white key, 100 px its length) and
each key's far part (white keys: the back 60 %, black keys: the back 30 %, where fingers rarely
are) reduced to its mean brightness. A pressed key tilts and changes brightness there; its
"motion" is the absolute change over 4 frames, z-scored per key by its median and MAD over the
video. For the MIDI as recorded and re-timed as another take would be (``apfd.synth.retime``),
the script prints the lag (frames, MIDI against video at ``--offset``) where the notes' key
motion peaks: over the whole piece and per 4-s window of notes. A recorded MIDI's windows stay
within a frame or two of 0; a rubato take's swing with its tempo curve, a drifting clock's walk.

Not used by the pipeline: it decodes every frame a second time (Bach: 9 s for a 20-s extract).
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import cv2
import numpy as np

from apfd.keyboard.geometry import KeyboardGeometry, is_black
from apfd.midi import Notes, read_midi
from apfd.synth.retime import VARIANTS

PX, PY = 16, 100  # rectified pixels per white key, per key length
LAGS = np.arange(-10, 11)
WINDOW_S = 4.0


def rectified_frames(video: Path, keyboard: KeyboardGeometry) -> np.ndarray:
    """[frames, PY, PX x white keys] grey keyboards."""
    scale = np.diag([PX, PY, 1.0]) @ keyboard.homography
    width = int(keyboard.layout.n_white * PX)
    cap = cv2.VideoCapture(str(video))
    out = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        out.append(cv2.warpPerspective(grey, scale, (width, PY), flags=cv2.INTER_AREA))
    cap.release()
    return np.stack(out).astype(np.float32)


def key_motion(rect: np.ndarray, keyboard: KeyboardGeometry) -> dict[int, np.ndarray]:
    """pitch -> [frames] z-scored brightness change of the key's far part."""
    pitches, centre, width = keyboard.layout.key_arrays()
    out = {}
    for p, c, w in zip(pitches, centre, width):
        x0 = int(round((c - 0.3 * w) * PX))
        x1 = max(int(round((c + 0.3 * w) * PX)), x0 + 1)
        depth = int((0.3 if is_black(int(p)) else 0.6) * PY)
        s = rect[:, :depth, x0:x1].mean(axis=(1, 2)).astype(np.float64)
        s = np.convolve(s, np.ones(2) / 2, "same")
        change = np.zeros_like(s)
        change[2:-2] = np.abs(s[4:] - s[:-4])
        mad = np.median(np.abs(change - np.median(change))) + 1e-6
        out[int(p)] = (change - np.median(change)) / (1.4826 * mad)
    return out


def lag_profile(motion: dict[int, np.ndarray], notes: Notes, offset: float, fps: float) -> np.ndarray:
    """[lags, notes] each note's key motion at its onset frame + lag (capped at 8; NaN outside)."""
    n_frames = len(next(iter(motion.values())))
    out = np.full((len(LAGS), len(notes)), np.nan)
    for i, (on, p) in enumerate(zip(notes.onset, notes.pitch)):
        if int(p) not in motion:
            continue
        frames = int(round((on + offset) * fps)) + LAGS
        ok = (frames >= 0) & (frames < n_frames)
        out[ok, i] = np.minimum(motion[int(p)][frames[ok]], 8.0)
    return out


def window_lags(profile: np.ndarray, notes: Notes, min_notes: int = 6) -> list[int]:
    block = np.floor((notes.onset - notes.onset[0]) / WINDOW_S).astype(int)
    lags = []
    for b in np.unique(block):
        members = block == b
        if members.sum() >= min_notes and np.isfinite(profile[:, members]).any():
            lags.append(int(LAGS[np.nanargmax(np.nanmean(profile[:, members], axis=1))]))
    return lags


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("midi", type=Path)
    ap.add_argument("--offset", type=float, required=True, help="the MIDI-to-video offset (s)")
    ap.add_argument("--keyboard", type=Path, required=True, help="a video.json with the video's keyboard")
    args = ap.parse_args()
    meta = json.loads(args.keyboard.read_text())
    keyboard, fps = KeyboardGeometry.from_json(meta["keyboard"]), float(meta["fps"])
    motion = key_motion(rectified_frames(args.video, keyboard), keyboard)
    notes = read_midi(args.midi)
    print("| MIDI | whole-piece peak lag (frames) | peak / median motion | per-window peak lags |")
    print("|---|---|---|---|")
    for name, (variant, _) in VARIANTS.items():
        if name.startswith("transposed") or name == "first half":
            continue
        retimed = variant(notes)
        profile = lag_profile(motion, retimed, args.offset, fps)
        whole = np.nanmean(profile, axis=1)
        lags = window_lags(profile, retimed)
        print(f"| {name} | {int(LAGS[np.nanargmax(whole)]):+d} | {np.nanmax(whole):.2f} / {np.nanmedian(whole):.2f} | "
              f"{' '.join(f'{v:+d}' for v in lags)} |", flush=True)


if __name__ == "__main__":
    warnings.simplefilter("ignore", RuntimeWarning)  # windows whose notes all fall outside the video
    main()
