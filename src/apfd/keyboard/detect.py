"""Detect the keyboard whichever way the camera shows it: the driver.

Frames are combined (per-pixel median) and the keyboard is looked for in the combined image turned
each way a camera can show it (``Orientation``: four quarter turns, each mirrored or not, and the
frame's dominant edge angle for a keyboard at 20-45°), each by the upright detector
(``apfd.keyboard.upright``). Each turn is judged by the layout's own evidence: only the far end up
gives black keys that start at the back edge (the other turns find no keyboard), and only the
unmirrored view puts the instrument's ends (A0 and C8 on an 88) where the image ends, so a
mirrored reading is an odd run of keys or an instrument shifted past the seen ends. The best turn
must beat every other by the layout margin, else the orientation is not settled and the fit is
unreliable.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from apfd.errors import NoKeyboardError
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.keyboard.layout import INSTRUMENTS, MARGIN, playable
from apfd.keyboard.orientation import Orientation
from apfd.keyboard.upright import detect_upright
from apfd.keyboard.verify import check
from apfd.sparse_decode import cheap_sample_indices, keyframe_indices, read_frames
from apfd.video import VideoInfo, probe

#: The turns tried, each with its mirror image (the same view flipped), pair by pair until one
#: gives keys the image bears out: an upright video pays for its mirror's look only (~0.15 s on Bach).
QUARTER_PAIRS: tuple[tuple[Orientation, Orientation], ...] = (
    (Orientation(0), Orientation(0, True)),
    (Orientation(180), Orientation(180, True)),
    (Orientation(90), Orientation(270, True)),
    (Orientation(270), Orientation(90, True)),
)
#: below this dominant edge angle (degrees) the quarter turns already hold the keyboard upright
#: (the upright detector takes ~15°)
MIN_ANGLE = 10.0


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
    """Find the keyboard in frames of one video (fixed camera), whichever way the camera shows it,
    name its keys and verify the fit; the geometry is in the frames turned by its ``orientation``.

    Raises ``NoKeyboardError`` where there is no keyboard and ``KeyboardFitError`` where the
    fit is unreliable (unless ``allow_unreliable``: then ``geometry.fit`` says so)."""
    geo = find_oriented(combine_frames(frames), len(frames), pitch_range)
    check(geo.fit, allow_unreliable)
    return geo


def find_oriented(grey: np.ndarray, n: int, pitch_range: tuple[int, int] | None = None) -> KeyboardGeometry:
    """The keyboard in the orientation its evidence chooses (see the module's docstring)."""
    found: list[KeyboardGeometry] = []
    for pair in _pairs(grey):
        found += _look(grey, n, pitch_range, pair)
        if any(g.fit.lattice_holds for g in found):  # the keys are there: only their naming may be in doubt
            break
    if not found:
        raise NoKeyboardError(f"no keyboard found in {n} sampled frames")
    return _choose(found, pitch_range)


def _look(grey: np.ndarray, n: int, pitch_range: tuple[int, int] | None,
          turns: tuple[Orientation, ...]) -> list[KeyboardGeometry]:
    out = []
    h, w = grey.shape
    fill = float(np.median(grey))  # an angled turn's empty canvas: neither key nor gap
    blank = None
    for o in turns:
        outside = o.outside(w, h)
        if outside is not None:  # an angled turn: a frame turned before (black corners) is off the frame too
            blank = _blank_corners(grey) if blank is None else blank
            outside |= o.apply(blank.astype(np.uint8) * 255) > 127
        try:
            geo = detect_upright(o.apply(grey, fill), n, pitch_range, o, outside, (w, h))
        except NoKeyboardError:
            continue
        # a turned view is a keyboard only where the image bears its lattice out (stripes turned
        # over can pass the upright detector's shape tests)
        if o.is_identity or geo.fit.lattice_holds:
            out.append(geo)
    return out


def _choose(found: list[KeyboardGeometry], pitch_range: tuple[int, int] | None) -> KeyboardGeometry:
    """A reliable fit before an unreliable one (and one whose lattice holds before one whose
    does not), a layout that holds the piece's range before one
    that does not, then the fewest keys mispredicted. A rival turn as good (within the layout
    margin; an odd run of keys, whose prior is in its score, must be better) leaves the orientation
    unsettled: a reason of the fit, which is the turn tried first of the two (one end cut by the
    frame and no range to tell)."""
    span = playable(pitch_range)

    def holds(g: KeyboardGeometry) -> bool:
        return span is None or (g.layout.contains(span[0]) and g.layout.contains(span[1]))

    pool = [g for g in found if g.fit.reliable] or [g for g in found if g.fit.lattice_holds] or found
    pool = [g for g in pool if holds(g)] or pool
    best = min(pool, key=lambda g: g.fit.layout_score)
    rivals = [g for g in pool if g is not best
              and g.fit.layout_score < best.fit.layout_score + (0.0 if _odd(g) else MARGIN)]
    if rivals:  # unsettled: the turn tried first (the usual camera) is kept
        tried = {id(g): i for i, g in enumerate(found)}
        best, other = sorted([best, rivals[0]], key=lambda g: tried[id(g)])
        best.fit.reasons.append(f"the orientation is not settled: the keys read as well "
                                f"{best.orientation.describe()} as {other.orientation.describe()}")
    return best


def _odd(g: KeyboardGeometry) -> bool:
    """Whether both ends were seen and the keys between are no instrument's (an odd run)."""
    return g.fit.decided_by.startswith("both ends") and (g.n_keys, g.lowest_pitch) not in INSTRUMENTS


def _blank_corners(grey: np.ndarray) -> np.ndarray:
    """The black corners of a frame that was turned before it was encoded (a rotated recording):
    black regions that reach the frame's corners. Off the frame, so that keys cut there are cut,
    not ended (looked for only in angled turns, where such corners arise)."""
    h, w = grey.shape
    _, labels = cv2.connectedComponents((grey <= 12).astype(np.uint8), connectivity=4)
    ids = {int(labels[y, x]) for y, x in ((0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1)) if grey[y, x] <= 12}
    return np.isin(labels, list(ids)) if ids else np.zeros((h, w), bool)


def dominant_angle(grey: np.ndarray) -> float:
    """The image's dominant edge direction modulo 90° (degrees, -45..45, clockwise): a keyboard's
    long edges and key gaps, weighted by gradient strength."""
    small = cv2.resize(grey, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA).astype(np.float32)
    gx, gy = cv2.Sobel(small, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(small, cv2.CV_32F, 0, 1, ksize=3)
    mag2 = gx * gx + gy * gy
    z = (mag2 * np.exp(4j * np.arctan2(gy, gx))).sum()
    return float(np.degrees(np.angle(z)) / 4.0)


def _pairs(grey: np.ndarray) -> Iterator[tuple[Orientation, Orientation]]:
    """The quarter turns, then (only if asked for: the angle costs a pass over the image) the
    turns that bring the dominant edge angle upright where it is not already near."""
    yield from QUARTER_PAIRS
    a = dominant_angle(grey)
    if abs(a) >= MIN_ANGLE:
        for q in (0, 90, 180, 270):
            yield Orientation(q - a), Orientation(a - q, True)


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
