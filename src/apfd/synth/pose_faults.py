"""The landmark model's failures on real footage, injected into drawn landmarks (issue 29).

On Fuer Elise's left-hand broken chords (E2-E3-G#3 5-2-1) the landmark model draws the thumb's tip
under the index finger and the index's tip where the thumb presses: the tips cross by 1-2 white
keys and the index is read, sure, on the thumb's key. The renderer draws a correct hand, so the
synthetic suites never showed it; :func:`thumb_under_index` draws it into a case's landmarks.
"""

from __future__ import annotations

import numpy as np

from apfd.hands.topology import FINGER_JOINTS, TIPS
from apfd.keyboard.geometry import KeyboardGeometry

#: how far past the index's tip the thumb's is drawn (white keys, toward the little finger)
UNDER = 0.4


def thumb_under_index(landmarks: np.ndarray, keyboard: KeyboardGeometry, video_onsets: np.ndarray,
                      hands: np.ndarray, fingers: np.ndarray, hand: str, fps: float,
                      frames: int = 4) -> np.ndarray:
    """``landmarks`` [n_frames, 2, 21, >=2] with, from each onset of ``hand``'s thumb (video time)
    for ``frames`` frames, the index's tip drawn where the thumb's was and the thumb's tip ``UNDER``
    white keys past it, on the little finger's side (image x; a camera above the keys)."""
    out = np.array(landmarks, dtype=np.float64, copy=True)
    h = 0 if hand == "L" else 1
    toward_little = -1.0 if hand == "L" else 1.0
    px = keyboard.width_px / keyboard.layout.n_white * UNDER
    thumb, index = TIPS[0], TIPS[1]
    for t in np.asarray(video_onsets)[(np.asarray(hands) == hand) & (np.asarray(fingers) == 1)]:
        start = int(round(t * fps))
        for f in range(max(start, 0), min(start + frames, len(out))):
            thumb_at, index_at = out[f, h, thumb, :2].copy(), out[f, h, index, :2].copy()
            out[f, h, index, :2] = thumb_at
            out[f, h, thumb, :2] = index_at + [toward_little * px, 0.0]
    return out


def finger_shift(landmarks: np.ndarray, start_frame: int, end_frame: int, hand: str) -> np.ndarray:
    """``landmarks`` with ``hand``'s fingers one finger off from ``start_frame`` to ``end_frame``
    (exclusive): each finger's joints drawn where the finger on its thumb side is (the middle
    finger's on the index, ...), the thumb's one finger spacing further out - the second real take's
    right hand through a whole passage, a consistent shift no per-video calibration sees."""
    out = np.array(landmarks, dtype=np.float64, copy=True)
    h = 0 if hand == "L" else 1
    span = slice(max(start_frame, 0), min(end_frame, len(out)))
    chains = [list(j) for j in FINGER_JOINTS]  # base to tip, four joints per finger
    true = [out[span, h][:, c, :2].copy() for c in chains]
    for k in range(1, 5):
        out[span, h, chains[k], :2] = true[k - 1]
    out[span, h, chains[0], :2] = true[0] + (true[0] - true[1])
    return out
