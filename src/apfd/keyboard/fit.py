"""Homographies from the keyboard plane to the image.

A first fit from the black keys' centres, then a refit on the gaps between
white keys, which lie on the key plane (black-key tops stand above it and
shift with parallax), with a near-minimax fit that spreads lens distortion
over the keyboard.
"""

from __future__ import annotations

import cv2
import numpy as np

from apfd.keyboard.extent import Extent
from apfd.keyboard.geometry import Lens
from apfd.keyboard.pattern import BLACK_CENTRES
from apfd.keyboard.rectified import PROVISIONAL_BLACK, SX, Rectified
from apfd.keyboard.rows import Blob, KeyRow

#: Smallest lens term kept: below it the ends move by under about a quarter key, which the
#: near-minimax homography spreads better than an extrapolated radial term (Bach: k = -0.014
#: put the far corner 19 px out; the homography alone is within 3 px).
MIN_LENS_K = 0.025


def _edge_crossings(grey: np.ndarray, b: Blob, y: float) -> tuple[float, float] | None:
    """Sub-pixel left/right edge of a black key on image row ``y`` (half-level crossings)."""
    H, W = grey.shape
    yi = int(round(y))
    if not 0 <= yi < H:
        return None
    pad = int(max(3, round(1.3 * b.w)))
    xc = b.x_at(y)
    xa, xb = int(max(0, xc - pad)), int(min(W, xc + pad + 1))
    prof = grey[max(0, yi - 1): yi + 2, xa:xb].astype(np.float32).mean(axis=0)
    c = int(round(xc)) - xa
    if not 0 < c < len(prof) - 1:
        return None
    inner = float(prof[max(0, c - 1): c + 2].min())
    left, right = prof[:c], prof[c:]
    if len(left) < 2 or len(right) < 2:
        return None
    lv = 0.5 * (inner + float(left.max()))
    rv = 0.5 * (inner + float(right.max()))
    xl = _crossing(prof, c, -1, lv)
    xr = _crossing(prof, c, +1, rv)
    if xl is None or xr is None:
        return None
    return xa + xl, xa + xr


def _crossing(prof: np.ndarray, start: int, step: int, level: float) -> float | None:
    """Walk from ``start`` until the profile rises through ``level``; interpolate the position."""
    i = start
    while 0 <= i + step < len(prof):
        a, b = prof[i], prof[i + step]
        if a < level <= b:
            f = (level - a) / (b - a)
            return i + step * f + 0.5  # +0.5: pixel centres to edge coordinates
        i += step
    return None


