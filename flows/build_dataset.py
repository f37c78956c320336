"""Flow: extract every new or changed video of a catalog (and inbox), then commit the
dataset's Delta tables once."""

from __future__ import annotations

import os
from pathlib import Path

from prefect import flow, get_run_logger, task
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE
from prefect.runtime import flow_run
from prefect.states import Failed
from prefect.transactions import CommitMode, transaction

import apfd
from apfd import stop
from apfd.config import settings
from apfd.dataset import tables as ds
from apfd.dataset.catalog import CatalogEntry, allowed_roots
from apfd.paths import check_inside
from apfd.dataset.fetch import Downloader, is_url
from apfd.errors import ApfdError, InputError
from apfd.tasks.parameters import checked
from apfd.dataset.plan import (build_summary, check_transcription, corrections_file, extract_key, failed_row,
                               gather_entries, kept_row,
                               plan_build, reason, sha256_or_none, with_corrections)
from apfd.fingerprint import code_version
from apfd.flows.extract import run_video
from apfd.models import model_sha256s
from apfd.pipeline.params import PipelineParams, VideoInputs
from apfd.tasks.cache import retry_on_io
from apfd.tasks.runners import FromSettings, describe
from apfd.tasks.server import guard_temporary_server
from apfd.video import content_sha256

if not os.environ.get("PREFECT_API_URL"):  # a run here starts Prefect's temporary server: it dies with us
    guard_temporary_server()  # (with a running server there is none, and its modules are not imported)


@task(name="fetch-inputs", task_run_name="fetch-inputs[{entry.video_id}]", retries=2, retry_delay_seconds=5,
      retry_condition_fn=retry_on_io, persist_result=False)
def fetch_inputs(entry: CatalogEntry, downloads: Path, roots: list[Path] | None = None) -> dict[str, Path]:
    """Local paths of the entry's files, downloading URLs into ``downloads/<video_id>/``; every path,
    downloaded or not, resolved and checked against the allowed ``roots`` (and the downloads folder)."""
    fetcher = Downloader(downloads / entry.video_id, roots=roots)
    files = {k: fetcher.fetch(v, k) if is_url(v) else Path(v) for k, v in entry.locations().items()}
    if roots is None:
        return files
    allowed = [*roots, downloads / entry.video_id]
    return {k: check_inside(p, allowed) for k, p in files.items()}


def _snapshot(files: dict[str, Path], corrections: Path | None) -> dict[Path, str]:
    """The sha256 of every file a video's rows depend on, taken once before its extraction."""
    paths = [*files.values(), *([corrections] if corrections is not None else [])]
    return {p: content_sha256(p) for p in paths if p.is_file()}


def _check_snapshot(snapshot: dict[Path, str]) -> None:
    """InputError when a file changed while the video was extracted: its rows and caches would mix contents."""
    for p, digest in snapshot.items():
        if not p.is_file() or content_sha256(p) != digest:
            raise InputError(f"{p} changed while the build read it: not committed, rerun the build")


@task(name="commit-dataset", task_run_name="commit-dataset[{n_videos} videos]", retries=3,
      retry_delay_seconds=2, retry_condition_fn=retry_on_io, persist_result=False)
def commit(root: Path, rows: list[dict], tables: list, metadata: dict, n_videos: int) -> str | None:
    return ds.commit_build(root, rows, tables, metadata)


@task(name="process-video", task_run_name="process-video[{entry.video_id}]", cache_policy=NO_CACHE,
      persist_result=False)
def process_video(entry: CatalogEntry, work_dir: Path, params: PipelineParams, held: tuple[str, str] | None,
                  corrections: Path | None, roots: list[Path] | None = None) -> dict:
    """One video's whole unit of work, submitted to the build's task runner (a thread or a Dask worker).

    Fetches the inputs, skips the video when its ``extract_key`` is what the dataset holds, else
    runs the stage tasks (each cached on content) as nested task runs. Returns ``{"row": the
    videos-table row, "notes": its notes table or None, "recomputed": bool}``; a failure becomes a
    ``failed`` row with its reason, never an exception, so one video never stops the others.
    """
    log = get_run_logger()
    key = None
    try:
        stop.check()
        files = fetch_inputs(entry, work_dir / "downloads", roots)
        snapshot = _snapshot(files, corrections)  # hashed once; checked again after the extraction
        key = extract_key(files, entry, params, corrections)
        if held == (key, "ok"):
            log.info("%s: unchanged since the last commit, not recomputed", entry.video_id)
            return {"row": kept_row(entry.video_id, key), "notes": None, "recomputed": False}
        check_transcription(entry)
        inputs = VideoInputs(entry.video_id, files["video"], files.get("midi"), files.get("audio"), entry.offset)
        # each stage's cache record is written as soon as the stage ends (EAGER), as it is in the
        # extract flow, not only when this whole task ends: a crash or a failing later stage keeps them
        with transaction(commit_mode=CommitMode.EAGER):
            result = run_video(inputs, params, work_dir / "videos" / entry.video_id)
        _check_snapshot(snapshot)
        row = ds.video_row(result.meta, video_id=entry.video_id, extract_key=key,
                           video_sha256=sha256_or_none(files.get("video")),
                           midi_sha256=sha256_or_none(files.get("midi")), catalog=entry.model_dump())
        log.info("%s: %d notes extracted", entry.video_id, result.meta.n_notes)
        return {"row": row, "notes": with_corrections(result.table, corrections), "recomputed": True}
    except stop.Stopped:
        raise  # the build stops: no row for this video, nothing committed
    except Exception as exc:  # one video's failure never stops the build
        log.error("%s failed: %s", entry.video_id, reason(exc))
        return {"row": failed_row(entry, key, exc), "notes": None, "recomputed": True}


