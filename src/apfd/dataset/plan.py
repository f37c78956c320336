"""What a build must do, decided without Prefect: which videos, their ``extract_key``, which changed.

A video's rows depend on its inputs' content, its reviewer's corrections, the pipeline's
parameters, the models and the code; ``extract_key`` hashes all of them. A video whose key is
what the dataset holds (with status ``ok``) is not extracted again, so ``apfd build`` and
``apfd refresh`` can tell "nothing to do" before any Prefect server starts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa

from apfd.dataset.catalog import CatalogEntry, load_catalog, merge_sources
from apfd.dataset.inbox import scan_inbox
from apfd.dataset.fetch import is_url
from apfd.errors import ApfdError
from apfd.fingerprint import code_version, file_sha256, fingerprint
from apfd.pipeline.params import PipelineParams

SAMPLE_SEED = 0
SAMPLE_SECONDS = 20.0


def sample_entry(out_dir: Path, seed: int = SAMPLE_SEED, seconds: float = SAMPLE_SECONDS) -> CatalogEntry:
    """The built-in synthetic performance; rendered once, reused while its meta matches."""
    from apfd.synth.sample import render_sample

    meta_path = out_dir / "meta.json"
    fresh = False
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        fresh = meta.get("seed") == seed and meta.get("seconds") == seconds and (out_dir / "video.mp4").is_file()
    if not fresh:
        render_sample(out_dir, seed=seed, seconds=seconds)
    return CatalogEntry(video_id=out_dir.name, video=str(out_dir / "video.mp4"), midi=str(out_dir / "midi.mid"),
                        title=f"Synthetic performance (seed {seed})", composer="apfd.synth", licence="CC0")


def gather_entries(catalog: Path | None, inbox: Path | None, work_dir: Path) -> list[CatalogEntry]:
    """The catalog's entries and the inbox's videos; the built-in sample when neither is given."""
    entries = load_catalog(Path(catalog), roots=[Path(inbox)] if inbox else None) if catalog else []
    if inbox:

        entries = merge_sources(entries, scan_inbox(Path(inbox)))
    if catalog is None and inbox is None:
        entries = [sample_entry(work_dir / "samples" / f"sample-{SAMPLE_SEED}")]
    return entries


def corrections_file(video_id: str) -> Path | None:
    """A reviewer's corrections for the video (``apfd review`` page), merged as status 'human'."""
    from apfd.config import settings

    folder = settings().corrections_dir  # VIDEO_ID.json, as the page saves it; older pages saved VIDEO_ID-corrections.json
    return next((p for p in (folder / f"{video_id}.json", folder / f"{video_id}-corrections.json") if p.is_file()),
                None)


def extract_key(files: dict[str, Path], entry: CatalogEntry, params: PipelineParams,
                corrections: Path | None) -> str:
    """What a video's rows depend on (inputs, reviewers' corrections, parameters, models, code)."""
    from apfd.models import model_sha256s

    urls = {k: v for k, v in entry.locations().items() if is_url(v)}  # a changed URL is a changed input
    # no MIDI: the notes come from the transcription model, whose sha256 the key then holds
    transcriber = [] if files.get("midi") is not None else [{"transcription": transcription_sha256()}]
    return fingerprint(files.get("video"), files.get("midi"), files.get("audio"), corrections, entry.offset,
                       params, model_sha256s(), code_version(), *([urls] if urls else []), *transcriber)


def transcription_sha256() -> str | None:
    """The pinned transcription model's sha256 (verified), None where it is not installed."""
    from apfd.transcribe.model import available, verify

    return verify() if available() else None


def check_transcription(entry: CatalogEntry) -> None:
    """An entry without MIDI needs transcription on (``APFD_TRANSCRIBE``); InputError otherwise."""
    from apfd.errors import InputError
    from apfd.transcribe.model import transcription_on

    if entry.midi is None and not transcription_on():
        raise InputError(f"{entry.video_id} has no MIDI and transcription is off (APFD_TRANSCRIBE, or the "
                         "transcription model is not installed)")


def local_files(entry: CatalogEntry) -> dict[str, Path] | None:
    """The entry's files when all are local paths; None when one must be downloaded first."""
    locations = entry.locations()
    if any(is_url(v) for v in locations.values()):
        return None
    return {k: Path(v) for k, v in locations.items()}


