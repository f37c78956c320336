"""Video hand tracking: landmark regions follow the hands, palms are searched rarely.

As in MediaPipe's tracking graph, each hand's next region comes from its
landmarks, and the (tiled, costly: 14 tiles on Bach) palm detector runs only
when a hand is missing or a tracked hand fades (backing off while searches
find nothing). Hands
keep their left/right slot: a tracked hand carries a decaying vote of its
handedness evidence, and slots are assigned jointly with the wrists' x order
and nearness to where each slot was last seen, so one bad frame cannot swap them.

The tracker itself steps on every ``anchor_every``-th frame (3; up to twice as far
apart while the hands stay still). Between two such anchors the landmark model runs
only where interpolation would not do: a hand whose wrist or a fingertip moved more
than ``fill_motion`` white-key widths, or that came, went or changed track, gets the
middle frame looked at, and the halves in turn; a hand lost across the gap makes the
tracker walk the gap frame by frame. On Bach this runs the model on 43 % of the
frames with the same notes (docs/speed.md).
"""

from __future__ import annotations

import io

import itertools
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apfd.errors import InputError
from apfd.hands.detect import Hand, HandDetector, TilePlan, iou_matrix, right_score
from apfd.hands.roi import Roi, box_from_landmarks, roi_from_landmarks
from apfd.keys import KeyboardGeometry
from apfd.video import LazyFrame, as_bgr

LEFT, RIGHT = 0, 1


@dataclass
class HandTrack:
    """Per-frame landmarks of the Left (axis 1 = 0) and Right (= 1) hand; NaN where unseen."""

    landmarks: np.ndarray  # float32 [n_frames, 2, 21, 3]
    scores: np.ndarray  # float32 [n_frames, 2], 0 where unseen
    frame_seen: np.ndarray  # bool [n_frames], frames actually processed
    #: wall seconds of the tracking loop by part (decode wait, landmarks, palm search); not saved
    timings: dict[str, float] = field(default_factory=dict)
    #: how the tracker chose the frames the model saw (``track_every``, ``fill_motion``); not saved
    sampling: dict[str, float] = field(default_factory=dict)

    @classmethod
    def empty(cls, n_frames: int) -> "HandTrack":
        return cls(np.full((n_frames, 2, 21, 3), np.nan, np.float32),
                   np.zeros((n_frames, 2), np.float32), np.zeros(n_frames, bool))

    @property
    def n_frames(self) -> int:
        return int(len(self.scores))

    def seen(self) -> np.ndarray:
        """bool [n_frames, 2]: hand present in the frame."""
        return np.isfinite(self.landmarks[:, :, 0, 0])

    def both_share(self) -> float:
        """Share of processed frames in which both hands are present."""
        n = int(self.frame_seen.sum())
        return float(self.seen()[self.frame_seen].all(axis=1).sum() / n) if n else 0.0

    def to_bytes(self) -> bytes:
        """The ``.npz`` content (``hands.npz`` of an extraction), for atomic writers."""
        buf = io.BytesIO()
        np.savez_compressed(buf, landmarks=self.landmarks, scores=self.scores, frame_seen=self.frame_seen)
        return buf.getvalue()

    def interpolated(self, max_gap: int) -> "HandTrack":
        """Frames the models skipped, filled linearly between the processed frames either side.

        A hand is filled in only where it is present in both neighbours and they
        are at most ``max_gap`` frames apart; ``frame_seen`` still marks the
        frames the models saw.
        """
        out = HandTrack(self.landmarks.copy(), self.scores.copy(), self.frame_seen.copy(), dict(self.timings),
                        dict(self.sampling))
        done = np.flatnonzero(self.frame_seen)
        present = self.seen()
        for a, b in zip(done[:-1], done[1:]):
            if 1 < b - a <= max_gap:
                for s in (LEFT, RIGHT):
                    if present[a, s] and present[b, s]:
                        out.fill_line(s, a, b)
        return out

    def fill_line(self, slot: int, a: int, b: int) -> None:
        """Put ``slot``'s hand in frames a+1 .. b-1 on the line between frames a and b
        (score: the lower of the two ends)."""
        w = ((np.arange(a + 1, b) - a) / (b - a)).astype(np.float32)[:, None, None]
        self.landmarks[a + 1 : b, slot] = (1 - w) * self.landmarks[a, slot] + w * self.landmarks[b, slot]
        self.scores[a + 1 : b, slot] = min(self.scores[a, slot], self.scores[b, slot])

    def save(self, path: Path) -> None:
        Path(path).write_bytes(self.to_bytes())

    @classmethod
    def load(cls, path: Path) -> "HandTrack":
        try:
            with np.load(Path(path)) as z:
                t = cls(z["landmarks"].astype(np.float32), z["scores"].astype(np.float32),
                        z["frame_seen"].astype(bool))
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"unreadable hand track {path}: {exc}".replace("\n", " ")) from None
        if t.landmarks.shape[1:] != (2, 21, 3) or len(t.scores) != len(t.landmarks):
            raise InputError(f"malformed hand track {path}: landmarks {t.landmarks.shape}")
        return t


