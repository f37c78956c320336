"""Video hand tracking: landmark regions follow the hands, palms are searched rarely.

As in MediaPipe's tracking graph, each hand's next region comes from its
landmarks, and the (tiled, costly) palm detector runs only when a hand is
missing or a tracked hand fades (backing off while searches find nothing).
Hands keep their Left/Right slot (:mod:`apfd.hands.slots`).

The tracker itself steps on every ``anchor_every``-th frame (3; up to twice as far
apart while the hands stay still). Between two such anchors the landmark model runs
only where interpolation would not do (:mod:`apfd.hands.fill`); a hand lost across the
gap makes the tracker walk the gap frame by frame. With ``glimpse`` (the survey's) a hand that
moved is first looked for where its patch went (:mod:`apfd.hands.glimpse`). The models' landmarks are then
smoothed (:mod:`apfd.hands.smoothing`) into a :class:`~apfd.hands.result.HandTrack`;
the knobs are :class:`~apfd.hands.params.TrackerParams`, their measured effects in
docs/speed.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import numpy as np

from apfd.hands.detect import Hand, HandDetector
from apfd.hands.fill import Filler
from apfd.hands.glimpse import Glimpses, small_grey
from apfd.hands.params import TrackerParams
from apfd.hands.result import HandTrack, RawTrack
from apfd.hands.roi import Roi, roi_from_landmarks
from apfd.hands.slots import Track, TrackState, advance, assign_slots, evidence, same_hand
from apfd.hands.smoothing import smooth
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.video import LazyFrame, as_bgr


def track_video(frames: Iterable[tuple[int, np.ndarray | LazyFrame]], n_frames: int,
                keyboard: KeyboardGeometry | None, detector: HandDetector | None = None,
                redetect_every: int | None = None, progress: Callable[[int], None] | None = None,
                params: TrackerParams | None = None, spacing: int = 1) -> HandTrack:
    """Landmarks of the left and right hand in every frame of a video.

    The tracker (:func:`step`) runs on every ``params.anchor_every``-th frame;
    the frames between get the landmark model only where a hand moved or came
    and went (:class:`Filler`), and are otherwise interpolated. ``frames`` may
    skip indices (the tracker fills those only where it judged a gap smooth;
    :meth:`HandTrack.interpolated` fills the rest);
    ``params``, when given, overrides ``redetect_every``. ``progress`` gets the
    number of frames of the video passed so far. Anchors are ``anchor_every`` x ``spacing`` frame
    indices apart (``spacing``: k for a ``frames`` that gives every k-th frame).
    """
    params = params or TrackerParams(redetect_every=redetect_every)
    det = detector if detector is not None else HandDetector()
    raw = RawTrack(n_frames)
    key_width = _key_width(keyboard)
    glimpses = Glimpses(params.glimpse * key_width) if params.glimpse is not None and key_width else None
    filler = Filler(det, raw, params, key_width, glimpses)
    state = TrackState()
    clock = {"decode": 0.0, "landmarks": 0.0, "palm": 0.0}
    pending: list[tuple[int, np.ndarray]] = []  # frames since the last anchor
    last: int | None = None  # the last anchor
    gap = params.anchor_every  # frames to the next anchor
    source = iter(frames)
    while True:
        t0 = time.perf_counter()
        item = next(source, None)
        clock["decode"] += time.perf_counter() - t0
        if item is not None and not 0 <= item[0] < n_frames:
            continue
        if item is not None:
            pending.append(item)
            if last is not None and item[0] - last < gap * spacing:
                continue
        elif not pending:
            break
        idx, frame = pending.pop()  # the newest frame is the next anchor; the rest lie between
        image = as_bgr(frame)
        small = small_grey(image) if glimpses is not None else None
        # the looks between earlier anchors share the model call of this anchor's tracks
        looks = filler.plan()
        followed, found = follow(det, image, state, clock, looks.crops, _shifts(glimpses, state, small))
        filler.apply(looks, found)
        walked = bool(pending) and _must_walk(state.tracks, followed, params)
        if walked:
            for f, between in pending:
                between = as_bgr(between)
                step(det, between, f, keyboard, state, params, clock)
                _record(raw, glimpses, f, state, between)
            last, pending = pending[-1][0], []
            followed, _ = follow(det, image, state, clock)
        step(det, image, idx, keyboard, state, params, clock, followed)
        _record(raw, glimpses, idx, state, image, small)
        if last is not None:  # the first anchor keeps the first gap
            moved = filler.add(last, pending, idx)
            gap = _next_gap(gap, not (moved or walked), params)
        last, pending = idx, []
        if progress is not None:
            progress(idx + 1)
    t0 = time.perf_counter()
    filler.finish()
    clock["landmarks"] += time.perf_counter() - t0
    out = smooth(raw, params.fps)
    filler.interpolate(out)
    out.timings = clock
    out.sampling = {"track_every": params.anchor_every, "fill_motion": params.fill_motion}
    out.raw = raw
    out.glimpses = glimpses
    out.crops = crops_run(det)
    return out


def _record(raw: RawTrack, glimpses: Glimpses | None, frame: int, state: TrackState, image: np.ndarray,
            small: np.ndarray | None = None) -> None:
    """The tracks' hands in ``frame`` into ``raw``, and their patches into ``glimpses``."""
    raw.record(frame, state.tracks)
    if glimpses is not None and state.tracks:
        small = small if small is not None else small_grey(image)
        for t in state.tracks:
            glimpses.add(frame, t.slot, small, t.hand.landmarks, t.uid)


