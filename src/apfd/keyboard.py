"""Find the piano keyboard in video frames and name its keys.

The keyboard is found from its most distinctive structure, the row of black
keys: narrow dark blobs of equal size whose tops (back edge) and bottoms lie on
two lines and whose spacing follows the 2+3 pattern of an octave. Matching the
blobs to that pattern gives each black key's rectified position, from which a
first homography is fitted (so perspective and rotation are handled, and keys
are placed from the image rather than by interpolating between corners). It is
refitted on the gaps between white keys, which lie on the key plane (black-key
tops stand above it and shift with parallax), with a near-minimax fit that
spreads lens distortion over the keyboard. The back and front edges are
refined on the rectified image, the white keys are followed outwards to the
ends of the keyboard (or the frame edge), and the octave is chosen from the
instrument size or the piece's pitch range.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from apfd.errors import NoKeyboardError
from apfd.keys import BLACK_LENGTH, STANDARD_LOWEST, KeyboardGeometry, KeyboardLayout
from apfd.video import VideoInfo, cheap_sample_indices, keyframe_indices, probe, read_frames

#: Centres of the five black keys of an octave, white-key units from its C.
_BLACK_CENTRES = np.array([1.5, 3.5, 6.5, 8.5, 10.5]) * 7.0 / 12.0
#: Semitone of each white key of an octave (C D E F G A B).
_WHITE_SEMITONE = np.array([0, 2, 4, 5, 7, 9, 11])
_MIN_BLACK_KEYS = 7  # fewer matched black keys (about 1.5 octaves) is not evidence of a keyboard
_PROVISIONAL_BLACK = BLACK_LENGTH  # rectified y of black-key bottoms before refinement
_SX = 32.0  # rectified samples per white key (x)
_SY = 160.0  # rectified samples per unit of y
_KEY_LIKE = 0.75  # a white key is at least this bright relative to the keys just inside it


@dataclass(frozen=True)
class _Blob:
    """A dark, tall, narrow candidate black key.

    Black keys seen off-axis lean (their sides show), so the blob keeps the
    slope of its centre line, ``slope`` = dx/dy, and its mean width.
    """

    cx: float  # centre x at mid height
    y0: float
    y1: float
    w: float
    slope: float = 0.0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    def x_at(self, y: float) -> float:
        return self.cx + self.slope * (y - 0.5 * (self.y0 + self.y1))


@dataclass(frozen=True)
class _KeyRow:
    """Black keys matched to the octave pattern: blobs and their key indices."""

    blobs: list[_Blob]
    index: np.ndarray  # black-key index: octave * 5 + class (C# = 0 .. A# = 4)
    rms: float  # residual of the 1-D fit, white-key units

    @property
    def u_centre(self) -> np.ndarray:
        return 7.0 * (self.index // 5) + _BLACK_CENTRES[self.index % 5]


# ----------------------------------------------------------------- combining


def combine_frames(frames: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median of the frames' grey levels: removes hands and effects that move."""
    if not frames:
        raise NoKeyboardError("no keyboard found in 0 sampled frames")
    grey = [f if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    if len(grey) == 1:
        return grey[0].copy()
    stack = np.stack(grey)
    return np.partition(stack, len(grey) // 2, axis=0)[len(grey) // 2]


# ------------------------------------------------------------ black keys


def _black_blobs(grey: np.ndarray, bw: float) -> list[_Blob]:
    """Dark narrow blobs about ``bw`` pixels wide, separated from any dark background.

    A horizontal closing fills objects narrower than the kernel with the
    brightness beside them, so (closing - image) is high only on narrow dark
    things lying on a bright surface: black keys, not the dark fallboard.
    """
    k = int(round(2.2 * bw)) | 1
    closed = cv2.morphologyEx(grey, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (k, 1)))
    hat = cv2.subtract(closed, grey)
    mask = ((hat.astype(np.int16) > 8) & (hat.astype(np.float32) > 0.45 * closed)).astype(np.uint8)
    ow = max(2, int(round(bw / 3)))  # drop thin white-key gaps and stems
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (ow, 3)))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    out = []
    for i in range(1, n):
        x, y, bw_box, h, area = (int(v) for v in stats[i])
        mw = area / max(h, 1)
        if not (0.5 * bw <= mw <= 2.0 * bw and h >= 2.0 * mw and h >= 8 and bw_box <= mw + 0.5 * h):
            continue
        ys, xs = np.nonzero(labels[y:y + h, x:x + bw_box] == i)
        if len(ys) < 10:
            continue
        yc, xc = ys.mean(), xs.mean()
        vy = float(((ys - yc) ** 2).mean())
        slope = float(((ys - yc) * (xs - xc)).mean() / vy) if vy > 0 else 0.0
        if abs(slope) > 0.3:
            continue
        ym = 0.5 * (h - 1)
        out.append(_Blob(x + xc + slope * (ym - yc) + 0.5, float(y), float(y + h), float(mw), slope))
    return out


