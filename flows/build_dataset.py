"""Flow: extract every new or changed video of a catalog (and inbox), then commit the
dataset's Delta tables once."""

from __future__ import annotations

from pathlib import Path

from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.runtime import flow_run
from prefect.transactions import CommitMode, transaction

import apfd
from apfd import dataset as ds
from apfd.assign import AssignParams
from apfd.catalog import CatalogEntry, load_catalog, merge_sources, scan_inbox
from apfd.config import settings
from apfd.contract import read_notes, read_video_meta
from apfd.errors import ApfdError
from apfd.extract import tracker_params
from apfd.fetch import Downloader, is_url
from apfd.fingerprint import code_version, file_sha256, fingerprint
from apfd.models import model_sha256s
from flows.extract import run_stages
from tasks.cache import retry_on_io
from tasks.runners import FromSettings, describe

SAMPLE_SEED = 0
SAMPLE_SECONDS = 20.0


@task(name="render-sample", task_run_name="render-sample[seed={seed}]", persist_result=False)
def render_sample(out_dir: Path, seed: int, seconds: float) -> CatalogEntry:
    """The built-in synthetic performance; rendered once, reused while its meta matches."""
    import json

    from apfd.synth.sample import render_sample as render

    meta_path = out_dir / "meta.json"
    fresh = False
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        fresh = meta.get("seed") == seed and meta.get("seconds") == seconds and (out_dir / "video.mp4").is_file()
    if not fresh:
        render(out_dir, seed=seed, seconds=seconds)
    return CatalogEntry(video_id=out_dir.name, video=str(out_dir / "video.mp4"), midi=str(out_dir / "midi.mid"),
                        title=f"Synthetic performance (seed {seed})", composer="apfd.synth", licence="CC0")


@task(name="fetch-inputs", task_run_name="fetch-inputs[{entry.video_id}]", retries=2, retry_delay_seconds=5,
      retry_condition_fn=retry_on_io, persist_result=False)
def fetch_inputs(entry: CatalogEntry, downloads: Path) -> dict[str, Path]:
    """Local paths of the entry's files, downloading URLs into ``downloads/<video_id>/``."""
    fetcher = Downloader(downloads / entry.video_id)
    return {k: fetcher.fetch(v, k) if is_url(v) else Path(v) for k, v in entry.locations().items()}


@task(name="commit-dataset", task_run_name="commit-dataset[{n_videos} videos]", retries=3,
      retry_delay_seconds=2, retry_condition_fn=retry_on_io, persist_result=False)
def commit(root: Path, rows: list[dict], tables: list, metadata: dict, n_videos: int) -> str | None:
    return ds.commit_build(root, rows, tables, metadata)


def extract_key(files: dict[str, Path], entry: CatalogEntry, params: AssignParams,
                corrections: Path | None, frame_step: int = 1, track_every: int | None = None) -> str:
    """What a video's rows depend on (inputs, reviewers' corrections, parameters, models, code)."""
    return fingerprint(files.get("video"), files.get("midi"), files.get("audio"), corrections, entry.offset,
                       params, frame_step, tracker_params(track_every), model_sha256s(), code_version())


def corrections_file(video_id: str) -> Path | None:
    """A reviewer's corrections for the video (``apfd review`` page), merged as status 'human'."""
    path = settings().corrections_dir / f"{video_id}.json"
    return path if path.is_file() else None


def video_notes(out_dir: Path, corrections: Path | None):
    table = read_notes(out_dir / "notes.parquet")
    if corrections is None:
        return table
    from apfd.review import apply_corrections, load_corrections

    return apply_corrections(table, load_corrections(corrections))


def _reason(exc: BaseException) -> str:
    if isinstance(exc, ApfdError):
        return str(exc)
    first = (str(exc).splitlines() or [""])[0]
    return f"{type(exc).__name__}: {first}"[:500]


def _sha(path: Path | None) -> str | None:
    return file_sha256(path) if path is not None and path.is_file() else None


def gather_entries(catalog: Path | None, inbox: Path | None, work_dir: Path) -> list[CatalogEntry]:
    entries = load_catalog(Path(catalog), roots=[Path(inbox)] if inbox else None) if catalog else []
    if inbox:
        entries = merge_sources(entries, scan_inbox(Path(inbox)))
    if catalog is None and inbox is None:
        entries = [render_sample(work_dir / "samples" / f"sample-{SAMPLE_SEED}", SAMPLE_SEED, SAMPLE_SECONDS)]
    return entries


@task(name="extract-video", task_run_name="extract-video[{entry.video_id}]", cache_policy=NO_CACHE,
      persist_result=False)
