"""PIG v1.2 text files: reading, writing, and the notes every model consumes.

A PIG line is ``id onset offset pitch-name onset-vel offset-vel channel finger``;
channel 0 is the right hand, 1 the left.  The finger column may be missing (7
columns) or a placeholder such as 0: predictions fill it in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apfd.errors import InputError
from apfd.keyboard.geometry import parse_pitch
from apfd.outputs.exports.pig import HEADER, pitch_name


def pitch_from_name(name: str) -> int:
    """MIDI number of a PIG pitch name such as ``C4``, ``Eb3`` or ``G#5`` (C4 = 60)."""
    try:
        return parse_pitch(name)
    except ValueError:
        raise InputError(f"not a pitch name: {name!r}") from None


@dataclass
class Notes:
    """Notes of one score in input order; ``hand`` 0 = right, 1 = left."""

    onset: np.ndarray
    offset: np.ndarray
    pitch: np.ndarray
    hand: np.ndarray
    fingers: list[str] = field(default_factory=list)  # annotator strings, '' when absent
    rows: list[list[str]] = field(default_factory=list)  # the input's columns, for writing back

    def __len__(self) -> int:
        return len(self.pitch)


def parse_pig(text: str, source: str = "input") -> Notes:
    """Parse PIG text; raises InputError (one line) on malformed or empty input."""
    rows: list[list[str]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("//"):
            continue
        cols = line.split("\t") if "\t" in line else line.split()
        if len(cols) < 7:
            raise InputError(f"{source}: line {lineno} has {len(cols)} columns, a PIG line needs 7 or 8")
        rows.append(cols)
    if not rows:
        raise InputError(f"{source}: no notes")
    try:
        onset = np.array([float(r[1]) for r in rows])
        offset = np.array([float(r[2]) for r in rows])
        hand = np.array([int(r[6]) for r in rows])
    except ValueError as exc:
        raise InputError(f"{source}: malformed PIG line ({exc})") from None
    if not set(hand.tolist()) <= {0, 1}:
        raise InputError(f"{source}: channel must be 0 (right) or 1 (left)")
    bad = np.flatnonzero(~(np.isfinite(onset) & np.isfinite(offset) & (onset >= 0) & (offset >= onset)))
    if len(bad):
        i = int(bad[0])
        raise InputError(f"{source}: note {rows[i][0]} has onset {rows[i][1]} and offset {rows[i][2]}: "
                         "times must be finite seconds, onset >= 0 and offset >= onset")
    pitch = np.array([pitch_from_name(r[3]) for r in rows])
    fingers = [r[7].strip() if len(r) > 7 else "" for r in rows]
    return Notes(onset, offset, pitch, hand, fingers, rows)


def read_pig(path: str | Path) -> Notes:
    """Read a PIG file (7 or 8 columns; an 8th column is kept only as ground truth)."""
    from apfd.fingering.limits import check_pig_text, check_size

    p = Path(path)
    try:
        check_size(p)
        text = p.read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {p}: {exc.__class__.__name__}") from None
    check_pig_text(text, p.name)
    return parse_pig(text, source=p.name)


def format_pig(notes: Notes, fingers: list[int]) -> str:
    """PIG text with the predicted finger in column 8 (left hand negative); other columns kept."""
    lines = [HEADER]
    rows = notes.rows or [
        [str(i), f"{notes.onset[i]:.6f}", f"{notes.offset[i]:.6f}", pitch_name(int(notes.pitch[i])),
         "64", "80", str(int(notes.hand[i]))]
        for i in range(len(notes))
    ]
    for row, hand, finger in zip(rows, notes.hand, fingers):
        signed = -abs(finger) if hand == 1 else abs(finger)
        lines.append("\t".join([*row[:7], str(signed)]))
    return "\n".join(lines) + "\n"
