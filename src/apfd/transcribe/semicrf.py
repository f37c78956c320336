"""The semi-Markov CRF over note intervals that Transkun decodes (Yan and Duan, ISMIR 2021), in numpy.

Each key is a track of non-overlapping intervals over the frames of a segment: ``score[k, e, b]``
is the score of a note of key ``k`` from frame ``b`` to frame ``e`` (``e >= b``; the diagonal is a
one-frame note), frames outside every note score 0. :func:`viterbi` is Transkun's
``viterbiBackward`` (the best set of intervals, decoded from the end so a segment can be entered
at a forced frame); :func:`onset_marginals` is the forward-backward pass of its training loss,
giving the probability that a note of key ``k`` starts at frame ``b`` - the note's confidence.
"""

from __future__ import annotations

import numpy as np


def viterbi(score: np.ndarray, start: np.ndarray | None = None) -> list[list[tuple[int, int]]]:
    """The best intervals ``[(begin, end), ...]`` of each key (``score`` ``[K, T, T]`` as above),
    each key's path read from its ``start`` frame (default 0) onward; the skip score is 0."""
    k, t, _ = score.shape
    q = np.zeros((t, k), score.dtype)
    ptr = np.zeros((t, k), np.int64)  # at frame b: -1 skip to b+1, else the interval's end - b - 1
    diag = np.diagonal(score, axis1=1, axis2=2).T  # [T, K]
    q[t - 1] = np.where(diag[t - 1] > 0, diag[t - 1], 0.0)
    for b in range(t - 2, -1, -1):
        options = np.concatenate([q[b + 1:b + 2], q[b + 1:] + score[:, b + 1:, b].T], axis=0)  # [1 + T-b-1, K]
        best = options.argmax(axis=0)
        ptr[b] = best - 1
        q[b] = options[best, np.arange(k)] + np.where(diag[b] > 0, diag[b], 0.0)
    on_diag = diag > 0
    starts = np.zeros(k, np.int64) if start is None else np.asarray(start, np.int64)
    out = []
    for key in range(k):
        j, path = int(starts[key]), []
        while j < t - 1:
            if on_diag[j, key]:
                path.append((j, j))
            sel = int(ptr[j, key])
            if sel < 0:
                j += 1
            else:
                end = sel + j + 1
                path.append((j, end))
                j = end
        if on_diag[t - 1, key]:
            path.append((t - 1, t - 1))
        out.append(path)
    return out


def _softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, x)


def onset_marginals(score: np.ndarray) -> np.ndarray:
    """``[T, K]`` the probability that an interval of key ``k`` begins at frame ``b`` and ends later
    (one-frame notes are not counted: Transkun reads them as separate events)."""
    s = score
    k, t, _ = s.shape
    single = _softplus(np.diagonal(s, axis1=1, axis2=2).T)  # [T, K]
    fwd = np.zeros((t, k), np.float64)
    fwd[0] = single[0]
    for i in range(1, t):
        fwd[i] = np.logaddexp(fwd[i - 1], _logsumexp(fwd[:i] + s[:, i, :i].T, axis=0)) + single[i]
    bwd = np.zeros((t, k), np.float64)
    bwd[t - 1] = single[t - 1]
    begins = np.full((t, k), -np.inf)  # log sum over ends e > b of exp(bwd[e] + s[e, b])
    for b in range(t - 2, -1, -1):
        begins[b] = _logsumexp(bwd[b + 1:] + s[:, b + 1:, b].T, axis=0)
        bwd[b] = np.logaddexp(bwd[b + 1], begins[b]) + single[b]
    log_z = fwd[t - 1]
    return np.exp(np.minimum(fwd + begins - log_z[None, :], 0.0))


def _logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(x, axis=axis)
    m = np.where(np.isfinite(m), m, 0.0)
    return m + np.log(np.sum(np.exp(x - np.expand_dims(m, axis)), axis=axis))
