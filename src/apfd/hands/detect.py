"""Still-image hand detection: tiled palm detection, landmarks, left/right labels.

Hands in a top-down piano video are small (a 1920-px frame letterboxed to the
palm model's 192 px leaves ~25 px per hand), so the palm model also runs on
overlapping square tiles sized to ~2.5-3 hands: over the keyboard band when
the keyboard is known and over the lower two thirds of the frame (see
:class:`TilePlan`). Each palm region is landmarked, re-centred on its own
landmarks, and the hands are labelled by chirality and the paper's rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from apfd.hands.landmarks import (LANDMARK_OUTPUTS, PALM_OUTPUTS, LandmarkModel, LandmarkResult, model_threads,
                                  ModelFn, Runner)
from apfd.hands.palm import PALM_INPUT, PalmDetections, decode, iou_matrix, weighted_nms
from apfd.hands.roi import Roi, box_from_landmarks, roi_from_landmarks, roi_from_palm
from apfd.hands.topology import INDEX_MCP, MIDDLE_MCP, PINKY_MCP, WRIST
from apfd.keyboard.geometry import KeyboardGeometry


@dataclass
class Hand:
    """One detected hand; ``box`` and ``landmarks`` in image pixels (z scaled like x)."""

    label: str
    score: float
    box: np.ndarray
    landmarks: np.ndarray
    handedness: float
    presence: float

    def to_json(self) -> dict:
        return {
            "label": self.label,
            "score": round(float(self.score), 4),
            "box": [round(float(v), 1) for v in self.box],
            "landmarks": [[round(float(x), 1), round(float(y), 1)] for x, y in self.landmarks[:, :2]],
        }


@dataclass(frozen=True)
class Tile:
    """A square image region (may reach past the border; the outside is black)."""

    x0: float
    y0: float
    side: float


def _spread(lo: float, hi: float, side: float, overlap: float) -> np.ndarray:
    """Start positions of tiles of ``side`` covering [lo, hi] with the given overlap."""
    span = hi - lo
    if span <= side:
        return np.array([(lo + hi - side) / 2])
    n = max(2, int(np.ceil((span - side) / (side * (1 - overlap)))) + 1)
    return np.linspace(lo, hi - side, n)


def grid_tiles(x_lo: float, x_hi: float, y_lo: float, y_hi: float, side: float,
               overlap: float) -> list[Tile]:
    """Square tiles of ``side`` covering a rectangle, overlapping by ``overlap``."""
    return [Tile(float(x), float(y), side) for y in _spread(y_lo, y_hi, side, overlap)
            for x in _spread(x_lo, x_hi, side, overlap)]


#: Tile sides as fractions of the frame height (no keyboard): the palm model
#: works best when the tile is 2.5-3 hand sizes, and hands span 0.17-0.3 of
#: the height in piano-hands' 1080p frames.
FRAME_TILE_SIDES = (0.8, 2 / 3, 1 / 2)
#: Tile sides in white-key widths when the keyboard is known: a hand spans
#: 6-8.5 white keys in piano-hands (median 7.4), so these are 2.3-3.8 hands.
KEYBOARD_TILE_SIDES = (17.0, 22.0, 28.0)


@dataclass(frozen=True)
class TilePlan:
    """Which tiles the palm detector sees.

    ``frame_sides``: fractions of the frame height, tiling its lower two
    thirds; ``keyboard_sides``: white-key widths, tiling the keyboard band;
    ``with_keyboard``: which of the two sets to use when a keyboard is known
    ("keyboard" alone is cheaper, "both" finds more hands in still images).
    """

    frame_sides: tuple[float, ...] = FRAME_TILE_SIDES
    keyboard_sides: tuple[float, ...] = KEYBOARD_TILE_SIDES
    overlap: float = 0.5
    with_keyboard: str = "both"


def frame_tiles(shape: tuple[int, ...], keyboard: KeyboardGeometry | None = None,
                plan: TilePlan = TilePlan()) -> list[Tile]:
    """Letterboxed whole frame plus tiles over where the hands are expected."""
    h, w = shape[:2]
    side = max(h, w)
    tiles = [Tile((w - side) / 2, (h - side) / 2, side)]
    if keyboard is not None:
        tiles += keyboard_tiles(shape, keyboard, plan.keyboard_sides, plan.overlap)
        if plan.with_keyboard == "keyboard":
            return tiles
    for f in plan.frame_sides:
        tiles += grid_tiles(0, w, h / 3, h, f * h, plan.overlap)
    return tiles


def keyboard_tiles(shape: tuple[int, ...], keyboard: KeyboardGeometry,
                   sides: Sequence[float] = KEYBOARD_TILE_SIDES, overlap: float = 0.5) -> list[Tile]:
    """Square tiles along the keyboard band, from its back edge to in front of it.

    Sides scale with the white-key width in pixels, so the hand fills a
    similar share of the palm input whatever the video's zoom.
    """
    h, w = shape[:2]
    c = keyboard.corners
    key_w = keyboard.width_px / keyboard.layout.n_white
    depth = float(0.5 * (np.linalg.norm(c[3] - c[0]) + np.linalg.norm(c[2] - c[1])))
    x_lo = max(0.0, float(c[:, 0].min()))
    x_hi = min(float(w), float(c[:, 0].max()))
    y_lo = max(0.0, float(min(c[0, 1], c[1, 1])) - 0.3 * depth)
    y_hi = min(float(h), float(max(c[2, 1], c[3, 1])) + 0.8 * depth)
    tiles: list[Tile] = []
    for k in sides:
        side = min(float(max(h, w)), k * key_w)
        tiles += grid_tiles(x_lo, x_hi, y_lo, max(y_hi, y_lo + side), side, overlap)
    return tiles


def tile_input(image_bgr: np.ndarray, tile: Tile, size: int, out: np.ndarray) -> None:
    """Write the tile, scaled to ``size`` px, RGB in [0, 1], into ``out`` (size,size,3)."""
    h, w = image_bgr.shape[:2]
    k = size / tile.side
    x0, y0 = max(0, int(round(tile.x0))), max(0, int(round(tile.y0)))
    x1 = min(w, int(round(tile.x0 + tile.side)))
    y1 = min(h, int(round(tile.y0 + tile.side)))
    out[...] = 0.0
    if x1 <= x0 or y1 <= y0:
        return
    dx0 = min(size - 1, max(0, int(round((x0 - tile.x0) * k))))
    dy0 = min(size - 1, max(0, int(round((y0 - tile.y0) * k))))
    dw = min(size, max(dx0 + 1, int(round((x1 - tile.x0) * k)))) - dx0
    dh = min(size, max(dy0 + 1, int(round((y1 - tile.y0) * k)))) - dy0
    patch = cv2.resize(image_bgr[y0:y1, x0:x1], (dw, dh), interpolation=cv2.INTER_AREA)
    rgb = cv2.cvtColor(patch, cv2.COLOR_BGR2RGB)
    out[dy0 : dy0 + dh, dx0 : dx0 + dw] = rgb * (1.0 / 255.0)


class PalmModel:
    """Palm detection over a set of tiles, merged in image pixels."""

    def __init__(self, model: ModelFn, min_score: float = 0.5, nms_iou: float = 0.3) -> None:
        self.model = model
        self.min_score = min_score
        self.nms_iou = nms_iou

    def __call__(self, image_bgr: np.ndarray, tiles: Sequence[Tile]) -> PalmDetections:
        batch = np.empty((len(tiles), PALM_INPUT, PALM_INPUT, 3), np.float32)
        for i, t in enumerate(tiles):
            tile_input(image_bgr, t, PALM_INPUT, batch[i])
        out = self.model(batch)
        parts = []
        for i, t in enumerate(tiles):
            d = weighted_nms(decode(out["regressors"][i], out["scores"][i], self.min_score), self.nms_iou)
            if not len(d):
                continue
            k = t.side / PALM_INPUT
            off = np.array([t.x0, t.y0], np.float32)
            parts.append(PalmDetections(d.boxes * k + np.tile(off, 2), d.keypoints * k + off, d.scores))
        return weighted_nms(PalmDetections.concat(parts), self.nms_iou)


@lru_cache(maxsize=2)
def default_runner(which: str) -> Runner:
    """One shared onnxruntime session per model for the whole process."""
    from apfd import models

    if which == "palm":
        return Runner(models.load_session(models.PALM_MODEL), PALM_OUTPUTS)
    cores = model_threads()
    solo = models.load_session(models.LANDMARK_MODEL, threads=cores) if cores > 1 else None
    return Runner(models.load_session(models.LANDMARK_MODEL), LANDMARK_OUTPUTS, solo=solo)


def chirality(landmarks: np.ndarray) -> float:
    """Sine of the angle from the hand's axis (wrist -> middle MCP) to index -> pinky MCP.

    Seen from above with the palm down, a right hand has its thumb on the
    left of its axis, so the value is positive for right hands and negative
    for left ones; it matched piano-hands' labels 99.5 % of the time.
    """
    v1 = landmarks[MIDDLE_MCP, :2] - landmarks[WRIST, :2]
    v2 = landmarks[PINKY_MCP, :2] - landmarks[INDEX_MCP, :2]
    n = float(np.linalg.norm(v1) * np.linalg.norm(v2))
    return float(v1[0] * v2[1] - v1[1] * v2[0]) / n if n > 0 else 0.0


def right_score(landmarks: np.ndarray, handedness: float) -> float:
    """Evidence for a right hand (> 0) from chirality, the model's handedness breaking ties.

    The model's handedness alone was right 98.2 % of the time on piano-hands,
    chirality 99.5 %; giving handedness half weight corrects no chirality
    errors there but decides when the hand is seen edge-on.
    """
    return chirality(landmarks) + 0.5 * (2.0 * handedness - 1.0)


def label_hands(hands: list[Hand], max_hands: int = 2) -> list[Hand]:
    """At most two hands, left to right, labelled by the paper's rule.

    With more than two candidates the best of each label is kept (a player
    has one left and one right hand; in duet frames the top two by score are
    often two right hands); if the kept two share a label, the leftmost in
    image x becomes 'L' and the other 'R'.
    """
    hands = sorted(hands, key=lambda h: -h.score)
    if len(hands) > max_hands:
        lefts = [h for h in hands if h.label == "L"]
        rights = [h for h in hands if h.label == "R"]
        hands = [lefts[0], rights[0]] if lefts and rights and max_hands == 2 else hands[:max_hands]
    hands.sort(key=lambda h: float(h.landmarks[0, 0]))
    if len(hands) == 2 and hands[0].label == hands[1].label:
        hands[0].label, hands[1].label = "L", "R"
    return hands


#: Region variants (size factor, angle or None = keep) tried for a palm whose
#: region shows no hand: palm boxes of dim or partly hidden hands are often
#: too small, and hands on a keyboard point up.
RETRY_VARIANTS: tuple[tuple[float, float | None], ...] = ((1.6, None), (1.0, 0.0), (1.6, 0.0))


class HandDetector:
    """Finds up to two labelled hands in a BGR image.

    ``min_score`` is the palm score that starts a landmark run; ``min_presence``
    is the landmark model's hand-presence probability a hand must reach.
    Labels come from :func:`right_score`; ``Hand.handedness`` is the model's
    probability of a right hand (read on the unmirrored crop, where it matched
    the labels of piano-hands; on the mirrored crop it is inverted).
    """

    def __init__(self, min_score: float = 0.5, min_presence: float = 0.5, nms_iou: float = 0.3,
                 max_candidates: int = 6, dedupe_iou: float = 0.4, refine: int = 2,
                 refine_presence: float = 0.05, retry: bool = True,
                 mirror: bool = False, palm_model: ModelFn | None = None,
                 landmark_model: ModelFn | None = None, box_margin: float = 0.05,
                 tiles: TilePlan = TilePlan()) -> None:
        self.tiles = tiles
        self.palm = PalmModel(palm_model or default_runner("palm"), min_score, nms_iou)
        self.landmarks = LandmarkModel(landmark_model or default_runner("landmark"), mirror=mirror)
        self.min_presence = min_presence
        self.max_candidates = max_candidates
        self.dedupe_iou = dedupe_iou
        self.refine = refine
        self.refine_presence = refine_presence
        self.retry = retry
        self.box_margin = box_margin

    def palm_rois(self, image_bgr: np.ndarray, keyboard: KeyboardGeometry | None = None,
                  plan: TilePlan | None = None) -> list[Roi]:
        """Candidate hand regions from the tiled palm detector, best first."""
        tiles = frame_tiles(image_bgr.shape, keyboard, plan or self.tiles)
        dets = self.palm(image_bgr, tiles)
        order = np.argsort(-dets.scores)[: self.max_candidates]
        return [roi_from_palm(dets.boxes[i], dets.keypoints[i]) for i in order]

    def hands_from_rois(self, image_bgr: np.ndarray, rois: Sequence[Roi]) -> list[Hand]:
        """Landmark the regions, re-centre them on their landmarks, drop absent hands.

        A palm region is often off-centre or too small, so every candidate that
        shows a trace of a hand is landmarked again from its own landmarks'
        region (``refine`` times); a candidate still not seen as a hand is
        retried with the :data:`RETRY_VARIANTS` of its region (larger, upright).
        """
        res = self._refined(image_bgr, list(rois))
        failed = np.flatnonzero(res.presence < self.min_presence)
        if self.retry and failed.size:
            variants = [Roi(rois[i].cx, rois[i].cy, rois[i].size * k, rois[i].angle if a is None else a)
                        for i in failed for k, a in RETRY_VARIANTS]
            res2 = self._refined(image_bgr, variants)
            pres = res2.presence.reshape(len(failed), len(RETRY_VARIANTS))
            best = pres.argmax(1)
            for j, i in enumerate(failed):
                v = j * len(RETRY_VARIANTS) + best[j]
                if res2.presence[v] > res.presence[i]:
                    res.landmarks[i] = res2.landmarks[v]
                    res.presence[i] = res2.presence[v]
                    res.handedness[i] = res2.handedness[v]
        keep = np.flatnonzero(res.presence >= self.min_presence)
        hands = [self._hand(res.landmarks[i], res.presence[i], res.handedness[i]) for i in keep]
        return dedupe(hands, self.dedupe_iou)

    def _refined(self, image_bgr: np.ndarray, rois: list[Roi]) -> LandmarkResult:
        res = self.landmarks(image_bgr, rois)
        for _ in range(self.refine):
            idx = np.flatnonzero(res.presence >= self.refine_presence)
            if not idx.size:
                break
            res2 = self.landmarks(image_bgr, [roi_from_landmarks(res.landmarks[i]) for i in idx])
            better = res2.presence >= res.presence[idx]
            sel = idx[better]
            res.landmarks[sel] = res2.landmarks[better]
            res.presence[sel] = res2.presence[better]
            res.handedness[sel] = res2.handedness[better]
        return res

    def follow_many(self, crops: Sequence[tuple[np.ndarray, Roi]]) -> list[Hand | None]:
        """One landmark pass per tracked region, of one image or several, as one batch (same
        order); None where the hand is gone."""
        res = self.landmarks.crops(crops)
        return [self._hand(res.landmarks[i], res.presence[i], res.handedness[i])
                if res.presence[i] >= self.min_presence else None for i in range(len(crops))]

    def _hand(self, lms: np.ndarray, presence: float, handedness: float) -> Hand:
        if self.landmarks.mirror:
            handedness = 1.0 - handedness
        right = right_score(lms, handedness) > 0
        return Hand("R" if right else "L", float(presence),
                    box_from_landmarks(lms, self.box_margin), lms.astype(np.float32),
                    float(handedness), float(presence))

    def detect(self, image_bgr: np.ndarray, keyboard: KeyboardGeometry | None = None) -> list[Hand]:
        return label_hands(self.hands_from_rois(image_bgr, self.palm_rois(image_bgr, keyboard)))


def dedupe(hands: list[Hand], iou: float) -> list[Hand]:
    """Greedy removal of boxes overlapping a better hand by more than ``iou``."""
    hands = sorted(hands, key=lambda h: -h.score)
    if len(hands) < 2:
        return hands
    m = iou_matrix(np.stack([h.box for h in hands]), np.stack([h.box for h in hands]))
    kept: list[int] = []
    for i in range(len(hands)):
        if all(m[i, j] <= iou for j in kept):
            kept.append(i)
    return [hands[i] for i in kept]
