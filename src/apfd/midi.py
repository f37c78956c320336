"""MIDI reading (pretty_midi): the notes of a performance, in onset order."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from apfd.errors import InputError
from apfd.video import check_file


@dataclass(frozen=True)
class Notes:
    """Notes as parallel arrays, sorted by onset then pitch (the ``note_index`` order)."""

    onset: np.ndarray  # float64 seconds, MIDI time
    offset: np.ndarray  # float64 seconds, MIDI time
    pitch: np.ndarray  # int16
    velocity: np.ndarray  # int16

    def __len__(self) -> int:
        return len(self.onset)

    @property
    def pitch_range(self) -> tuple[int, int]:
        return int(self.pitch.min()), int(self.pitch.max())

    @classmethod
    def from_arrays(cls, onset, offset, pitch, velocity) -> "Notes":
        onset = np.asarray(onset, dtype=np.float64)
        pitch = np.asarray(pitch, dtype=np.int16)
        order = np.lexsort((pitch, onset))
        offset = np.maximum(np.asarray(offset, dtype=np.float64)[order], onset[order])
        return cls(onset[order], offset, pitch[order], np.asarray(velocity, dtype=np.int16)[order])


def read_midi(path: Path) -> Notes:
    """Read every non-drum note; raise InputError for a non-MIDI file or one without notes."""
    import pretty_midi

    path = check_file(path, "MIDI file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pretty_midi warns on odd but valid files
            pm = pretty_midi.PrettyMIDI(str(path))
    except Exception as exc:
        raise InputError(f"not a readable MIDI file: {path} ({type(exc).__name__})") from None
    notes = [n for inst in pm.instruments if not inst.is_drum for n in inst.notes]
    if not notes:
        raise InputError(f"MIDI file has no (non-drum) notes: {path}")
    return Notes.from_arrays(
        [n.start for n in notes], [n.end for n in notes], [n.pitch for n in notes], [n.velocity for n in notes]
    )