@dataclass
class BuildPlan:
    """The entries of a build, and which of them are unchanged since the dataset's last commit."""

    entries: list[CatalogEntry]
    unchanged: set[str] = field(default_factory=set)
    failed: list[dict] = field(default_factory=list)  # new failed rows of inbox files that waited too long

    @property
    def todo(self) -> list[CatalogEntry]:
        return [e for e in self.entries if e.video_id not in self.unchanged]

    @property
    def nothing_to_do(self) -> bool:
        return not self.todo and not self.failed


def plan_build(entries: list[CatalogEntry], held: dict[str, tuple[str, str]], params: PipelineParams,
               inbox: Path | None = None) -> BuildPlan:
    """Which entries' keys match what the dataset holds; an entry with a URL, or whose files
    cannot be hashed, is left for the build to fetch and check. The inbox's files that waited too
    long for their partner and are not yet failed rows of the dataset are ``failed``."""
    from apfd.dataset.inbox import inbox_failures

    unchanged = set()
    for entry in entries:
        files = local_files(entry)
        if files is None or entry.video_id not in held:
            continue
        try:
            key = extract_key(files, entry, params, corrections_file(entry.video_id))
        except (OSError, ApfdError):
            continue
        if held[entry.video_id] == (key, "ok"):
            unchanged.add(entry.video_id)
    return BuildPlan(entries, unchanged, inbox_failures(inbox, held, {e.video_id for e in entries}))


def reason(exc: BaseException) -> str:
    """A failed video's one-line reason for its ``failed`` row."""
    if isinstance(exc, ApfdError):
        return str(exc)
    first = (str(exc).splitlines() or [""])[0]
    return f"{type(exc).__name__}: {first}"[:500]


def sha256_or_none(path: Path | None) -> str | None:
    return file_sha256(path) if path is not None and path.is_file() else None


def kept_row(video_id: str, key: str) -> dict:
    """The row of a video the dataset holds unchanged: the commit keeps its rows as they are."""
    return {"video_id": video_id, "extract_key": key, "status": "ok"}


def failed_row(entry: CatalogEntry, key: str | None, exc: BaseException) -> dict:
    """The ``failed`` row; a corrections file that cannot be applied keeps the video's committed notes
    (``tables.KEEP_NOTES``): the extraction they came from is not in question, the review is."""
    from apfd.corrections import CorrectionsError
    from apfd.dataset import tables as ds

    row = ds.video_row(None, video_id=entry.video_id, extract_key=key or "", video_sha256=None,
                       midi_sha256=None, reason=reason(exc), catalog=entry.model_dump())
    if isinstance(exc, CorrectionsError):
        row[ds.KEEP_NOTES] = True
    return row


def with_corrections(table: pa.Table, corrections: Path | None) -> pa.Table:
    """The notes with a reviewer's corrections merged (status 'human'); ``CorrectionsError`` when the
    file is malformed, names another video, or does not match the notes."""
    if corrections is None:
        return table
    from apfd.corrections import CorrectionsError, apply_corrections, read_corrections

    video_id, found = read_corrections(corrections)
    ids = set(table.column("video_id").to_pylist()) if table.num_rows else set()
    if video_id is not None and ids and ids != {video_id}:
        raise CorrectionsError(f"corrections file {corrections} is for video {video_id!r}, not {sorted(ids)[0]!r}")
    return apply_corrections(table, found)


def refresh_sources(catalog: Path | None, inbox: Path | None) -> tuple[Path | None, Path]:
    """A refresh's catalog (``APFD_CATALOG`` when it exists) and inbox (created if missing)."""
    from apfd.config import settings

    s = settings()
    catalog = Path(catalog) if catalog else (s.catalog_file if s.catalog_file.is_file() else None)
    inbox = Path(inbox) if inbox else s.inbox_dir
    inbox.mkdir(parents=True, exist_ok=True)
    return catalog, inbox


def build_summary(root: Path, committed: bool, recomputed: list[str]) -> dict:
    """What a build reports: the dataset's location, version and counts after it."""
    from apfd.dataset import tables as ds

    info = ds.info(root)
    return {"location": str(info.location.resolve()), "version": info.version, "name": info.name,
            "committed": committed, "n_notes": info.n_notes, "n_videos": info.n_videos,
            "n_failed": info.n_failed, "recomputed": recomputed}