def _key_row_inliers(blobs: list[_Blob], rng: np.random.Generator) -> np.ndarray:
    """Indices of the largest set of blobs whose tops and bottoms lie on two lines (RANSAC)."""
    n = len(blobs)
    if n < _MIN_BLACK_KEYS:
        return np.zeros(0, dtype=int)
    cx = np.array([b.cx for b in blobs])
    top = np.array([b.y0 for b in blobs])
    bot = np.array([b.y1 for b in blobs])
    h = bot - top
    w = np.array([b.w for b in blobs])
    i, j = np.triu_indices(n, 1)
    ok = (np.abs(h[i] - h[j]) < 0.15 * np.maximum(h[i], h[j])) & (np.abs(cx[i] - cx[j]) > 2 * w[i])
    ok &= np.abs(w[i] - w[j]) < 0.4 * np.maximum(w[i], w[j])
    i, j = i[ok], j[ok]
    if len(i) == 0:
        return np.zeros(0, dtype=int)
    if len(i) > 4000:
        pick = rng.choice(len(i), 4000, replace=False)
        i, j = i[pick], j[pick]
    dx = cx[j] - cx[i]
    mt = (top[j] - top[i]) / dx
    mb = (bot[j] - bot[i]) / dx
    keep = (np.abs(mt) < 0.25) & (np.abs(mb) < 0.25)
    i, j, mt, mb = i[keep], j[keep], mt[keep], mb[keep]
    if len(i) == 0:
        return np.zeros(0, dtype=int)
    tol = np.maximum(2.0, 0.06 * 0.5 * (h[i] + h[j]))[:, None]
    pt = top[i][:, None] + mt[:, None] * (cx[None, :] - cx[i][:, None])
    pb = bot[i][:, None] + mb[:, None] * (cx[None, :] - cx[i][:, None])
    wref = 0.5 * (w[i] + w[j])[:, None]
    inl = (np.abs(top[None, :] - pt) < tol) & (np.abs(bot[None, :] - pb) < tol)
    inl &= np.abs(w[None, :] - wref) < 0.45 * wref
    best = int(np.argmax(inl.sum(axis=1)))
    idx = np.flatnonzero(inl[best])
    # refit both edges (quadratic: lens distortion bends them) and take the inliers again
    for _ in range(3):
        if len(idx) < 4:
            break
        deg = 2 if len(idx) >= 8 else 1
        at = np.polyfit(cx[idx], top[idx], deg)
        ab = np.polyfit(cx[idx], bot[idx], deg)
        hm = float(np.median(h[idx]))
        tl = max(2.0, 0.06 * hm)
        wm = float(np.median(w[idx]))
        idx = np.flatnonzero((np.abs(top - np.polyval(at, cx)) < tl) & (np.abs(bot - np.polyval(ab, cx)) < tl)
                             & (np.abs(w - wm) < 0.45 * wm))
    return idx