class OneEuro:
    """One-Euro filter over an array of values (Casiez et al. 2012), in frame units.

    Values are divided by ``scale`` (the hand's size) before the speed term,
    so ``beta`` does not depend on the zoom; slow jitter is smoothed with
    ``min_cutoff`` while fast finger moves raise the cutoff and pass unlagged.
    Defaults (Hz at ``fps``) are lighter than MediaPipe's: on a 60-px hand they
    cut 1-px jitter by ~30 % and lag a fingertip moving 8 px/frame by < 1 px.
    """

    def __init__(self, fps: float = 25.0, min_cutoff: float = 1.0, beta: float = 20.0,
                 d_cutoff: float = 4.0) -> None:
        self.fps = fps
        self.min_cutoff = min_cutoff
        self.beta = beta
        self.d_cutoff = d_cutoff
        self.x: np.ndarray | None = None
        self.dx: np.ndarray | None = None

    def reset(self) -> None:
        self.x = None
        self.dx = None

    @staticmethod
    def _alpha(cutoff: np.ndarray | float, dt: float) -> np.ndarray | float:
        tau = 1.0 / (2 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, x: np.ndarray, scale: float = 1.0, frames: int = 1) -> np.ndarray:
        if self.x is None or self.dx is None:
            self.x, self.dx = x.copy(), np.zeros_like(x)
            return x.copy()
        dt = max(frames, 1) / self.fps
        s = 1.0 / max(scale, 1e-6)
        dx = (x - self.x) * s / dt
        self.dx += self._alpha(self.d_cutoff, dt) * (dx - self.dx)
        cutoff = self.min_cutoff + self.beta * np.abs(self.dx)
        self.x += self._alpha(cutoff, dt) * (x - self.x)
        return self.x.copy()


_TRACK_IDS = itertools.count()


@dataclass
class _Track:
    """One followed hand."""

    hand: Hand
    vote: float  # decayed sum of right-hand evidence (> 0: right)
    slot: int = -1
    age: int = 0
    uid: int = field(default_factory=lambda: next(_TRACK_IDS))

    @property
    def wrist_x(self) -> float:
        return float(self.hand.landmarks[0, 0])


