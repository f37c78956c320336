"""The one data contract: per-note and per-video schemas, used by every reader and writer.

``notes.parquet`` (one row per note: the recorded MIDI's, or the transcription's) and ``video.json`` (one object per video)
are what ``apfd extract`` writes; the Delta tables ``notes`` and ``videos`` of the
dataset hold the same columns (``videos`` flattens ``video.json`` and adds the
build's bookkeeping). Finger order in ``probs`` is L1..L5, R1..R5.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, Field, field_validator

FINGERS = ("L1", "L2", "L3", "L4", "L5", "R1", "R2", "R3", "R4", "R5")
N_FINGERS = len(FINGERS)

#: Note statuses: 'ok' means the distribution is measured from a seen hand; 'unaligned' the same,
#: at an offset whose MIDI failed the pairing test (``--allow-unreliable-alignment``); 'human' a
#: reviewer's correction.
STATUSES = ("ok", "no_hand", "outside_keyboard", "outside_video", "human", "unaligned")
#: the statuses whose rows carry a distribution
MEASURED = ("ok", "unaligned", "human")
#: why a measured note's confidence is at most 0.9 (``apfd.assignment.doubts``): the picture's two
#: best fingers close, the thumb drawn past the index, the musical prior for another finger, the
#: press frames disagreeing, a window the clock line fits worse, a note the transcription doubts
DECODE_DOUBTS = ("close_call", "thumb_index_swap", "prior_disagrees", "frames_disagree")  # video.json's too
DOUBTS = (*DECODE_DOUBTS, "weak_alignment", "unsure_note")

NOTES_SCHEMA = pa.schema(
    [
        pa.field("video_id", pa.string(), nullable=False),
        pa.field("note_index", pa.int32(), nullable=False),
        pa.field("pitch", pa.int16(), nullable=False),
        pa.field("onset_s", pa.float64(), nullable=False),
        pa.field("offset_s", pa.float64(), nullable=False),
        pa.field("video_time_s", pa.float64(), nullable=False),
        pa.field("velocity", pa.int16(), nullable=False),
        pa.field("hand", pa.string()),
        pa.field("finger", pa.int8()),
        pa.field("pig_finger", pa.int8()),
        pa.field("confidence", pa.float32()),
        pa.field("probs", pa.list_(pa.float32(), N_FINGERS)),
        pa.field("n_frames", pa.int16(), nullable=False),
        pa.field("status", pa.string(), nullable=False),
        #: how sure the transcription is that the note was played (its onset posterior, [0, 1]);
        #: null for notes of a recorded MIDI (no transcription: the instrument recorded them)
        pa.field("transcription_confidence", pa.float32()),
        #: a measured note with confidence <= 0.9: why (of ``DOUBTS``); [] for a sure one; null for a
        #: note without a distribution, a human's, or one written before the column
        pa.field("doubts", pa.list_(pa.string())),
    ]
)
#: columns a notes table written before they existed may lack (read as null)
ADDED_NOTE_COLUMNS = ("transcription_confidence", "doubts")
#: where a video's notes came from: its recorded MIDI, or a transcription of its sound
MIDI_SOURCES = ("recorded", "transcribed")

#: Columns of the dataset's ``videos`` Delta table (one row per video and build).
VIDEOS_SCHEMA = pa.schema(
    [
        pa.field("video_id", pa.string(), nullable=False),
        pa.field("status", pa.string(), nullable=False),  # 'ok' | 'failed'
        pa.field("reason", pa.string()),
        pa.field("extract_key", pa.string()),  # hash of inputs + parameters + models + code
        pa.field("video_sha256", pa.string()),
        pa.field("midi_sha256", pa.string()),
        pa.field("fps", pa.float64()),
        pa.field("n_frames", pa.int32()),
        pa.field("width", pa.int32()),
        pa.field("height", pa.int32()),
        pa.field("midi_to_video_offset_s", pa.float64()),
        pa.field("alignment_method", pa.string()),
        pa.field("keyboard_corners", pa.list_(pa.float64())),  # x0,y0,..,x3,y3 (Delta has no fixed-size list)
        pa.field("n_keys", pa.int16()),
        pa.field("lowest_pitch", pa.int16()),
        pa.field("n_notes", pa.int32()),
        pa.field("piece_confidence", pa.float64()),
        pa.field("mean_log_confidence", pa.float64()),
        pa.field("models", pa.string()),  # JSON {file: sha256}
        pa.field("video_json", pa.string()),  # the full video.json, for provenance
        pa.field("title", pa.string()),
        pa.field("composer", pa.string()),
        pa.field("licence", pa.string()),
        pa.field("midi_source", pa.string()),  # 'recorded' | 'transcribed' (null: a failed video's row)
    ]
)
ADDED_VIDEO_COLUMNS = ("midi_source",)


class KeyboardOrientation(BaseModel):
    """How the frames are turned to show the keyboard upright (``apfd.keyboard.orientation``):
    flipped left-right first where ``mirrored``, then turned clockwise by ``rotation_deg``."""

    model_config = ConfigDict(extra="forbid")
    rotation_deg: float = 0.0
    mirrored: bool = False


class KeyboardInfo(BaseModel):
    model_config = ConfigDict(extra="forbid")
    corners: list[list[float]] = Field(min_length=4, max_length=4)  # pixels of the upright (turned) frame
    n_keys: int
    lowest_pitch: int
    orientation: KeyboardOrientation = Field(default_factory=KeyboardOrientation)  # absent: upright
    lens: dict[str, Any] | None = None  # radial lens term (apfd.keyboard.geometry.Lens), where fitted
    fit: dict[str, Any] | None = None  # the fit's verification (apfd.keyboard.verify.KeyboardFit)


class VideoMeta(BaseModel):
    """Schema of ``video.json``.

    Beyond the declared fields (``extra="allow"``) it carries ``assignment``: the ``AssignParams``
    of the run, ``calibration`` (``TipCalibration.to_json``) and ``unsure`` (issue 29), a list of
    ``{note_index, confidence, reasons}`` for the measured notes with confidence <= 0.9, reasons
    from ``apfd.assignment.doubts.REASONS`` (null without the sequence decode)."""

    model_config = ConfigDict(extra="allow")
    video_id: str
    fps: float
    n_frames: int
    width: int
    height: int
    midi_to_video_offset_s: float
    alignment_method: Literal["given", "audio", "video_search", "audio+video_search"] | str
    keyboard: KeyboardInfo
    n_notes: int
    piece_confidence: float
    mean_log_confidence: float
    models: dict[str, str]
    timings_s: dict[str, float]
    alignment: dict[str, Any] = Field(default_factory=dict)
    hands: dict[str, Any] = Field(default_factory=dict)
    #: 'recorded' (the MIDI given with the video; a video.json without the field) or 'transcribed'
    midi_source: Literal["recorded", "transcribed"] = "recorded"
    #: the transcription's model, parameters and timings (``apfd.transcribe``); null when recorded
    transcription: dict[str, Any] | None = None

    @field_validator("mean_log_confidence", mode="before")
    @classmethod
    def _no_measured_note(cls, v: Any) -> Any:
        # no note had a hand: the mean log confidence is -inf, which JSON writes as null
        return float("-inf") if v is None else v


def with_added_columns(table: pa.Table, schema: pa.Schema | None = None) -> pa.Table:
    """``table`` with the columns added to the contract since it was written, as nulls
    (:data:`ADDED_NOTE_COLUMNS`; ``midi_source`` for a ``videos`` table)."""
    schema = schema or NOTES_SCHEMA
    added = ADDED_NOTE_COLUMNS if schema is NOTES_SCHEMA else ADDED_VIDEO_COLUMNS
    for name in added:
        if name not in table.column_names:
            field = schema.field(name)
            table = table.append_column(field, pa.nulls(table.num_rows, field.type))
    return table


def validate_notes(table: pa.Table) -> pa.Table:
    """Cast to the contract schema and check the invariants; raises ValueError."""
    table = with_added_columns(table)  # a table from before a column was added: null
    missing = [n for n in NOTES_SCHEMA.names if n not in table.column_names]
    if missing:
        raise ValueError(f"notes table lacks columns {missing}")
    try:
        table = table.select(NOTES_SCHEMA.names).cast(NOTES_SCHEMA)
    except (pa.ArrowException, TypeError) as exc:  # a column of the wrong type
        raise ValueError(f"notes table does not fit the contract: {str(exc).splitlines()[0]}") from None
    if table.num_rows == 0:
        return table
    d = table.to_pydict()
    for i in range(table.num_rows):
        status = d["status"][i]
        if status not in STATUSES:
            raise ValueError(f"row {i}: unknown status {status!r}")
        probs, hand, finger, pig = d["probs"][i], d["hand"][i], d["finger"][i], d["pig_finger"][i]
        if probs is None:
            if hand is not None or finger is not None:
                raise ValueError(f"row {i}: hand/finger set without probs")
            continue
        if not math.isclose(sum(probs), 1.0, abs_tol=1e-3) or min(probs) < 0:
            raise ValueError(f"row {i}: probs do not form a distribution")
        if hand not in ("L", "R") or finger is None or not 1 <= finger <= 5:
            raise ValueError(f"row {i}: hand/finger invalid ({hand!r}, {finger!r})")
        if pig != (finger if hand == "R" else -finger):
            raise ValueError(f"row {i}: pig_finger {pig} disagrees with {hand}{finger}")
    tc = [c for c in d["transcription_confidence"] if c is not None]
    if tc and not all(0.0 <= c <= 1.0 for c in tc):  # NaN fails too
        raise ValueError("transcription_confidence must be in [0, 1] or null")
    unknown = {r for reasons in d["doubts"] if reasons for r in reasons} - set(DOUBTS)
    if unknown:
        raise ValueError(f"doubts holds unknown reasons {sorted(unknown)}")
    idx = np.asarray(d["note_index"])
    if not np.array_equal(np.sort(idx), np.arange(len(idx))):
        raise ValueError("note_index must be 0..n-1")
    return table


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write via a temporary file in the same folder, then rename: never half-written. A path that
    is a folder (``--out ..``) is an ``InputError``, before anything is written."""
    from apfd.errors import InputError

    path = Path(path)
    if path.is_dir() or path.name in ("", ".", ".."):
        raise InputError(f"{path} is a folder: give a file name to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would hide outputs from other readers
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def notes_parquet_bytes(table: pa.Table) -> bytes:
    """The contract-checked notes as Parquet (zstd), ready for an atomic write."""
    sink = pa.BufferOutputStream()
    pq.write_table(validate_notes(table), sink, compression="zstd")
    return sink.getvalue().to_pybytes()


def write_notes(table: pa.Table, path: Path) -> None:
    atomic_write_bytes(path, notes_parquet_bytes(table))


def read_notes(path: Path) -> pa.Table:
    return validate_notes(pq.read_table(path))


def write_video_meta(meta: VideoMeta, path: Path) -> None:
    atomic_write_bytes(path, (meta.model_dump_json(indent=2) + "\n").encode())


def read_video_meta(path: Path) -> VideoMeta:
    try:
        doc = json.loads(Path(path).read_text())
    except RecursionError:  # nested past what the JSON reader recurses into: not a video.json
        raise ValueError(f"{path} nests too deep for a video.json") from None
    return VideoMeta.model_validate(doc)
