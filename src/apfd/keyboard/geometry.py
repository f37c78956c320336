"""Piano key geometry in rectified keyboard coordinates, and its image mapping.

Rectified coordinates: ``x`` in white-key widths from the left edge of the
lowest (white) key, ``y`` from 0 at the far end of the keys (the back, top of a
top-down image) to 1 at the front edge the player touches.

Black keys sit at their real places in the octave: at the back of a piano the
twelve keys of an octave are (very nearly) equally wide, 7/12 of a white key, so
semitone ``s`` of an octave spans ``[s, s + 1] * 7/12`` white widths from its C.
C#/D# and F#/G#/A# are therefore *not* centred on white-key boundaries.
White keys are narrow at the back between black keys and full width at the front.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from apfd.keyboard.orientation import Orientation

#: Index of each pitch class among the white keys of its octave (None = black).
_WHITE_INDEX = (0, None, 1, None, 2, 3, None, 4, None, 5, None, 6)
BLACK_LENGTH = 0.63  # black key length / white key length (~95 mm / 150 mm)
BLACK_WIDTH = 7.0 / 12.0  # white-key units
NOTE_NAMES = ("C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B")

#: Lowest pitch of the usual instrument sizes (number of keys -> MIDI pitch).
STANDARD_LOWEST = {88: 21, 76: 28, 73: 28, 61: 36, 49: 36, 37: 48, 25: 48}


def is_black(pitch: int) -> bool:
    return _WHITE_INDEX[pitch % 12] is None


def note_name(pitch: int) -> str:
    return f"{NOTE_NAMES[pitch % 12]}{pitch // 12 - 1}"


_STEP = {"C": 0, "D": 2, "E": 4, "F": 5, "G": 7, "A": 9, "B": 11}
_SPELLED = re.compile(r"^([A-Ga-g])([#b]*)(-?\d+)$")


def parse_pitch(name: str) -> int:
    """MIDI pitch of a spelled pitch such as F#3, Ab5, Bbb2 or C##5 (C4 = 60); ValueError otherwise."""
    m = _SPELLED.match(name.strip())
    if not m:
        raise ValueError(f"not a spelled pitch: {name!r}")
    acc = m.group(2).count("#") - m.group(2).count("b")
    return 12 * (int(m.group(3)) + 1) + _STEP[m.group(1).upper()] + acc


def white_index(pitch: int) -> float:
    """Absolute white-key position of a pitch's left edge (C-1 = 0).

    For a black key this is its (fractional) left edge in white-key units.
    """
    octave, pc = divmod(pitch, 12)
    wi = _WHITE_INDEX[pc]
    if wi is not None:
        return 7.0 * octave + wi
    return 7.0 * octave + pc * BLACK_WIDTH


def count_white(lowest_pitch: int, n_keys: int) -> int:
    return sum(1 for p in range(lowest_pitch, lowest_pitch + n_keys) if not is_black(p))


