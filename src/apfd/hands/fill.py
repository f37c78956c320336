"""Gap filling between the tracker's anchors (:class:`Filler`).

The tracker steps on every ``anchor_every``-th frame; between two anchors the landmark model
runs only where interpolation would not do: a hand whose wrist or a fingertip moved more than
``fill_motion`` white-key widths, or that came, went or changed track, gets the middle frame
looked at, and the halves in turn. The remaining gaps are filled linearly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from apfd.hands.detect import Hand, HandDetector
from apfd.hands.glimpse import Glimpses, small_grey
from apfd.hands.params import TrackerParams
from apfd.hands.result import LEFT, RIGHT, HandTrack, RawTrack
from apfd.hands.roi import Roi, roi_from_landmarks
from apfd.hands.slots import without_other_slots
from apfd.hands.topology import MOTION_POINTS
from apfd.video import as_bgr

#: Landmarks whose movement decides whether a frame between two model frames needs its own
#: look (the wrist and the five fingertips), as an index array.
_MOTION_POINTS = np.array(MOTION_POINTS)


@dataclass
class _Looks:
    """One round of looks between anchors: the crops, whose hand each is for, and the halves
    that open once they are answered."""

    crops: list[tuple[np.ndarray, Roi]] = field(default_factory=list)
    #: (frame, slot, owner, gap index, whether the hand has that owner at both ends of the gap)
    targets: list[tuple[int, int, int, int, bool]] = field(default_factory=list)
    #: each target frame's small grey copy (:mod:`apfd.hands.glimpse`), when patches are kept
    smalls: list[np.ndarray | None] = field(default_factory=list)
    #: the looked-at gaps: (first anchor, frames between, index of the middle one, last anchor, slots)
    gaps: list = field(default_factory=list)


class Filler:
    """Runs the landmark model on the frames between two anchors where interpolation would not do.

    For each hand slot, a gap between two model frames is split at its middle
    frame (and the halves in turn) while the hand comes or goes across it,
    changes track, or any of the wrist and fingertips moves more than
    ``params.fill_motion`` white-key widths (a seventh of the hand's width when
    no keyboard is known); the remaining gaps are interpolated.
    """

    def __init__(self, det: HandDetector, raw: RawTrack, params: TrackerParams,
                 key_width: float | None, glimpses: Glimpses | None = None) -> None:
        self.det = det
        self.glimpses = glimpses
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
            small = small_grey(image) if self.glimpses is not None else None
            for s in need:
                lm, owner = self._guess(lo, hi, m, s)
                steady = owner >= 0 and self.raw.owner[lo, s] == self.raw.owner[hi, s]
                looks.crops.append((image, roi_from_landmarks(lm).moved(self._shift(lo, hi, m, s, small, lm))))
                looks.targets.append((m, s, owner, len(looks.gaps), steady))
                looks.smalls.append(small)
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
        for (m, s, owner, g, steady), hand, small in zip(looks.targets, found, looks.smalls):
            if hand is not None:
                self.raw.ran[m, s] = True
                self.raw.set(m, s, hand, owner)
                if self.glimpses is not None and small is not None:
                    self.glimpses.add(m, s, small, hand.landmarks)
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

    def _shift(self, a: int, b: int, m: int, s: int, small: np.ndarray | None, guess: np.ndarray) -> np.ndarray | None:
        """How far slot ``s``'s hand in frame ``m`` lies from ``guess`` by its patch from the nearer
        end of the gap (:mod:`apfd.hands.glimpse`; None: not far, or unsure)."""
        if self.glimpses is None:
            return None
        patch = self.glimpses.nearest(m, s, np.array([f for f in (a, b) if (f, s) in self.glimpses.by_frame]))
        return self.glimpses.far_shift(patch, small, guess)

    def _without_other_slots(self, looks: _Looks, found: list[Hand | None]) -> list[Hand | None]:
        """``found`` with None where a look's hand is the one the other slot holds in that frame
        (from an anchor, or a better-scored look of the same batch)."""
        raw = self.raw

        def held(m: int, s: int) -> np.ndarray | None:
            return raw.landmarks[m, s] if raw.owner[m, s] >= 0 else None

        return without_other_slots([(m, s) for m, s, *_rest in looks.targets], found, held,
                                   self.params.same_hand_iou, self.det_box_margin)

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
