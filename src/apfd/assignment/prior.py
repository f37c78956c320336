"""The musical prior of the sequence decode (issue 29): the shipped fingering model's chain.

The BiLSTM-CRF of ``apfd.fingering`` (trained on PIG 031-150, notes only) scores, for one hand's
notes in its order, each note's fingers (``emit``) and each step's pair of fingers (``trans``): a
first-order chain over the same states as the video decode's. A product of experts with the video
evidence is then exact: the decode adds ``weight`` times the model's log-scores to its own
emissions and transitions. The model knows what hands do (the thumb, not the index, on a broken
chord's top note; 5-4 on a semitone trill), the video what this pianist did; a small weight lets the
prior break the video's near ties and weigh against readings a hand rarely plays, while a clear
picture (a few nats) still wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from apfd.midi import Notes


@dataclass(frozen=True)
class HandPrior:
    """One hand's notes in the model's chain order and the model's log-scores along it."""

    order: np.ndarray  # [m] note rows (onset, then pitch from the thumb's side inside a chord)
    emit: np.ndarray  # [m, 5] fingers 1..5, normalised per note (log-softmax)
    trans: np.ndarray  # [m, 5, 5] trans[i]: fingers (note i-1, note i); trans[0] unused
    init: np.ndarray  # [5] the first note's


def hand_prior(notes: Notes, rows: np.ndarray, left: bool) -> HandPrior:
    """The shipped fingering model's chain over ``rows`` (the notes one hand plays)."""
    from apfd.fingering.features import hand_sequence
    from apfd.fingering.model import default_model

    seq = hand_sequence(notes.pitch[rows], notes.onset[rows], notes.offset[rows], left, index=np.asarray(rows))
    # the learned chain alone: the video decode's weight was set on it, and the video itself says
    # what a hand can reach (the decode-time hand rules of apfd.fingering.ergonomics stay out)
    emit, trans, init = default_model().hand_scores(seq, rules=False)
    emit = np.asarray(emit, float)
    init = np.asarray(init, float)
    return HandPrior(np.asarray(seq.index), emit - logsumexp(emit, axis=1, keepdims=True),
                     np.asarray(trans, float), init - logsumexp(init))
