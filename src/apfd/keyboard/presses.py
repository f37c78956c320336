"""The keys' own brightness, frame by frame: a clock finer than the fingertips give.

A pressed key tilts, and its far end (the back of a white key, the back of a black one, where
fingers rarely are) changes brightness within a frame of the onset: on Bach, whose hand rests over
the whole figure so its fingertips cannot time a press to better than ~0.4 s, the notes' key motion
peaks within two frames of the recorded MIDI's onsets in every 4-s window (``scripts/key_motion.py``;
docs/assignment.md). :class:`KeyLightMeter` reads one frame (the rectified keyboard's far band, a
few thousand pixels), :func:`key_motion` turns the series into each key's z-scored change. The
pairing test reads it (``apfd.pairing_keys``).
"""

from __future__ import annotations

import numpy as np

from apfd.keyboard.geometry import KeyboardGeometry, is_black

PX = 8  # rectified pixels per white key
DEPTH_PX = 24  # rows for the back 60 % of a key's length
WHITE_DEPTH, BLACK_DEPTH = 0.6, 0.3  # the share of a key's length measured from its far end
HALF_WIDTH = 0.3  # of a key's width each side of its centre (wider let a neighbour's press in: Für Elise)


class KeyLightMeter:
    """Each key's mean brightness at its far end in one upright grey frame."""

    def __init__(self, keyboard: KeyboardGeometry) -> None:
        layout = keyboard.layout
        self.size = (int(layout.n_white * PX), DEPTH_PX)
        # where each pixel of the rectified far band lies in the frame (the keyboard's lens included)
        u, v = np.meshgrid(np.arange(self.size[0]) + 0.5, np.arange(self.size[1]) + 0.5)
        rect = np.stack([u.ravel() / PX, v.ravel() * WHITE_DEPTH / DEPTH_PX], axis=1)
        image = keyboard.to_image(rect).astype(np.float32).reshape(self.size[1], self.size[0], 2)
        self.map_x, self.map_y = np.ascontiguousarray(image[..., 0]), np.ascontiguousarray(image[..., 1])
        pitches, centre, width = layout.key_arrays()
        self.pitches = pitches
        self.x0 = np.clip(np.rint((centre - HALF_WIDTH * width) * PX).astype(np.int64), 0, self.size[0] - 1)
        self.x1 = np.maximum(np.clip(np.rint((centre + HALF_WIDTH * width) * PX).astype(np.int64), 0, self.size[0]),
                             self.x0 + 1)
        self.black = np.array([is_black(int(p)) for p in pitches])
        self.rows = np.where(self.black, int(DEPTH_PX * BLACK_DEPTH / WHITE_DEPTH), DEPTH_PX)

    def __call__(self, grey: np.ndarray) -> np.ndarray:
        import cv2

        band = cv2.remap(grey, self.map_x, self.map_y, cv2.INTER_LINEAR).astype(np.float32)
        out = np.empty(len(self.pitches), np.float32)
        for black in (False, True):
            rows = int(self.rows[self.black == black][0]) if (self.black == black).any() else 0
            if rows == 0:
                continue
            cum = np.concatenate([[0.0], np.cumsum(band[:rows].sum(axis=0), dtype=np.float64)])
            k = self.black == black
            out[k] = (cum[self.x1[k]] - cum[self.x0[k]]) / ((self.x1[k] - self.x0[k]) * rows)
        return out


def key_motion(light: np.ndarray) -> np.ndarray:
    """``[frames, keys]`` brightness (NaN where unmeasured) -> each key's change over 4 frames
    (smoothed over 2), z-scored by its median and MAD over the video; NaN where unknown."""
    light = np.asarray(light, np.float32)
    smooth = 0.5 * (light + np.vstack([light[:1], light[:-1]]))
    change = np.full(light.shape, np.nan, np.float32)
    change[2:-2] = np.abs(smooth[4:] - smooth[:-4])
    with np.errstate(all="ignore"):
        med = np.nanmedian(change, axis=0)
        mad = np.nanmedian(np.abs(change - med), axis=0)
        z = (change - med) / (1.4826 * mad + 1e-6)
    return z.astype(np.float32)