@dataclass
class TrackerParams:
    """Knobs of the tracker (frame units)."""

    #: a palm search every this many frames even while both hands are tracked and clear
    #: (None: never, as MediaPipe's tracking graph; each search costs ~14 model calls, and on
    #: Bach the 12 such searches of 250 frames apart found nothing)
    redetect_every: int | None = None
    retry_every: int = 2  # first palm search period while fewer than two hands are tracked ...
    retry_max: int = 4  # ... doubling after each search that finds nothing, up to this: a
    # cap of 12 lost 6 % of the left hand's frames on the suite's coloured-light video
    fade_presence: float = 0.8  # a tracked hand below this triggers a palm search, backing
    # off up to fade_retry_max: a fading hand is still tracked, and a search skips palms
    # inside tracked hands, so repeated searches rarely add anything
    fade_retry_max: int = 250
    vote_decay: float = 0.97
    same_hand_iou: float = 0.3
    slot_memory: int = 50  # frames a lost slot's last position still counts
    fps: float = 25.0
    #: the tracker runs on every anchor_every-th frame; a frame between gets the landmark
    #: model only where a hand's wrist or a fingertip moved more than fill_motion white-key
    #: widths across the gap, or a hand came, went or changed track (bisecting the gap)
    anchor_every: int = 3
    fill_motion: float = 0.25
    #: while no hand needed a look in the last gap, the next one doubles, up to stretch x
    #: anchor_every frames (not with anchor_every 1, which means the model on every frame)
    stretch: int = 2
    #: palm search tiles: the keyboard band alone when known (searches repeat
    #: over frames, so the cheaper set suffices)
    tiles: TilePlan = field(default_factory=lambda: TilePlan(with_keyboard="keyboard"))


@dataclass
class _State:
    tracks: list[_Track] = field(default_factory=list)
    last_pos: list[np.ndarray | None] = field(default_factory=lambda: [None, None])
    last_seen: list[int] = field(default_factory=lambda: [-(10**9), -(10**9)])
    last_detect: int = -(10**9)
    retry: int = 0  # current palm search period while a hand is missing or faded


def _same_hand(a: Hand, b: Hand, iou: float) -> bool:
    """Overlapping boxes, or one hand's wrist inside the other's box."""
    if iou_matrix(a.box[None], b.box[None])[0, 0] > iou:
        return True
    x, y = b.landmarks[0, :2]
    return bool(a.box[0] <= x <= a.box[2] and a.box[1] <= y <= a.box[3])


def assign_slots(tracks: list[_Track], state: _State, frame: int, params: TrackerParams) -> None:
    """Give each of (at most two) tracks a Left/Right slot, choosing the best permutation.

    Cost terms: the handedness vote (which grows with a track's age), the
    wrists' x order (left hand left), and nearness to where each slot was
    last seen (for a hand coming back).
    """
    slots = (LEFT, RIGHT)
    best, best_cost = None, math.inf
    for perm in itertools.permutations(slots, len(tracks)):
        cost = 0.0
        for t, s in zip(tracks, perm):
            cost -= t.vote if s == RIGHT else -t.vote
            if t.slot == s:
                cost -= 0.5  # continuity
            pos = state.last_pos[s]
            if t.slot != s and pos is not None and frame - state.last_seen[s] <= params.slot_memory:
                size = float(np.ptp(t.hand.landmarks[:, 0])) + 1.0
                cost += min(2.0, np.linalg.norm(t.hand.landmarks[0, :2] - pos) / size) * 0.5
        if len(tracks) == 2:
            left = tracks[perm.index(LEFT)]
            right = tracks[perm.index(RIGHT)]
            if left.wrist_x > right.wrist_x:
                cost += 1.0
        if cost < best_cost:
            best, best_cost = perm, cost
    for t, s in zip(tracks, best or ()):
        t.slot = s


def _evidence(hand: Hand) -> float:
    return float(np.clip(right_score(hand.landmarks, hand.handedness), -1.5, 1.5))


