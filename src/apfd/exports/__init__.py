"""Exports of a video's fingering for other tools: PIG text, MusicXML, MIDI with marks.

Each writer takes the contract's notes table (``notes.parquet``), so it works on
one ``apfd extract`` folder or on rows of the dataset's ``notes`` table alike.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from apfd.errors import InputError


def read_results_notes(video_dir: Path) -> pa.Table:
    """The notes of an ``apfd extract --out`` folder, contract-checked; InputError if absent."""
    from apfd.contract import read_notes

    path = Path(video_dir) / "notes.parquet"
    if not path.is_file():
        raise InputError(f"{video_dir} has no notes.parquet: is it an 'apfd extract --out' folder?")
    try:
        return read_notes(path)
    except (ValueError, OSError, pa.ArrowException) as exc:
        raise InputError(f"unreadable notes {path}: {str(exc).splitlines()[0]}") from None
