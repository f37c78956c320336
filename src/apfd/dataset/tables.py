"""The versioned APFD dataset: Delta tables ``notes`` and ``videos`` under one folder.

A build writes ONE commit per table: predicate overwrites that replace the rows
of the videos whose extraction changed. ``notes`` is committed before
``videos``; ``videos`` (with each video's ``extract_key``) is the record of what
the dataset holds, so an interrupted build is redone, never half-counted.
A build in which nothing changed commits nothing: no new version.
"""

from __future__ import annotations

import datetime as dt
import json
import time
from dataclasses import dataclass
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.compute as pc
from deltalake import CommitProperties, DeltaTable, write_deltalake

from apfd.contract import NOTES_SCHEMA, VIDEOS_SCHEMA, VideoMeta, validate_notes
from apfd.errors import InputError


@dataclass(frozen=True)
class DatasetInfo:
    location: Path
    version: int | None  # Delta version of the notes table
    name: str | None  # dataset version name, e.g. 2026.12.13 or 2026.12.13.2
    n_notes: int
    n_videos: int
    n_failed: int


def notes_path(root: Path) -> Path:
    return Path(root) / "notes"


def videos_path(root: Path) -> Path:
    return Path(root) / "videos"


def video_row(meta: VideoMeta | None, *, video_id: str, extract_key: str, video_sha256: str | None,
              midi_sha256: str | None, reason: str | None = None, catalog: dict | None = None) -> dict:
    """One row of the ``videos`` table; ``meta`` None means the video failed."""
    catalog = catalog or {}
    row = {name: None for name in VIDEOS_SCHEMA.names}
    row.update(video_id=video_id, extract_key=extract_key, video_sha256=video_sha256,
               midi_sha256=midi_sha256, title=catalog.get("title"), composer=catalog.get("composer"),
               licence=catalog.get("licence"))
    if meta is None:
        row.update(status="failed", reason=reason or "unknown error")
        return row
    row.update(
        status="ok", fps=meta.fps, n_frames=meta.n_frames, width=meta.width, height=meta.height,
        midi_to_video_offset_s=meta.midi_to_video_offset_s, alignment_method=meta.alignment_method,
        keyboard_corners=[float(v) for xy in meta.keyboard.corners for v in xy],
        n_keys=meta.keyboard.n_keys, lowest_pitch=meta.keyboard.lowest_pitch, n_notes=meta.n_notes,
        piece_confidence=meta.piece_confidence, mean_log_confidence=meta.mean_log_confidence,
        models=json.dumps(meta.models, sort_keys=True), video_json=meta.model_dump_json(),
        midi_source=meta.midi_source,
    )
    return row


def to_delta_notes(table: pa.Table) -> pa.Table:
    """The notes contract as Delta stores it: Delta has no fixed-size list, so ``probs``
    becomes a list<float32> (still of length 10 or null)."""
    i = table.schema.get_field_index("probs")
    return table.set_column(i, pa.field("probs", pa.list_(pa.float32())), table.column(i).cast(pa.list_(pa.float32())))


def _load(path: Path) -> DeltaTable | None:
    return DeltaTable(str(path)) if DeltaTable.is_deltatable(str(path)) else None


def current_keys(root: Path) -> dict[str, tuple[str, str]]:
    """video_id -> (extract_key, status) of what the dataset holds now."""
    dt_ = _load(videos_path(root))
    if dt_ is None:
        return {}
    t = pl.read_delta(dt_, columns=["video_id", "extract_key", "status"])
    return {v: (k, s) for v, k, s in t.iter_rows()}


def _named_commits(path: Path) -> dict[str, int]:
    dt_ = _load(path)
    if dt_ is None:
        return {}
    return {str(h["apfd.dataset_version"]): int(h["version"]) for h in dt_.history() if h.get("apfd.dataset_version")}


def version_names(root: Path) -> list[tuple[int, str]]:
    """(Delta version of ``notes``, name) of every *complete* build, oldest first.

    A build is complete once its ``videos`` commit (written last) carries its name; a build
    killed between the two commits is not a version, and the next build redoes its videos.
    """
    notes = _named_commits(notes_path(root))
    videos = _named_commits(videos_path(root))
    return sorted((notes[name], name) for name in videos if name in notes)


