"""What a hand can do, as penalties on the model's chain: spans, crossings, the thumb on black keys.

The learned scores know what PIG's annotators did; these rules know what the hand can't, so a
scale or an arpeggio the data holds few of still gets a playable fingering. Each rule gives a
violation in units (1 = a move the books never print); ``FingeringModel`` adds ``-weight`` times
them to the emission and transition scores before decoding, weight chosen on PIG 126-150.

Everything is in the canonical right hand (features.py mirrors the left), fingers 0..4 = 1..5:

- spans: the largest practical stretch between two fingers, in semitones, after Parncutt,
  Sloboda, Clarke, Raekallio & Desain (1997), *An ergonomic model of keyboard fingering* (MaxPrac,
  table 1): 1-2 10, 1-3 12, 1-4 14, 1-5 15, 2-3 5, 2-4 7, 2-5 9, 3-4 4, 3-5 7, 4-5 5; a chord
  must fit, and so must two quick notes in a row (under 0.25 s);
- a chord's notes take rising fingers (they are ordered by pitch from the thumb's side);
- going up, a lower finger only as the thumb passing under 2, 3 or 4 (within 7 semitones, 5 after
  4); going down, a higher finger only as 2, 3 or 4 crossing over the thumb (the same reach);
  crossings of other fingers (3 over 4, 5 over the thumb, the thumb under 5) count as violations;
- the same finger on two different keys within 0.3 s (no legato, no time to move);
- in a stepwise run (both neighbours within two semitones, not a chord), the thumb or 5 on a
  black key, as the scale books never print it (half a unit).
"""

from __future__ import annotations

import numpy as np

from apfd.fingering.features import HandSeq, is_black

_PAIRS = {(0, 1): 10, (0, 2): 12, (0, 3): 14, (0, 4): 15, (1, 2): 5, (1, 3): 7, (1, 4): 9,
          (2, 3): 4, (2, 4): 7, (3, 4): 5}
MAX_SPAN = np.zeros((5, 5))
for (_a, _b), _s in _PAIRS.items():
    MAX_SPAN[_a, _b] = MAX_SPAN[_b, _a] = _s
CROSS_REACH = np.array([0.0, 7.0, 7.0, 5.0, 0.0])  # thumb under / over finger 2, 3, 4 (semitones)
QUICK_S = 0.25
LEGATO_S = 0.3

_A = np.arange(5)[:, None]  # finger on the previous note
_B = np.arange(5)[None, :]  # finger on this note


def _step_penalty(d: float, gap: float, chord: bool) -> np.ndarray:
    """[5,5] violations of the move (previous finger a, this finger b) over ``d`` semitones."""
    pen = np.zeros((5, 5))
    if chord:  # d >= 0: fingers rise with pitch, within the span
        pen += (_B <= _A)
        pen += np.where(_B > _A, np.clip(d - MAX_SPAN, 0, None) / 2, 0)
        return pen
    if d == 0:
        return pen
    if gap < LEGATO_S:
        pen += (_A == _B)
    up = d > 0
    lo, hi = (_A, _B) if up else (_B, _A)  # lo: the finger on the lower key
    dist = abs(d)
    normal = (hi > lo)
    if gap < QUICK_S:
        pen += np.where(normal, np.clip(dist - MAX_SPAN, 0, None) / 4, 0)
    crossing = (hi < lo)  # the higher key taken by the lower-numbered finger
    thumb_cross = crossing & (hi == 0) & (lo >= 1) & (lo <= 3)
    reach = CROSS_REACH[np.broadcast_to(lo, (5, 5))]
    pen += np.where(thumb_cross, np.clip(dist - reach, 0, None) / 2, 0)
    pen += (crossing & ~thumb_cross)
    return pen


def penalties(seq: HandSeq) -> tuple[np.ndarray, np.ndarray]:
    """(emit [n,5], trans [n,5,5]) violations of one canonical hand sequence (trans[0] zero);
    ``_step_penalty`` step by step, computed for all steps at once."""
    n = len(seq)
    emit = np.zeros((n, 5))
    trans = np.zeros((n, 5, 5))
    if n >= 2:
        p = seq.pitch.astype(float)
        d = np.diff(p)[:, None, None]
        gap = np.diff(np.asarray(seq.onset, dtype=float))[:, None, None]
        chord = (np.diff(seq.chord) == 0)[:, None, None]
        a, b = _A[None], _B[None]
        in_chord = (b <= a) + np.where(b > a, np.clip(d - MAX_SPAN, 0, None) / 2, 0)
        up = d > 0
        lo, hi = np.where(up, a, b), np.where(up, b, a)
        dist = np.abs(d)
        seq_pen = ((a == b) & (gap < LEGATO_S)).astype(float)
        seq_pen += np.where((hi > lo) & (gap < QUICK_S), np.clip(dist - MAX_SPAN[lo, hi], 0, None) / 4, 0)
        crossing = hi < lo
        thumb_cross = crossing & (hi == 0) & (lo >= 1) & (lo <= 3)
        seq_pen += np.where(thumb_cross, np.clip(dist - CROSS_REACH[lo], 0, None) / 2, 0)
        seq_pen += crossing & ~thumb_cross
        seq_pen *= d != 0
        trans[1:] = np.where(chord, in_chord, seq_pen)
    black = is_black(seq.pitch)
    single = np.bincount(seq.chord)[seq.chord] == 1 if n else np.zeros(0, dtype=bool)
    if n >= 3:
        p = seq.pitch.astype(float)
        run = np.zeros(n, dtype=bool)
        run[1:-1] = black[1:-1] & single[1:-1] & (np.abs(p[1:-1] - p[:-2]) <= 2) & (np.abs(p[2:] - p[1:-1]) <= 2)
        emit[run, 0] += 0.5
        emit[run, 4] += 0.5
    return emit, trans
