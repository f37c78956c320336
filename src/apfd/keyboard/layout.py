"""Name the keys: choose the instrument (size and lowest key) whose lattice the image shows.

The image fixes the keys' pitch classes (the 2+3 black-key pattern) but not the
octave, and the ends only as far as they are seen. Candidates are the instruments
that exist (88 A0-C8, 76 E1-G7, 73 E1-E7, 61 C2-C7, 49 C2-C6 / C3-C7, 37 C3-C6,
25 C3-C5) placed on the lattice, the run of keys as measured (an odd size), and,
where the frame cuts an end, the visible run in every octave. Each is scored by
the keys it mispredicts: a key it puts where the image has none, or a key the
image has outside it (``evidence(j)``: 1 a clear white key at pattern slot j, 0
clearly none). The image decides first; the piece's pitch range breaks ties
(a note outside a layout is evidence against it) and names a cut-off run.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from apfd.keyboard.extent import Extent
from apfd.keyboard.geometry import KeyboardLayout, note_name

#: Semitone of each white key of an octave (C D E F G A B).
_WHITE_SEMITONE = np.array([0, 2, 4, 5, 7, 9, 11])
#: The instruments that exist: (keys, lowest pitch).
INSTRUMENTS = ((88, 21), (76, 28), (73, 28), (61, 36), (49, 36), (49, 48), (37, 48), (25, 48))
_ODD_SIZE = 1.5  # prior cost of a run of keys that is no instrument's
MARGIN = 1.0  # a layout wins when the runner-up mispredicts at least one key more


def _white_pitch(j: int, octave_shift: int) -> int:
    """MIDI pitch of white key ``j`` (pattern units, C at multiples of 7) for an octave shift."""
    return 12 * (j // 7 + octave_shift) + int(_WHITE_SEMITONE[j % 7])


def _name(lay: KeyboardLayout) -> str:
    return f"{lay.n_keys} from {note_name(lay.lowest_pitch)}"


def _run(left: int, right: int, shift: int) -> KeyboardLayout | None:
    lo, hi = _white_pitch(left, shift), _white_pitch(right - 1, shift)
    if lo < 0 or hi > 127 or hi < lo:
        return None
    return KeyboardLayout(lo, hi - lo + 1)


def _pattern_origin(lay: KeyboardLayout, shift: int) -> int:
    """Pattern slot of the layout's lowest white key for an octave shift."""
    octave, pc = divmod(lay.lowest_pitch, 12)
    return 7 * (octave - shift) + int(np.flatnonzero(_WHITE_SEMITONE == pc)[0])


def playable(pitch_range: tuple[int, int] | None) -> tuple[int, int] | None:
    """The part of the piece's range an 88-key piano can play: notes no piano has (a MIDI file's
    pitch 10 or 120) say nothing about which instrument this is; they become ``outside_keyboard``."""
    if pitch_range is None:
        return None
    lo, hi = max(int(pitch_range[0]), 21), min(int(pitch_range[1]), 108)
    return (lo, hi) if lo <= hi else None


