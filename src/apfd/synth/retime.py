"""MIDI variants that a wrong pairing looks like (issue 31's pairing matrix): the same notes as
another take would play them, a clock that runs slightly fast or slow, part of the MIDI, another key.

Every variant is a function ``Notes -> Notes``, deterministic for its arguments; ``VARIANTS`` names
each with whether the pairing test must accept it (``True``: the MIDI was still recorded with the
video) or refuse it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from apfd.midi import Notes

Variant = Callable[[Notes], Notes]


def _retimed(notes: Notes, warp: Callable[[np.ndarray], np.ndarray]) -> Notes:
    onset = warp(notes.onset)
    return Notes.from_arrays(onset, np.maximum(warp(notes.offset), onset + 0.01), notes.pitch, notes.velocity)


def rubato(amplitude_s: float, period_s: float) -> Variant:
    """A tempo curve: each note early or late by up to ``amplitude_s``, swinging every ``period_s``."""
    return lambda n: _retimed(n, lambda t: t + amplitude_s * np.sin(2 * np.pi * (t - n.onset[0]) / period_s))


def tempo(factor: float) -> Variant:
    """Every interval ``factor`` times as long (1.1: 10 % slower); 1 +- 0.001 is a drifting clock."""
    return lambda n: _retimed(n, lambda t: n.onset[0] + (t - n.onset[0]) * factor)


def another_take(seed: int, tempo_sd: float = 0.05, correlation_s: float = 3.0) -> Variant:
    """A player's own timing: the local tempo wanders (``tempo_sd``, smooth over ``correlation_s``)."""
    def variant(n: Notes) -> Notes:
        rng = np.random.default_rng(seed)
        dt = 0.05
        grid = np.arange(n.onset[0] - 1.0, n.offset.max() + 2.0, dt)
        k = max(1, int(correlation_s / dt))
        kernel = np.exp(-0.5 * (np.arange(-3 * k, 3 * k + 1) / k) ** 2)
        eps = np.convolve(rng.standard_normal(len(grid)), kernel / np.sqrt((kernel ** 2).sum()), "same") * tempo_sd
        clock = np.cumsum((1.0 + eps) * dt)
        clock += n.onset[0] - np.interp(n.onset[0], grid, clock)
        return _retimed(n, lambda t: np.interp(t, grid, clock))
    return variant


def skip(start: float, end: float) -> Variant:
    """The passage between shares ``start`` and ``end`` of the piece left out (the rest closes up)."""
    def variant(n: Notes) -> Notes:
        a, b = _at(n, start), _at(n, end)
        keep = (n.onset < a) | (n.onset >= b)
        shift = np.where(n.onset >= b, b - a, 0.0)[keep]
        return Notes.from_arrays(n.onset[keep] - shift, n.offset[keep] - shift, n.pitch[keep], n.velocity[keep])
    return variant


def repeat(start: float, end: float) -> Variant:
    """The passage between shares ``start`` and ``end`` of the piece played twice."""
    def variant(n: Notes) -> Notes:
        a, b = _at(n, start), _at(n, end)
        seg = (n.onset >= a) & (n.onset < b)
        later = np.where(n.onset >= b, b - a, 0.0)
        return Notes.from_arrays(np.concatenate([n.onset + later, n.onset[seg] + (b - a)]),
                                 np.concatenate([n.offset + later, n.offset[seg] + (b - a)]),
                                 np.concatenate([n.pitch, n.pitch[seg]]), np.concatenate([n.velocity, n.velocity[seg]]))
    return variant


def sloppy(seed: int, share: float = 0.1) -> Variant:
    """Another take that also drops ``share`` of the notes and adds as many wrong ones near others."""
    def variant(n: Notes) -> Notes:
        rng = np.random.default_rng(seed)
        n = another_take(seed)(n)
        keep = rng.random(len(n)) > share
        add = rng.choice(len(n), int(share * len(n)))
        wrong = np.clip(n.pitch[add] + rng.choice([-2, -1, 1, 2], len(add)), 0, 127)
        return Notes.from_arrays(np.concatenate([n.onset[keep], n.onset[add] + 0.05]),
                                 np.concatenate([n.offset[keep], n.offset[add] + 0.1]),
                                 np.concatenate([n.pitch[keep], wrong]),
                                 np.concatenate([n.velocity[keep], n.velocity[add]]))
    return variant


def first_half(n: Notes) -> Notes:
    """The MIDI cut to its first half of notes (the recording stopped early)."""
    m = max(1, len(n) // 2)
    return Notes(n.onset[:m], n.offset[:m], n.pitch[:m], n.velocity[:m])


def transpose(semitones: int) -> Variant:
    """Every note ``semitones`` higher (a MIDI exported with a transposition)."""
    return lambda n: Notes(n.onset, n.offset, np.clip(n.pitch + semitones, 0, 127).astype(np.int16), n.velocity)


def _at(n: Notes, share: float) -> float:
    return float(n.onset[0] + share * (n.onset[-1] - n.onset[0]))


#: name -> (variant, the pairing test must accept it)
VARIANTS: dict[str, tuple[Variant, bool]] = {
    "recorded": (lambda n: n, True),
    "clock +0.1%": (tempo(1.001), True),
    "clock -0.1%": (tempo(0.999), True),
    "first half": (first_half, True),
    "rubato 0.3 s / 15 s": (rubato(0.3, 15.0), False),
    "rubato 0.15 s / 8 s": (rubato(0.15, 8.0), False),
    "tempo +10%": (tempo(1.1), False),
    "tempo -10%": (tempo(0.9), False),
    "another take 1": (another_take(1), False),
    "another take 2": (another_take(2), False),
    "another take, steadier": (another_take(3, tempo_sd=0.03), False),
    "passage skipped": (skip(0.4, 0.5), False),
    "passage repeated": (repeat(0.4, 0.5), False),
    "sloppier take": (sloppy(4), False),
    "transposed +1": (transpose(1), False),
    "transposed +12": (transpose(12), False),
}