def track_video(frames: Iterable[tuple[int, np.ndarray | LazyFrame]], n_frames: int,
                keyboard: KeyboardGeometry | None, detector: HandDetector | None = None,
                redetect_every: int | None = None, progress: Callable[[int], None] | None = None,
                params: TrackerParams | None = None) -> HandTrack:
    """Landmarks of the left and right hand in every frame of a video.

    The tracker (:func:`step`) runs on every ``params.anchor_every``-th frame;
    the frames between get the landmark model only where a hand moved or came
    and went (:class:`_Filler`), and are otherwise interpolated. ``frames`` may
    skip indices (the tracker fills those only where it judged a gap smooth;
    :meth:`HandTrack.interpolated` fills the rest);
    ``params``, when given, overrides ``redetect_every``. ``progress`` gets the
    number of frames of the video passed so far.
    """
    params = params or TrackerParams(redetect_every=redetect_every)
    det = detector if detector is not None else HandDetector()
    raw = _RawTrack(n_frames)
    filler = _Filler(det, raw, params, _key_width(keyboard))
    state = _State()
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
            if last is not None and len(pending) < gap:
                continue
        elif not pending:
            break
        idx, frame = pending.pop()  # the newest frame is the next anchor; the rest lie between
        image = as_bgr(frame)
        # the looks between earlier anchors share the model call of this anchor's tracks
        looks = filler.plan()
        followed, found = follow(det, image, state, clock, looks.crops)
        filler.apply(looks, found)
        walked = bool(pending) and _must_walk(state.tracks, followed, params)
        if walked:
            for f, between in pending:
                step(det, as_bgr(between), f, keyboard, state, params, clock)
                raw.record(f, state.tracks)
            last, pending = pending[-1][0], []
            followed, _ = follow(det, image, state, clock)
        step(det, image, idx, keyboard, state, params, clock, followed)
        raw.record(idx, state.tracks)
        moved = filler.add(last, pending, idx) if last is not None else True
        # while the hands stay still the anchors spread out (up to stretch x anchor_every)
        still = not (moved or walked) and params.anchor_every > 1
        gap = min(gap * 2, params.anchor_every * params.stretch) if still else params.anchor_every
        last, pending = idx, []
        if progress is not None:
            progress(idx + 1)
    t0 = time.perf_counter()
    filler.finish()
    clock["landmarks"] += time.perf_counter() - t0
    out = raw.smoothed(params.fps)
    filler.interpolate(out)
    out.timings = clock
    out.sampling = {"track_every": params.anchor_every, "fill_motion": params.fill_motion}
    return out


def _must_walk(tracks: list[_Track], followed: list[Hand | None], params: TrackerParams) -> bool:
    """Whether the gap before an anchor must be walked frame by frame, as the tracker does at
    anchor_every=1: a hand was lost across it, began to fade, or two tracks' regions now hold
    the same hand (it moved out of or off-centre in its region, or left)."""
    for t, h in zip(tracks, followed):
        if h is None or h.presence < params.fade_presence <= t.hand.presence:
            return True
    found = [h for h in followed if h is not None]
    return len(found) == 2 and _same_hand(found[0], found[1], params.same_hand_iou)


def _key_width(keyboard: KeyboardGeometry | None) -> float | None:
    return keyboard.width_px / keyboard.layout.n_white if keyboard is not None else None


class _RawTrack:
    """The models' landmarks per frame and slot before smoothing, and which track they belong to."""

    def __init__(self, n_frames: int) -> None:
        self.landmarks = np.full((n_frames, 2, 21, 3), np.nan, np.float64)
        self.scores = np.zeros((n_frames, 2), np.float32)
        self.owner = np.full((n_frames, 2), -1, np.int64)  # uid of the track, -1 = no hand
        self.ran = np.zeros((n_frames, 2), bool)  # the model looked for this slot's hand

    def record(self, frame: int, tracks: list[_Track]) -> None:
        self.ran[frame] = True
        for t in tracks:
            self.set(frame, t.slot, t.hand, t.uid)

    def set(self, frame: int, slot: int, hand: Hand, owner: int) -> None:
        self.landmarks[frame, slot] = hand.landmarks
        self.scores[frame, slot] = hand.score
        self.owner[frame, slot] = owner

    def smoothed(self, fps: float) -> HandTrack:
        """One-Euro smoothing of each slot's model frames in order, restarted when the hand changes."""
        n = len(self.scores)
        out = HandTrack.empty(n)
        out.frame_seen[:] = self.ran.any(axis=1)
        for s in (LEFT, RIGHT):
            f = OneEuro(fps)
            prev_frame, prev_owner = None, -1
            for i in np.flatnonzero(self.ran[:, s]):
                owner = int(self.owner[i, s])
                if owner >= 0:
                    if owner != prev_owner:
                        f.reset()
                    lm = self.landmarks[i, s]
                    size = float(max(np.ptp(lm[:, 0]), np.ptp(lm[:, 1]), 1.0))
                    gap = 1 if prev_frame is None else max(1, int(i) - prev_frame)
                    out.landmarks[i, s] = f(lm, size, gap)
                    out.scores[i, s] = self.scores[i, s]
                prev_frame, prev_owner = int(i), owner
        return out