def choose_layout(ext: Extent, pitch_range: tuple[int, int] | None,
                  evidence: Callable[[int], float | None] | None = None) -> tuple[KeyboardLayout, int, dict]:
    """(layout, pattern slot of its lowest white key, the choice: score, runner-up, what decided it,
    reasons it is not to be trusted)."""
    evidence = evidence or (lambda j: 1.0 if ext.left <= j < ext.right else 0.0)
    pitch_range = playable(pitch_range)
    lo_w, hi_w = ext.left - 10, ext.right + 10
    ev = {j: evidence(j) for j in range(lo_w, hi_w)}

    def cost(left: int, right: int) -> float:
        """Keys mispredicted by a layout spanning pattern slots [left, right)."""
        c = 0.0
        for j, e in ev.items():
            if e is None:
                continue  # off the frame: no evidence either way
            c += (1.0 - e) if left <= j < right else e
        return c

    base = -(ext.left // 7)
    cands: list[tuple[float, KeyboardLayout, int, str]] = []  # (image cost, layout, origin, kind)
    for s in range(base - 2, base + 12):
        for n, lo in INSTRUMENTS:
            lay = KeyboardLayout(lo, n)
            o = _pattern_origin(lay, s)
            if abs(o - ext.left) <= 4 and abs(o + lay.n_white - ext.right) <= 4:
                cands.append((cost(o, o + lay.n_white), lay, o, "instrument"))
        run = _run(ext.left, ext.right, s)
        if run is not None and 21 <= run.lowest_pitch and run.highest_pitch <= 108:  # within a piano
            kind = "cut" if (ext.left_cut or ext.right_cut) else "odd"
            extra = 0.0 if kind == "cut" else _ODD_SIZE
            cands.append((cost(ext.left, ext.right) + extra, run, ext.left, kind))
    if not cands:
        return _run(ext.left, ext.right, base + 4) or KeyboardLayout(21, 88), ext.left, {
            "score": float("inf"), "decided_by": "guess", "reasons": ["no layout fits the keys seen"]}
    cut = ext.left_cut or ext.right_cut
    if cut:
        cands = [c for c in cands if c[3] == "cut"] or cands
    best_img = min(c[0] for c in cands)
    reasons: list[str] = []

    def fits_range(lay: KeyboardLayout) -> bool:
        return pitch_range is None or (lay.lowest_pitch <= pitch_range[0] and pitch_range[1] <= lay.highest_pitch)

    # the image decides: all layouts within the margin of the best are still in play
    close = [c for c in cands if c[0] < best_img + MARGIN]
    if cut:
        pick, decided = _name_cut_run(close, ext, pitch_range, reasons)
    else:
        in_range = [c for c in close if fits_range(c[1])]
        pool = in_range or close
        pool.sort(key=lambda c: c[0])
        pick = pool[0]
        # rivals: other instruments as good (an odd run must be better: its prior is in its cost)
        same = [c for c in pool if (c[1], c[2]) != (pick[1], pick[2])
                and (c[0] < pick[0] + MARGIN if c[3] == "instrument" else c[0] < pick[0])]
        decided = "both ends"
        if in_range and len(in_range) < len(close):
            decided = "both ends + pitch range"
        if same:
            reasons.append(f"the image fits {_name(pick[1])} and {_name(same[0][1])} alike"
                           + ("" if pitch_range is None else f" and the piece's pitch range "
                              f"{note_name(pitch_range[0])}-{note_name(pitch_range[1])} does not decide"))
    lay, origin = pick[1], pick[2]
    if pitch_range is not None and not fits_range(lay) and not cut:
        reasons.append(f"the piece's pitch range {note_name(pitch_range[0])}-{note_name(pitch_range[1])} "
                       f"lies outside the keyboard {note_name(lay.lowest_pitch)}-{note_name(lay.highest_pitch)}")
    others = sorted((c for c in cands if (c[1].lowest_pitch, c[1].n_keys) != (lay.lowest_pitch, lay.n_keys)),
                    key=lambda c: c[0])
    choice = {"score": pick[0], "decided_by": decided, "reasons": reasons,
              "runner_up": _name(others[0][1]) if others else None,
              "runner_up_score": float(others[0][0]) if others else None}
    return lay, origin, choice


def _name_cut_run(close: list, ext: Extent, pitch_range: tuple[int, int] | None,
                  reasons: list[str]) -> tuple[tuple, str]:
    """Name a run cut by the frame: by its seen end (only A0 starts on A, E1 on E), else the pitch
    range; with neither the octave is not known and the fit is unreliable."""
    runs = sorted(close, key=lambda c: abs(0.5 * (c[1].lowest_pitch + c[1].highest_pitch) - 64.5))
    inst = [KeyboardLayout(lo, n) for n, lo in INSTRUMENTS]
    if not ext.left_cut:  # the low end is seen: an instrument starting there and long enough
        seen = [c for c in runs if any(i.lowest_pitch == c[1].lowest_pitch and i.n_keys >= c[1].n_keys
                                       for i in inst)]
    elif not ext.right_cut:  # the high end, likewise
        seen = [c for c in runs if any(i.highest_pitch == c[1].highest_pitch and i.n_keys >= c[1].n_keys
                                       for i in inst)]
    else:
        seen = []
    if len(seen) == 1:
        return seen[0], "left end" if not ext.left_cut else "right end"
    pool = seen or runs
    if pitch_range is not None:
        pmin, pmax = pitch_range

        def cover(c: tuple) -> float:
            lay = c[1]
            return min(pmax, lay.highest_pitch) - max(pmin, lay.lowest_pitch)

        best = max(cover(c) for c in pool)
        top = [c for c in pool if cover(c) >= best]
        # a keyboard cut by the frame must still be a piano: the run within A0-C8
        real = [c for c in top if c[1].lowest_pitch >= 21 and c[1].highest_pitch <= 108] or top
        if len(real) > 1:
            reasons.append(f"the keyboard is cut by the frame and the piece's pitch range "
                           f"{note_name(pmin)}-{note_name(pmax)} fits {len(real)} octaves of it")
        real.sort(key=lambda c: abs(0.5 * (c[1].lowest_pitch + c[1].highest_pitch) - 0.5 * (pmin + pmax)))
        return real[0], "pitch range"
    if len(pool) > 1 or not seen:
        which = "both ends are" if ext.left_cut and ext.right_cut else "one end is"
        reasons.append(f"{which} outside the frame and no pitch range names the octave")
    return pool[0], "guess"