def _match_pattern(t: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Match sorted blob positions ``t`` (pixels along the key row) to the black-key pattern.

    Scale (pixels per white key) and phase are searched on the middle dozen
    blobs, where a linear map holds even under strong perspective; the match is
    then grown outwards with a quadratic map. Returns (black-key index per blob,
    rms residual in white-key units, boolean mask of accepted blobs).
    """
    n = len(t)
    mid = n // 2
    lo, hi = max(0, mid - 6), min(n, mid + 6)
    coef = _linear_pattern_fit(t[lo:hi])
    good = np.zeros(n, dtype=bool)
    while True:
        lo, hi = max(0, lo - 4), min(n, hi + 4)
        for _ in range(2):
            u = np.polyval(coef, t)
            idx = _nearest_black(u)
            uc = 7.0 * (idx // 5) + _BLACK_CENTRES[idx % 5]
            res = np.abs(u - uc)
            good = np.zeros(n, dtype=bool)
            good[lo:hi] = res[lo:hi] < 0.3
            # one blob per key among the accepted ones (the others get unique dummy indices)
            good &= ~_duplicated(np.where(good, idx, -10**6 - np.arange(n)), res)
            if good.sum() < 3:
                break
            deg = 2 if good.sum() >= 10 else 1
            coef = np.polyfit(t[good], uc[good], deg)
        if (lo == 0 and hi == n) or good.sum() < 3:
            break
    u = np.polyval(coef, t)
    idx = _nearest_black(u)
    uc = 7.0 * (idx // 5) + _BLACK_CENTRES[idx % 5]
    res = np.abs(u - uc)
    good = (res < 0.25) & ~_duplicated(idx, res)
    rms = float(np.sqrt(np.mean(res[good] ** 2))) if good.any() else np.inf
    return idx, rms, good


def _linear_pattern_fit(t: np.ndarray) -> np.ndarray:
    """Best linear map (pixels -> white-key units) putting the blobs ``t`` on black-key centres.

    Hypotheses: a middle blob is one of the five black keys of an octave, and
    the scale lies within a factor 0.6..1.6 of that implied by the median spacing.
    """
    s0 = float(np.median(np.diff(t))) / (7.0 / 6.0)
    scales = s0 * np.exp(np.linspace(np.log(0.6), np.log(1.6), 300))
    mid = len(t) // 2
    anchors = [a for a in (mid - 1, mid, mid + 1) if 0 <= a < len(t)]
    rel = np.array([t - t[a] for a in anchors for _ in _BLACK_CENTRES])  # (hyp, blob)
    base = np.array([c for _ in anchors for c in _BLACK_CENTRES])[:, None]
    u_all = rel[None, :, :] / scales[:, None, None] + base[None, :, :]  # (scale, hyp, blob)
    cost = (np.minimum(_pattern_residual(u_all), 0.25) ** 2).sum(axis=2)
    si, hi = np.unravel_index(int(np.argmin(cost)), cost.shape)
    a = anchors[hi // 5]
    s = scales[si]
    return np.array([1.0 / s, base[hi, 0] - t[a] / s])


def _pattern_residual(u: np.ndarray) -> np.ndarray:
    """Distance (white-key units) from each position to the nearest black-key centre."""
    k = (np.mod(u, 7.0) * (len(_RESIDUAL_TABLE) - 1) / 7.0).astype(np.int64)
    return _RESIDUAL_TABLE[k]


def _residual_table(n: int = 2801) -> np.ndarray:
    m = np.linspace(0.0, 7.0, n)[:, None]
    c = np.concatenate([_BLACK_CENTRES - 7.0, _BLACK_CENTRES, _BLACK_CENTRES + 7.0])
    return np.min(np.abs(m - c[None, :]), axis=1)


_RESIDUAL_TABLE = _residual_table()


def _nearest_black(u: np.ndarray) -> np.ndarray:
    """Index (octave*5 + class) of the black key whose centre is nearest each position."""
    octave = np.floor(u / 7.0)
    cand_oct = octave[:, None] + np.array([-1, 0, 1])[None, :]
    pos = 7.0 * cand_oct[:, :, None] + _BLACK_CENTRES[None, None, :]
    dist = np.abs(pos - u[:, None, None]).reshape(len(u), -1)
    k = np.argmin(dist, axis=1)
    o = cand_oct.reshape(len(u), 3)[np.arange(len(u)), k // 5]
    return (o * 5 + k % 5).astype(int)


def _duplicated(idx: np.ndarray, res: np.ndarray) -> np.ndarray:
    """True for every blob that shares its key index with a better-fitting blob."""
    dup = np.zeros(len(idx), dtype=bool)
    for v in np.unique(idx):
        where = np.flatnonzero(idx == v)
        if len(where) > 1:
            keep = where[np.argmin(res[where])]
            dup[where[where != keep]] = True
    return dup


def _find_key_row(grey: np.ndarray) -> _KeyRow | None:
    """Best black-key row over a range of key sizes (largest matched set wins)."""
    h, w = grey.shape
    rng = np.random.default_rng(0)
    best: _KeyRow | None = None
    bw = max(3.0, w / 220.0)
    while bw <= w / 22.0:
        blobs = _black_blobs(grey, bw)
        idx = _key_row_inliers(blobs, rng)
        bw *= 1.35
        if len(idx) < _MIN_BLACK_KEYS:
            continue
        row = [blobs[i] for i in idx]
        row.sort(key=lambda b: b.cx)
        cx = np.array([b.cx for b in row])
        top = np.array([b.y0 for b in row])
        m = np.polyfit(cx, top, 1)[0]
        t = cx * np.cos(np.arctan(m)) + top * np.sin(np.arctan(m))
        kidx, rms, good = _match_pattern(t)
        if good.sum() < _MIN_BLACK_KEYS or rms > 0.12:
            continue
        cand = _KeyRow([b for b, g in zip(row, good) if g], kidx[good], rms)
        if best is None or (len(cand.blobs), -cand.rms) > (len(best.blobs), -best.rms):
            best = cand
    return best


# --------------------------------------------------------------- homography


def _edge_crossings(grey: np.ndarray, b: _Blob, y: float) -> tuple[float, float] | None:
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


def _fit_homography(grey: np.ndarray, row: _KeyRow) -> np.ndarray | None:
    """Homography from provisional rectified coordinates to the image, from black-key edges.

    Provisional rectified ``y`` puts the back edge at 0 and the black-key ends
    at BLACK_LENGTH; the true front edge is found later. Only key centres are
    used: seen off-axis a black key's side face widens its dark area, so widths
    would fake perspective, while spacings between keys do not.
    """
    src, dst = [], []
    for b, k in zip(row.blobs, row.index):
        c = 7.0 * (k // 5) + _BLACK_CENTRES[k % 5]
        for f in (0.2, 0.5, 0.8):
            y = b.y0 + f * b.h
            e = _edge_crossings(grey, b, y)
            if e is None:
                continue
            src.append([c, f * _PROVISIONAL_BLACK])
            dst.append([0.5 * (e[0] + e[1]), y])
    if len(src) < 8:
        return None
    src_a = np.array(src, np.float64)
    dst_a = np.array(dst, np.float64)
    hmat, mask = cv2.findHomography(src_a, dst_a, cv2.RANSAC, max(1.5, 0.1 * np.median([b.w for b in row.blobs])))
    if hmat is None:
        return None
    inl = mask.ravel().astype(bool)
    if inl.sum() >= 8:
        hmat, _ = cv2.findHomography(src_a[inl], dst_a[inl], 0)
    return hmat


# ---------------------------------------------------------- rectified image


@dataclass(frozen=True)
class _Rectified:
    """The grey image resampled in provisional rectified coordinates."""

    img: np.ndarray  # float32
    valid: np.ndarray  # bool: sample inside the frame
    u0: float
    v0: float

    def col(self, u: float) -> int:
        return int(round((u - self.u0) * _SX))

    def row(self, v: float) -> int:
        return int(round((v - self.v0) * _SY))

    def patch(self, u_a: float, u_b: float, v_a: float, v_b: float) -> tuple[np.ndarray, np.ndarray]:
        ca, cb = max(0, self.col(u_a)), min(self.img.shape[1], self.col(u_b))
        ra, rb = max(0, self.row(v_a)), min(self.img.shape[0], self.row(v_b))
        return self.img[ra:rb, ca:cb], self.valid[ra:rb, ca:cb]


def _rectify(grey: np.ndarray, hmat: np.ndarray, u_range: tuple[float, float],
             v_range: tuple[float, float]) -> _Rectified:
    """Sample the image on a regular rectified grid (for profiles along and across keys)."""
    u0, u1 = u_range
    v0, v1 = v_range
    wpx = int(np.ceil((u1 - u0) * _SX))
    hpx = int(np.ceil((v1 - v0) * _SY))
    scale = np.array([[1.0 / _SX, 0, u0], [0, 1.0 / _SY, v0], [0, 0, 1]])
    m = hmat @ scale  # rectified-grid pixel -> image pixel
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    img = cv2.warpPerspective(grey.astype(np.float32), m, (wpx, hpx), flags=flags, borderValue=-1.0)
    return _Rectified(img, img >= 0, u0, v0)


def _refine_back(rect: _Rectified, row: _KeyRow) -> float:
    """Back edge: going up the narrow white strips between black keys, where they stop being bright.

    The first drop below half the strip's brightness is taken, not the strongest
    step: rendered keyboards often have a glowing line just above a dark band.
    """
    v_a, v_b = -0.3, 0.3
    prof = _median_profile(rect, _white_back_centres(row), v_a, v_b)
    if prof is None or len(prof) < int(0.5 * (v_b - v_a) * _SY):
        return 0.0
    inside = prof[_rect_rows(0.1, 0.25, v_a)]
    if inside.size == 0:
        return 0.0
    start = int(round((0.1 - v_a) * _SY))
    level = 0.5 * (float(np.median(inside)) + float(prof[:start].min()))
    hit = _first_below(prof, start, -1, level)
    return 0.0 if hit is None else v_a + hit / _SY


def _refine_front(rect: _Rectified, row: _KeyRow, back: float) -> float:
    """Front edge: going down the white keys (below the black ones), where they stop being bright.

    Falls back on the strongest bright -> dark step when the surface in front of
    the keys is itself bright.
    """
    lo, hi = int(np.floor(row.u_centre.min())), int(np.ceil(row.u_centre.max()))
    us = [j + 0.5 for j in range(lo, hi)]
    bl = _PROVISIONAL_BLACK - back
    v_a, v_b = back + bl * 1.1, back + bl * 2.3
    prof = _median_profile(rect, us, v_a, v_b)
    if prof is None or len(prof) < 10:
        return back + bl / 0.63
    n_in = max(3, int(0.12 * bl * _SY))
    inside = float(np.median(prof[:n_in]))
    level = 0.5 * (inside + float(prof.min()))
    hit = _first_below(prof, 0, +1, level)
    if hit is not None and prof.min() < 0.6 * inside:
        return v_a + hit / _SY
    sm = np.convolve(prof, np.ones(3) / 3, mode="same")
    d = sm[2:] - sm[:-2]
    d[:n_in] = 0
    return v_a + (int(np.argmin(d)) + 1) / _SY


def _rect_rows(v_lo: float, v_hi: float, v_a: float) -> slice:
    """Profile indices of rows v_lo..v_hi for a profile that starts at v_a."""
    return slice(int(round((v_lo - v_a) * _SY)), int(round((v_hi - v_a) * _SY)))


def _first_below(prof: np.ndarray, start: int, step: int, level: float) -> float | None:
    """Sub-pixel index where the profile, walked from ``start``, first falls below ``level``."""
    i = start
    while 0 <= i + step < len(prof):
        a, b = prof[i], prof[i + step]
        if a >= level > b:
            return i + step * (a - level) / (a - b)
        i += step
    return None


def _white_back_centres(row: _KeyRow) -> list[float]:
    """Rectified x of the white strips between adjacent detected black keys (at the back)."""
    us = []
    idx = row.index
    for a, b in zip(idx[:-1], idx[1:]):
        if b == a + 1:
            ca = 7.0 * (a // 5) + _BLACK_CENTRES[a % 5]
            cb = 7.0 * (b // 5) + _BLACK_CENTRES[b % 5]
            mid = 0.5 * (ca + cb)
            if cb - ca < 1.5:  # strip between two keys of a group: one white key wide
                us.append(mid)
            else:  # E|F or B|C: two strips
                us += [mid - 0.45, mid + 0.45]
    return us


def _median_profile(rect: _Rectified, us: list[float], v_a: float, v_b: float) -> np.ndarray | None:
    """Median over narrow columns at ``us`` of the rectified image from row v_a down to v_b.

    The profile stops at the first row where fewer than three columns lie in the frame.
    """
    ra, rb = rect.row(v_a), min(rect.row(v_b), rect.img.shape[0])
    if ra < 0 or rb - ra < 5:
        return None
    cols = []
    for u in us:
        c = rect.col(u)
        if 1 <= c < rect.img.shape[1] - 1:
            seg = rect.img[ra:rb, c - 1: c + 2].mean(axis=1)
            ok = rect.valid[ra:rb, c - 1: c + 2].all(axis=1)
            cols.append(np.where(ok, seg, np.nan))
    if len(cols) < 3:
        return None
    arr = np.array(cols)
    n_ok = np.isfinite(arr).sum(axis=0)
    end = int(np.argmax(n_ok < 3)) if (n_ok < 3).any() else arr.shape[1]
    if end < 5:
        return None
    return np.nanmedian(arr[:, :end], axis=0)


# ----------------------------------------------------------------- extent


def _key_brightness(rect: _Rectified, j: int, back: float, front: float) -> tuple[float, float]:
    """(median brightness, visible fraction) of white key ``j``'s front part."""
    ln = front - back
    p, v = rect.patch(j + 0.2, j + 0.8, back + 0.72 * ln, back + 0.95 * ln)
    if p.size == 0:
        return 0.0, 0.0
    vis = float(v.mean())
    return (float(np.median(p[v])) if v.any() else 0.0), vis


def _black_present(rect: _Rectified, k: int, back: float, black_end: float, white_ref: float) -> bool:
    """Whether black key ``k`` (octave*5 + class) is dark about where the pattern puts it.

    The window is wider than the key: black-key tops stand above the key plane
    and, seen off-axis, lie up to a third of a key outwards of their footprint.
    """
    c = 7.0 * (k // 5) + _BLACK_CENTRES[k % 5]
    bl = black_end - back
    p, v = rect.patch(c - 0.35, c + 0.35, back + 0.15 * bl, back + 0.7 * bl)
    if not v.any():
        return False
    return float(np.percentile(p[v], 30)) < 0.55 * white_ref


def _black_between(j: int) -> int | None:
    """Index of the black key at the boundary between white keys j-1 and j, if there is one."""
    pc = j % 7  # white key j's class (0 = C)
    if pc in (0, 3):  # C and F have no black key on their left
        return None
    octave = j // 7
    cls = {1: 0, 2: 1, 4: 2, 5: 3, 6: 4}[pc]
    return octave * 5 + cls


@dataclass(frozen=True)
class _Extent:
    """White-key boundaries of the keyboard (pattern units) and whether each end is the frame's."""

    left: int
    right: int
    left_cut: bool
    right_cut: bool


def _find_extent(rect: _Rectified, row: _KeyRow, back: float, front: float, black_end: float) -> _Extent:
    """Follow white keys outwards from the black-key row until the keyboard ends or the frame does.

    The walk starts inside the outermost black keys, so that a dark patch
    beside the keyboard taken for a black key must pass the key tests too.
    """
    uc = np.sort(row.u_centre)
    lo = int(np.floor(uc[1]))
    hi = int(np.ceil(uc[-2]))
    # black keys cut by the frame can put the first white keys outside it
    cut_lo = cut_hi = False
    while hi - lo > 1 and _key_brightness(rect, lo, back, front)[1] < 0.5:
        lo, cut_lo = lo + 1, True
    while hi - lo > 1 and _key_brightness(rect, hi - 1, back, front)[1] < 0.5:
        hi, cut_hi = hi - 1, True
    inner = [_key_brightness(rect, j, back, front)[0] for j in range(lo, hi)]
    left, left_cut = _walk(rect, lo, -1, inner[::-1], back, front, black_end)
    right, right_cut = _walk(rect, hi, +1, inner, back, front, black_end)
    return _Extent(left, right, left_cut or cut_lo, right_cut or cut_hi)


def _walk(rect: _Rectified, edge: int, step: int, near: list[float], back: float, front: float,
          black_end: float) -> tuple[int, bool]:
    """Extend the keyboard boundary ``edge`` by white keys in direction ``step`` (-1 left, +1 right).

    A key is added while its front is about as bright as the keys just inside
    (light often falls off towards the ends, so the reference moves along) and
    the black key the pattern puts beside it is there. Up to two keys that fail
    (lit in colour, under a hand) are accepted when the two keys beyond them
    pass. Returns the boundary and whether the frame edge stopped the walk.
    """
    near = list(near)
    while True:
        verdict = _key_verdict(rect, edge, step, near, back, front, black_end)
        if verdict == "key":
            edge += step
            continue
        if verdict in ("cut", "partial"):
            return edge + (step if verdict == "partial" else 0), True
        for skip in (1, 2):  # look past one or two odd keys
            e2 = edge + skip * step
            if _key_verdict(rect, e2, step, near, back, front, black_end, dry=True) == "key" and \
                    _key_verdict(rect, e2 + step, step, near, back, front, black_end, dry=True) == "key":
                edge = e2
                break
        else:
            return edge, False


def _key_verdict(rect: _Rectified, edge: int, step: int, near: list[float], back: float, front: float,
                 black_end: float, dry: bool = False) -> str:
    """Whether the white key beyond boundary ``edge`` is a key ('key'), partly outside the frame
    ('partial': at least half visible, 'cut': less), or not part of the keyboard ('end')."""
    j = edge - 1 if step < 0 else edge
    bright, vis = _key_brightness(rect, j, back, front)
    if vis < 0.5:
        return "cut" if (vis > 0.0 or _outside(rect, j)) else "end"
    # light falls off towards the ends (local reference), hands and lit keys are brighter (global one)
    ref = min(float(np.median(near[-3:])), float(np.median(near)))
    bk = _black_between(edge) if step < 0 else _black_between(j)
    if bright < _KEY_LIKE * ref or (bk is not None and not _black_present(rect, bk, back, black_end, ref)):
        return "end"
    if vis < 0.99:
        return "partial"
    if not dry:
        near.append(bright)
    return "key"


def _outside(rect: _Rectified, j: int) -> bool:
    """True when white key ``j`` lies beyond the frame (or the sampled grid)."""
    c = rect.col(j + 0.5)
    return c < 0 or c >= rect.img.shape[1] or not rect.valid[:, c].any()


# ------------------------------------------------------------------ naming


def _white_pitch(j: int, octave_shift: int) -> int:
    """MIDI pitch of white key ``j`` (pattern units, C at multiples of 7) for an octave shift."""
    return 12 * (j // 7 + octave_shift) + int(_WHITE_SEMITONE[j % 7])


def _choose_layout(ext: _Extent, pitch_range: tuple[int, int] | None) -> KeyboardLayout:
    """Name the keys: standard instrument sizes when both ends are seen, else the piece's range."""
    n_white = ext.right - ext.left

    def layout(shift: int) -> KeyboardLayout:
        lo = _white_pitch(ext.left, shift)
        hi = _white_pitch(ext.right - 1, shift)
        return KeyboardLayout(lo, hi - lo + 1)

    base = -(ext.left // 7)
    cands = []
    for s in range(base - 2, base + 12):
        c = layout(s)
        if 0 <= c.lowest_pitch and c.highest_pitch <= 127:
            cands.append(c)
    if not ext.left_cut and not ext.right_cut:
        for c in cands:
            if STANDARD_LOWEST.get(c.n_keys) == c.lowest_pitch:
                return c
        # an end key or two missed (e.g. lit, under a hand): the one placement inside a standard size
        for size in (88, 76, 61, 49):
            std = KeyboardLayout(STANDARD_LOWEST[size], size)
            fits = [c for c in cands if std.lowest_pitch <= c.lowest_pitch and c.highest_pitch <= std.highest_pitch]
            if len(fits) == 1 and n_white >= std.n_white - 6:
                return fits[0]
    if pitch_range is not None:
        pmin, pmax = pitch_range

        def fit(c: KeyboardLayout) -> tuple[float, float]:
            cover = min(pmax, c.highest_pitch) - max(pmin, c.lowest_pitch)
            centre = abs(0.5 * (c.lowest_pitch + c.highest_pitch) - 0.5 * (pmin + pmax))
            return (cover, -centre)

        return max(cands, key=fit)
    if not ext.left_cut:
        for c in cands:  # a seen left end: A0 (88 keys), E1 (76 keys)
            if c.lowest_pitch in (21, 28) and n_white <= 52:
                return c
    return min(cands, key=lambda c: abs(0.5 * (c.lowest_pitch + c.highest_pitch) - 64.5))


# ------------------------------------------------------------------ public


def detect_keyboard(frames: list[np.ndarray], pitch_range: tuple[int, int] | None = None) -> KeyboardGeometry:
    """Find the keyboard in frames of one video (fixed camera) and name its keys."""
    n = len(frames)
    grey = combine_frames(frames)
    row = _find_key_row(grey)
    if row is None:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    hmat = _fit_homography(grey, row)
    if hmat is None:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    umin, umax = float(row.u_centre.min()), float(row.u_centre.max())
    extra = max(2.0, 57.0 - (umax - umin)) + 2.0  # no keyboard has more than 57 white keys
    u_range, v_range = (umin - extra, umax + extra), (-0.4, 2.0)
    rect, back, front, ext = _measure(grey, hmat, row, u_range, v_range)
    better = _refit_on_gaps(hmat, rect, ext, back, front)
    if better is not None:
        hmat = better
        rect, back, front, ext = _measure(grey, hmat, row, u_range, v_range)
    black_ratio = (_PROVISIONAL_BLACK - back) / max(front - back, 1e-6)
    # at least a few white keys, at most the 97 keys (57 white) of the largest pianos, and
    # black keys about 0.65 as long as the white ones (0.64..0.69 measured on real keyboards)
    if not (3 <= ext.right - ext.left <= 57 and 0.5 <= black_ratio <= 0.8):
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    if not _looks_like_keys(rect, row, back, front):
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    layout = _choose_layout(ext, pitch_range)
    quad = np.array([[ext.left, back], [ext.right, back], [ext.right, front], [ext.left, front]], np.float64)
    corners = cv2.perspectiveTransform(quad[None], hmat)[0]
    if not _plausible_quad(corners, ext.right - ext.left):
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    return KeyboardGeometry(corners, layout)


def _measure(grey: np.ndarray, hmat: np.ndarray, row: _KeyRow, u_range: tuple[float, float],
             v_range: tuple[float, float]) -> tuple[_Rectified, float, float, _Extent]:
    """Rectify with ``hmat`` and find the back edge, the front edge and the two ends."""
    rect = _rectify(grey, hmat, u_range, v_range)
    back = _refine_back(rect, row)
    front = _refine_front(rect, row, back)
    return rect, back, front, _find_extent(rect, row, back, front, _PROVISIONAL_BLACK)


def _refit_on_gaps(hmat: np.ndarray, rect: _Rectified, ext: _Extent, back: float, front: float) -> np.ndarray | None:
    """Refit the homography on the gaps between white keys, which lie on the key plane.

    Black-key tops stand above that plane, so seen off-axis they are displaced
    outwards (parallax, ~1 % at the ends of a wide shot); the white-key gaps are
    not. Gaps are measured in the front part of every key and, where no black
    key is in the way (E|F, B|C), also at the back; they are tracked from the
    middle outwards because lens distortion moves them smoothly away from the
    first model towards the ends.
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
            dst.append(cv2.perspectiveTransform(np.array([[[u, v]]], np.float64), hmat)[0, 0])
    if len(src) < 16:
        return None
    src_a, dst_a = np.array(src, np.float64), np.array(dst, np.float64)
    ends = np.array([[[ext.left, back], [ext.right, back], [ext.right, front], [ext.left, front]]], np.float64)
    c0 = cv2.perspectiveTransform(ends, hmat)[0]
    unit = float(np.linalg.norm(c0[1] - c0[0]) / max(1, ext.right - ext.left))
    h1, mask = cv2.findHomography(src_a, dst_a, cv2.RANSAC, max(1.0, 0.1 * unit))
    if h1 is None or mask.sum() < max(16, 0.5 * len(src)):
        return None
    inl = mask.ravel().astype(bool)
    h1, _ = cv2.findHomography(src_a[inl], dst_a[inl], 0)
    h1 = _fit_near_minimax(src_a[inl], dst_a[inl], h1)
    # the gaps may only correct the black-key model (parallax, distortion), not replace it
    c1 = cv2.perspectiveTransform(ends, h1)[0]
    if np.linalg.norm(c1 - c0, axis=1).max() > 0.6 * unit:
        return None
    return h1


def _track_gaps(rect: _Rectified, js: list[int], v_a: float, v_b: float, spacing: float) -> dict[int, float]:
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


def _gap_position(rect: _Rectified, u_c: float, half: float, v_a: float, v_b: float) -> float | None:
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
    return rect.u0 + (c0 + k + off) / _SX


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


def _looks_like_keys(rect: _Rectified, row: _KeyRow, back: float, front: float) -> bool:
    """White keys must be clearly brighter than the black keys between them."""
    lo, hi = int(np.floor(row.u_centre.min())), int(np.ceil(row.u_centre.max()))
    white = np.median([_key_brightness(rect, j, back, front)[0] for j in range(lo, hi)])
    bl = _PROVISIONAL_BLACK - back
    dark = []
    for k in row.index:
        c = 7.0 * (k // 5) + _BLACK_CENTRES[k % 5]
        p, v = rect.patch(c - 0.12, c + 0.12, back + 0.2 * bl, back + 0.7 * bl)
        if v.any():
            dark.append(float(np.median(p[v])))
    return bool(dark) and white > 20 and float(np.median(dark)) < 0.6 * white


def detect_keyboard_in_video(path: Path, n_frames: int = 24, seed: int = 0,
                             pitch_range: tuple[int, int] | None = None,
                             info: VideoInfo | None = None) -> KeyboardGeometry:
    """Detect the keyboard on about ``n_frames`` seeded random frames of a video, chosen
    near keyframes so that reading them costs little (``cheap_sample_indices``); ``info``:
    the video's probe when the caller has it."""
    info = info or probe(Path(path))
    keys = keyframe_indices(Path(path), info.fps)
    idx = cheap_sample_indices(info.n_frames, n_frames, keys, seed)
    frames = list(read_frames(Path(path), idx, keys).values())
    return detect_keyboard(frames, pitch_range)


def draw_keyboard(image: np.ndarray, geometry: KeyboardGeometry) -> np.ndarray:
    """Debug image: the quad, every key outline, and the name of each C."""
    from apfd.keyboard_debug import draw

    return draw(image, geometry)