#: Landmarks whose movement decides whether a frame between two model frames needs its own
#: look: the wrist and the five fingertips (the points the assignment reads).
_MOTION_POINTS = np.array([0, 4, 8, 12, 16, 20])


@dataclass
class _Looks:
    """One round of looks between anchors: the crops, whose hand each is for, and the halves
    that open once they are answered."""

    crops: list[tuple[np.ndarray, Roi]] = field(default_factory=list)
    #: (frame, slot, owner, gap index, whether the hand has that owner at both ends of the gap)
    targets: list[tuple[int, int, int, int, bool]] = field(default_factory=list)
    #: the looked-at gaps: (first anchor, frames between, index of the middle one, last anchor, slots)
    gaps: list = field(default_factory=list)


class _Filler:
    """Runs the landmark model on the frames between two anchors where interpolation would not do.

    For each hand slot, a gap between two model frames is split at its middle
    frame (and the halves in turn) while the hand comes or goes across it,
    changes track, or any of the wrist and fingertips moves more than
    ``params.fill_motion`` white-key widths (a seventh of the hand's width when
    no keyboard is known); the remaining gaps are interpolated.
    """

    def __init__(self, det: HandDetector, raw: _RawTrack, params: TrackerParams,
                 key_width: float | None) -> None:
        self.det = det
        self.raw = raw
        self.params = params
        self.key_width = key_width
        self.gaps: list[tuple[int, int, int]] = []  # (slot, a, b): interpolate between a and b
        self.det_box_margin = float(getattr(det, "box_margin", 0.05))
        #: open (sub)gaps: (first anchor, the frames between, last anchor, slots to judge)
        self.todo: list[tuple[int, list[tuple[int, np.ndarray]], int, tuple[int, ...]]] = []

    def add(self, a: int, between: list[tuple[int, np.ndarray]], b: int) -> bool:
        """A gap between anchors ``a`` and ``b`` (``between``: its frames, in order) to bisect;
        False when neither hand needs a look in it (the hands were still)."""
        need = self._judge(a, b, (LEFT, RIGHT))
        if need and between:
            self.todo.append((a, between, b, need))
        return bool(need)

    def plan(self) -> _Looks:
        """The next looks of every gap still open: each gap's middle frame, for its hands that
        need one. Breadth first, so the looks of all open gaps (and the caller's own) go to the
        model as one batch and its calls run side by side on the cores."""
        looks = _Looks()
        for lo, frames, hi, slots in self.todo:
            need = self._judge(lo, hi, slots)
            if not need or not frames:
                continue
            mid = len(frames) // 2
            m, frame = frames[mid]
            image = as_bgr(frame)
            for s in need:
                lm, owner = self._guess(lo, hi, m, s)
                steady = owner >= 0 and self.raw.owner[lo, s] == self.raw.owner[hi, s]
                looks.crops.append((image, roi_from_landmarks(lm)))
                looks.targets.append((m, s, owner, len(looks.gaps), steady))
            looks.gaps.append((lo, frames, mid, hi, need))
        self.todo = []
        return looks

    def apply(self, looks: _Looks, found: list[Hand | None]) -> None:
        """Record what the looks found; the halves of the looked-at gaps are open next.

        A look that finds the hand the other slot holds in that frame found nothing. A look
        that misses a hand its track holds at both ends of the gap is taken for a miss of the
        model, not an absence: that hand's gap is interpolated instead of split further.
        """
        found = self._without_other_slots(looks, found)
        dropped: set[tuple[int, int]] = set()  # (gap index, slot)
        for (m, s, owner, g, steady), hand in zip(looks.targets, found):
            if hand is not None:
                self.raw.ran[m, s] = True
                self.raw.set(m, s, hand, owner)
            elif steady:
                lo, _, _, hi, _ = looks.gaps[g]
                self.gaps.append((s, lo, hi))
                dropped.add((g, s))
            else:
                self.raw.ran[m, s] = True
        for g, (lo, frames, mid, hi, need) in enumerate(looks.gaps):
            slots = tuple(s for s in need if (g, s) not in dropped)
            if slots:
                m = frames[mid][0]
                self.todo += [(lo, frames[:mid], m, slots), (m, frames[mid + 1 :], hi, slots)]

    def _without_other_slots(self, looks: _Looks, found: list[Hand | None]) -> list[Hand | None]:
        """``found`` with None where a look's hand is the one the other slot holds in that frame
        (from an anchor, or a better-scored look of the same batch)."""
        found = list(found)
        by_frame: dict[tuple[int, int], int] = {(m, s): i for i, (m, s, *_rest) in enumerate(looks.targets)}
        iou = self.params.same_hand_iou
        for i, (m, s, *_rest) in enumerate(looks.targets):
            hand = found[i]
            if hand is None:
                continue
            j = by_frame.get((m, 1 - s))
            if j is not None and found[j] is not None:
                if _same_hand(hand, found[j], iou) and (hand.score, -i) < (found[j].score, -j):
                    found[i] = None
            elif j is None and self.raw.owner[m, 1 - s] >= 0:
                lm = self.raw.landmarks[m, 1 - s]
                other = Hand("", 1.0, box_from_landmarks(lm, self.det_box_margin), lm.astype(np.float32), 0.5, 1.0)
                if _same_hand(hand, other, iou):
                    found[i] = None
        return found

    def finish(self) -> None:
        """Bisect the gaps still open to the end (after the last anchor)."""
        while self.todo:
            looks = self.plan()
            self.apply(looks, self.det.follow_many(looks.crops) if looks.crops else [])

    def _judge(self, a: int, b: int, slots: tuple[int, ...]) -> tuple[int, ...]:
        """The slots whose hand needs a look between ``a`` and ``b``; the others' gaps are noted
        for interpolation (where the hand is there at both ends)."""
        need = []
        for s in slots:
            if self._needs_look(a, b, s):
                need.append(s)
            elif self.raw.owner[a, s] >= 0 and b - a > 1:
                self.gaps.append((s, a, b))
        return tuple(need)

    def _needs_look(self, a: int, b: int, s: int) -> bool:
        oa, ob = self.raw.owner[a, s], self.raw.owner[b, s]
        if oa < 0 and ob < 0:
            return False
        if oa != ob:
            return True
        pa, pb = self.raw.landmarks[a, s, _MOTION_POINTS, :2], self.raw.landmarks[b, s, _MOTION_POINTS, :2]
        move = float(np.linalg.norm(pb - pa, axis=1).max())
        return move > self.params.fill_motion * self._scale(pa)

    def _scale(self, points: np.ndarray) -> float:
        if self.key_width is not None:
            return self.key_width
        return float(np.ptp(points[:, 0])) / 7.0 + 1.0  # a hand spans ~7 white keys

    def _guess(self, a: int, b: int, m: int, s: int) -> tuple[np.ndarray, int]:
        """Where slot ``s``'s hand should be at frame ``m``, and the track it would belong to."""
        raw = self.raw
        oa, ob = int(raw.owner[a, s]), int(raw.owner[b, s])
        if oa >= 0 and oa == ob:
            w = (m - a) / (b - a)
            return (1 - w) * raw.landmarks[a, s] + w * raw.landmarks[b, s], oa
        if oa >= 0 and (ob < 0 or m - a <= b - m):
            return raw.landmarks[a, s], oa
        return raw.landmarks[b, s], ob

    def interpolate(self, out: HandTrack) -> None:
        """Fill the gaps judged smooth, linearly between the smoothed landmarks at their ends."""
        for s, a, b in self.gaps:
            out.fill_line(s, a, b)


