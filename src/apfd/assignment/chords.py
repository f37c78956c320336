"""Notes struck together use different fingers: a chord's exact marginals (``AssignParams.chord_exclusive``)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from apfd.contract import N_FINGERS

MAX_CHORD = 5  # larger chords (10**k joint states) keep their independent distributions


def chords(onsets: np.ndarray, ok: np.ndarray, window_s: float) -> list[np.ndarray]:
    """Index groups (2..MAX_CHORD notes) of measured notes whose onsets chain within ``window_s``."""
    idx = np.flatnonzero(ok)
    idx = idx[np.argsort(onsets[idx], kind="stable")]
    if len(idx) < 2:
        return []
    breaks = np.flatnonzero(np.diff(onsets[idx]) > window_s) + 1
    return [g for g in np.split(idx, breaks) if 2 <= len(g) <= MAX_CHORD]


def exclusive_marginals(probs: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """Each chord's per-note distributions conditioned on its notes using different fingers.

    The joint over a chord of k notes is the product of their distributions restricted
    to injective finger assignments; each note gets its exact marginal of that joint.
    """
    out = probs.copy()
    for g in groups:
        k = len(g)
        joint = probs[g[0]]
        for i in g[1:]:
            joint = np.multiply.outer(joint, probs[i])
        joint = joint * _distinct(k)
        total = joint.sum()
        if not total > 0:
            continue
        for j, note in enumerate(g):
            out[note] = joint.sum(axis=tuple(a for a in range(k) if a != j)) / total
    return out


@lru_cache(maxsize=None)
def _distinct(k: int) -> np.ndarray:
    """bool [10]*k: the fingers of all k notes differ."""
    grid = np.indices((N_FINGERS,) * k)
    mask = np.ones((N_FINGERS,) * k, bool)
    for a in range(k):
        for b in range(a + 1, k):
            mask &= grid[a] != grid[b]
    return mask