def now_name(kind: str):
    """A run name that says when (the UI lists many runs of one flow: ``refresh-2026-12-24-093000``)."""
    import datetime as dt

    return lambda: f"{kind}-{dt.datetime.now().strftime('%Y-%m-%d-%H%M%S')}"


@flow(name="build-dataset", flow_run_name=now_name("build"), task_runner=FromSettings())
def build_dataset(catalog: Path | None = None, dataset: Path | None = None, work: Path | None = None,
                  mode: str = "improved", inbox: Path | None = None, frame_step: int = 1,
                  track_every: int | None = None, model_frames: str | None = None) -> dict:
    """Build (or refresh) the dataset; returns its location, version and counts.

    ``mode``, ``frame_step``, ``track_every`` and ``model_frames`` are ``apfd build``'s options of
    the same names. Each video is one ``extract-video`` task submitted to the flow's task runner
    (threads, or Dask: ``APFD_TASK_RUNNER`` / ``APFD_DASK_ADDRESS``), so videos run side by side. Videos
    whose inputs, parameters, models and code are unchanged since the dataset's last commit
    are not extracted again; if nothing changed, nothing is committed.
    """
    # SIGTERM / SIGINT: the running extractions stop at their next frame, nothing is committed, and the
    # run ends Failed with one line (under `apfd build`) or through Prefect's own bridge (a worker's cancel)
    with stop.on_signals(chain=not stop.owned_by_cli()):
        try:
            catalog, dataset, work, inbox = checked(catalog=catalog, dataset=dataset, work=work, inbox=inbox)
            return _build(catalog, dataset, work, mode, inbox, frame_step, track_every, model_frames)
        except ApfdError as exc:  # one line in the log and on the command line, no traceback
            get_run_logger().error("%s", exc)
            return Failed(message=str(exc), data=exc)


def _build(catalog: Path | None, dataset: Path | None, work: Path | None, mode: str, inbox: Path | None,
           frame_step: int, track_every: int | None, model_frames: str | None) -> dict:
    from prefect.context import FlowRunContext

    # a bad knob fails the run before any video
    params = PipelineParams.of(mode, frame_step, track_every, model_frames)
    log = get_run_logger()
    s = settings()
    root = Path(dataset) if dataset else s.dataset_dir
    work_dir = Path(work) if work else s.work_dir
    held = ds.current_keys(root)
    entries = gather_entries(catalog, inbox, work_dir)
    roots = [*allowed_roots(catalog, inbox), work_dir / "samples"]
    ctx = FlowRunContext.get()
    log.info("%d videos on %s", len(entries), describe(ctx.task_runner) if ctx else "?")
    # local videos whose extract_key is what the dataset holds need no task at all (URLs are fetched
    # and checked in their task)
    plan = plan_build(entries, held, params, inbox)
    futures = {entry.video_id: process_video.submit(entry, work_dir, params, held.get(entry.video_id),
                                                    corrections_file(entry.video_id), roots)
               for entry in plan.todo}
    rows, tables, recomputed = [], [], []
    for entry in entries:  # catalog order
        if entry.video_id in plan.unchanged:
            log.info("%s: unchanged since the last commit, not recomputed", entry.video_id)
            rows.append(kept_row(entry.video_id, held[entry.video_id][0]))
            continue
        try:
            out = futures[entry.video_id].result()
        except stop.Stopped:
            raise
        except Exception as exc:  # the unit itself was lost (a worker died, a result did not arrive)
            log.error("%s failed: %s", entry.video_id, reason(exc))
            out = {"row": failed_row(entry, None, exc), "notes": None, "recomputed": True}
        rows.append(out["row"])
        if out["notes"] is not None:
            tables.append(out["notes"])
        if out["recomputed"]:
            recomputed.append(entry.video_id)
    for row in plan.failed:  # inbox files that waited too long for their partner
        log.error("%s failed: %s", row["video_id"], row["reason"])
        rows.append(row)
    metadata = {"flow_run_id": str(flow_run.get_id() or ""), "code_version": code_version(),
                "apfd_version": apfd.__version__, "models": model_sha256s()}
    stop.check()  # a signal before the commit: nothing committed
    with stop.shielded():  # a signal during the commit waits for it to end: never half committed
        name = commit(root, rows, tables, metadata, len(rows))
    if stop.requested():
        raise stop.Stopped(f"stopped by a signal after the commit of version {name or '(none)'}")
    summary = build_summary(root, name is not None, recomputed)
    summary["failed"] = {r["video_id"]: r["reason"] for r in rows if r["status"] == "failed"}
    if name is None:
        log.info("nothing changed: dataset stays at version %s (Delta %s)", summary["name"], summary["version"])
    else:
        log.info("committed dataset version %s (Delta %s)", name, summary["version"])
    create_table_artifact(key="apfd-build-videos", description="videos of this build", table=[
        {"video_id": r["video_id"], "status": r["status"], "notes": r.get("n_notes"),
         "offset_s": r.get("midi_to_video_offset_s"), "alignment": r.get("alignment_method"),
         "mean_log_confidence": r.get("mean_log_confidence"), "reason": r.get("reason"),
         "recomputed": "fps" in r} for r in rows])
    create_markdown_artifact(key="apfd-dataset", description="APFD dataset after this build", markdown=(
        f"# APFD dataset {summary['name']}\n\n| | |\n|---|---|\n| location | `{summary['location']}` |\n"
        f"| Delta version | {summary['version']} |\n| new commit | {'yes' if name else 'no (nothing changed)'} |\n"
        f"| videos | {summary['n_videos']} ({summary['n_failed']} failed) |\n| notes | {summary['n_notes']} |\n"))
    return summary
