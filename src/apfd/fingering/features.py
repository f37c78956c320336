"""Keyboard geometry and per-note features, computed per hand in a canonical right hand.

The left hand is mirrored onto the right around the D / G# axis (pitch -> 124 - pitch,
D4 = 62 fixed), which maps white keys to white and black to black, so one model
serves both hands and each hand's data augments the other.  Within a hand, notes
are ordered by onset and, inside a chord (onsets closer than CHORD_S), by
canonical pitch, so a chord's fingers rise along the sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHORD_S = 0.03
MIRROR = 124
# x-position of each pitch class in white-key widths (C = 0), symmetric about D and G#
_X = np.array([0.0, 0.6, 1.0, 1.4, 2.0, 3.0, 3.55, 4.0, 4.5, 5.0, 5.45, 6.0])
_BLACK = np.array([0, 1, 0, 1, 0, 0, 1, 0, 1, 0, 1, 0], dtype=bool)
N_INTERVAL = 12  # transition buckets clip the semitone interval to +-N_INTERVAL
N_BUCKETS = (2 * N_INTERVAL + 1) * 2 * 4


def key_x(pitch: np.ndarray) -> np.ndarray:
    """Physical horizontal position of the key, in white-key widths."""
    p = np.asarray(pitch, dtype=int)
    return 7.0 * (p // 12) + _X[p % 12]


def is_black(pitch: np.ndarray) -> np.ndarray:
    return _BLACK[np.asarray(pitch, dtype=int) % 12]


@dataclass
class HandSeq:
    """One hand's notes in model order; ``index`` maps back to the input rows."""

    index: np.ndarray
    pitch: np.ndarray  # canonical (mirrored for the left hand)
    onset: np.ndarray
    offset: np.ndarray
    left: bool
    chord: np.ndarray  # chord id per note (same id = simultaneous)

    def __len__(self) -> int:
        return len(self.index)


def chord_ids(onset: np.ndarray, within: float = CHORD_S) -> np.ndarray:
    """Chord id per note of an onset-sorted array (onsets within ``within`` of the chord's first)."""
    chord = np.zeros(len(onset), dtype=int)
    start = onset[0] if len(onset) else 0.0
    for i in range(1, len(onset)):
        if onset[i] - start > within:
            start = onset[i]
            chord[i] = chord[i - 1] + 1
        else:
            chord[i] = chord[i - 1]
    return chord


def hand_sequence(pitch: np.ndarray, onset: np.ndarray, offset: np.ndarray, left: bool,
                  index: np.ndarray | None = None) -> HandSeq:
    """Order one hand's notes (onset, then canonical pitch inside a chord)."""
    pitch = np.asarray(pitch, dtype=int)
    canon = MIRROR - pitch if left else pitch
    idx = np.arange(len(pitch)) if index is None else np.asarray(index)
    order0 = np.lexsort((canon, onset))
    chord = chord_ids(np.asarray(onset, dtype=float)[order0])
    order = order0[np.lexsort((canon[order0], chord))]
    return HandSeq(idx[order], canon[order], np.asarray(onset, float)[order],
                   np.asarray(offset, float)[order], left, chord)


def hand_sequences(pitch, onset, offset, hand) -> list[HandSeq]:
    """Right then left hand sequences of a score (empty hands dropped)."""
    hand = np.asarray(hand)
    out = []
    for h in (0, 1):
        sel = np.flatnonzero(hand == h)
        if len(sel):
            out.append(hand_sequence(np.asarray(pitch)[sel], np.asarray(onset)[sel],
                                     np.asarray(offset)[sel], h == 1, sel))
    return out


def _shift(a: np.ndarray, k: int, fill: float = 0.0) -> np.ndarray:
    """a[i - k] (k > 0: previous notes; k < 0: next notes), ``fill`` outside."""
    out = np.full_like(a, fill, dtype=float)
    if k > 0:
        out[k:] = a[:-k]
    elif k < 0:
        out[:k] = a[-k:]
    else:
        out[:] = a
    return out


N_FEATURES = 28


def note_features(seq: HandSeq) -> np.ndarray:
    """[n, N_FEATURES] float32 geometry / timing features, why: the finger depends on
    where neighbouring keys lie physically and how much time the hand has to move."""
    n = len(seq)
    x = key_x(seq.pitch)
    b = is_black(seq.pitch).astype(float)
    p = seq.pitch.astype(float)
    cols = []
    for k in (1, 2, 3, -1, -2, -3):
        valid = _shift(np.ones(n), k)
        cols += [np.clip((x - _shift(x, k)) * valid / 7.0, -2, 2), valid]
    for k in (1, -1):
        cols += [np.clip((p - _shift(p, k)) * _shift(np.ones(n), k) / 12.0, -2, 2), _shift(b, k)]
    cols.append(b)
    chord = seq.chord.astype(float)
    same_prev = (_shift(chord, 1, -1) == chord).astype(float)
    same_next = (_shift(chord, -1, -1) == chord).astype(float)
    ioi_prev = np.log1p(np.clip(seq.onset - _shift(seq.onset, 1, -10.0), 0, 10) * 10)
    ioi_next = np.log1p(np.clip(_shift(seq.onset, -1, 10.0 + seq.onset.max(initial=0)) - seq.onset, 0, 10) * 10)
    legato = np.clip(_shift(seq.offset, 1, -1.0) - seq.onset, -1, 1)
    dur = np.log1p(np.clip(seq.offset - seq.onset, 0, 10) * 10)
    sizes = np.bincount(seq.chord)[seq.chord].astype(float)
    first = np.searchsorted(seq.chord, seq.chord)
    rank = np.arange(n) - first
    cols += [same_prev, same_next, ioi_prev, ioi_next, legato, dur,
             (sizes - 1) / 4, rank / 4, (sizes - 1 - rank) / 4, (p - 60) / 24,
             np.full(n, float(seq.left))]
    return np.stack(cols, axis=1).astype(np.float32)


def transition_buckets(seq: HandSeq) -> np.ndarray:
    """Bucket of each step i-1 -> i (semitone interval, same chord, black/white pair); 0 at i=0."""
    n = len(seq)
    out = np.zeros(n, dtype=np.int32)
    if n < 2:
        return out
    d = np.clip(np.diff(seq.pitch), -N_INTERVAL, N_INTERVAL) + N_INTERVAL
    same = (np.diff(seq.chord) == 0).astype(int)
    b = is_black(seq.pitch).astype(int)
    bw = 2 * b[:-1] + b[1:]
    out[1:] = (d * 2 + same) * 4 + bw
    return out
