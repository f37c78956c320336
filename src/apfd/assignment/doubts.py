"""Why a note is unsure (issue 29): the reasons recorded for every measured note whose confidence
is at most ``UNSURE``, in video.json's ``assignment.unsure`` and in the notes' ``doubts`` column.

A user filters the dataset by ``confidence``; these say what made a note's answer doubtful, so a
reviewer knows where to look:

- ``close_call``: the picture's own two best fingers are close (the second at least ``CLOSE`` of
  the first, before the sequence decode): two fingertips near the key;
- ``thumb_index_swap``: in a press frame the answer's hand had its thumb tip past its index tip,
  so the two may be drawn the wrong way round (``AssignParams.swap_max``);
- ``prior_disagrees``: the musical prior alone (the fingering model's chain over the hand's
  notes) would play the note with another finger;
- ``frames_disagree``: the press frames, each on its own, point at different fingers.

The ``doubts`` column adds what lowered a confidence after the picture's answer:

- ``weak_alignment``: the note's window fits the clock line worse than its neighbours (the pairing
  test's support, below ``SUPPORTED``, capped its confidence);
- ``unsure_note``: a transcribed note the transcription itself is unsure was played
  (``transcription_confidence`` below ``UNSURE``).
"""

from __future__ import annotations

import numpy as np

from apfd.contract import DECODE_DOUBTS, DOUBTS

UNSURE = 0.9
CLOSE = 0.25
SUPPORTED = 0.99
REASONS = DECODE_DOUBTS  # the picture's and the prior's (video.json's ``assignment.unsure``)


def unsure_notes(evidence: np.ndarray, probs: np.ndarray, ok: np.ndarray, ll: np.ndarray, valid: np.ndarray,
                 crossed: np.ndarray | None, prior: np.ndarray) -> list[dict]:
    """[{note_index, confidence, reasons}] for the ``ok`` notes with confidence <= UNSURE.

    evidence / probs [n, 10]: before / after the decode; ll [n, W, 10] the press frames' evidence,
    valid [n, W]; crossed [n, W, 2] per hand whether its thumb lay past its index (None: not looked
    at); prior [n, 5] the prior's marginals over the answer's hand (NaN where it was not run)."""
    out = []
    best = np.argmax(np.where(ok[:, None], probs, -1.0), axis=1)
    hand = best // 5
    seen = valid & np.isfinite(ll).any(axis=2)
    frame_best = np.argmax(np.where(np.isfinite(ll), ll, -np.inf), axis=2)  # [n, W]
    for i in np.flatnonzero(ok):
        conf = float(probs[i, best[i]])
        if conf > UNSURE:
            continue
        top = np.sort(evidence[i])[::-1]
        why = {
            "close_call": bool(top[1] >= CLOSE * top[0]),
            "thumb_index_swap": bool(crossed is not None and best[i] % 5 < 2
                                     and (crossed[i, :, hand[i]] & valid[i]).any()),
            "prior_disagrees": bool(np.isfinite(prior[i]).all() and int(np.argmax(prior[i])) != best[i] % 5),
            "frames_disagree": bool(len(set(frame_best[i][seen[i]].tolist())) > 1),
        }
        out.append({"note_index": int(i), "confidence": round(conf, 3), "reasons": [r for r in REASONS if why[r]]})
    return out


def doubts_column(confidence: np.ndarray, measured: np.ndarray, unsure: list[dict] | None,
                  support: np.ndarray | None, transcription: np.ndarray | None) -> list[list[str] | None]:
    """Each note's ``doubts``: for a measured note whose final ``confidence`` is at most ``UNSURE``,
    the reasons (of :data:`DOUBTS`; empty where none is known), [] for a sure one, None for a note
    without a distribution. ``unsure``: the decode's list (None: no decode, e.g. paper mode)."""
    picture = {u["note_index"]: u["reasons"] for u in unsure or []}
    out: list[list[str] | None] = []
    for i, (c, m) in enumerate(zip(confidence, measured)):
        if not m:
            out.append(None)
            continue
        if not c <= UNSURE:
            out.append([])
            continue
        why = set(picture.get(i, []))
        if support is not None and support[i] < SUPPORTED:
            why.add("weak_alignment")
        if transcription is not None and transcription[i] < UNSURE:
            why.add("unsure_note")
        out.append([r for r in DOUBTS if r in why])
    return out