def next_version_name(root: Path, today: dt.date | None = None) -> str:
    """Date-based name; a second build on the same day gets a ``.N`` suffix."""
    base = (today or dt.date.today()).strftime("%Y.%m.%d")
    taken = set(_named_commits(notes_path(root))) | set(_named_commits(videos_path(root)))
    if base not in taken:
        return base
    n = 2
    while f"{base}.{n}" in taken:
        n += 1
    return f"{base}.{n}"


def _in_list(ids: list[str]) -> str:
    quoted = ", ".join("'" + i.replace("'", "''") + "'" for i in ids)
    return f"video_id IN ({quoted})"


def _replace(path: Path, rows: pa.Table, ids: list[str], props: CommitProperties) -> None:
    if _load(path) is None:
        write_deltalake(str(path), rows, mode="append", commit_properties=props)
    else:
        # merge: a table written before a column was added to the contract gains it (null in old rows)
        write_deltalake(str(path), rows, mode="overwrite", predicate=_in_list(ids), commit_properties=props,
                        schema_mode="merge")


COMMIT_ATTEMPTS = 5
#: a ``failed`` row with this key set keeps the video's committed notes (a corrections file that could
#: not be applied: the video's extraction stands); without it a failed video has no notes
KEEP_NOTES = "_keep_notes"


def commit_build(root: Path, videos: list[dict], notes: list[pa.Table], metadata: dict,
                 version_name: str | None = None) -> str | None:
    """Commit the changed videos' rows; return the new version name, or None if nothing changed.

    Builds on one machine take turns through a lock file; writers elsewhere are caught by
    Delta's optimistic concurrency, and the whole read-compare-write is retried on conflict.
    """
    from deltalake.exceptions import CommitFailedError
    from filelock import FileLock

    from deltalake.exceptions import DeltaError

    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        for attempt in range(COMMIT_ATTEMPTS):
            try:
                with FileLock(str(root / ".commit.lock"), timeout=600):
                    return _commit_once(root, videos, notes, metadata, version_name)
            except CommitFailedError:
                if attempt == COMMIT_ATTEMPTS - 1:
                    raise
                time.sleep(0.2 * 2**attempt)
    except (OSError, DeltaError) as exc:  # a read-only or full disk, a table it cannot write: one line
        if isinstance(exc, CommitFailedError):
            raise
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:300]
        raise InputError(f"cannot commit to the dataset at {root}: {type(exc).__name__}: {first}") from None
    return None


def remove_videos(root: Path, ids: list[str], reason: str) -> tuple[str, int]:
    """Take videos out of the dataset (a licence withdrawn, a bad recording): one new version without
    their rows in ``notes`` and ``videos``, the ids and the reason in its commit metadata; earlier
    versions keep them (Delta time travel). Returns (version name, notes removed)."""
    from filelock import FileLock

    root = Path(root)
    if _load(videos_path(root)) is None:
        raise InputError(f"no dataset at {root}")
    with FileLock(str(root / ".commit.lock"), timeout=600):
        for path in (notes_path(root), videos_path(root)):
            check_intact(path)
        held = current_keys(root)
        unknown = sorted(set(ids) - set(held))
        if unknown:
            raise InputError(f"not in the dataset at {root}: {', '.join(unknown)} (apfd versions / the videos table "
                             "list what is)")
        n_notes = pl.read_delta(str(notes_path(root))).filter(pl.col("video_id").is_in(ids)).height
        name = next_version_name(root)
        props = CommitProperties(custom_metadata={"apfd.dataset_version": name, "apfd.videos_removed": json.dumps(ids),
                                                  "apfd.removal_reason": reason})
        _replace(notes_path(root), to_delta_notes(NOTES_SCHEMA.empty_table()), ids, props)
        _replace(videos_path(root), VIDEOS_SCHEMA.empty_table(), ids, props)  # last: the version is complete
    return name, n_notes


def check_intact(path: Path) -> None:
    """Every data file of the table's current version is there (a deleted Parquet file would be
    committed over, and the rows in it lost for good); InputError naming the table and a file."""
    from urllib.parse import unquote, urlparse

    table = _load(path)
    if table is None:
        return
    missing = [u for u in table.file_uris() if not Path(unquote(urlparse(u).path) if "://" in u else u).is_file()]
    if missing:
        raise InputError(f"dataset table {path} is damaged: {len(missing)} of its data files are missing "
                         f"(e.g. {Path(missing[0]).name}); restore them or an earlier version before a new commit")


