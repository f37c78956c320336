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

SECONDS_PER_QUARTER = 0.5  # MusicXML offsets -> seconds (the models only see relative timing)


@dataclass
class Score:
    """Notes in input order, plus music21 handles when the input was MusicXML."""

    notes: Notes
    m21: object | None = None
    refs: list = field(default_factory=list)  # per note: (music21 Note or Chord, index in chord)


def _notes(onset, offset, pitch, hand) -> Notes:
    return Notes(np.asarray(onset, float), np.asarray(offset, float), np.asarray(pitch, int), np.asarray(hand, int))


def read_midi(path: Path, hands: str = "model") -> Score:
    """Hands from the tracks (the highest-sounding track is the right hand, the lowest the left, one
    between them the nearer one's), or by ``hands`` (the separator, or a split at middle C) when one
    track holds both; read and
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


def write_musicxml(score: Score, fingers: list[int], out: Path, title: str | None = None) -> None:
    """Fingered MusicXML: annotate the input's own score, or engrave the notes as a printed edition
    (``apfd.outputs.exports.musicxml.build_score``: tempo and key from the notes, pitches spelled
    in the key, full 4/4 bars, the title given or "Fingering")."""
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
        if title:
            if m21.metadata is None:
                m21.metadata = music21.metadata.Metadata()
            m21.metadata.title = title
        m21.write("musicxml", fp=str(out))
        return
    from music21.musicxml.m21ToXml import GeneralObjectExporter

    from apfd.contract import atomic_write_bytes
    from apfd.outputs.exports.musicxml import build_score

    atomic_write_bytes(Path(out), GeneralObjectExporter(build_score(notes_table(score.notes, fingers), None, title)).parse())


def notes_table(notes: Notes, fingers: list[int]):
    """The notes as the table ``build_score`` engraves (hand 'R'/'L', finger 1..5)."""
    import pyarrow as pa

    return pa.table({"onset_s": pa.array(notes.onset, pa.float64()), "offset_s": pa.array(notes.offset, pa.float64()),
                     "pitch": pa.array(notes.pitch.astype(int), pa.int32()),
                     "hand": pa.array(["L" if h == 1 else "R" for h in notes.hand]),
                     "finger": pa.array([abs(int(f)) for f in fingers], pa.int32())})
