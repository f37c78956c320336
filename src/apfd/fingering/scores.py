"""Scores other than PIG: MIDI (pretty_midi) and MusicXML (music21) in, fingered MusicXML out.

Hands come from the MIDI's tracks (the higher track is the right hand) or the score's
staves (the first is the right hand).  A single track or staff holding both hands is split
by the learned hand separator (``hands.py``), or at middle C on request (``hands="split-at-C4"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apfd.errors import InputError
from apfd.fingering.pig import Notes, read_pig

SPLIT_PITCH = 60
SECONDS_PER_QUARTER = 0.5  # MusicXML offsets -> seconds (the models only see relative timing)


@dataclass
class Score:
    """Notes in input order, plus music21 handles when the input was MusicXML."""

    notes: Notes
    m21: object | None = None
    refs: list = field(default_factory=list)  # per note: (music21 Note or Chord, index in chord)


def _notes(onset, offset, pitch, hand) -> Notes:
    return Notes(np.asarray(onset, float), np.asarray(offset, float), np.asarray(pitch, int), np.asarray(hand, int))


def split_hands(pitch: np.ndarray) -> np.ndarray:
    return np.where(np.asarray(pitch) >= SPLIT_PITCH, 0, 1)


def read_midi(path: Path, hands: str = "model") -> Score:
    """Hands from the tracks (the highest-sounding track is the right hand, the lowest the left, one
    between them the nearer one's), or a split at middle C when one track holds both; read and
    checked by ``apfd.midi.read_tracks``."""
    from apfd.midi import read_tracks

    tracks = read_tracks(path)
    rows = []
    if len(tracks) >= 2:
        # the highest-sounding track is the right hand, the lowest the left; a track between them
        # (a 16-track export) goes to the hand whose track it sounds nearer to: every note is kept
        means = [float(np.mean([n.pitch for n in t])) for t in tracks]
        hi, lo = max(means), min(means)
        for t, m in zip(tracks, means):
            h = 0 if m == hi or (m != lo and hi - m <= m - lo) else 1
            rows += [(n.start, n.end, n.pitch, h) for n in t]
    else:
        from apfd.fingering.hands import assign_hands

        one = tracks[0]
        h = assign_hands(np.array([n.pitch for n in one]), np.array([n.start for n in one]), hands)
        rows = [(n.start, n.end, n.pitch, int(k)) for n, k in zip(one, h)]
    rows.sort(key=lambda r: (r[0], r[2]))
    return Score(_notes(*zip(*rows)))


def read_musicxml(path: Path, hands: str = "model") -> Score:
    import music21

    from apfd.fingering.limits import check_musicxml, musicxml_bytes

    data = musicxml_bytes(path)
    check_musicxml(data, path.name)
    try:
        # the checked bytes themselves, never music21's pickle cache (a shared temp folder: a planted
        # pickle runs its code, a replaced score comes back with its old notes)
        score = music21.converter.parseData(data, format="musicxml")
    except InputError:
        raise
    except Exception as exc:  # music21 raises many types on bad files
        raise InputError(f"{path.name}: not a readable MusicXML file ({exc.__class__.__name__})") from None
    parts = list(score.parts) or [score]
    rows = []
    for h, part in enumerate(parts[:2]):
        for el in part.recurse().notes:
            tie = getattr(el, "tie", None)
            if tie is not None and tie.type in ("stop", "continue"):
                continue  # not a new key press
            start = float(el.getOffsetInHierarchy(part)) * SECONDS_PER_QUARTER
            end = start + max(float(el.quarterLength), 0.125) * SECONDS_PER_QUARTER
            pitches = [p.midi for p in el.pitches]
            for k, pitch in enumerate(pitches):
                rows.append((start, end, pitch, h, el, k))
    if not rows:
        raise InputError(f"{path.name}: score without notes")
    if len(parts) < 2:  # one staff holds both hands
        from apfd.fingering.hands import assign_hands

        split = assign_hands(np.array([r[2] for r in rows]), np.array([r[0] for r in rows]), hands)
        rows = [(r[0], r[1], r[2], int(k), r[4], r[5]) for r, k in zip(rows, split)]
    rows.sort(key=lambda r: (r[0], r[2]))
    return Score(_notes(*zip(*[r[:4] for r in rows])), score, [(r[4], r[5]) for r in rows])


def load_score(path: str | Path, hands: str = "model") -> Score:
    """PIG (.txt), MIDI (.mid/.midi) or MusicXML (.xml/.musicxml/.mxl), by extension; ``hands``
    splits a one-track MIDI or one-staff score (``hands.MODES``)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"no such score file: {p}")
    suffix = p.suffix.lower()
    if suffix in (".mid", ".midi"):
        return read_midi(p, hands)
    if suffix in (".xml", ".musicxml", ".mxl"):
        return read_musicxml(p, hands)
    if suffix not in (".txt", ".pig", ""):
        raise InputError(f"{p.name}: not a score: give PIG (.txt), MIDI (.mid, .midi) or MusicXML (.xml, .musicxml, .mxl)")
    return Score(read_pig(p))


def _fingering(f: int):
    import music21

    return music21.articulations.Fingering(abs(int(f)))


def write_musicxml(score: Score, fingers: list[int], out: Path) -> None:
    """Fingered MusicXML: annotate the input's own score, or engrave the notes on two staves."""
    if score.m21 is not None:
        import music21

        m21 = score.m21
        by_el: dict[int, tuple[object, dict[int, int]]] = {}
        for (el, k), f in zip(score.refs, fingers):
            by_el.setdefault(id(el), (el, {}))[1][k] = f
        for el, per_note in by_el.values():  # replace the score's own fingerings
            el.articulations = [a for a in el.articulations if not isinstance(a, music21.articulations.Fingering)]
            for k in sorted(per_note):  # chords: the k-th fingering belongs to the k-th note
                el.articulations.append(_fingering(per_note[k]))
    else:
        m21 = _engrave(score.notes, fingers)
    m21.write("musicxml", fp=str(out))


def engraved_events(notes: Notes, fingers: list[int], hand: int) -> list[tuple[float, float, list[int], list[int]]]:
    """One hand as (offset, quarterLength, pitches ascending, fingers) on a 16th grid, no overlaps."""
    q = np.round(notes.onset / SECONDS_PER_QUARTER * 4) / 4
    groups: dict[float, list[tuple[int, int]]] = {}
    for i in np.flatnonzero(notes.hand == hand):
        groups.setdefault(float(q[i]), []).append((int(notes.pitch[i]), int(fingers[i])))
    starts = sorted(groups)
    events = []
    for j, s in enumerate(starts):
        nxt = starts[j + 1] if j + 1 < len(starts) else s + 1.0
        chord = sorted(set(groups[s]))
        pitches = sorted({p for p, _ in chord})
        fs = [next(f for p2, f in chord if p2 == p) for p in pitches]
        events.append((s, min(nxt - s, 4.0), pitches, fs))
    return events


def _engrave(notes: Notes, fingers: list[int]):
    import music21

    score = music21.stream.Score()
    for hand, cl in ((0, music21.clef.TrebleClef()), (1, music21.clef.BassClef())):
        part = music21.stream.PartStaff()
        part.insert(0, cl)
        part.insert(0, music21.meter.TimeSignature("4/4"))
        for start, ql, pitches, fs in engraved_events(notes, fingers, hand):
            el = music21.note.Note(pitches[0]) if len(pitches) == 1 else music21.chord.Chord(pitches)
            el.quarterLength = ql
            for f in fs:
                el.articulations.append(_fingering(f))
            part.insert(start, el)
        score.insert(0, part)
    return score.makeNotation()