def _shifts(glimpses: Glimpses | None, state: TrackState, small: np.ndarray | None) -> list[np.ndarray | None] | None:
    """How far each track's hand moved since the model last saw it (:mod:`apfd.hands.glimpse`;
    None where it did not move far or the match is unsure)."""
    if glimpses is None or small is None:
        return None
    return [glimpses.far_shift(glimpses.by_track.get(t.uid), small, t.hand.landmarks) for t in state.tracks]


def _next_gap(gap: int, still: bool, params: TrackerParams) -> int:
    """Frames to the next anchor: they spread out while the hands stay still (up to ``stretch`` x
    ``anchor_every``) and are ``anchor_every`` again when one moves."""
    if params.anchor_every <= 1:
        return params.anchor_every
    return min(gap * 2, params.anchor_every * params.stretch) if still else params.anchor_every


def crops_run(det: HandDetector) -> int:
    """The landmark crops ``det`` has run (0 for a stand-in without a landmark model)."""
    return int(getattr(getattr(det, "landmarks", None), "crops_run", 0))


def _must_walk(tracks: list[Track], followed: list[Hand | None], params: TrackerParams) -> bool:
    """Whether the gap before an anchor must be walked frame by frame, as the tracker does at
    anchor_every=1: a hand was lost across it, began to fade, or two tracks' regions now hold
    the same hand (it moved out of or off-centre in its region, or left)."""
    for t, h in zip(tracks, followed):
        if h is None or h.presence < params.fade_presence <= t.hand.presence:
            return True
    found = [h for h in followed if h is not None]
    return len(found) == 2 and same_hand(found[0], found[1], params.same_hand_iou)


def _key_width(keyboard: KeyboardGeometry | None) -> float | None:
    return keyboard.width_px / keyboard.layout.n_white if keyboard is not None else None


def follow(det: HandDetector, image: np.ndarray, state: TrackState, clock: dict[str, float] | None = None,
           extra: list[tuple[np.ndarray, Roi]] | None = None,
           shifts: list[np.ndarray | None] | None = None) -> tuple[list[Hand | None], list[Hand | None]]:
    """Each track's hand in ``image``, looked for in the region of its last landmarks (moved by
    its ``shifts``, image pixels, where given); and the hands of ``extra`` crops (other frames'
    regions) answered in the same model call."""
    extra = extra or []
    shifts = shifts or [None] * len(state.tracks)
    crops = extra + [(image, roi_from_landmarks(t.hand.landmarks).moved(d)) for t, d in zip(state.tracks, shifts)]
    if not crops:
        return [], []
    t0 = time.perf_counter()
    found = det.follow_many(crops)
    if clock is not None:
        clock["landmarks"] = clock.get("landmarks", 0.0) + time.perf_counter() - t0
    return found[len(extra):], found[: len(extra)]