def fit_homography(grey: np.ndarray, row: KeyRow, lens0: Lens | None = None) -> tuple[np.ndarray, Lens | None] | None:
    """Homography from provisional rectified coordinates to the image, from black-key edges.

    Provisional rectified ``y`` puts the back edge at 0 and the black-key ends
    at BLACK_LENGTH; the true front edge is found later. Only key centres are
    used: seen off-axis a black key's side face widens its dark area, so widths
    would fake perspective, while spacings between keys do not. Returns the homography
    (to undistorted image points) and the lens, where the row is measurably bent (about
    ``lens0``'s centre and radius: the frame's, unless a turned canvas holds the frame).
    """
    src, dst = [], []
    for b, k in zip(row.blobs, row.index):
        c = 7.0 * (k // 5) + BLACK_CENTRES[k % 5]
        for f in (0.2, 0.5, 0.8):
            y = b.y0 + f * b.h
            e = _edge_crossings(grey, b, y)
            if e is None:
                continue
            src.append([c, f * PROVISIONAL_BLACK])
            dst.append([0.5 * (e[0] + e[1]), y])
    if len(src) < 8:
        return None
    src_a = np.array(src, np.float64)
    dst_a = np.array(dst, np.float64)
    tol = max(1.5, 0.1 * np.median([b.w for b in row.blobs]))
    hmat, mask = cv2.findHomography(src_a, dst_a, cv2.RANSAC, tol)
    if hmat is None:
        return None
    inl = mask.ravel().astype(bool)
    if inl.sum() >= 8:
        hmat, _ = cv2.findHomography(src_a[inl], dst_a[inl], 0)
    # a bent row (lens distortion): the homography explains only the middle; a radial term
    # fitted with it on every matched black key explains the ends too
    if inl.mean() < 0.95 and len(src_a) >= 24:
        lens, h2 = _lens_from_keys(src_a, dst_a, hmat, lens0 or Lens.for_frame(0.0, grey.shape[1], grey.shape[0]),
                                   tol)
        if lens is not None:
            return h2, lens
    return hmat, None


def _lens_from_keys(src: np.ndarray, dst: np.ndarray, h0: np.ndarray, lens0: Lens, tol: float
                    ) -> tuple[Lens | None, np.ndarray]:
    """Homography and lens term from black-key centres (robust); the lens where it explains
    clearly more keys than the homography alone."""
    from scipy.optimize import least_squares

    def residual(p: np.ndarray) -> np.ndarray:
        m = np.append(p[:8], 1.0).reshape(3, 3)
        lens = Lens(float(p[8]), lens0.cx, lens0.cy, lens0.r)
        return (cv2.perspectiveTransform(src[None], m)[0] - lens.undistort(dst)).ravel()

    p0 = np.append((h0 / h0[2, 2]).ravel()[:8], 0.0)
    best = None
    for k0 in (0.0, 0.1, -0.1):
        p0[8] = k0
        res = least_squares(residual, p0, loss="soft_l1", f_scale=tol, max_nfev=600)
        err = np.linalg.norm(residual(res.x).reshape(-1, 2), axis=1)
        n_in = int((err < tol).sum())
        if best is None or n_in > best[0]:
            best = (n_in, res.x)
    m0 = np.append(p0[:8], 1.0).reshape(3, 3)
    flat_in = int((np.linalg.norm(cv2.perspectiveTransform(src[None], m0)[0] - dst, axis=1) < tol).sum())
    n_in, p = best
    if not MIN_LENS_K <= abs(p[8]) <= 0.5 or n_in < flat_in + max(3, 0.05 * len(src)):
        return None, h0
    err = np.linalg.norm(residual(p).reshape(-1, 2), axis=1)
    keep = err < tol
    res = least_squares(lambda q: residual(q).reshape(-1, 2)[keep].ravel(), p, max_nfev=400)
    return Lens(float(res.x[8]), lens0.cx, lens0.cy, lens0.r), np.append(res.x[:8], 1.0).reshape(3, 3)


def refit_on_gaps(hmat: np.ndarray, rect: Rectified, ext: Extent, back: float, front: float,
                  lens: Lens | None = None, lens0: Lens | None = None
                  ) -> tuple[np.ndarray, Lens | None] | None:
    """Refit the homography on the gaps between white keys, which lie on the key plane.

    Black-key tops stand above that plane, so seen off-axis they are displaced
    outwards (parallax, ~1 % at the ends of a wide shot); the white-key gaps are
    not. Gaps are measured in the front part of every key and, where no black
    key is in the way (E|F, B|C), also at the back; they are tracked from the
    middle outwards because lens distortion moves them smoothly away from the
    first model towards the ends.

    ``hmat`` maps rectified points to undistorted image points and ``lens`` those to the
    image. With ``lens0`` (the frame's centre and radius) a radial lens term is fitted with the homography,
    and kept where it makes the worst gap residual clearly smaller: a homography cannot
    follow a bent key row, and over a wide keyboard the ends then drift by a key or more.
    Returns the new (homography, lens), or None when the gaps do not support a refit.
    """
    ln = front - back
    bands = [((back + 0.7 * ln, back + 0.8 * ln), None), ((back + 0.82 * ln, back + 0.94 * ln), None),
             ((back + 0.08 * ln, back + 0.3 * ln), (0, 3))]
    src, dst = [], []
    for (v_a, v_b), classes in bands:
        js = [j for j in range(ext.left + 1, ext.right) if classes is None or j % 7 in classes]
        v = 0.5 * (v_a + v_b)
        for j, u in _track_gaps(rect, js, v_a, v_b, 1.0 if classes is None else 3.5).items():
            src.append([j, v])
            dst.append(to_image(np.array([[u, v]], np.float64), hmat, lens)[0])
    if len(src) < 16:
        return None
    src_a, dst_a = np.array(src, np.float64), np.array(dst, np.float64)
    ends = np.array([[ext.left, back], [ext.right, back], [ext.right, front], [ext.left, front]], np.float64)
    c0 = to_image(ends, hmat, lens)
    unit = float(np.linalg.norm(c0[1] - c0[0]) / max(1, ext.right - ext.left))
    und = dst_a if lens is None else lens.undistort(dst_a)
    h1, mask = cv2.findHomography(src_a, und, cv2.RANSAC, max(1.0, 0.1 * unit))
    if h1 is None or mask.sum() < max(16, 0.5 * len(src)):
        return None
    inl = mask.ravel().astype(bool)
    if lens0 is not None:  # the lens too: RANSAC again on the bent row, from the current lens
        lens1, h1 = _fit_lens(src_a, dst_a, h1, lens or lens0, unit)
        if lens1 is not None:
            err = np.linalg.norm(to_image(src_a, h1, lens1) - dst_a, axis=1)
            inl = err < max(1.0, 0.1 * unit)
            if inl.sum() < max(16, 0.5 * len(src)):
                return None
            lens1, h1 = _fit_lens(src_a[inl], dst_a[inl], h1, lens1, unit)
        lens = lens1
        und = dst_a if lens is None else lens.undistort(dst_a)
        if lens is None:
            h1, mask = cv2.findHomography(src_a, und, cv2.RANSAC, max(1.0, 0.1 * unit))
            if h1 is None or mask.sum() < max(16, 0.5 * len(src)):
                return None
            inl = mask.ravel().astype(bool)
    if lens is None:
        h1, _ = cv2.findHomography(src_a[inl], und[inl], 0)
        h1 = _fit_near_minimax(src_a[inl], und[inl], h1)
    # the gaps may only correct the black-key model (parallax, distortion), not replace it
    c1 = to_image(ends, h1, lens)
    if np.linalg.norm(c1 - c0, axis=1).max() > (0.6 if lens is None else 1.5) * unit:
        return None
    return h1, lens


def to_image(pts: np.ndarray, hmat: np.ndarray, lens: Lens | None) -> np.ndarray:
    """Rectified points (N x 2) to image pixels through ``hmat`` and the lens."""
    out = cv2.perspectiveTransform(np.asarray(pts, np.float64)[None], hmat)[0]
    return out if lens is None else lens.distort(out)


def _fit_lens(src: np.ndarray, dst: np.ndarray, h0: np.ndarray, lens0: Lens, unit: float
              ) -> tuple[Lens | None, np.ndarray]:
    """Homography and radial lens term together (near-minimax, residuals in undistorted pixels).

    Returns (lens, homography); the lens is None where it does not make the worst residual at
    least a third smaller and by a tenth of a key or more (then the plain homography is refitted).
    """
    from scipy.optimize import least_squares

    def residual(p: np.ndarray, lens: Lens) -> np.ndarray:
        m = np.append(p[:8], 1.0).reshape(3, 3)
        return (cv2.perspectiveTransform(src[None], m)[0] - lens.undistort(dst)).ravel()

    def lens_of(k: float) -> Lens:
        return Lens(float(k), lens0.cx, lens0.cy, lens0.r)

    hp = (h0 / h0[2, 2]).ravel()[:8]
    flat = Lens(0.0, lens0.cx, lens0.cy, lens0.r)
    h_flat, _ = cv2.findHomography(src, dst, 0)
    if h_flat is None:
        return None, h0
    pf = (h_flat / h_flat[2, 2]).ravel()[:8]
    pf = least_squares(lambda p: (residual(p, flat) / max(0.5, unit * 0.05)) ** 3, pf, method="lm",
                       max_nfev=400).x
    worst_flat = float(np.abs(residual(pf, flat)).reshape(-1, 2).max(axis=0).max())
    p0 = np.append(hp, lens0.k)
    scale = max(0.5, unit * 0.05)
    res = least_squares(lambda p: (residual(p, lens_of(p[8])) / scale) ** 3, p0, method="lm", max_nfev=800)
    k = float(res.x[8])
    worst = float(np.abs(residual(res.x, lens_of(k))).reshape(-1, 2).max(axis=0).max())
    if not MIN_LENS_K <= abs(k) <= 0.5 or not (worst < 0.67 * worst_flat and worst_flat - worst > 0.1 * unit):
        return None, np.append(pf, 1.0).reshape(3, 3)
    return lens_of(k), np.append(res.x[:8], 1.0).reshape(3, 3)


def _track_gaps(rect: Rectified, js: list[int], v_a: float, v_b: float, spacing: float) -> dict[int, float]:
    """Gap positions for boundaries ``js``, tracked outwards from the middle (j -> rectified x)."""
    if not js:
        return {}
    mid = len(js) // 2
    found: dict[int, float] = {}
    for order in (js[mid:], js[:mid][::-1]):
        recent: list[float] = [found[js[mid]] - js[mid]] if js[mid] in found else []
        for j in order:
            pred = float(np.median(recent[-3:])) if recent else 0.0
            width = 0.3 if recent else 0.35
            u = _gap_position(rect, j + pred, width, v_a, v_b)
            if u is None or (recent and abs(u - j - pred) > 0.12 * spacing):
                continue
            found[j] = u
            recent.append(u - j)
    return found


def _fit_near_minimax(src: np.ndarray, dst: np.ndarray, h0: np.ndarray) -> np.ndarray:
    """Refine a homography to keep its largest residuals small (L6 norm); ``src`` are inliers.

    Lens distortion bends the key row, which no homography follows; a
    least-squares fit then lets the ends (the corners) drift by several pixels,
    while a near-minimax fit spreads the error evenly over the keyboard.
    """
    from scipy.optimize import least_squares

    def project(p: np.ndarray, pts: np.ndarray) -> np.ndarray:
        m = np.append(p, 1.0).reshape(3, 3)
        return cv2.perspectiveTransform(pts[None], m)[0]

    p0 = (h0 / h0[2, 2]).ravel()[:8]
    scale = max(0.5, float(np.median(np.linalg.norm(project(p0, src) - dst, axis=1))))
    res = least_squares(lambda p: (((project(p, src) - dst) / scale) ** 3).ravel(), p0, method="lm", max_nfev=400)
    return np.append(res.x, 1.0).reshape(3, 3)


def _gap_position(rect: Rectified, u_c: float, half: float, v_a: float, v_b: float) -> float | None:
    """Rectified x of the dark line between two white keys, searched within ``half`` of ``u_c``."""
    p, ok = rect.patch(u_c - half, u_c + half, v_a, v_b)
    if p.shape[0] < 2 or p.shape[1] < 7 or not ok.all():
        return None
    prof = p.mean(axis=0)
    k = int(np.argmin(prof))
    if not 1 <= k < len(prof) - 1:
        return None
    if prof[k] > 0.93 * float(np.median(prof)):
        return None
    a, b, c = prof[k - 1], prof[k], prof[k + 1]
    den = a - 2 * b + c
    off = 0.5 * (a - c) / den if den > 0 else 0.0
    c0 = max(0, rect.col(u_c - half))
    return rect.u0 + (c0 + k + off) / SX
