"""The keyboard of an image that shows it upright: the steps in order, and the checks that reject
what is not a keyboard.

The black-key row found, the homography fitted and refitted, the edges and ends measured, the
result checked for plausibility, the keys named and the fit verified (not yet judged: the caller
compares orientations first, ``apfd.keyboard.detect``).
"""

from __future__ import annotations

import cv2
import numpy as np

from apfd.errors import NoKeyboardError
from apfd.keyboard.edges import refine_back, refine_front
from apfd.keyboard.extent import Extent, find_extent, key_brightness
from apfd.keyboard.fit import fit_homography, refit_on_gaps, to_image
from apfd.keyboard.geometry import KeyboardGeometry, Lens
from apfd.keyboard.layout import choose_layout
from apfd.keyboard.orientation import Orientation
from apfd.keyboard.pattern import BLACK_CENTRES
from apfd.keyboard.rectified import PROVISIONAL_BLACK, Rectified, rectify
from apfd.keyboard.rows import KeyRow, find_key_row
from apfd.keyboard.verify import make_fit, verify_fit


def detect_upright(grey: np.ndarray, n: int, pitch_range: tuple[int, int] | None = None,
                   orientation: Orientation = Orientation(), outside: np.ndarray | None = None,
                   frame: tuple[int, int] | None = None) -> KeyboardGeometry:
    """The keyboard of a combined grey image that shows it upright (far end up, rotation within
    ~15°), named and verified but not yet judged (``check``); ``outside``: the turned canvas's
    pixels that are not the frame's (they count as off the frame); ``frame``: the (width, height)
    of the frame the canvas holds, whose half-diagonal a lens term is measured by (the canvas's
    centre is the frame's)."""
    h, w = grey.shape
    lens0 = Lens(0.0, 0.5 * w, 0.5 * h, 0.5 * float(np.hypot(*(frame or (w, h)))))
    row = find_key_row(grey)
    if row is None:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    first = fit_homography(grey, row, lens0)
    if first is None:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    hmat, lens = first
    umin, umax = float(row.u_centre.min()), float(row.u_centre.max())
    extra = max(2.0, 57.0 - (umax - umin)) + 2.0  # no keyboard has more than 57 white keys
    u_range, v_range = (umin - extra, umax + extra), (-0.4, 2.0)
    seen = grey if outside is None else np.where(outside, -1.0, grey.astype(np.float32))
    rect, back, front, ext = _measure(seen, hmat, lens, row, u_range, v_range)
    # refit on the white-key gaps (and a lens term where the key row is bent) until the
    # keyboard's extent stops growing: a bent row's ends are only reached once it is modelled
    for i in range(4):
        better = refit_on_gaps(hmat, rect, ext, back, front, lens, lens0)
        if better is None:
            break
        hmat, lens = better
        prev = ext
        rect, back, front, ext = _measure(seen, hmat, lens, row, u_range, v_range)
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
    return KeyboardGeometry(corners, layout, lens, fit, orientation)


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
