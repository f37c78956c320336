"""Per-frame features of the fingertips that the assigner weighs: which hand is which by shape,
how far a finger is extended, how much a tip jumps, how disordered a hand's fingers are, the narrow
part of a white key, and how near a frame is to one the model ran on."""

from __future__ import annotations

import warnings

import numpy as np

from apfd.contract import N_FINGERS
from apfd.keyboard.geometry import KeyboardGeometry

def near_weights(model_frames: np.ndarray, reach: float) -> np.ndarray:
    """[n] 1 on the frames marked in ``model_frames``, falling linearly to 0 at ``reach`` frames
    from the nearest one."""
    marked = np.flatnonzero(np.asarray(model_frames, bool))
    n = len(model_frames)
    if not len(marked):
        return np.zeros(n)
    pos = np.searchsorted(marked, np.arange(n))
    before = np.abs(np.arange(n) - marked[np.clip(pos - 1, 0, None)])
    after = np.abs(marked[np.clip(pos, None, len(marked) - 1)] - np.arange(n))
    return np.clip(1.0 - np.minimum(before, after) / reach, 0.0, 1.0)


def relabel_hands(landmarks: np.ndarray, keyboard: KeyboardGeometry, margin: float = 0.5) -> np.ndarray:
    """[n_frames, 2, 21, >=2] with each frame's hands named by their shape, not the tracker's slot.

    Seen from above with the palm down, a right hand's index knuckle lies left of its little
    finger's, a left hand's right of it. At a crossing the tracker can follow the crossing hand in
    the other's slot; a frame whose one seen hand has the other's shape (by ``margin`` white keys),
    or whose two hands both have each other's, has its slots swapped."""
    from apfd.hands.topology import INDEX_MCP, PINKY_MCP

    lm = np.asarray(landmarks)
    if len(lm) == 0:
        return lm
    knuckles = keyboard.to_rectified(lm[:, :, [INDEX_MCP, PINKY_MCP], :2].astype(np.float64))[..., 0]
    span = knuckles[:, :, 1] - knuckles[:, :, 0]  # little minus index: > 0 right hand, < 0 left
    looks = np.where(span > margin, 1, np.where(span < -margin, 0, -1))  # -1: unclear or unseen
    seen = np.isfinite(span)
    swap = ((looks[:, 0] == 1) & ~seen[:, 1]) | ((looks[:, 1] == 0) & ~seen[:, 0]) \
        | ((looks[:, 0] == 1) & (looks[:, 1] == 0))
    if not swap.any():
        return lm
    out = lm.copy()
    out[swap] = lm[swap][:, ::-1]
    return out


def hand_disorder(x: np.ndarray, gap: float = 0.3) -> np.ndarray:
    """[n_frames, 10] per hand (its five columns alike): the sum over neighbouring long fingers
    (2-3, 3-4, 4-5) of how much closer than ``gap`` white keys, in the hand's order (the left's
    fall with pitch, the right's rise), they lie; 0 where unseen."""
    out = np.zeros(x.shape)
    for h, direction in ((0, -1.0), (1, 1.0)):
        long = x[:, 5 * h + 1:5 * h + 5]
        d = direction * np.diff(long, axis=1)  # [n, 3]: > 0 in order
        bad = np.nan_to_num(np.clip(gap - d, 0.0, None), nan=0.0).sum(axis=1)
        out[:, 5 * h:5 * h + 5] = bad[:, None]
    return out


def thumb_crossing(x: np.ndarray) -> np.ndarray:
    """[n_frames, 2] per hand (L, R): how far (white keys) the thumb's tip lies on the little
    finger's side of the index's tip (0 where it lies on its own side or either is unseen).

    Issue 29: on Fuer Elise's broken chords the landmark model draws the left thumb's tip under the
    index (and the index where the thumb is): the two tips cross by 1-2 white keys, which a thumb
    passing under the hand does only briefly and by less."""
    out = np.zeros((len(x), 2))
    for h, direction in ((0, -1.0), (1, 1.0)):
        cross = direction * (x[:, 5 * h] - x[:, 5 * h + 1])
        out[:, h] = np.nan_to_num(np.clip(cross, 0.0, None), nan=0.0)
    return out


def tip_jitter(x: np.ndarray) -> np.ndarray:
    """[n_frames, 10] how far each fingertip jumps at a frame (|dx|, 0 where a neighbour frame is
    unknown): the smallest of its move from the frame before, its move to the frame after and its
    distance from their midpoint. A finger arriving on its key or leaving it moves on one side
    only, a hand gliding along the keys lies on the line between its neighbours; a landmark that
    jumps for one frame does neither."""
    if len(x) < 3:
        return np.zeros(x.shape)
    pad = np.full((1, x.shape[1]), np.nan)
    prev = np.concatenate([pad, x[:-1]])
    nxt = np.concatenate([x[1:], pad])
    j = np.minimum(np.minimum(np.abs(x - prev), np.abs(nxt - x)), np.abs(x - 0.5 * (prev + nxt)))
    return np.nan_to_num(j, nan=0.0)


def finger_extension(landmarks: np.ndarray) -> np.ndarray:
    """[n_frames, 10] tip-to-base distance of each finger (the thumb's CMC, the others' MCP) over
    its median in the video: ~1 for a finger reaching the keys, well below for one tucked in."""
    from apfd.hands.topology import FINGER_JOINTS

    lm = np.asarray(landmarks, dtype=np.float64)
    base = lm[:, :, [j[0] for j in FINGER_JOINTS], :2]
    tip = lm[:, :, [j[-1] for j in FINGER_JOINTS], :2]
    d = np.linalg.norm(tip - base, axis=-1).reshape(len(lm), N_FINGERS)
    with np.errstate(all="ignore"), warnings.catch_warnings():  # a finger never seen: NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(np.where(d > 0, d, np.nan), axis=0) if len(d) else np.full(N_FINGERS, np.nan)
        return d / med[None, :]


def narrow_parts(pitches: np.ndarray, layout) -> tuple[np.ndarray, np.ndarray]:
    """Per note, the x range of its key's back part (between the black keys; a black key's own)."""
    lo = np.full(len(pitches), -np.inf)
    hi = np.full(len(pitches), np.inf)
    for i, p in enumerate(np.asarray(pitches, dtype=np.int64)):
        if layout.contains(int(p)):
            poly = layout.polygon(int(p))
            lo[i], hi[i] = poly[0, 0], poly[1, 0]
    return lo, hi