def step(det: HandDetector, image: np.ndarray, frame: int, keyboard: KeyboardGeometry | None,
         state: TrackState, params: TrackerParams, clock: dict[str, float] | None = None,
         followed: list[Hand | None] | None = None) -> None:
    """Advance the tracks by one frame (updates ``state`` in place; adds seconds to ``clock``).

    ``followed``: the tracks' hands in this frame when the caller has already looked (:func:`follow`).
    """
    clock = clock if clock is not None else {}
    tracks = state.tracks
    if followed is None:
        followed, _ = follow(det, image, state, clock)
    kept: list[Track] = []
    unfollowed: list[Track] = []
    for t, h in zip(tracks, followed):
        if h is None:
            unfollowed.append(t)
            continue
        advance(t, h, params)
        if not any(same_hand(k.hand, h, params.same_hand_iou) for k in kept):
            kept.append(t)
    relocated = _relocate(det, image, unfollowed, keyboard, params, clock)
    for t, h in zip(unfollowed, relocated):  # after every followed hand, so a relocated one cannot take another's
        if h is None or any(same_hand(k.hand, h, params.same_hand_iou) for k in kept):
            continue
        advance(t, h, params)
        kept.append(t)
    since = frame - state.last_detect
    lost = len(kept) < len(tracks)
    missing = len(kept) < 2
    wanting = missing or any(t.hand.presence < params.fade_presence for t in kept)
    periodic = params.redetect_every is not None and since >= params.redetect_every
    need = periodic or lost or (wanting and since >= max(state.retry, params.retry_every))
    if need:
        state.last_detect = frame
        t0 = time.perf_counter()
        new = _new_tracks(det, image, keyboard, kept, params)
        clock["palm"] = clock.get("palm", 0.0) + time.perf_counter() - t0
        cap = params.retry_max if missing else params.fade_retry_max
        state.retry = (params.retry_every if new or lost
                       else min(cap, max(state.retry, params.retry_every) * 2))
        kept += new
    kept = sorted(kept, key=lambda t: -t.hand.score)[:2]
    assign_slots(kept, state, frame, params)
    for t in kept:
        state.last_pos[t.slot] = t.hand.landmarks[0, :2].astype(np.float64)
        state.last_seen[t.slot] = frame
    state.tracks = kept


def _relocate(det: HandDetector, image: np.ndarray, tracks: list[Track], keyboard: KeyboardGeometry | None,
              params: TrackerParams, clock: dict[str, float]) -> list[Hand | None]:
    """Each lost track's hand looked for again around its last region, where a palm search (that
    often misses a dim hand) would run the palm model on every tile. By default the region is
    re-centred and enlarged (:meth:`HandDetector.hands_from_rois`: a few landmark calls, one
    after another); with ``params.sweep`` and a keyboard, the region is shifted along the
    keyboard both ways and enlarged (:data:`SWEEP`, hands on a keyboard move along it), all
    tracks' candidates in one model call, and the surest find re-centred on its landmarks."""
    if not tracks:
        return []
    t0 = time.perf_counter()
    if params.sweep and keyboard is not None:
        found = _swept(det, image, [roi_from_landmarks(t.hand.landmarks) for t in tracks], keyboard)
    else:
        found = [next(iter(det.hands_from_rois(image, [roi_from_landmarks(t.hand.landmarks)])), None)
                 for t in tracks]
    clock["landmarks"] = clock.get("landmarks", 0.0) + time.perf_counter() - t0
    return found


#: where :func:`_swept` looks for a lost hand: its last region shifted along the keyboard by
#: these shares of the region's side, enlarged 1.3x (together they cover shifts up to ~1.6
#: sides; four crops, an even batch for the two cores)
SWEEP = (-1.1, -0.45, 0.45, 1.1)
SWEEP_SCALE = 1.3


def _swept(det: HandDetector, image: np.ndarray, rois: list[Roi], keyboard: KeyboardGeometry) -> list[Hand | None]:
    """The hand near each region along the keyboard (:data:`SWEEP`), the surest find re-centred: two model calls."""
    along = keyboard.corners[1] - keyboard.corners[0]
    along = along / (np.linalg.norm(along) + 1e-9)
    crops = [(image, Roi(r.cx + k * r.size * along[0], r.cy + k * r.size * along[1], r.size * SWEEP_SCALE, r.angle))
             for r in rois for k in SWEEP]
    found = det.follow_many(crops)
    best: list[Hand | None] = []
    for j in range(len(rois)):
        cands = [h for h in found[j * len(SWEEP) : (j + 1) * len(SWEEP)] if h is not None]
        best.append(max(cands, key=lambda h: h.presence) if cands else None)
    sure = [i for i, h in enumerate(best) if h is not None]
    again = det.follow_many([(image, roi_from_landmarks(best[i].landmarks)) for i in sure]) if sure else []
    for i, h in zip(sure, again):
        if h is not None and h.presence >= best[i].presence:
            best[i] = h
    return best


def _new_tracks(det: HandDetector, image: np.ndarray, keyboard: KeyboardGeometry | None,
                kept: list[Track], params: TrackerParams) -> list[Track]:
    """Hands found by the palm detector that no current track already follows."""
    rois = [r for r in det.palm_rois(image, keyboard, plan=params.tiles)
            if not any(_inside(r, t.hand.box) for t in kept)]
    if not rois:
        return []
    new: list[Track] = []
    for h in det.hands_from_rois(image, rois):
        if any(same_hand(t.hand, h, params.same_hand_iou) for t in kept + new):
            continue
        new.append(Track(h, evidence(h)))
    return new


def _inside(roi: Roi, box: np.ndarray) -> bool:
    return bool(box[0] <= roi.cx <= box[2] and box[1] <= roi.cy <= box[3])