def follow(det: HandDetector, image: np.ndarray, state: _State, clock: dict[str, float] | None = None,
           extra: list[tuple[np.ndarray, Roi]] | None = None) -> tuple[list[Hand | None], list[Hand | None]]:
    """Each track's hand in ``image``, looked for in the region of its last landmarks; and the
    hands of ``extra`` crops (other frames' regions) answered in the same model call."""
    extra = extra or []
    crops = extra + [(image, roi_from_landmarks(t.hand.landmarks)) for t in state.tracks]
    if not crops:
        return [], []
    t0 = time.perf_counter()
    found = det.follow_many(crops)
    if clock is not None:
        clock["landmarks"] = clock.get("landmarks", 0.0) + time.perf_counter() - t0
    return found[len(extra):], found[: len(extra)]


def step(det: HandDetector, image: np.ndarray, frame: int, keyboard: KeyboardGeometry | None,
         state: _State, params: TrackerParams, clock: dict[str, float] | None = None,
         followed: list[Hand | None] | None = None) -> None:
    """Advance the tracks by one frame (updates ``state`` in place; adds seconds to ``clock``).

    ``followed``: the tracks' hands in this frame when the caller has already looked (:func:`follow`).
    """
    clock = clock if clock is not None else {}
    tracks = state.tracks
    if followed is None:
        followed, _ = follow(det, image, state, clock)
    kept: list[_Track] = []
    unfollowed: list[_Track] = []
    for t, h in zip(tracks, followed):
        if h is None:
            unfollowed.append(t)
            continue
        _advance(t, h, params)
        if not any(_same_hand(k.hand, h, params.same_hand_iou) for k in kept):
            kept.append(t)
    for t in unfollowed:  # after every followed hand, so a relocated one cannot take another's
        h = _relocate(det, image, t, clock)
        if h is None or any(_same_hand(k.hand, h, params.same_hand_iou) for k in kept):
            continue
        _advance(t, h, params)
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


