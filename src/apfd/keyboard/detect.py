"""Detect the keyboard: the driver that runs the steps and rejects what is not a keyboard.

Frames are combined, the black-key row found, the homography fitted and refitted,
the edges and ends measured, the result checked for plausibility, and the keys named.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from apfd.errors import NoKeyboardError
from apfd.keyboard.edges import refine_back, refine_front
from apfd.keyboard.extent import Extent, find_extent, key_brightness
from apfd.keyboard.fit import fit_homography, refit_on_gaps, to_image
from apfd.keyboard.geometry import KeyboardGeometry, Lens
from apfd.keyboard.layout import choose_layout
from apfd.keyboard.pattern import BLACK_CENTRES
from apfd.keyboard.rectified import PROVISIONAL_BLACK, Rectified, rectify
from apfd.keyboard.rows import KeyRow, find_key_row
from apfd.keyboard.verify import check, make_fit, verify_fit
from apfd.sparse_decode import cheap_sample_indices, keyframe_indices, read_frames
from apfd.video import VideoInfo, probe


def combine_frames(frames: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median of the frames' grey levels: removes hands and effects that move."""
    if not frames:
        raise NoKeyboardError("no keyboard found in 0 sampled frames")
    grey = [f if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    if len(grey) == 1:
        return grey[0].copy()
    stack = np.stack(grey)
    return np.partition(stack, len(grey) // 2, axis=0)[len(grey) // 2]


def detect_keyboard(frames: list[np.ndarray], pitch_range: tuple[int, int] | None = None,
                    allow_unreliable: bool = False) -> KeyboardGeometry:
    """Find the keyboard in frames of one video (fixed camera), name its keys and verify the fit.

    Raises ``NoKeyboardError`` where there is no keyboard and ``KeyboardFitError`` where the
    fit is unreliable (unless ``allow_unreliable``: then ``geometry.fit`` says so)."""
    n = len(frames)
    grey = combine_frames(frames)
    row = find_key_row(grey)
    if row is None:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    first = fit_homography(grey, row)
    if first is None:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    hmat, lens = first
    umin, umax = float(row.u_centre.min()), float(row.u_centre.max())
    extra = max(2.0, 57.0 - (umax - umin)) + 2.0  # no keyboard has more than 57 white keys
    u_range, v_range = (umin - extra, umax + extra), (-0.4, 2.0)
    rect, back, front, ext = _measure(grey, hmat, lens, row, u_range, v_range)
    # refit on the white-key gaps (and a lens term where the key row is bent) until the
    # keyboard's extent stops growing: a bent row's ends are only reached once it is modelled
    for i in range(4):
        better = refit_on_gaps(hmat, rect, ext, back, front, lens, frame=(grey.shape[1], grey.shape[0]))
        if better is None:
            break
        hmat, lens = better
        prev = ext
        rect, back, front, ext = _measure(grey, hmat, lens, row, u_range, v_range)
        if lens is None or (ext.left, ext.right) == (prev.left, prev.right):
            break
    black_ratio = (PROVISIONAL_BLACK - back) / max(front - back, 1e-6)
    # at least a few white keys, at most the 97 keys (57 white) of the largest pianos, and
    # black keys about 0.65 as long as the white ones (0.64..0.69 measured on real keyboards)
    if not (3 <= ext.right - ext.left <= 57 and 0.5 <= black_ratio <= 0.8):
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    if not _looks_like_keys(rect, row, back, front):
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    if not _plausible_quad(_quad(hmat, lens, ext.left, ext.right, back, front), ext.right - ext.left):
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    inner = [key_brightness(rect, j, back, front)[0] for j in range(ext.left, ext.right)]
    layout, origin, choice = choose_layout(ext, pitch_range, _evidence(rect, ext, inner, back, front))
    white_ref = float(np.median(inner))
    fit = make_fit(verify_fit(rect, layout, origin, back, front, PROVISIONAL_BLACK, white_ref), choice)
    corners = _quad(hmat, lens, origin, origin + layout.n_white, back, front)
    geo = KeyboardGeometry(corners, layout, lens, fit)
    check(fit, allow_unreliable)
    return geo


def _quad(hmat: np.ndarray, lens: Lens | None, left: float, right: float, back: float, front: float) -> np.ndarray:
    quad = np.array([[left, back], [right, back], [right, front], [left, front]], np.float64)
    return to_image(quad, hmat, lens)


def _evidence(rect: Rectified, ext: Extent, inner: list[float], back: float, front: float):
    """Evidence that pattern slot ``j`` holds a white key: 1 clear, 0 none, None off the frame.

    Brightness is judged against the nearest keys inside the measured extent (light falls
    off towards the ends), and the black keys the pattern puts beside the slot must be there.
    """
    from apfd.keyboard.extent import _black_present
    from apfd.keyboard.pattern import black_between

    def ev(j: int) -> float | None:
        bright, vis = key_brightness(rect, j, back, front)
        if vis < 0.5:
            return None
        k = int(np.clip(j, ext.left, ext.right - 1)) - ext.left
        near = inner[max(0, k - 2): k + 3]
        ref = float(np.median(near)) if near else float(np.median(inner))
        if ref <= 0:
            return None
        e = float(np.clip((bright / ref - 0.35) / 0.4, 0.0, 1.0))
        for b in (black_between(j), black_between(j + 1)):
            if b is not None and not _black_present(rect, b, back, PROVISIONAL_BLACK, ref):
                e *= 0.3
        return e

    return ev


def _measure(grey: np.ndarray, hmat: np.ndarray, lens: Lens | None, row: KeyRow, u_range: tuple[float, float],
             v_range: tuple[float, float]) -> tuple[Rectified, float, float, Extent]:
    """Rectify with ``hmat`` (and the lens) and find the back edge, the front edge and the two ends."""
    rect = rectify(grey, hmat, u_range, v_range, lens)
    back = refine_back(rect, row)
    front = refine_front(rect, row, back)
    return rect, back, front, find_extent(rect, row, back, front, PROVISIONAL_BLACK)


def _plausible_quad(c: np.ndarray, n_white: int) -> bool:
    """A keyboard seen from above: convex, near-parallel front and back, keys longer than wide."""
    if not cv2.isContourConvex(c.astype(np.float32).reshape(-1, 1, 2)):
        return False
    back, front = np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[2] - c[3])
    left, right = np.linalg.norm(c[3] - c[0]), np.linalg.norm(c[2] - c[1])
    if not 0.75 < back / front < 1.33 or not 0.6 < left / right < 1.67:
        return False
    key_aspect = 0.5 * (left + right) / (0.5 * (back + front) / n_white)
    return 2.5 < key_aspect < 14.0


def _looks_like_keys(rect: Rectified, row: KeyRow, back: float, front: float) -> bool:
    """White keys must be clearly brighter than the black keys between them."""
    lo, hi = int(np.floor(row.u_centre.min())), int(np.ceil(row.u_centre.max()))
    white = np.median([key_brightness(rect, j, back, front)[0] for j in range(lo, hi)])
    bl = PROVISIONAL_BLACK - back
    dark = []
    for k in row.index:
        c = 7.0 * (k // 5) + BLACK_CENTRES[k % 5]
        p, v = rect.patch(c - 0.12, c + 0.12, back + 0.2 * bl, back + 0.7 * bl)
        if v.any():
            dark.append(float(np.median(p[v])))
    return bool(dark) and white > 20 and float(np.median(dark)) < 0.6 * white


def detect_keyboard_in_video(path: Path, n_frames: int = 24, seed: int = 0,
                             pitch_range: tuple[int, int] | None = None,
                             info: VideoInfo | None = None, allow_unreliable: bool = False) -> KeyboardGeometry:
    """Detect the keyboard on about ``n_frames`` seeded random frames of a video, chosen
    near keyframes so that reading them costs little (``cheap_sample_indices``); ``info``:
    the video's probe when the caller has it."""
    info = info or probe(Path(path))
    keys = keyframe_indices(Path(path), info.fps)
    idx = cheap_sample_indices(info.n_frames, n_frames, keys, seed)
    frames = list(read_frames(Path(path), idx, keys).values())
    return detect_keyboard(frames, pitch_range, allow_unreliable)