def _commit_once(root: Path, videos: list[dict], notes: list[pa.Table], metadata: dict,
                 version_name: str | None) -> str | None:
    for path in (notes_path(root), videos_path(root)):
        check_intact(path)
    held = current_keys(root)
    changed = [v for v in videos if held.get(v["video_id"]) != (v["extract_key"], v["status"])]
    if not changed:
        return None
    ids = sorted({v["video_id"] for v in changed})
    ok_ids = {v["video_id"] for v in changed if v["status"] == "ok"}
    keep_ids = sorted({v["video_id"] for v in changed if v["status"] != "ok" and v.get(KEEP_NOTES)})
    parts = [validate_notes(t) for t in notes if t.num_rows]
    all_notes = pa.concat_tables(parts) if parts else NOTES_SCHEMA.empty_table()
    mask = pc.is_in(all_notes.column("video_id"), pa.array(sorted(ok_ids), pa.string()))
    new_notes = to_delta_notes(all_notes.filter(mask))
    if keep_ids and _load(notes_path(root)) is not None:  # written back as they are: the overwrite keeps them
        kept = pl.read_delta(str(notes_path(root))).filter(pl.col("video_id").is_in(keep_ids)).to_arrow()
        if kept.num_rows:
            for name in (n for n in new_notes.schema.names if n not in kept.column_names):  # older rows: null
                kept = kept.append_column(name, pa.nulls(kept.num_rows, new_notes.schema.field(name).type))
            new_notes = pa.concat_tables([new_notes, kept.select(new_notes.schema.names).cast(new_notes.schema)])
    name = version_name or next_version_name(root)
    props = CommitProperties(custom_metadata={
        "apfd.dataset_version": name,
        "apfd.videos_changed": json.dumps(ids),
        **{f"apfd.{k}": (v if isinstance(v, str) else json.dumps(v, sort_keys=True)) for k, v in metadata.items()},
    })
    _replace(notes_path(root), new_notes, ids, props)
    rows = pa.Table.from_pylist([{k: v for k, v in r.items() if k != KEEP_NOTES} for r in changed],
                                schema=VIDEOS_SCHEMA)
    _replace(videos_path(root), rows, ids, props)
    return name


def info(root: Path) -> DatasetInfo:
    """Location, latest complete version and its counts."""
    root = Path(root)
    builds = _builds(root)
    if not builds:
        return DatasetInfo(root, None, None, 0, 0, 0)
    latest = _counted(root, builds[-1])
    status = pl.read_delta(str(videos_path(root)), version=latest["videos_version"], columns=["status"])["status"]
    return DatasetInfo(root, latest["notes_version"], latest["name"], latest["n_notes"], len(status),
                       int((status == "failed").sum()))


def _builds(root: Path) -> list[dict]:
    """Every complete named build from the two tables' histories (no table data read)."""
    notes_dt = _load(notes_path(root))
    if notes_dt is None:
        return []
    videos_by_name = _named_commits(videos_path(root))
    times = {int(h["version"]): h.get("timestamp") for h in notes_dt.history()}
    out = []
    for version, name in version_names(root):
        ts = times.get(version)
        out.append({"name": name, "notes_version": version, "videos_version": videos_by_name[name],
                    "committed_at": dt.datetime.fromtimestamp(ts / 1000, dt.timezone.utc).isoformat() if ts else None})
    return out


def _counted(root: Path, build: dict) -> dict:
    """A build with its row counts (reads that version of both tables)."""
    return {**build, "n_notes": DeltaTable(str(notes_path(root)), version=build["notes_version"]).count(),
            "n_videos": DeltaTable(str(videos_path(root)), version=build["videos_version"]).count()}


def versions(root: Path) -> list[dict]:
    """Every complete named build: Delta versions of both tables, time, and counts then."""
    root = Path(root)
    return [_counted(root, b) for b in _builds(root)]


def resolve_version(root: Path, version: str | int | None) -> dict:
    """A build by name (``2026.12.13``) or by the notes table's Delta version; None = latest."""

    builds = _builds(Path(root))
    if not builds:
        raise InputError(f"no dataset at {root}")
    if version is None:
        return _counted(Path(root), builds[-1])
    for b in builds:
        if str(version) in (b["name"], str(b["notes_version"])):
            return _counted(Path(root), b)
    raise InputError(f"no dataset version {version!r} (have: {', '.join(b['name'] for b in builds)})")


def read_version(root: Path, build: dict) -> tuple[pl.DataFrame, pl.DataFrame]:
    notes = pl.read_delta(str(notes_path(root)), version=build["notes_version"])
    videos = pl.read_delta(str(videos_path(root)), version=build["videos_version"])
    return notes, videos
