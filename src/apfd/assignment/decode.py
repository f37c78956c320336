"""Per-hand sequence decode of the fingering (issue 20, docs/assignment.md "Sequence decode").

A note's own frames give each finger a probability (``FingerAssigner``'s per-frame Gaussians,
after the per-video tip calibration and with the key's 2-D outline); this module ties the notes of
one hand together. The notes a hand plays, in order of onset (a chord's notes in pitch order),
form a chain whose state is the finger; between two neighbours in the chain:

- a finger cannot press two keys at once: the same finger on another key is ruled out while the
  first is held or struck together with it, and unlikely within a fast passage (alternating keys
  get different fingers): strongly on neighbouring keys (``SHIFT``), weakly on wider steps (the
  same finger with the hand shifting: the little finger on A5 then C#6), not at all on a leap
  wider than the hand (``LEAP``);
- a chord's notes get different fingers in the hand's order (the right hand's fingers rise with
  pitch, the left's fall);
- two long fingers (2-5) do not cross: a step toward the little finger's side is played by a
  finger further toward it, unless the thumb passes under or a finger over it, or the hand leaps.

Forward-backward gives each note's marginal over the hand's fingers; the hand itself is the one its
evidence favours (the hands are far apart in all but crossings, where the evidence still holds),
and the other hand keeps its share. The evidence stays in charge: the transitions are ties'
tie-breakers and rule out impossible sequences, they carry no fingering style.
"""

from __future__ import annotations

import numpy as np

from apfd.assignment.prior import hand_prior
from apfd.midi import Notes

#: log-penalties of the chain's transitions
IMPOSSIBLE = 9.0  # the same finger on two keys at once; a chord out of order
SAME_FINGER_FAST = 3.0  # the same finger on another key within FAST_S
SAME_FINGER_SLOW = 0.7
CROSSING = 2.5  # two long fingers crossing (within CROSS_S)
FAST_S = 0.35
CROSS_S = 1.0
HELD_MARGIN_S = 0.02
#: a step wider than this (white keys, a hand's span from thumb to little finger without
#: stretching) is a leap: the hand relocates, so neither the same finger nor two long fingers
#: crossing is unlikely (issue 5's synthetic suite plays R5 on C5 then on E6 0.22 s later)
LEAP = 4.5
SHIFT = 1.5  # white keys: a step to a neighbouring key (an alternation's); wider ones may shift the hand


def chain_order(notes: Notes, idx: np.ndarray) -> np.ndarray:
    """``idx`` sorted by onset, then pitch."""
    return idx[np.lexsort((notes.pitch[idx], notes.onset[idx]))]


def transition(prev: int, nxt: int, notes: Notes, centre: np.ndarray, hand: int,
               chord_window_s: float) -> np.ndarray:
    """[5, 5] log-potential of fingers (f_prev, f_next) for two neighbours of one hand's chain."""
    dt = float(notes.onset[nxt] - notes.onset[prev])
    chord = dt <= chord_window_s
    held = float(notes.offset[prev]) > float(notes.onset[nxt]) + HELD_MARGIN_S
    same_key = int(notes.pitch[nxt]) == int(notes.pitch[prev])
    direction = 1.0 if hand == 1 else -1.0  # + : toward the little finger
    step = direction * float(centre[nxt] - centre[prev])
    f = np.arange(1, 6)
    diff = f[None, :] - f[:, None]  # f_next - f_prev
    out = np.zeros((5, 5))
    if not same_key:
        same = diff == 0
        leap = abs(step) > LEAP  # the hand must move: any finger may take the next key
        if chord or held:
            out[same] -= IMPOSSIBLE
        elif not leap:
            # fast on a neighbouring key: an alternation, two fingers; a wider step may be the same
            # finger with the hand shifting (the left thumb on E3, then on B2 0.19 s later)
            out[same] -= SAME_FINGER_FAST if dt < FAST_S and abs(step) <= SHIFT else SAME_FINGER_SLOW
        if abs(step) > 1e-6:
            wrong_way = (np.sign(diff) != np.sign(step)) & (diff != 0)
            if chord:
                out[wrong_way] -= IMPOSSIBLE
            elif dt < CROSS_S and (held or not leap):
                long_fingers = (f[:, None] > 1) & (f[None, :] > 1)
                out[wrong_way & long_fingers] -= CROSSING * (IMPOSSIBLE / CROSSING if held else 1.0)
    return out


def forward_backward(emission: np.ndarray, trans: list[np.ndarray]) -> np.ndarray:
    """Marginals [m, 5] of a chain with log-emissions [m, 5] and log-transitions [m-1] x [5, 5]."""
    m = len(emission)
    alpha = np.zeros_like(emission)
    beta = np.zeros_like(emission)
    alpha[0] = emission[0]
    for i in range(1, m):
        alpha[i] = emission[i] + _lse(alpha[i - 1][:, None] + trans[i - 1], axis=0)
    for i in range(m - 2, -1, -1):
        beta[i] = _lse(trans[i] + (emission[i + 1] + beta[i + 1])[None, :], axis=1)
    post = alpha + beta
    post -= post.max(axis=1, keepdims=True)
    p = np.exp(post)
    return p / p.sum(axis=1, keepdims=True)


def _lse(a: np.ndarray, axis: int) -> np.ndarray:
    top = np.max(a, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    return (np.log(np.sum(np.exp(a - top), axis=axis, keepdims=True)) + top).squeeze(axis)


def decode(probs: np.ndarray, notes: Notes, centre: np.ndarray, ok: np.ndarray,
           chord_window_s: float = 0.03, floor: float = 1e-4, prior_weight: float = 0.0,
           prior_out: np.ndarray | None = None) -> np.ndarray:
    """Per-note distributions [n, 10] after the per-hand chain decode (rows not ``ok`` unchanged).

    ``prior_weight`` > 0: the chain is the fingering model's (``apfd.assignment.prior``), its
    log-scores times the weight added to the evidence and to the transitions above; ``prior_out``
    [n, 5], when given, receives the model's own marginals over each note's hand."""
    out = probs.copy()
    hand_p = np.stack([np.nansum(probs[:, :5], axis=1), np.nansum(probs[:, 5:], axis=1)], axis=1)
    hand_of = np.argmax(hand_p, axis=1)
    for h in (0, 1):
        rows = np.flatnonzero(ok & (hand_of == h))
        if len(rows) == 0:
            continue
        prior = hand_prior(notes, rows, left=h == 0) if prior_weight > 0 else None
        idx = prior.order if prior is not None else chain_order(notes, rows)
        share = probs[idx][:, 5 * h:5 * h + 5]
        share = share / np.maximum(share.sum(axis=1, keepdims=True), 1e-300)
        emission = np.log(np.maximum(share, floor))
        trans = [transition(a, b, notes, centre, h, chord_window_s) for a, b in zip(idx[:-1], idx[1:])]
        if prior is not None:
            emission = emission + prior_weight * prior.emit
            emission[0] += prior_weight * prior.init
            trans = [t + prior_weight * prior.trans[i + 1] for i, t in enumerate(trans)]
            if prior_out is not None:
                first = prior.emit.copy()
                first[0] += prior.init
                prior_out[idx] = forward_backward(first, list(prior.trans[1:]))
        marg = forward_backward(emission, trans)
        out[idx, 5 * h:5 * h + 5] = marg * hand_p[idx, h][:, None]
    return out
