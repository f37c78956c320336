"""A moved hand's region re-found without the model: the hand's patch matched in a small grey frame.

Between two frames the landmark model saw, a gliding hand leaves the region its last landmarks give
(the motion tracker's anchors are 3-6 frames apart, the survey's 12; a hand glides several white
keys in that time), and the tracker would walk the frames between and sweep or search for it.
Before the model looks for it, the hand's patch where the model last saw it (a quarter-size grey
copy of its box) is matched (normalised cross-correlation) around where the hand is expected, and
the region is moved by the match's displacement where that is sure and large: a fraction of a
millisecond against ~10 ms for a model crop, and the model still re-centres the region on the
hand it finds. Measured effects: docs/speed.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

#: the grey copies' scale (a 1280x720 frame: 320x180)
SCALE = 0.25
#: a match below this correlation is not sure: the region stays
MIN_MATCH = 0.5
#: how far around the expected box the patch is looked for, in box widths (x) and heights (y)
REACH = (1.5, 0.5)
#: a patch narrower or lower than this (small pixels) is not matched
MIN_SIDE = 6


def small_grey(image: np.ndarray) -> np.ndarray:
    """The frame as a quarter-size grey image (what patches are cut from and matched in)."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    return cv2.resize(grey, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_AREA)


def _small(landmarks: np.ndarray) -> np.ndarray | None:
    """The landmarks' x, y in small pixels (None if any is not finite)."""
    p = np.asarray(landmarks, np.float64)[:, :2] * SCALE
    return p if np.isfinite(p).all() else None


def _box(p: np.ndarray, shape: tuple[int, ...]) -> tuple[int, int, int, int] | None:
    """The bounding box of points ``p`` (small pixels), clipped to a small image (None if too small)."""
    x0, y0 = np.maximum(np.floor(p.min(axis=0)), 0).astype(int)
    x1 = int(min(np.ceil(p[:, 0].max()), shape[1]))
    y1 = int(min(np.ceil(p[:, 1].max()), shape[0]))
    if x1 - x0 < MIN_SIDE or y1 - y0 < MIN_SIDE:
        return None
    return int(x0), int(y0), x1, y1


@dataclass(frozen=True)
class Patch:
    """A hand's look in a small grey frame: its pixels, cut from the landmarks' box clipped to the
    frame, and where the cut lies from the box's unclipped corner (small pixels; > 0 where the
    hand reached past the frame's top or left edge)."""

    pixels: np.ndarray
    dx: float
    dy: float

    @classmethod
    def cut(cls, small: np.ndarray, landmarks: np.ndarray) -> "Patch | None":
        p = _small(landmarks)
        box = _box(p, small.shape) if p is not None else None
        if p is None or box is None:
            return None
        x0, y0, x1, y1 = box
        corner = p.min(axis=0)
        return cls(small[y0:y1, x0:x1].copy(), x0 - float(corner[0]), y0 - float(corner[1]))

    def shift(self, small: np.ndarray, expected: np.ndarray) -> np.ndarray | None:
        """How far (image pixels, dx dy) the hand lies from ``expected`` (landmarks where it is
        thought to be) in ``small``, by the best match of the patch around there; None if unsure."""
        p = _small(expected)
        if p is None:
            return None
        corner = p.min(axis=0)
        h, w = self.pixels.shape
        ex, ey = corner[0] + self.dx, corner[1] + self.dy  # where the patch would lie unmoved
        mx, my = int(REACH[0] * w), int(REACH[1] * h)
        x0, y0 = max(int(round(ex)) - mx, 0), max(int(round(ey)) - my, 0)
        x1, y1 = min(int(round(ex)) + w + mx, small.shape[1]), min(int(round(ey)) + h + my, small.shape[0])
        if x1 - x0 < w or y1 - y0 < h:
            return None
        score = cv2.matchTemplate(small[y0:y1, x0:x1], self.pixels, cv2.TM_CCOEFF_NORMED)
        _, best, _, at = cv2.minMaxLoc(score)
        if not best >= MIN_MATCH:
            return None
        return np.array([x0 + at[0] - ex, y0 + at[1] - ey], np.float64) / SCALE


@dataclass
class Glimpses:
    """The hands' patches where the model saw them, by (frame, slot), and by track; a region is
    moved only by more than ``min_px`` image pixels (smaller moves the model follows anyway)."""

    min_px: float
    by_frame: dict[tuple[int, int], Patch] = field(default_factory=dict)
    by_track: dict[int, Patch] = field(default_factory=dict)

    def add(self, frame: int, slot: int, small: np.ndarray, landmarks: np.ndarray, track: int | None = None) -> None:
        patch = Patch.cut(small, landmarks)
        if patch is None:
            return
        self.by_frame[(frame, slot)] = patch
        if track is not None:
            self.by_track[track] = patch

    def nearest(self, frame: int, slot: int, frames: np.ndarray) -> Patch | None:
        """The patch of ``slot`` at the frame of ``frames`` (sorted, where the model saw it) nearest ``frame``."""
        if not len(frames):
            return None
        i = int(np.searchsorted(frames, frame))
        near = [frames[j] for j in (i - 1, i) if 0 <= j < len(frames)]
        f = min(near, key=lambda g: abs(int(g) - frame))
        return self.by_frame.get((int(f), slot))

    def far_shift(self, patch: Patch | None, small: np.ndarray | None, expected: np.ndarray) -> np.ndarray | None:
        """How far (image pixels, dx dy) ``patch``'s hand lies from ``expected`` in ``small``, where
        that is more than ``min_px``; None where it is not far, the match is unsure, or there is no
        patch or small frame (the region stays where it was)."""
        if patch is None or small is None:
            return None
        shift = patch.shift(small, expected)
        return shift if shift is not None and float(np.hypot(*shift)) > self.min_px else None