def _advance(track: _Track, hand: Hand, params: TrackerParams) -> None:
    """The track follows ``hand`` into this frame: its handedness vote and age go on."""
    track.hand = hand
    track.vote = params.vote_decay * track.vote + _evidence(hand)
    track.age += 1


def _relocate(det: HandDetector, image: np.ndarray, track: _Track, clock: dict[str, float]) -> Hand | None:
    """A lost track's hand looked for again around its last region, re-centred and enlarged
    (:meth:`HandDetector.hands_from_rois`): a few landmark calls, where a palm search that
    often misses a dim hand costs 14 palm tiles."""
    t0 = time.perf_counter()
    found = det.hands_from_rois(image, [roi_from_landmarks(track.hand.landmarks)])
    clock["landmarks"] = clock.get("landmarks", 0.0) + time.perf_counter() - t0
    return found[0] if found else None


def _new_tracks(det: HandDetector, image: np.ndarray, keyboard: KeyboardGeometry | None,
                kept: list[_Track], params: TrackerParams) -> list[_Track]:
    """Hands found by the palm detector that no current track already follows."""
    rois = [r for r in det.palm_rois(image, keyboard, plan=params.tiles)
            if not any(_inside(r, t.hand.box) for t in kept)]
    if not rois:
        return []
    new: list[_Track] = []
    for h in det.hands_from_rois(image, rois):
        if any(_same_hand(t.hand, h, params.same_hand_iou) for t in kept + new):
            continue
        new.append(_Track(h, _evidence(h)))
    return new


def _inside(roi: Roi, box: np.ndarray) -> bool:
    return bool(box[0] <= roi.cx <= box[2] and box[1] <= roi.cy <= box[3])
