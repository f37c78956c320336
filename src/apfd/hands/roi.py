"""Rotated hand regions: from palms or landmarks to a square crop and back.

A region is a rotated square in image pixels. ``crop_matrix`` gives the 2x3
affine mapping crop pixels to image pixels (used with ``WARP_INVERSE_MAP``), so
that landmarks predicted in the crop map back with the same matrix. Rotations
follow MediaPipe: an angle ``r`` turns the crop's "up" (-y) towards the image
direction ``(sin r, -cos r)``, i.e. towards the fingers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from apfd.hands.palm import KP_MIDDLE_MCP, KP_WRIST
from apfd.hands.topology import ROI_LANDMARKS

#: Landmarks used for the next frame's region (MediaPipe hand_landmarks_to_rect).
_ROI_LANDMARKS = np.array(ROI_LANDMARKS)


@dataclass(frozen=True)
class Roi:
    """A rotated square: centre (px), side (px), rotation (radians)."""

    cx: float
    cy: float
    size: float
    angle: float

    def moved(self, shift: np.ndarray | None) -> "Roi":
        """The region moved by ``shift`` (dx, dy image pixels; None: where it is)."""
        if shift is None:
            return self
        return Roi(self.cx + float(shift[0]), self.cy + float(shift[1]), self.size, self.angle)

    def corners(self) -> np.ndarray:
        """The four corners in image pixels (crop TL, TR, BR, BL)."""
        local = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
        m = crop_matrix(self, 1)
        return local @ m[:, :2].T + m[:, 2]


def normalize_radians(a: float) -> float:
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


def _rotation(p0: np.ndarray, p1: np.ndarray) -> float:
    """Angle that turns the direction p0 -> p1 to image-vertical (up)."""
    return normalize_radians(math.pi / 2 - math.atan2(-(p1[1] - p0[1]), p1[0] - p0[0]))


def _transform(cx: float, cy: float, w: float, h: float, angle: float,
               scale: float, shift_y: float) -> Roi:
    """MediaPipe RectTransformation: shift along the rotated y axis, square, scale."""
    c, s = math.cos(angle), math.sin(angle)
    dy = h * shift_y
    cx, cy = cx - dy * s, cy + dy * c
    return Roi(cx, cy, max(w, h) * scale, angle)


def roi_from_palm(box: np.ndarray, keypoints: np.ndarray, scale: float = 2.6,
                  shift_y: float = -0.5) -> Roi:
    """Hand region from a palm box (x0,y0,x1,y1 px) and its 7 keypoints (px)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    angle = _rotation(keypoints[KP_WRIST], keypoints[KP_MIDDLE_MCP])
    return _transform((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0, angle, scale, shift_y)


def roi_from_landmarks(landmarks: np.ndarray, scale: float = 2.0, shift_y: float = -0.1) -> Roi:
    """Next-frame region from 21 landmarks (px), as MediaPipe's tracking loop does."""
    pts = np.asarray(landmarks, np.float64)[_ROI_LANDMARKS, :2]
    wrist = pts[0]
    # partial indices: 4 = index MCP, 6 = middle MCP, 8 = ring MCP
    p1 = ((pts[4] + pts[8]) / 2 + pts[6]) / 2
    angle = _rotation(wrist, p1)
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    c, s = math.cos(angle), math.sin(angle)
    rot_inv = np.array([[c, s], [-s, c]])  # R(-angle)
    proj = (pts - centre) @ rot_inv.T
    plo, phi = proj.min(0), proj.max(0)
    pc = (plo + phi) / 2
    rot = np.array([[c, -s], [s, c]])
    cx, cy = centre + rot @ pc
    w, h = phi - plo
    return _transform(float(cx), float(cy), float(w), float(h), angle, scale, shift_y)


def crop_matrix(roi: Roi, out_size: int, mirror: bool = False) -> np.ndarray:
    """2x3 affine taking crop pixels (0..out_size) to image pixels.

    With ``mirror`` the crop is the horizontal mirror image of the region, so a
    left hand looks like a right hand to the model; the same matrix still maps
    its predictions back to the image.
    """
    c, s = math.cos(roi.angle), math.sin(roi.angle)
    k = roi.size / out_size
    a = np.array([[c, -s], [s, c]]) * k
    if mirror:
        a = a @ np.array([[-1.0, 0.0], [0.0, 1.0]])
    t = np.array([roi.cx, roi.cy]) - a @ np.array([out_size / 2, out_size / 2])
    return np.hstack([a, t[:, None]])


def crop(image: np.ndarray, matrix: np.ndarray, out_size: int,
         border: int = cv2.BORDER_CONSTANT) -> np.ndarray:
    """Sample the region of ``matrix`` (crop -> image) into an out_size square."""
    return cv2.warpAffine(image, matrix, (out_size, out_size),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=border)


def to_image(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Map crop-pixel points (..., 2 or 3) to image pixels; z is scaled like x."""
    pts = np.asarray(points, np.float64)
    out = pts.copy()
    out[..., :2] = pts[..., :2] @ matrix[:, :2].T + matrix[:, 2]
    if pts.shape[-1] > 2:
        out[..., 2] = pts[..., 2] * math.hypot(matrix[0, 0], matrix[1, 0])
    return out


def to_crop(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_image` for (..., 2) points."""
    a = matrix[:, :2]
    return (np.asarray(points, np.float64)[..., :2] - matrix[:, 2]) @ np.linalg.inv(a).T


def box_from_landmarks(landmarks: np.ndarray, margin: float = 0.05) -> np.ndarray:
    """Axis-aligned box (x0,y0,x1,y1) around the landmarks, grown by ``margin`` per side."""
    pts = np.asarray(landmarks)[:, :2]
    lo, hi = pts.min(0), pts.max(0)
    pad = (hi - lo) * margin
    return np.concatenate([lo - pad, hi + pad]).astype(np.float64)
