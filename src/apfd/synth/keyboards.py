"""Keyboard stress scenes: rendered keyboards with every key's true place, for the keyboard detector.

A scene is a keyboard of a real size (or a cut part of one) drawn through a
perspective camera (keystone, one end nearer, rotation up to ±15°), then bent
by a radial lens model (barrel or pincushion), lit unevenly (vignetting,
shadowed ends), with instrument effects (lit keys, a glow line), a fallboard
that reflects the keys, and hands that cover the ends in some of the frames.
The truth is every key's centre in image pixels through the same camera and
lens, so a detector's lattice can be scored key by key.

Lens model (image centre ``c``, half-diagonal ``R``): the undistorted point of
an image pixel ``p`` is ``c + (p - c) (1 + k |p - c|² / R²)``; ``k > 0`` is
barrel (the ends of a wide keyboard are squeezed), ``k < 0`` pincushion.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from apfd.keyboard.geometry import (
    BLACK_LENGTH,
    STANDARD_LOWEST,
    KeyboardGeometry,
    KeyboardLayout,
    is_black,
)

#: Key length in white-key widths (150 mm / 23.5 mm).
KEY_ASPECT = 6.4


@dataclass(frozen=True)
class StressCase:
    """One scene. ``cut``: 'left' / 'right' / 'both' pushes that end ``cut_keys`` white keys out of
    the frame; ``hands_ends``: share of frames with a hand over each end; ``expect``: 'ok' or 'error'
    (a deliberately undecidable or non-piano scene)."""

    name: str
    n_keys: int = 88
    lowest: int = 21
    size: tuple[int, int] = (960, 540)
    fill: float = 0.94
    rotation_deg: float = 0.0
    keystone: float = 0.04  # back edge shorter than the front by this share
    yaw: float = 0.0  # one end nearer the camera: left end taller by this share, right shorter
    lens_k: float = 0.0
    vignette: float = 0.0
    dim_ends: float = 0.0  # brightness lost at the two ends (shadow), 0..1
    cut: str | None = None
    cut_keys: float = 0.0
    lit: int = 0
    reflection: float = 0.0
    hands_ends: float = 0.0
    n_frames: int = 1
    seed: int = 0
    pitch_range: tuple[int, int] | None = None
    kind: str = "piano"  # 'piano' or 'no-piano'
    expect: str = "ok"

    @property
    def layout(self) -> KeyboardLayout:
        return KeyboardLayout(self.lowest, self.n_keys)


@dataclass
class StressScene:
    """Frames and truth: ``centres`` pitch -> image point of the key's centre (white keys at 0.8
    of their length, black at 0.35), ``unit`` pitch -> local white-key width in pixels, ``visible``:
    the keys whose front centre is inside the frame."""

    case: StressCase
    frames: list[np.ndarray]
    centres: dict[int, np.ndarray] = field(default_factory=dict)
    unit: dict[int, float] = field(default_factory=dict)
    visible: list[int] = field(default_factory=list)
    left_seen: bool = True
    right_seen: bool = True

    @property
    def visible_layout(self) -> KeyboardLayout | None:
        """The keys a detector should report: the visible run, from a white key to a white key."""
        white = [p for p in self.visible if not is_black(p)]
        if not white:
            return None
        return KeyboardLayout(min(white), max(white) - min(white) + 1)


def _camera(case: StressCase) -> KeyboardGeometry:
    """The undistorted keyboard quad: the keyboard (cut or whole) across ``fill`` of the frame."""
    w, h = case.size
    lay = case.layout
    n = lay.n_white
    kw = case.fill * w / n
    if case.cut in ("left", "right"):
        kw = case.fill * w / max(n - case.cut_keys, 3)
    elif case.cut == "both":
        kw = case.fill * w / max(n - 2 * case.cut_keys, 3)
    key_len = KEY_ASPECT * kw
    if key_len > 0.3 * h:
        key_len = 0.3 * h
        kw = key_len / KEY_ASPECT
    width = kw * n
    x0 = 0.5 * (w - width)
    if case.cut == "left":
        x0 = -case.cut_keys * kw
    elif case.cut == "right":
        x0 = w - (n - case.cut_keys) * kw
    y0 = 0.5 * h - 0.5 * key_len
    ys, yw = case.keystone, case.yaw
    pts = np.array([[0.5 * ys * width, -0.5 * yw * key_len], [width - 0.5 * ys * width, 0.5 * yw * key_len],
                    [width, key_len * (1 - 0.5 * yw)], [0.0, key_len * (1 + 0.5 * yw)]])
    pts += [x0, y0]
    a = np.deg2rad(case.rotation_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = np.array([0.5 * w, y0 + 0.5 * key_len])
    corners = (pts - centre) @ rot.T + centre
    # keep the rotated keyboard inside the frame height
    lo, hi = corners[:, 1].min(), corners[:, 1].max()
    corners[:, 1] += 0.5 * h - 0.5 * (lo + hi)
    return KeyboardGeometry(corners, lay)


def _lens_maps(case: StressCase) -> tuple[np.ndarray, np.ndarray] | None:
    """remap() maps: for each output (distorted) pixel the undistorted source pixel."""
    if case.lens_k == 0.0:
        return None
    w, h = case.size
    c = np.array([0.5 * w, 0.5 * h])
    r2max = float(c @ c)
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32) + 0.5, np.arange(h, dtype=np.float32) + 0.5)
    dx, dy = xs - c[0], ys - c[1]
    f = 1.0 + case.lens_k * (dx * dx + dy * dy) / r2max
    return (c[0] + dx * f - 0.5).astype(np.float32), (c[1] + dy * f - 0.5).astype(np.float32)


def distort_points(case: StressCase, pts: np.ndarray) -> np.ndarray:
    """Undistorted image points -> where the lens puts them (inverse of the remap model)."""
    pts = np.asarray(pts, np.float64)
    if case.lens_k == 0.0:
        return pts.copy()
    w, h = case.size
    c = np.array([0.5 * w, 0.5 * h])
    r2max = float(c @ c)
    u = pts - c
    ru = np.linalg.norm(u, axis=-1, keepdims=True)
    rd = ru.copy()
    for _ in range(30):  # rd (1 + k rd^2 / R^2) = ru
        g = rd * (1 + case.lens_k * rd ** 2 / r2max) - ru
        dg = 1 + 3 * case.lens_k * rd ** 2 / r2max
        rd = rd - g / dg
    scale = np.where(ru > 0, rd / np.maximum(ru, 1e-12), 1.0)
    return c + u * scale


def _key_points(layout: KeyboardLayout) -> dict[int, np.ndarray]:
    return {p: np.array([layout.centre_x(p), 0.35 if is_black(p) else 0.8]) for p in layout.pitches}


def render_scene(case: StressCase) -> StressScene:
    """Render ``case.n_frames`` frames and the truth."""
    rng = np.random.default_rng([case.seed, 0x5EED])
    w, h = case.size
    if case.kind == "no-piano":
        return StressScene(case, [_no_piano(rng, case.size) for _ in range(case.n_frames)],
                           left_seen=False, right_seen=False)
    geo = _camera(case)
    base, _white = _static(geo, case, rng)
    maps = _lens_maps(case)
    light = _lighting(geo, case, rng)
    frames = []
    for i in range(case.n_frames):
        f = base.copy()
        if case.lit:
            _lit_keys(f, geo, rng, case.lit)
        if case.hands_ends > 0:
            for end in (0, 1):
                if rng.uniform() < case.hands_ends:
                    _hand(f, geo, rng, end)
        f = f * light
        if maps is not None:
            f = cv2.remap(f, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        f = cv2.GaussianBlur(f, (0, 0), 0.6)
        f += rng.normal(0, 2.5, f.shape).astype(np.float32)
        frames.append(np.clip(f, 0, 255).astype(np.uint8))
    scene = StressScene(case, frames)
    lay = geo.layout
    pts = _key_points(lay)
    pitches = list(pts)
    img_pts = distort_points(case, geo.to_image(np.array([pts[p] for p in pitches])))
    # local white-key width: the distance between the fronts of neighbouring white keys, through the lens
    for p, q in zip(pitches, img_pts):
        scene.centres[p] = q
        xc = lay.centre_x(p)
        yy = 0.35 if is_black(p) else 0.8
        a, b = distort_points(case, geo.to_image(np.array([[xc - 0.5, yy], [xc + 0.5, yy]])))
        scene.unit[p] = float(np.linalg.norm(b - a))
        front = distort_points(case, geo.to_image(np.array([[xc, 0.85]])))[0]
        if 0 <= front[0] < w and 0 <= front[1] < h:
            scene.visible.append(p)
    ends = distort_points(case, geo.to_image(np.array([[0.0, 0.85], [lay.n_white, 0.85]])))
    scene.left_seen = bool(0 <= ends[0, 0] < w)
    scene.right_seen = bool(0 <= ends[1, 0] < w)
    return scene


def _static(geo: KeyboardGeometry, case: StressCase, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """The keyboard and its surroundings in undistorted image space (float BGR)."""
    w, h = case.size
    img = np.full((h, w, 3), rng.uniform(45, 85), np.float32)
    img += cv2.GaussianBlur(rng.normal(0, 10, (h, w)).astype(np.float32), (0, 0), 6)[..., None]
    n = geo.layout.n_white
    s = 4  # fixed-point bits for fillPoly

    def poly(p: np.ndarray) -> np.ndarray:
        return np.round(p * (1 << s)).astype(np.int32)

    # the case around the keys (cheeks at the ends), then the fallboard behind them
    body = geo.to_image(np.array([[-1.2, -0.9], [n + 1.2, -0.9], [n + 1.2, 1.08], [-1.2, 1.08]]))
    cv2.fillPoly(img, [poly(body)], (30, 30, 32), cv2.LINE_AA, s)
    fall = geo.to_image(np.array([[-0.05, -0.55], [n + 0.05, -0.55], [n + 0.05, 0.0], [-0.05, 0.0]]))
    cv2.fillPoly(img, [poly(fall)], (22, 22, 24), cv2.LINE_AA, s)
    white_level = rng.uniform(205, 240)
    polys = {p: geo.layout.polygon(p) for p in geo.layout.pitches}
    if case.reflection > 0:  # the keys mirrored in the glossy fallboard, foreshortened and dim
        r = case.reflection
        for p, pg in polys.items():
            if is_black(p):
                continue
            q = pg.copy()
            q[:, 1] = -0.45 * np.clip(q[:, 1], 0, 1.0)
            col = 22 + r * (white_level - 22)
            cv2.fillPoly(img, [poly(geo.to_image(q))], (col, col, col), cv2.LINE_AA, s)
        for p, pg in polys.items():
            if is_black(p):
                q = pg.copy()
                q[:, 1] = -0.45 * q[:, 1]
                cv2.fillPoly(img, [poly(geo.to_image(q))], (20, 20, 22), cv2.LINE_AA, s)
    for p, pg in polys.items():
        if not is_black(p):
            q = poly(geo.to_image(pg))
            cv2.fillPoly(img, [q], (white_level,) * 3, cv2.LINE_AA, s)
            cv2.polylines(img, [q], True, (white_level * 0.55,) * 3, 1, cv2.LINE_AA, s)
    for p, pg in polys.items():
        if is_black(p):
            cv2.fillPoly(img, [poly(geo.to_image(pg))], (18, 18, 20), cv2.LINE_AA, s)
            # the top's highlight: a lighter line along the black key
            x0, x1 = geo.layout.x_range(p)
            xm = 0.5 * (x0 + x1)
            hl = geo.to_image(np.array([[xm, 0.05], [xm, BLACK_LENGTH - 0.05]]))
            cv2.line(img, tuple(poly(hl[0])), tuple(poly(hl[1])), (45, 45, 48), 1, cv2.LINE_AA, s)
    return img, white_level


def _lighting(geo: KeyboardGeometry, case: StressCase, rng: np.random.Generator) -> np.ndarray:
    """Per-pixel gain: a lamp to one side, vignetting, shadows over both ends."""
    w, h = case.size
    xs, ys = np.meshgrid(np.linspace(-1, 1, w, dtype=np.float32), np.linspace(-1, 1, h, dtype=np.float32))
    gain = np.linspace(rng.uniform(0.85, 1.0), rng.uniform(0.85, 1.0), w, dtype=np.float32)[None, :] + 0 * ys
    if case.vignette > 0:
        r2 = (xs ** 2 + ys ** 2) / 2.0
        gain = gain * (1.0 - case.vignette * r2 / 0.5 * 0.5)
    if case.dim_ends > 0:
        # shadow falling over the ends of the keyboard (in keyboard x, so it follows the keys)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        u = geo.to_rectified(np.stack([xx + 0.5, yy + 0.5], axis=-1))[..., 0] / geo.layout.n_white
        t = np.clip(np.minimum(u, 1 - u) / 0.18, 0, 1)
        gain = gain * (1.0 - case.dim_ends * (1 - t) ** 1.5)
    return np.clip(gain, 0.05, 1.2)[..., None].astype(np.float32)


def _lit_keys(img: np.ndarray, geo: KeyboardGeometry, rng: np.random.Generator, n: int) -> None:
    """Keys lit in colour by the instrument, their falling-note bars, and a glow line."""
    polys = {p: geo.layout.polygon(p) for p in geo.layout.pitches}
    s = 4
    for p in rng.choice(list(polys), min(n, len(polys)), replace=False):
        col = tuple(float(c) for c in rng.uniform(40, 255, 3))
        cv2.fillPoly(img, [np.round(geo.to_image(polys[int(p)]) * 16).astype(np.int32)], col, cv2.LINE_AA, s)
        x0, x1 = geo.layout.x_range(int(p))
        bar = geo.to_image(np.array([[x0, -rng.uniform(0.2, 0.5)], [x1, -rng.uniform(0.2, 0.5)],
                                     [x1, -0.02], [x0, -0.02]]))
        cv2.fillPoly(img, [np.round(bar * 16).astype(np.int32)], col, cv2.LINE_AA, s)
    g = geo.to_image(np.array([[0.0, -0.03], [geo.layout.n_white, -0.03]]))
    cv2.line(img, tuple(np.round(g[0] * 16).astype(int)), tuple(np.round(g[1] * 16).astype(int)),
             (255, 190, 255), 2, cv2.LINE_AA, s)


def _hand(img: np.ndarray, geo: KeyboardGeometry, rng: np.random.Generator, end: int) -> None:
    """A hand over the lowest (end 0) or highest (end 1) few keys: palm in front, fingers on the keys."""
    n = geo.layout.n_white
    u = rng.uniform(1.0, 4.5) if end == 0 else n - rng.uniform(1.0, 4.5)
    unit = geo.width_px / n
    skin = tuple(float(c) for c in rng.uniform([110, 135, 170], [160, 180, 230]))
    palm = geo.to_image(np.array([[u, 1.2]]))[0]
    cv2.ellipse(img, (int(palm[0]), int(palm[1])), (int(2.6 * unit), int(2.2 * unit)), 0, 0, 360, skin, -1)
    for f in range(5):
        tip = geo.to_image(np.array([[u - 2 + f, rng.uniform(0.35, 0.85)]]))[0]
        cv2.line(img, (int(palm[0]), int(palm[1])), (int(tip[0]), int(tip[1])), skin, max(2, int(0.75 * unit)))


def _no_piano(rng: np.random.Generator, size: tuple[int, int]) -> np.ndarray:
    """A room without a piano: a table with books, a striped rug and a window."""
    w, h = size
    img = np.full((h, w, 3), 120, np.float32)
    img += cv2.GaussianBlur(rng.normal(0, 25, (h, w)).astype(np.float32), (0, 0), 15)[..., None]
    for _ in range(12):  # books on a shelf: tall dark and light rectangles
        x, y = rng.uniform(0, w), rng.uniform(0, 0.5 * h)
        bw, bh = rng.uniform(0.01, 0.03) * w, rng.uniform(0.1, 0.25) * h
        cv2.rectangle(img, (int(x), int(y)), (int(x + bw), int(y + bh)), tuple(rng.uniform(20, 230, 3)), -1)
    step = w / 23.0
    for i in range(20):  # a rug with even stripes (not the 2+3 pattern)
        x = i * step + 0.05 * w
        cv2.rectangle(img, (int(x), int(0.62 * h)), (int(x + 0.45 * step), int(0.85 * h)), (40, 40, 40), -1)
    cv2.rectangle(img, (int(0.7 * w), int(0.05 * h)), (int(0.95 * w), int(0.4 * h)), (250, 250, 250), -1)
    return np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)


def standard_cases(size: tuple[int, int] = (960, 540)) -> list[StressCase]:
    """The stress suite: each real size, then one stress at a time on an 88-key keyboard, then
    the deliberately broken scenes (the detector must raise a clear error on those)."""
    cases = []
    for n, lo in sorted(STANDARD_LOWEST.items(), reverse=True):
        # the two 49-key instruments look alike: the piece's pitch range names them
        pr = (38, 82) if n == 49 else None
        cases.append(StressCase(f"size {n} from {lo}", n_keys=n, lowest=lo, size=size, seed=n, pitch_range=pr))
    cases.append(StressCase("size 49 from 48 (C3-C7), MIDI 50-93", n_keys=49, lowest=48, size=size, seed=490,
                            pitch_range=(50, 93)))
    base = StressCase("88", size=size)
    cases += [
        replace(base, name="rotation +15", rotation_deg=15.0, fill=0.82, seed=1),
        replace(base, name="rotation -15", rotation_deg=-15.0, fill=0.82, seed=2),
        replace(base, name="perspective: keystone 15 %", keystone=0.15, seed=3),
        replace(base, name="perspective: left end nearer (pan 15°)", yaw=0.18, keystone=0.05, seed=4),
        replace(base, name="perspective + rotation 10", yaw=-0.2, keystone=0.1, rotation_deg=10, fill=0.86, seed=5),
        replace(base, name="barrel lens", lens_k=0.08, seed=6),
        replace(base, name="strong barrel lens", lens_k=0.15, seed=7),
        replace(base, name="pincushion lens", lens_k=-0.06, seed=8),
        replace(base, name="vignetting", vignette=0.6, seed=9),
        replace(base, name="dim shadowed ends", dim_ends=0.6, seed=10),
        replace(base, name="vignetting + barrel + dim ends", vignette=0.5, lens_k=0.06, dim_ends=0.4, seed=11),
        replace(base, name="left end cut by the frame", cut="left", cut_keys=6.4, seed=12),
        # one end cut: its mirror image reads as another instrument's end (A0 as G7), so the piece's
        # range tells the two apart
        replace(base, name="right end cut by the frame, MIDI 24-88", cut="right", cut_keys=9.6, seed=13,
                pitch_range=(24, 88)),
        replace(base, name="61 keys, right end cut, MIDI 38-80", n_keys=61, lowest=36, cut="right", cut_keys=5.5,
                seed=14, pitch_range=(38, 80)),
        replace(base, name="lit keys (effects)", lit=10, n_frames=9, seed=15),
        replace(base, name="fallboard reflections", reflection=0.35, seed=16),
        replace(base, name="hands over the ends (45 % of frames)", hands_ends=0.45, n_frames=11, seed=17),
        replace(base, name="hands over the ends, single frame", hands_ends=1.0, n_frames=1, seed=18),
        replace(base, name="640x360", size=(640, 360), seed=19),
        replace(base, name="640x360 barrel + rotation 8", size=(640, 360), lens_k=0.06, rotation_deg=8, fill=0.9,
                seed=20),
        replace(base, name="76 keys rotated, pincushion", n_keys=76, lowest=28, rotation_deg=-9, lens_k=-0.05,
                fill=0.88, seed=21),
        # deliberately broken: the detector must say so, not name keys
        replace(base, name="BROKEN half off-frame, no end, no MIDI", cut="both", cut_keys=14, expect="error",
                seed=30),
        replace(base, name="BROKEN non-piano image", kind="no-piano", expect="error", seed=31),
    ]
    return cases


def uhd_case() -> StressCase:
    return StressCase("4K (3840x2160), barrel + rotation 5", size=(3840, 2160), lens_k=0.05, rotation_deg=5.0,
                      fill=0.93, seed=40)
