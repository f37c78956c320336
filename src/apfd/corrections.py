"""A reviewer's corrections of a video's fingering: read, checked against the notes, merged.

The review page (``apfd.outputs.review``) saves them; the build merges them into the
video's rows as status ``human``. They live apart from the page because the build needs
them and the page does not.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import pyarrow as pa

from apfd.contract import N_FINGERS, validate_notes
from apfd.errors import InputError


class CorrectionsError(InputError):
    """A reviewer's corrections file that cannot be applied: the video fails, its committed notes stay."""


@dataclass(frozen=True)
class Correction:
    """A reviewer's finger for one note (matched back by index, checked by pitch and onset)."""

    note_index: int
    pitch: int
    onset_s: float
    hand: str
    finger: int


MAX_BYTES = 50 * 2**20  # a corrections file larger than this is refused before it is parsed
FIELDS = ("note_index", "pitch", "onset_s", "hand", "finger")


def _integer(value: object, lo: int, hi: int) -> int | None:
    """``value`` as an int when it is an integer in [lo, hi] (3 or 3.0; never True, 2.5, nan or "3")."""
    if isinstance(value, bool):
        return None
    if isinstance(value, float):
        if not math.isfinite(value) or not value.is_integer():
            return None
        value = int(value)
    if not isinstance(value, int) or not lo <= value <= hi:
        return None
    return value


def _entry(path: Path, k: int, c: object) -> Correction:
    """One entry checked field by field; CorrectionsError names the entry and the field."""
    where = f"corrections file {path}: entry {k}"
    if not isinstance(c, dict):
        raise CorrectionsError(f"{where} is not an object")
    missing = [f for f in FIELDS if f not in c]
    if missing:
        raise CorrectionsError(f"{where} lacks {'/'.join(missing)}")
    note_index = _integer(c["note_index"], 0, 10**7)
    if note_index is None:
        raise CorrectionsError(f"{where}: note_index {c['note_index']!r} is not a note index (an integer >= 0)")
    pitch = _integer(c["pitch"], 0, 127)
    if pitch is None:
        raise CorrectionsError(f"{where}: pitch {c['pitch']!r} is not a MIDI pitch (an integer 0-127)")
    onset = c["onset_s"]
    if isinstance(onset, bool) or not isinstance(onset, (int, float)) or not math.isfinite(onset) \
            or abs(onset) > 10**6:
        raise CorrectionsError(f"{where}: onset_s {onset!r} is not a time in seconds")
    if c["hand"] not in ("L", "R"):
        raise CorrectionsError(f"{where}: hand {c['hand']!r} is not 'L' or 'R'")
    finger = _integer(c["finger"], 1, 5)
    if finger is None:
        raise CorrectionsError(f"{where}: finger {c['finger']!r} is not a finger (an integer 1-5)")
    return Correction(note_index, pitch, float(onset), c["hand"], finger)


def read_corrections(path: Path) -> tuple[str | None, list[Correction]]:
    """(video_id, corrections) of a saved corrections file; CorrectionsError when malformed.

    Every field is checked (an integer index, pitch and finger, never a truncated 2.7; a finite
    onset; hand L or R), and a note corrected twice is refused: nothing is dropped or rounded silently.
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_BYTES:
            raise CorrectionsError(f"corrections file {path} is over {MAX_BYTES // 2**20} MB")
        doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constants)
    except CorrectionsError:
        raise
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CorrectionsError(f"unreadable corrections file {path}: {type(exc).__name__}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("corrections"), list):
        raise CorrectionsError(f"corrections file {path} has no 'corrections' list")
    video_id = doc.get("video_id")
    if video_id is not None and not isinstance(video_id, str):
        raise CorrectionsError(f"corrections file {path}: video_id {video_id!r} is not a string")
    out, seen = [], set()
    for k, c in enumerate(doc["corrections"]):
        corr = _entry(path, k, c)
        if corr.note_index in seen:
            raise CorrectionsError(f"corrections file {path}: entry {k} corrects note {corr.note_index} again")
        seen.add(corr.note_index)
        out.append(corr)
    return video_id, out


def _no_constants(name: str) -> float:
    raise ValueError(f"{name} is not JSON")  # NaN / Infinity / -Infinity


def load_corrections(path: Path) -> list[Correction]:
    return read_corrections(path)[1]


def apply_corrections(notes: pa.Table, corrections: list[Correction]) -> pa.Table:
    """Notes with each corrected row set to the reviewer's finger: one-hot probs, confidence 1, 'human'.

    A correction must name an existing note with the same pitch and onset (1 ms), else InputError:
    corrections saved for another extraction must not land on the wrong notes.
    """
    rows = notes.to_pylist()
    pos = {r["note_index"]: i for i, r in enumerate(rows)}
    for c in corrections:
        i = pos.get(c.note_index)
        if i is None:
            raise CorrectionsError(f"correction for note {c.note_index}: no such note")
        r = rows[i]
        if r["pitch"] != c.pitch or abs(r["onset_s"] - c.onset_s) > 1e-3:
            raise CorrectionsError(f"correction for note {c.note_index} (pitch {c.pitch}, onset {c.onset_s:.3f} s) does "
                             f"not match the note (pitch {r['pitch']}, onset {r['onset_s']:.3f} s)")
        probs = [0.0] * N_FINGERS
        probs[(0 if c.hand == "L" else 5) + c.finger - 1] = 1.0
        r.update(hand=c.hand, finger=c.finger, pig_finger=c.finger if c.hand == "R" else -c.finger,
                 probs=probs, confidence=1.0, status="human", doubts=None)
    return validate_notes(pa.Table.from_pylist(rows, schema=notes.schema))


def corrections_to_json(video_id: str, corrections: list[Correction]) -> str:
    """The file the page saves (for tests and scripts)."""
    return json.dumps({"video_id": video_id, "corrections": [asdict(c) for c in corrections]}, indent=1)
