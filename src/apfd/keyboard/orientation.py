"""How a video's frames are turned so that the keyboard is upright: the far end of the keys at the
top, low keys on the left.

Cameras film pianos from behind the player (upright), from the far side (turned 180°), from the
side (90°), at an angle, or mirrored (front cameras, some screen recorders). The keyboard is found
in the frames turned each way (``apfd.keyboard.detect``), and every frame the pipeline decodes is
turned the same way, so the hands, the hand model's left/right (a mirrored image shows each hand as
the other one: un-mirroring fixes it), the rectified x, the depth cue, the overlay and the review
page all see the keyboard upright. The upright video is left as decoded (no copy, no cost).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_QUARTER = {90: cv2.ROTATE_90_CLOCKWISE, 180: cv2.ROTATE_180, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}


@dataclass(frozen=True)
class Orientation:
    """A frame is flipped left-right first where ``mirrored``, then turned clockwise by
    ``rotation_deg`` about its centre onto a canvas that holds all of it (quarter turns exactly,
    other angles resampled bilinearly)."""

    rotation_deg: float = 0.0
    mirrored: bool = False

    def __post_init__(self) -> None:
        r = float(self.rotation_deg) % 360.0
        object.__setattr__(self, "rotation_deg", 0.0 if np.isclose(r, 360.0) else round(r, 3))

    @property
    def is_identity(self) -> bool:
        return self.rotation_deg == 0.0 and not self.mirrored

    @property
    def quarter(self) -> int | None:
        """The turn in degrees when it is a multiple of 90, else None."""
        r = int(round(self.rotation_deg))
        return r if r % 90 == 0 and abs(r - self.rotation_deg) < 1e-9 else None

    def size(self, width: int, height: int) -> tuple[int, int]:
        """(width, height) of a turned frame."""
        return _canvas(self.rotation_deg, width, height)

    def matrix(self, width: int, height: int) -> np.ndarray:
        """2x3 affine map from a frame's pixel (centres) to the turned frame's."""
        w2, h2 = self.size(width, height)
        a = np.deg2rad(self.rotation_deg)
        c, s = np.cos(a), np.sin(a)
        flip = np.array([[-1.0, 0.0, width - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) if self.mirrored else np.eye(3)
        cx, cy, cx2, cy2 = (width - 1) / 2, (height - 1) / 2, (w2 - 1) / 2, (h2 - 1) / 2
        turn = np.array([[c, -s, cx2 - c * cx + s * cy], [s, c, cy2 - s * cx - c * cy], [0.0, 0.0, 1.0]])
        return (turn @ flip)[:2]

    def apply(self, image: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """The frame turned (the frame itself when the orientation is the identity); pixels of an
        angled turn's canvas outside the frame are ``fill``."""
        if self.is_identity:
            return image
        out = cv2.flip(image, 1) if self.mirrored else image
        q = self.quarter
        if q == 0:
            return out
        if q is not None:
            return cv2.rotate(out, _QUARTER[q])
        h, w = image.shape[:2]
        m = Orientation(self.rotation_deg).matrix(w, h)
        return cv2.warpAffine(out, m, self.size(w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=fill)

    def outside(self, width: int, height: int) -> np.ndarray | None:
        """Mask (bool, turned frame) of the canvas that lies outside the frame; None for quarter turns."""
        if self.quarter is not None:
            return None
        inside = self.apply(np.full((height, width), 255, np.uint8))
        return inside < 128

    @property
    def inverse(self) -> "Orientation":
        """The turn that undoes this one (a mirrored turn is its own inverse: a flip, then a turn,
        is the opposite turn, then the flip)."""
        return self if self.mirrored else Orientation(-self.rotation_deg)

    def to_json(self) -> dict:
        return {"rotation_deg": self.rotation_deg, "mirrored": self.mirrored}

    @classmethod
    def from_json(cls, d: dict | None) -> "Orientation":
        return cls() if not d else cls(float(d["rotation_deg"]), bool(d["mirrored"]))

    def describe(self) -> str:
        turn = f"turned {self.rotation_deg:g}°" if self.rotation_deg else "upright"
        return turn + (", mirrored" if self.mirrored else "")


def _canvas(rotation_deg: float, width: int, height: int) -> tuple[int, int]:
    a = np.deg2rad(rotation_deg)
    c, s = abs(np.cos(a)), abs(np.sin(a))
    w2, h2 = width * c + height * s, width * s + height * c
    return int(np.ceil(w2 - 1e-6)), int(np.ceil(h2 - 1e-6))
