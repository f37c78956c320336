"""A pedagogy suite: textbook passages with the fingerings the standard books print.

Every passage is one hand's notes with one or more accepted fingerings (where editors differ,
each reading is listed). An accepted fingering gives each note a set of fingers, so a per-note
choice the books leave to the player (an octave's 4 or 5 on a black key) is one reading, not
2^n. A passage is right when the prediction fits one reading on every note; a note count
takes the reading that fits the prediction best.

The rules are written out per family below, each with the books that print it:

- ABRSM, *Piano Scales & Arpeggios* (Grades 1-8, 2021 syllabus): scales, arpeggios, chromatic;
- W. A. Palmer, M. Manus & A. V. Lethco, *Alfred's Complete Book of Scales, Chords, Arpeggios &
  Cadences* (Alfred, 1994): the same scale and arpeggio fingerings, block and broken triads;
- C.-L. Hanon, *The Virtuoso Pianist*, Part III nos. 39 (the 24 scales), 40 (chromatic) and 41
  (arpeggios): the scale fingerings again;
- C. Czerny's studies (the *School of Velocity* Op. 299, *The Art of Finger Dexterity* Op. 740):
  a fast repeated key takes changing fingers, 3-2-1 (4-3-2 in some editions);
- Alfred's *Basic Piano Library* and J. Bastien, *Piano Basics*: five-finger positions and
  the repeated notes of a slow melody (one finger per key);
- Mozart, Sonata K. 545 (Henle and Bärenreiter urtexts, editors' fingering) and the common
  editions of the classical sonatinas: the Alberti bass 5-1-3-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apfd.fingering.features import is_black
from apfd.fingering.pig import Notes

Reading = list[frozenset[int]]  # per note, the fingers (1..5) the reading accepts

MAJOR = (0, 2, 4, 5, 7, 9, 11)
HARMONIC_MINOR = (0, 2, 3, 5, 7, 8, 11)
KEY_NAMES = ("C", "Db", "D", "Eb", "E", "F", "F#", "G", "Ab", "A", "Bb", "B")
MINOR_NAMES = ("C", "C#", "D", "Eb", "E", "F", "F#", "G", "G#", "A", "Bb", "B")


@dataclass
class Passage:
    name: str
    family: str
    hand: int  # 0 right, 1 left
    pitch: list[int]
    onset: list[float]
    offset: list[float]
    readings: list[Reading]

    def notes(self) -> Notes:
        n = len(self.pitch)
        return Notes(np.asarray(self.onset, float), np.asarray(self.offset, float),
                     np.asarray(self.pitch, int), np.full(n, self.hand, dtype=int))


def _fixed(fingers: list[int]) -> Reading:
    return [frozenset({f}) for f in fingers]


def _timed(name: str, family: str, hand: int, pitch: list[int], step: float, readings: list[Reading],
           gate: float = 1.0, chord: list[int] | None = None) -> Passage:
    """Evenly spaced notes (``chord[i]`` groups simultaneous notes), each held ``gate`` of the step."""
    slots = chord if chord is not None else list(range(len(pitch)))
    onset = [step * s for s in slots]
    return Passage(name, family, hand, pitch, onset, [t + step * gate for t in onset], readings)


# -- scales -------------------------------------------------------------------------------------------
# A scale fingering is the finger of each degree (tonic first) inside the scale, the bottom note's
# finger where it differs (the first and last note played) and the top note's (the turn).
# Right hand then left hand; from ABRSM, Alfred's Complete Book and Hanon no. 39, which agree on these.
# (degrees, bottom or 0, top or 0); the keys that start with the thumb on a white tonic share one.
_RH_WHITE = ("1231234", 0, 5)  # C G D A E B major; A E B C G D minor: 1 2 3 1 2 3 4 (5 at the top)
_LH_WHITE = ("1432132", 5, 0)  # C G D A E F major; A E C G D F minor: 5 4 3 2 1 3 2 1
MAJOR_FINGERING: dict[int, tuple[list[tuple[str, int, int]], list[tuple[str, int, int]]]] = {
    0: ([_RH_WHITE], [_LH_WHITE]), 7: ([_RH_WHITE], [_LH_WHITE]), 2: ([_RH_WHITE], [_LH_WHITE]),
    9: ([_RH_WHITE], [_LH_WHITE]), 4: ([_RH_WHITE], [_LH_WHITE]),
    11: ([_RH_WHITE], [("1321432", 4, 0)]),  # B: LH 4 3 2 1 4 3 2 1
    6: ([("2341231", 0, 0)], [("4321321", 0, 0)]),  # F#: RH 2 3 4 1 2 3 1 2, LH 4 3 2 1 3 2 1 4
    1: ([("2312341", 0, 0)], [("3214321", 0, 0)]),  # Db: RH 2 3 1 2 3 4 1 2, LH 3 2 1 4 3 2 1 3
    # Ab: RH 3 4 1 2 3 1 2 3; the top Ab with 4 in Hanon's and some older editions
    8: ([("3412312", 0, 0), ("3412312", 0, 4)], [("3214321", 0, 0)]),
    3: ([("3123412", 0, 0)], [("3214321", 0, 0)]),  # Eb: RH 3 1 2 3 4 1 2 3, LH 3 2 1 4 3 2 1 3
    10: ([("4123123", 2, 0)], [("3214321", 0, 0)]),  # Bb: RH 2 1 2 3 1 2 3 4, LH 3 2 1 4 3 2 1 3
    5: ([("1234123", 0, 4)], [_LH_WHITE]),  # F: RH 1 2 3 4 1 2 3 4
}
MINOR_FINGERING: dict[int, tuple[list[tuple[str, int, int]], list[tuple[str, int, int]]]] = {
    9: ([_RH_WHITE], [_LH_WHITE]), 4: ([_RH_WHITE], [_LH_WHITE]), 0: ([_RH_WHITE], [_LH_WHITE]),
    7: ([_RH_WHITE], [_LH_WHITE]), 2: ([_RH_WHITE], [_LH_WHITE]),
    11: ([_RH_WHITE], [("1321432", 4, 0)]),  # B minor: LH 4 3 2 1 4 3 2 1
    6: ([("3412312", 0, 0)], [("4321321", 0, 0)]),  # F# minor: RH 3 4 1 2 3 1 2 3, LH 4 3 2 1 3 2 1 4
    1: ([("3412312", 0, 0)], [("3214321", 0, 0)]),  # C# minor: RH 3 4 1 2 3 1 2 3, LH 3 2 1 4 3 2 1 3
    # G# minor: RH 3 4 1 2 3 1 2 3; LH 3 2 1 3 2 1 4 3 (ABRSM) or 3 2 1 4 3 2 1 3 (Alfred)
    8: ([("3412312", 0, 0)], [("3213214", 0, 0), ("3214321", 0, 0)]),
    3: ([("3123412", 0, 0)], [("2143213", 0, 0)]),  # Eb minor: RH 3 1 2 3 4 1 2 3, LH 2 1 4 3 2 1 3 2
    10: ([("4123123", 2, 0)], [("2132143", 0, 0)]),  # Bb minor: RH 2 1 2 3 1 2 3 4, LH 2 1 3 2 1 4 3 2
    5: ([("1234123", 0, 4)], [_LH_WHITE]),  # F minor: RH 1 2 3 4 1 2 3 4
}


def scale_passage(tonic: int, minor: bool, hand: int, octaves: int, step: float = 0.125) -> Passage:
    """Up ``octaves`` octaves from ``tonic`` (a MIDI number) and back, one note a step, legato."""
    degrees = HARMONIC_MINOR if minor else MAJOR
    up = [tonic + 12 * o + d for o in range(octaves) for d in degrees] + [tonic + 12 * octaves]
    pitch = up + up[-2::-1]
    top = len(up) - 1
    table = (MINOR_FINGERING if minor else MAJOR_FINGERING)[tonic % 12][hand]
    readings = []
    for digits, bottom, top_finger in table:
        fingers = [int(digits[(i % 7) if i <= top else ((2 * top - i) % 7)]) for i in range(len(pitch))]
        if bottom:
            fingers[0] = fingers[-1] = bottom
        if top_finger:
            fingers[top] = top_finger
        readings.append(_fixed(fingers))
    name = f"{(MINOR_NAMES if minor else KEY_NAMES)[tonic % 12]} {'harmonic minor' if minor else 'major'}"
    return _timed(f"scale {name} {'RH' if hand == 0 else 'LH'} {octaves} oct", "scales", hand, pitch, step,
                  readings)


def chromatic_passage(start: int, hand: int, octaves: int = 2, step: float = 0.125) -> Passage:
    """Chromatic scale (ABRSM, Alfred, Hanon no. 40): 3 on the black keys, the thumb on the white,
    2 on the white key after a white one going up (RH: F and C; LH, mirrored: E and B); the
    bottom note may take the thumb when the scale starts there."""
    up = list(range(start, start + 12 * octaves + 1))
    pitch = up + up[-2::-1]
    two = {0, 5} if hand == 0 else {4, 11}
    fingers = [3 if is_black(p) else 2 if p % 12 in two else 1 for p in pitch]
    readings = [_fixed(fingers)]
    if fingers[0] == 2:
        readings.append(_fixed([1] + fingers[1:-1] + [1]))
    return _timed(f"chromatic from {KEY_NAMES[start % 12]} {'RH' if hand == 0 else 'LH'}", "chromatic",
                  hand, pitch, step, readings)


# -- arpeggios ------------------------------------------------------------------------------------------
# ABRSM, Alfred's Complete Book and Hanon no. 41, for triads on white roots (B apart): per chord tone
# from the bottom. RH: 1 2 3 (root position), 1 2 4 (first inversion: a fourth between the 2nd and
# 3rd note), second inversion 1 2 4 (ABRSM) or 1 2 3 (Alfred), 5 on the top note. LH: 5 4 2 1
# (root, first inversion), 5 3 2 1 (second inversion: a fourth between the lowest two notes),
# 5 4 2 1 accepted there as well (Hanon), the thumb on the top note.
_ARP_RH = {0: [(1, 2, 3)], 1: [(1, 2, 4)], 2: [(1, 2, 4), (1, 2, 3)]}
_ARP_LH = {0: [(1, 4, 2)], 1: [(1, 4, 2)], 2: [(1, 3, 2), (1, 4, 2)]}


def _triad(root: int, minor: bool, inversion: int) -> list[int]:
    tones = [0, 3 if minor else 4, 7]
    rot = tones[inversion:] + [t + 12 for t in tones[:inversion]]
    return [root + t for t in rot]


def arpeggio_passage(root: int, minor: bool, inversion: int, hand: int, octaves: int = 2,
                     step: float = 0.15) -> Passage:
    chord = _triad(root, minor, inversion)
    up = [p + 12 * o for o in range(octaves) for p in chord] + [chord[0] + 12 * octaves]
    pitch = up + up[-2::-1]
    top = len(up) - 1
    readings = []
    for per_tone in (_ARP_RH if hand == 0 else _ARP_LH)[inversion]:
        fingers = [per_tone[(i if i <= top else 2 * top - i) % 3] for i in range(len(pitch))]
        if hand == 0:
            fingers[top] = 5
        else:
            fingers[0] = fingers[-1] = 5
        readings.append(_fixed(fingers))
    inv = ("root position", "first inversion", "second inversion")[inversion]
    name = f"arpeggio {(MINOR_NAMES if minor else KEY_NAMES)[root % 12]} {'minor' if minor else 'major'} {inv}"
    return _timed(f"{name} {'RH' if hand == 0 else 'LH'}", "arpeggios", hand, pitch, step, readings)


# -- block and broken triads ---------------------------------------------------------------------------
# Alfred's Complete Book (triads and their inversions) and Bastien's Piano Basics, in every key:
# RH 1 3 5 (root), 1 2 5 (first inversion), 1 3 5 (second); LH 5 3 1 (root), 5 3 1 or 5 4 1 (first
# inversion; editors differ), 5 2 1 (second). Chord fingers are listed from the lowest note.
_BLOCK_RH = {0: [(1, 3, 5)], 1: [(1, 2, 5)], 2: [(1, 3, 5)]}
_BLOCK_LH = {0: [(5, 3, 1)], 1: [(5, 3, 1), (5, 4, 1)], 2: [(5, 2, 1)]}


def _per_chord(options: list[list[tuple[int, ...]]], order: list[list[int]]) -> list[Reading]:
    """One reading: every chord's accepted fingers per note (a chord's alternatives are independent)."""
    reading: Reading = []
    for opts, idx in zip(options, order):
        for k in idx:
            reading.append(frozenset(o[k] for o in opts))
    return [reading]


def triad_passage(root: int, minor: bool, hand: int, broken: bool, step: float = 0.5) -> Passage:
    """Root position, first and second inversion, root position an octave up (and the broken form:
    each chord low-middle-high-middle)."""
    table = _BLOCK_RH if hand == 0 else _BLOCK_LH
    chords = [(_triad(root, minor, k), k) for k in (0, 1, 2)] + [([p + 12 for p in _triad(root, minor, 0)], 0)]
    pattern = [0, 1, 2, 1] if broken else [0, 1, 2]
    pitch, slots, options, order = [], [], [], []
    for j, (tones, inv) in enumerate(chords):
        pitch += [tones[k] for k in pattern]
        slots += [4 * j + i for i in range(4)] if broken else [j] * 3
        options.append(table[inv])
        order.append(pattern)
    kind = "broken" if broken else "block"
    name = f"{kind} triads {(MINOR_NAMES if minor else KEY_NAMES)[root % 12]} {'minor' if minor else 'major'}"
    return _timed(f"{name} {'RH' if hand == 0 else 'LH'}", f"{kind} triads", hand, pitch,
                  step / 2 if broken else step, _per_chord(options, order), chord=slots)


# -- accompaniment figures -----------------------------------------------------------------------------
# Alberti bass, I - IV6/4 - I - V6 - I, each chord low-high-middle-high in eighths. Every edition of
# K. 545 and of the Clementi / Kuhlau sonatinas fingers the left hand's C-G-E-G 5 1 3 1; the chord
# rule above gives the others (IV6/4: 5 1 2 1, V6: 5 1 3 1 or 5 1 4 1). In the right hand (as in the
# slow movements of the sonatas) the same chords give 1 5 3 5, 1 5 3 5 and 1 5 2 5.
_ALBERTI = ((0, 4, 7), (0, 5, 9), (0, 4, 7), (-1, 2, 7), (0, 4, 7))
_ALBERTI_INV = (0, 2, 0, 1, 0)


def alberti_passage(tonic: int, hand: int, step: float = 0.2) -> Passage:
    table = _BLOCK_RH if hand == 0 else _BLOCK_LH
    pitch, options, order = [], [], []
    for tones, inv in zip(_ALBERTI, _ALBERTI_INV):
        for _ in range(2):
            pitch += [tonic + tones[k] for k in (0, 2, 1, 2)]
            options.append(table[inv])
            order.append([0, 2, 1, 2])
    return _timed(f"Alberti {KEY_NAMES[tonic % 12]} major {'RH' if hand == 0 else 'LH'}", "accompaniment",
                  hand, pitch, step, _per_chord(options, order))


def broken_bass_passage(tonic: int, step: float = 0.25) -> Passage:
    """Left-hand root-fifth-octave bass (Alfred's Basic Piano Library, Bastien): 5 2 1 2, in I - V - I."""
    pitch = []
    for root in (tonic, tonic - 5, tonic):  # V a fourth below I
        pitch += [root, root + 7, root + 12, root + 7]
    return _timed(f"broken bass {KEY_NAMES[tonic % 12]} major LH", "accompaniment", 1, pitch, step,
                  [_fixed([5, 2, 1, 2] * 3)])


# -- repeated notes, octaves, five-finger positions ------------------------------------------------------
_ODE = (2, 2, 3, 4, 4, 3, 2, 1, 0, 0, 1, 2, 2, 1, 1)  # "Ode to Joy", degrees of the five-finger position


def melody_repeats_passage(tonic: int, hand: int, step: float = 0.5) -> Passage:
    """A slow melody in a five-finger position (Alfred's Basic Piano Library, Lesson Book 1, "Ode to
    Joy"): a repeated key keeps its finger, the thumb on the tonic (RH) or 5 (LH)."""
    pitch = [tonic + MAJOR[d] for d in _ODE]
    fingers = [d + 1 if hand == 0 else 5 - d for d in _ODE]
    return _timed(f"melody with repeated notes {KEY_NAMES[tonic % 12]} {'RH' if hand == 0 else 'LH'}",
                  "repeated notes", hand, pitch, step, [_fixed(fingers)], gate=0.9)


def fast_repeats_passage(start: int, hand: int, step: float = 0.1) -> Passage:
    """Fast repeated notes in threes on four rising keys, the fingers changed 3 2 1 (as in Czerny's
    studies; 4 3 2 in some editions), a rest between the groups."""
    keys = [start + d for d in MAJOR[:4]] if hand == 0 else [start - d for d in MAJOR[:4]]
    pitch = [k for k in keys for _ in range(3)]
    slots = [5 * g + i for g in range(4) for i in range(3)]
    return _timed(f"fast repeated notes from {KEY_NAMES[start % 12]} {'RH' if hand == 0 else 'LH'}",
                  "repeated notes", hand, pitch, step, [_fixed([3, 2, 1] * 4), _fixed([4, 3, 2] * 4)],
                  gate=0.8, chord=slots)


def octaves_passage(tonic: int, hand: int, step: float = 0.3) -> Passage:
    """A major scale in octaves, one octave up and back, detached (ABRSM: 1 and 5, or 1 and 4 on the
    black keys)."""
    up = [tonic + d for d in MAJOR] + [tonic + 12]
    lows = up + up[-2::-1]
    pitch, slots, reading = [], [], []
    for j, low in enumerate(lows):
        pitch += [low, low + 12]
        slots += [j, j]
        if hand == 0:
            reading += [frozenset({1}), frozenset({4, 5}) if is_black(low + 12) else frozenset({5})]
        else:
            reading += [frozenset({4, 5}) if is_black(low) else frozenset({5}), frozenset({1})]
    return _timed(f"octaves {KEY_NAMES[tonic % 12]} major {'RH' if hand == 0 else 'LH'}", "octaves", hand,
                  pitch, step, [reading], gate=0.6, chord=slots)


_FIVE = {"up and down": (0, 1, 2, 3, 4, 3, 2, 1, 0), "thirds": (0, 2, 1, 3, 2, 4, 3, 1, 0)}


def five_finger_passage(tonic: int, minor: bool, hand: int, pattern: str, step: float = 0.25) -> Passage:
    """Five-finger positions in every key (Alfred's Basic Piano Library, Bastien's Piano Basics):
    one finger per key, the thumb (RH) or 5 (LH) on the tonic."""
    degrees = HARMONIC_MINOR if minor else MAJOR
    pitch = [tonic + degrees[d] for d in _FIVE[pattern]]
    fingers = [d + 1 if hand == 0 else 5 - d for d in _FIVE[pattern]]
    name = f"{(MINOR_NAMES if minor else KEY_NAMES)[tonic % 12]} {'minor' if minor else 'major'}"
    return _timed(f"five-finger {name} {pattern} {'RH' if hand == 0 else 'LH'}", "five-finger", hand,
                  pitch, step, [_fixed(fingers)])


def suite() -> list[Passage]:
    """The whole suite, in a fixed order."""
    out: list[Passage] = []
    for minor in (False, True):
        for pc in range(12):
            for hand in (0, 1):
                for octaves in (2, 4):
                    base = (48 if octaves == 4 else 60) if hand == 0 else (36 if octaves == 4 else 48)
                    out.append(scale_passage(base + pc, minor, hand, octaves))
    out += [chromatic_passage((60 if hand == 0 else 48) + pc, hand) for pc in (0, 2, 4, 5, 7, 9) for hand in (0, 1)]
    for pc, minor in [(pc, False) for pc in (0, 2, 4, 5, 7, 9)] + [(pc, True) for pc in (0, 2, 4, 5, 7, 9)]:
        white = all(not is_black(p) for p in _triad(pc, minor, 0))
        for inversion in (0, 1, 2) if white else (0,):
            for hand in (0, 1):
                out.append(arpeggio_passage((60 if hand == 0 else 48) + pc, minor, inversion, hand))
    for minor in (False, True):
        for pc in range(12):
            for hand in (0, 1):
                for broken in (False, True):
                    out.append(triad_passage((60 if hand == 0 else 48) + pc, minor, hand, broken))
    for pc in range(12):
        out += [alberti_passage(48 + pc, 1), alberti_passage(60 + pc, 0), broken_bass_passage(36 + pc)]
        out += [melody_repeats_passage(60 + pc, 0), melody_repeats_passage(48 + pc, 1)]
    out += [fast_repeats_passage(p, h) for p, h in ((60, 0), (64, 0), (67, 0), (60, 1), (55, 1), (52, 1))]
    out += [octaves_passage(pc + (60 if hand == 0 else 36), hand) for pc in (0, 7, 2, 9, 4, 5, 10, 3)
            for hand in (0, 1)]
    for minor in (False, True):
        for pc in range(12):
            for hand in (0, 1):
                for pattern in _FIVE:
                    out.append(five_finger_passage((60 if hand == 0 else 48) + pc, minor, hand, pattern))
    return out


# -- scoring ---------------------------------------------------------------------------------------------

def fits(pred: list[int], reading: Reading) -> int:
    """Notes of ``pred`` (fingers 1..5) the reading accepts."""
    return sum(int(abs(f) in ok) for f, ok in zip(pred, reading))


def score_passage(passage: Passage, pred: list[int]) -> tuple[int, bool]:
    """(notes right under the best-fitting reading, whole passage right under some reading)."""
    best = max(fits(pred, r) for r in passage.readings)
    return best, best == len(passage.pitch)


def evaluate_suite(predict, passages: list[Passage] | None = None) -> dict:
    """``predict(notes) -> fingers``; share of notes and passages right, overall and per family,
    plus the failed passages (name, prediction, first reading)."""
    passages = suite() if passages is None else passages
    fam: dict[str, list[int]] = {}
    failures = []
    for p in passages:
        pred = [abs(int(f)) for f in predict(p.notes())]
        right, exact = score_passage(p, pred)
        row = fam.setdefault(p.family, [0, 0, 0, 0])
        row[0] += right
        row[1] += len(p.pitch)
        row[2] += int(exact)
        row[3] += 1
        if not exact:
            failures.append({"name": p.name, "predicted": pred,
                             "expected": [min(s) if len(s) == 1 else sorted(s) for s in p.readings[0]]})
    total = [sum(r[k] for r in fam.values()) for k in range(4)]

    def rates(r: list[int]) -> dict:
        return {"notes": 100.0 * r[0] / r[1], "passages": 100.0 * r[2] / r[3], "n_notes": r[1], "n_passages": r[3]}

    return {"overall": rates(total), "families": {k: rates(v) for k, v in fam.items()}, "failures": failures}


# -- rule-generated training material ----------------------------------------------------------------------

def training_passages() -> list[Passage]:
    """The same rules on other passages than the suite's: scales and arpeggios over 1 and 3 octaves,
    chromatic scales from the other starts, triads, figures and positions an octave further out and
    at other tempi, octaves in the other keys. For mixing into training (kept small against PIG);
    the suite's own passages are never among them."""
    out: list[Passage] = []
    for minor in (False, True):
        for pc in range(12):
            for hand in (0, 1):
                for octaves in (1, 3):
                    out.append(scale_passage((60 if hand == 0 else 48) + pc - (12 if octaves == 3 else 0),
                                             minor, hand, octaves, step=0.1 if octaves == 3 else 0.16))
    out += [chromatic_passage((60 if hand == 0 else 48) + pc, hand, octaves=1, step=0.1)
            for pc in (1, 3, 6, 8, 10, 11) for hand in (0, 1)]
    for pc, minor in [(pc, m) for m in (False, True) for pc in (0, 2, 4, 5, 7, 9)]:
        white = all(not is_black(p) for p in _triad(pc, minor, 0))
        for inversion in (0, 1, 2) if white else (0,):
            for hand in (0, 1):
                for octaves in (1, 3):
                    base = (60 if hand == 0 else 48) + pc - (12 if octaves == 3 and hand == 1 else 0)
                    out.append(arpeggio_passage(base, minor, inversion, hand, octaves, step=0.12))
    for minor in (False, True):
        for pc in range(12):
            for hand in (0, 1):
                for broken in (False, True):
                    out.append(triad_passage((72 if hand == 0 else 36) + pc, minor, hand, broken, step=0.4))
    for pc in range(12):
        out += [alberti_passage(36 + pc, 1, step=0.15), alberti_passage(72 + pc, 0, step=0.15),
                broken_bass_passage(48 + pc, step=0.3), melody_repeats_passage(72 + pc, 0, step=0.4),
                melody_repeats_passage(36 + pc, 1, step=0.4)]
    out += [fast_repeats_passage(p, h, step=0.08) for p, h in ((62, 0), (65, 0), (72, 0), (64, 1), (59, 1), (48, 1))]
    out += [octaves_passage(pc + (60 if hand == 0 else 36), hand, step=0.25) for pc in (11, 6, 1, 8)
            for hand in (0, 1)]
    for minor in (False, True):
        for pc in range(12):
            for hand in (0, 1):
                for pattern in _FIVE:
                    out.append(five_finger_passage((72 if hand == 0 else 36) + pc, minor, hand, pattern, step=0.2))
    return out


def labelled_passages(passages: list[Passage]) -> list[tuple]:
    """(HandSeq, labels 0..4) per passage, labelled with its first reading (the lowest finger a
    note's set allows)."""
    from apfd.fingering.features import hand_sequence

    out = []
    for p in passages:
        y = np.array([min(s) - 1 for s in p.readings[0]], dtype=np.int32)
        seq = hand_sequence(np.asarray(p.pitch), np.asarray(p.onset), np.asarray(p.offset), p.hand == 1)
        out.append((seq, y[seq.index]))
    return out