def extract_video(entry: CatalogEntry, work_dir: Path, mode: str, held: tuple[str, str] | None,
                  corrections: Path | None, frame_step: int = 1, track_every: int | None = None) -> dict:
    """One video's whole unit of work, submitted to the build's task runner (a thread or a Dask worker).

    Fetches the inputs, skips the video when its ``extract_key`` is what the dataset holds, else
    runs the stage tasks (each cached on content) as nested task runs. Returns ``{"row": the
    videos-table row, "notes": its notes table or None, "recomputed": bool}``; a failure becomes a
    ``failed`` row with its reason, never an exception, so one video never stops the others.
    """
    log = get_run_logger()
    out_dir = work_dir / "videos" / entry.video_id
    key = None
    try:
        files = fetch_inputs(entry, work_dir / "downloads")
        key = extract_key(files, entry, AssignParams(mode=mode), corrections, frame_step, track_every)
        if held == (key, "ok"):
            log.info("%s: unchanged since the last commit, not recomputed", entry.video_id)
            return {"row": {"video_id": entry.video_id, "extract_key": key, "status": "ok"},  # kept as is
                    "notes": None, "recomputed": False}
        # each stage's cache record is written as soon as the stage ends (EAGER), as it is in the
        # extract flow, not only when this whole task ends: a crash or a failing later stage keeps them
        with transaction(commit_mode=CommitMode.EAGER):
            run_stages(video=files["video"], midi=files["midi"], out_dir=out_dir, video_id=entry.video_id,
                       audio=files.get("audio"), offset=entry.offset, mode=mode, frame_step=frame_step,
                       track_every=track_every)
        table = video_notes(out_dir, corrections)
        meta = read_video_meta(out_dir / "video.json")
        row = ds.video_row(meta, video_id=entry.video_id, extract_key=key,
                           video_sha256=_sha(files.get("video")), midi_sha256=_sha(files.get("midi")),
                           catalog=entry.model_dump())
        log.info("%s: %d notes extracted", entry.video_id, meta.n_notes)
        return {"row": row, "notes": table, "recomputed": True}
    except Exception as exc:  # one video's failure never stops the build
        log.error("%s failed: %s", entry.video_id, _reason(exc))
        return {"row": failed_row(entry, key, exc), "notes": None, "recomputed": True}


def failed_row(entry: CatalogEntry, key: str | None, exc: BaseException) -> dict:
    return ds.video_row(None, video_id=entry.video_id, extract_key=key or "", video_sha256=None,
                        midi_sha256=None, reason=_reason(exc), catalog=entry.model_dump())


@flow(name="build-dataset", flow_run_name="build-dataset", task_runner=FromSettings())
def build_dataset(catalog: Path | None = None, dataset: Path | None = None, work: Path | None = None,
                  mode: str = "improved", inbox: Path | None = None, frame_step: int = 1,
                  track_every: int | None = None) -> dict:
    """Build (or refresh) the dataset; returns its location, version and counts.

    Each video is one ``extract-video`` task submitted to the flow's task runner (threads, or
    Dask: ``APFD_TASK_RUNNER`` / ``APFD_DASK_ADDRESS``), so videos run side by side. Videos
    whose inputs, parameters, models and code are unchanged since the dataset's last commit
    are not extracted again; if nothing changed, nothing is committed.
    """
    from prefect.context import FlowRunContext

    AssignParams(mode=mode)  # fail the run at once on a bad mode or tracker step, before any video
    tracker_params(track_every)
    log = get_run_logger()
    s = settings()
    root = Path(dataset) if dataset else s.dataset_dir
    work_dir = Path(work) if work else s.work_dir
    held = ds.current_keys(root)
    entries = gather_entries(catalog, inbox, work_dir)
    ctx = FlowRunContext.get()
    log.info("%d videos on %s", len(entries), describe(ctx.task_runner) if ctx else "?")
    futures = [extract_video.submit(entry, work_dir, mode, held.get(entry.video_id),
                                    corrections_file(entry.video_id), frame_step, track_every)
               for entry in entries]
    rows, tables, recomputed = [], [], []
    for entry, future in zip(entries, futures):  # catalog order
        try:
            out = future.result()
        except Exception as exc:  # the unit itself was lost (a worker died, a result did not arrive)
            log.error("%s failed: %s", entry.video_id, _reason(exc))
            out = {"row": failed_row(entry, None, exc), "notes": None, "recomputed": True}
        rows.append(out["row"])
        if out["notes"] is not None:
            tables.append(out["notes"])
        if out["recomputed"]:
            recomputed.append(entry.video_id)
    metadata = {"flow_run_id": str(flow_run.get_id() or ""), "code_version": code_version(),
                "apfd_version": apfd.__version__, "models": model_sha256s()}
    name = commit(root, rows, tables, metadata, len(rows))
    info = ds.info(root)
    if name is None:
        log.info("nothing changed: dataset stays at version %s (Delta %s)", info.name, info.version)
    else:
        log.info("committed dataset version %s (Delta %s)", name, info.version)
    summary = {"location": str(info.location.resolve()), "version": info.version, "name": info.name,
               "committed": name is not None, "n_notes": info.n_notes, "n_videos": info.n_videos,
               "n_failed": info.n_failed, "recomputed": recomputed}
    create_table_artifact(key="apfd-build-videos", description="videos of this build", table=[
        {"video_id": r["video_id"], "status": r["status"], "notes": r.get("n_notes"),
         "offset_s": r.get("midi_to_video_offset_s"), "alignment": r.get("alignment_method"),
         "mean_log_confidence": r.get("mean_log_confidence"), "reason": r.get("reason"),
         "recomputed": "fps" in r} for r in rows])
    create_markdown_artifact(key="apfd-dataset", description="APFD dataset after this build", markdown=(
        f"# APFD dataset {info.name}\n\n| | |\n|---|---|\n| location | `{summary['location']}` |\n"
        f"| Delta version | {info.version} |\n| new commit | {'yes' if name else 'no (nothing changed)'} |\n"
        f"| videos | {info.n_videos} ({info.n_failed} failed) |\n| notes | {info.n_notes} |\n"))
    return summary
