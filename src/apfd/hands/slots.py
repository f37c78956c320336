"""Which hand is which: the followed hands (:class:`Track`), their handedness votes and the
Left/Right slot each holds (:func:`assign_slots`).

A tracked hand carries a decaying vote of its handedness evidence, and slots are assigned
jointly with the wrists' x order and nearness to where each slot was last seen, so one bad
frame cannot swap them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from apfd.hands.detect import Hand, iou_matrix, right_score
from apfd.hands.params import TrackerParams
from apfd.hands.result import LEFT, RIGHT
from apfd.hands.roi import box_from_landmarks
from apfd.hands.topology import WRIST

_TRACK_IDS = itertools.count()


@dataclass
class Track:
    """One followed hand."""

    hand: Hand
    vote: float  # decayed sum of right-hand evidence (> 0: right)
    slot: int = -1
    age: int = 0
    uid: int = field(default_factory=lambda: next(_TRACK_IDS))

    @property
    def wrist_x(self) -> float:
        return float(self.hand.landmarks[WRIST, 0])


@dataclass
class TrackState:
    """The tracks, where each slot's hand was last seen, and the palm search schedule."""

    tracks: list[Track] = field(default_factory=list)
    last_pos: list[np.ndarray | None] = field(default_factory=lambda: [None, None])
    last_seen: list[int] = field(default_factory=lambda: [-(10**9), -(10**9)])
    last_detect: int = -(10**9)
    retry: int = 0  # current palm search period while a hand is missing or faded


def same_hand(a: Hand, b: Hand, iou: float) -> bool:
    """Overlapping boxes, or one hand's wrist inside the other's box."""
    if iou_matrix(a.box[None], b.box[None])[0, 0] > iou:
        return True
    x, y = b.landmarks[WRIST, :2]
    return bool(a.box[0] <= x <= a.box[2] and a.box[1] <= y <= a.box[3])


def without_other_slots(keys: Sequence[tuple[int, int]], found: list[Hand | None],
                        other: Callable[[int, int], np.ndarray | None], iou: float,
                        box_margin: float) -> list[Hand | None]:
    """``found`` (the hands of looks at the (frame, slot) ``keys``, one batch) with None where a
    look's hand is the one the other slot holds in that frame: a better-scored look of the same
    batch, or, where the other slot was not looked at, the landmarks ``other(frame, slot)`` gives
    (None: no hand known there)."""
    found = list(found)
    at = {key: i for i, key in enumerate(keys)}
    for i, (m, s) in enumerate(keys):
        hand = found[i]
        if hand is None:
            continue
        j = at.get((m, 1 - s))
        if j is not None:
            if found[j] is not None and same_hand(hand, found[j], iou) and (hand.score, -i) < (found[j].score, -j):
                found[i] = None
            continue
        lm = other(m, 1 - s)
        if lm is not None:
            held = Hand("", 1.0, box_from_landmarks(lm, box_margin), lm.astype(np.float32), 0.5, 1.0)
            if same_hand(hand, held, iou):
                found[i] = None
    return found


def assign_slots(tracks: list[Track], state: TrackState, frame: int, params: TrackerParams) -> None:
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
                cost += min(2.0, np.linalg.norm(t.hand.landmarks[WRIST, :2] - pos) / size) * 0.5
        if len(tracks) == 2:
            left = tracks[perm.index(LEFT)]
            right = tracks[perm.index(RIGHT)]
            if left.wrist_x > right.wrist_x:
                cost += 1.0
        if cost < best_cost:
            best, best_cost = perm, cost
    for t, s in zip(tracks, best or ()):
        t.slot = s


def evidence(hand: Hand) -> float:
    """One frame's right-hand evidence of ``hand`` (> 0: right), bounded."""
    return float(np.clip(right_score(hand.landmarks, hand.handedness), -1.5, 1.5))


def advance(track: Track, hand: Hand, params: TrackerParams) -> None:
    """The track follows ``hand`` into this frame: its handedness vote and age go on."""
    track.hand = hand
    track.vote = params.vote_decay * track.vote + evidence(hand)
    track.age += 1