@dataclass(frozen=True)
class KeyboardLayout:
    """Which keys an instrument has, and where each lies in rectified units."""

    lowest_pitch: int = 21
    n_keys: int = 88

    def __post_init__(self) -> None:
        if is_black(self.lowest_pitch):
            raise ValueError("a keyboard layout must start on a white key")
        if not 1 <= self.n_keys <= 128:
            raise ValueError("n_keys must be within 1..128")

    @property
    def highest_pitch(self) -> int:
        return self.lowest_pitch + self.n_keys - 1

    @property
    def pitches(self) -> range:
        return range(self.lowest_pitch, self.lowest_pitch + self.n_keys)

    @property
    def n_white(self) -> int:
        return count_white(self.lowest_pitch, self.n_keys)

    @property
    def origin(self) -> float:
        return white_index(self.lowest_pitch)

    def contains(self, pitch: int) -> bool:
        return self.lowest_pitch <= pitch <= self.highest_pitch

    def x_range(self, pitch: int) -> tuple[float, float]:
        """Left/right edge of the key's widest part (front for white keys)."""
        x0 = white_index(pitch) - self.origin
        return (x0, x0 + (BLACK_WIDTH if is_black(pitch) else 1.0))

    def centre_x(self, pitch: int) -> float:
        x0, x1 = self.x_range(pitch)
        return 0.5 * (x0 + x1)

    def width(self, pitch: int) -> float:
        return BLACK_WIDTH if is_black(pitch) else 1.0

    def polygon(self, pitch: int) -> np.ndarray:
        """Key outline (N x 2, rectified), clockwise from the back-left corner."""
        x0, x1 = self.x_range(pitch)
        if is_black(pitch):
            return np.array([[x0, 0.0], [x1, 0.0], [x1, BLACK_LENGTH], [x0, BLACK_LENGTH]])
        left_black = pitch - 1 >= self.lowest_pitch and is_black(pitch - 1)
        right_black = pitch + 1 <= self.highest_pitch and is_black(pitch + 1)
        bx0 = self.x_range(pitch - 1)[1] if left_black else x0
        bx1 = self.x_range(pitch + 1)[0] if right_black else x1
        pts = [[bx0, 0.0], [bx1, 0.0]]
        if right_black:
            pts += [[bx1, BLACK_LENGTH], [x1, BLACK_LENGTH]]
        pts += [[x1, 1.0], [x0, 1.0]]
        if left_black:
            pts += [[x0, BLACK_LENGTH], [bx0, BLACK_LENGTH]]
        return np.array(pts, dtype=np.float64)

    def key_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pitches, centre x, width) for every key, as arrays for vectorised use."""
        p = np.array(list(self.pitches), dtype=np.int16)
        cx = np.array([self.centre_x(int(q)) for q in p])
        w = np.array([self.width(int(q)) for q in p])
        return p, cx, w


def order_corners(pts: np.ndarray) -> np.ndarray:
    """Order four points as top-left, top-right, bottom-right, bottom-left."""
    pts = np.asarray(pts, dtype=np.float64).reshape(4, 2)
    by_y = pts[np.argsort(pts[:, 1])]
    top = by_y[:2][np.argsort(by_y[:2, 0])]
    bottom = by_y[2:][np.argsort(by_y[2:, 0])]
    return np.array([top[0], top[1], bottom[1], bottom[0]])


@dataclass(frozen=True)
class Lens:
    """Radial lens distortion about ``(cx, cy)``: the undistorted point of image pixel ``p`` is
    ``c + (p - c) (1 + k |p - c|^2 / r^2)`` (``r``: the frame's half-diagonal). ``k > 0`` is barrel
    distortion (a wide keyboard's ends squeezed), ``k < 0`` pincushion."""

    k: float
    cx: float
    cy: float
    r: float

    def undistort(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        d = p - [self.cx, self.cy]
        f = 1.0 + self.k * (d ** 2).sum(axis=-1, keepdims=True) / self.r ** 2
        return d * f + [self.cx, self.cy]

    def distort(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        d = p - [self.cx, self.cy]
        ru = np.sqrt((d ** 2).sum(axis=-1, keepdims=True)) / self.r
        rd = ru.copy()
        for _ in range(20):  # Newton on rd (1 + k rd^2) = ru
            rd = rd - (rd * (1 + self.k * rd ** 2) - ru) / (1 + 3 * self.k * rd ** 2)
        scale = np.where(ru > 0, rd / np.maximum(ru, 1e-12), 1.0)
        return d * scale + [self.cx, self.cy]

    def to_json(self) -> dict:
        return {"k": round(float(self.k), 6), "centre": [round(float(self.cx), 2), round(float(self.cy), 2)],
                "radius": round(float(self.r), 2)}

    @classmethod
    def from_json(cls, d: dict) -> "Lens":
        return cls(float(d["k"]), float(d["centre"][0]), float(d["centre"][1]), float(d["radius"]))

    @classmethod
    def for_frame(cls, k: float, width: int, height: int) -> "Lens":
        return cls(float(k), 0.5 * width, 0.5 * height, 0.5 * float(np.hypot(width, height)))


@dataclass(frozen=True)
class KeyboardGeometry:
    """A keyboard found in an image: its quad, its layout and the homography.

    ``corners`` are pixels of the frame turned by ``orientation`` (the frame itself when the
    camera shows the keyboard upright), in the order top-left, top-right, bottom-right,
    bottom-left, where *top* is the far end of the keys and *left* the low end.
    """

    corners: np.ndarray
    layout: KeyboardLayout = field(default_factory=KeyboardLayout)
    lens: Lens | None = None  # radial distortion, when the key row is measurably bent
    fit: object | None = field(default=None, compare=False)  # apfd.keyboard.verify.KeyboardFit
    orientation: Orientation = field(default_factory=Orientation)  # how the frames are turned upright

    def __post_init__(self) -> None:
        object.__setattr__(self, "corners", np.asarray(self.corners, dtype=np.float64).reshape(4, 2))

    @property
    def n_keys(self) -> int:
        return self.layout.n_keys

    @property
    def lowest_pitch(self) -> int:
        return self.layout.lowest_pitch

    @cached_property
    def homography(self) -> np.ndarray:
        """3x3 matrix mapping image pixels to rectified keyboard coordinates."""
        w = float(self.layout.n_white)
        dst = np.array([[0, 0], [w, 0], [w, 1], [0, 1]], dtype=np.float32)
        src = self.corners if self.lens is None else self.lens.undistort(self.corners)
        return cv2.getPerspectiveTransform(src.astype(np.float32), dst).astype(np.float64)

    @cached_property
    def inverse_homography(self) -> np.ndarray:
        return np.linalg.inv(self.homography)

    def to_rectified(self, points: np.ndarray) -> np.ndarray:
        if self.lens is not None:
            points = self.lens.undistort(points)
        return _apply_h(self.homography, points)

    def to_image(self, points: np.ndarray) -> np.ndarray:
        out = _apply_h(self.inverse_homography, points)
        return out if self.lens is None else self.lens.distort(out)

    @property
    def width_px(self) -> float:
        """Mean length of the front and back edges in pixels."""
        c = self.corners
        return float(0.5 * (np.linalg.norm(c[1] - c[0]) + np.linalg.norm(c[2] - c[3])))

    def key_polygons(self) -> dict[int, np.ndarray]:
        """Pitch -> key outline in image pixels (edges subdivided where a lens bends them)."""
        if self.lens is None:
            return {p: self.to_image(self.layout.polygon(p)) for p in self.layout.pitches}
        return {p: self.to_image(_subdivide(self.layout.polygon(p))) for p in self.layout.pitches}

    def to_json(self) -> dict:
        """``video.json``'s ``keyboard``: corners, size, lowest pitch, orientation, and the lens and
        the fit's verification where there are."""
        out = {
            "corners": [[round(float(x), 2), round(float(y), 2)] for x, y in self.corners],
            "n_keys": self.n_keys,
            "lowest_pitch": self.lowest_pitch,
            "orientation": self.orientation.to_json(),
        }
        if self.lens is not None:
            out["lens"] = self.lens.to_json()
        if self.fit is not None:
            out["fit"] = self.fit if isinstance(self.fit, dict) else self.fit.to_json()
        return out

    @classmethod
    def from_json(cls, d: dict) -> "KeyboardGeometry":
        """The geometry back from ``to_json`` (the fit record stays a dict: it is a report)."""
        lens = Lens.from_json(d["lens"]) if d.get("lens") else None
        return cls(np.array(d["corners"], dtype=np.float64),
                   KeyboardLayout(int(d["lowest_pitch"]), int(d["n_keys"])), lens, d.get("fit"),
                   Orientation.from_json(d.get("orientation")))


def _subdivide(poly: np.ndarray, n: int = 4) -> np.ndarray:
    """A polygon with every edge cut into ``n`` pieces (so a lens can bend it)."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        out += [a + (b - a) * t for t in np.arange(n) / n]
    return np.array(out)


def _apply_h(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    shape = pts.shape
    flat = pts.reshape(-1, 2)
    homog = np.concatenate([flat, np.ones((len(flat), 1))], axis=1) @ h.T
    with np.errstate(divide="ignore", invalid="ignore"):
        out = homog[:, :2] / homog[:, 2:3]
    return out.reshape(shape)
