"""Commands on the dataset: build, refresh, versions, export."""

from __future__ import annotations

import json
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from apfd.cli.common import (DatasetOption, FrameStep, ModeOption, ModelFrames, Quiet, TrackEvery, Verbose, err,
                             examples, one_line_errors, out)

app = typer.Typer()

CatalogOption = Annotated[Optional[Path], typer.Option(
    envvar="APFD_CATALOG", help="catalog YAML; default: ./catalog.yaml or APFD_HOME/catalog.yaml when it exists, "
                                "else the built-in sample (build) or the inbox alone (refresh)")]


@app.command(epilog=examples("apfd build", "apfd build --catalog videos/catalog.yaml -v"))
@one_line_errors
def build(catalog: CatalogOption = None, dataset: DatasetOption = None, mode: ModeOption = "improved",
          frame_step: FrameStep = 1, track_every: TrackEvery = None, model_frames: ModelFrames = None,
          quiet: Quiet = False, verbose: Verbose = False,
          prune: Annotated[bool, typer.Option("--prune", help="take the dataset's videos that the catalog no longer "
                                                          "lists out of it, in a new version")] = False) -> None:
    """Extract every new or changed catalog video and commit the Delta tables once (or not at all)."""
    from apfd.config import settings

    if catalog is None and settings().catalog_file.is_file():
        catalog = settings().catalog_file
    with _stops_cleanly():
        _run_build("build", catalog, None, dataset, mode, frame_step, track_every, model_frames,
                   _verbosity(quiet, verbose), prune=prune)


@app.command(epilog=examples("apfd refresh", "cp take1.mp4 take1.mid data/inbox/ && apfd refresh --quiet"))
@one_line_errors
def refresh(catalog: CatalogOption = None,
            inbox: Annotated[Optional[Path], typer.Option(
                envvar="APFD_INBOX", help="folder where NAME.mp4 + NAME.mid register video NAME "
                                          "(default: APFD_HOME/data/inbox)")] = None,
            dataset: DatasetOption = None, mode: ModeOption = "improved", frame_step: FrameStep = 1,
            track_every: TrackEvery = None, model_frames: ModelFrames = None, quiet: Quiet = False,
            verbose: Verbose = False) -> None:
    """Extract new or changed videos of the catalog and the inbox; one commit, or none."""
    from apfd.dataset.plan import refresh_sources

    with _stops_cleanly():
        catalog, inbox = refresh_sources(catalog, inbox)
        _run_build("refresh", catalog, inbox, dataset, mode, frame_step, track_every, model_frames,
                   _verbosity(quiet, verbose))


def _verbosity(quiet: bool, verbose: bool) -> int:
    return -1 if quiet else (1 if verbose else 0)


@contextmanager
def _stops_cleanly():
    """SIGTERM / SIGINT during a build or refresh (``apfd.stop``): the extractions stop at their next
    frame, nothing is committed, the temporary Prefect server is stopped, one line and exit 128 + signal;
    a second signal exits at once."""
    from apfd import stop
    from apfd.tasks.server import deliver_queued_to_server, stop_temporary_servers

    stop.reset()
    stop.at_exit(stop_temporary_servers)
    try:
        with stop.on_signals():
            yield
    except stop.Stopped:
        deliver_queued_to_server()  # else the exit waits a minute on log records sent to a stopped server
        stop_temporary_servers()
        raise


@contextmanager
def _said(quiet: bool):
    """The ``apfd`` logger's warnings while the build is planned, printed on stderr (no Prefect yet)."""
    import logging

    class Say(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if not quiet:
                err.print(record.getMessage(), style="yellow", highlight=False, markup=False)

    log = logging.getLogger("apfd")
    handler, propagate = Say(level=logging.WARNING), log.propagate
    log.addHandler(handler)
    log.propagate = False
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.propagate = propagate


def _run_build(kind: str, catalog: Path | None, inbox: Path | None, dataset: Path | None, mode: str,
               frame_step: int, track_every: int | None, model_frames: str | None = None,
               verbosity: int = 0, prune: bool = False) -> None:
    """Decide what needs work first (content hashes, no Prefect); start the flow only if something does."""
    from apfd.config import settings
    from apfd.dataset import tables as ds
    from apfd.dataset.plan import build_summary, gather_entries, plan_build
    from apfd.pipeline.params import PipelineParams

    params = PipelineParams.of(mode, frame_step, track_every, model_frames)  # a bad knob is one line here
    s = settings()
    root = dataset or s.dataset_dir
    with _said(quiet=verbosity < 0):  # the inbox's notes (a video waiting for its MIDI, a name twice)
        entries = gather_entries(catalog, inbox, s.work_dir)
    if kind == "build" and catalog is not None:
        _gone_from_catalog(root, catalog, {e.video_id for e in entries}, prune, verbosity)
    plan = plan_build(entries, ds.current_keys(root), params, inbox)
    if plan.nothing_to_do:
        if verbosity >= 0:
            for entry in plan.entries:
                err.print(f"{entry.video_id}: unchanged since the last commit, not recomputed", highlight=False)
            err.print(f"checked {len(plan.entries)} videos: nothing to do, no Prefect run started", highlight=False)
        _print_summary(build_summary(root, False, []))
        return
    from apfd.config import configure_prefect

    if verbosity >= 0 and plan.todo:
        err.print(f"{len(plan.todo)} of {len(plan.entries)} videos to extract: "
                  f"{', '.join(e.video_id for e in plan.todo)}", highlight=False)
    if verbosity >= 0 and plan.failed:  # the flow logs each one's reason
        err.print(f"{len(plan.failed)} inbox files waited too long for their partner: committing their failed rows "
                  f"({', '.join(r['video_id'] for r in plan.failed)})", highlight=False)
    configure_prefect(verbosity=verbosity)
    from apfd.cli.progress import BuildProgress, no_local_telemetry

    with err.status("starting Prefect", spinner="dots") if verbosity >= 0 and err.is_terminal else nullcontext():
        no_local_telemetry()
        from apfd.flows.build_dataset import build_dataset
        from apfd.flows.refresh import refresh

    flow = refresh if kind == "refresh" else build_dataset
    with BuildProgress(err, [e.video_id for e in plan.entries], quiet=verbosity < 0,
                       verbose=verbosity > 0).attached():
        summary = flow(catalog=catalog, inbox=inbox, dataset=dataset, mode=mode, frame_step=frame_step,
                       track_every=track_every, model_frames=model_frames)
    _print_summary(summary)


def _gone_from_catalog(root: Path, catalog: Path, listed: set[str], prune: bool, verbosity: int) -> None:
    """The dataset's videos the catalog no longer lists: said, or with ``--prune`` taken out."""
    from apfd.dataset import tables as ds

    gone = sorted(set(ds.current_keys(root)) - listed)
    if not gone:
        return
    if prune:
        name, n_notes = ds.remove_videos(root, gone, f"no longer in the catalog {Path(catalog).name}")
        if verbosity >= 0:
            err.print(f"removed {', '.join(gone)} ({n_notes} notes), no longer in {catalog}: version {name}",
                      highlight=False)
    elif verbosity >= 0:
        err.print(f"{len(gone)} videos of the dataset are no longer in {catalog}: {', '.join(gone)} "
                  "(apfd build --prune takes them out in a new version)", style="yellow", highlight=False)


def _print_summary(summary: dict) -> None:
    change = "new version committed" if summary["committed"] else "nothing changed, no new version"
    out.print(f"dataset: {summary['location']}\nversion: {summary['name']} (Delta version {summary['version']}; "
              f"{change})\nnotes: {summary['n_notes']} from {summary['n_videos']} videos "
              f"({summary['n_failed']} failed)", highlight=False)


@app.command(epilog=examples("apfd versions", "apfd versions --json | jq '.[-1].name'"))
@one_line_errors
def versions(dataset: DatasetOption = None,
             as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of a table")] = False) -> None:
    """List the dataset's named versions with their counts (an error when there is no dataset)."""
    from apfd.dataset import tables as ds
    from apfd.config import settings
    from apfd.errors import InputError

    root = dataset or settings().dataset_dir
    builds = ds.versions(root)
    if not builds:
        raise InputError(f"no dataset at {root} (apfd build makes one)")
    if as_json:
        print(json.dumps(builds))
        return
    table = Table("version", "Delta (notes/videos)", "notes", "videos", "committed at (UTC)")
    for b in builds:
        table.add_row(b["name"], f"{b['notes_version']}/{b['videos_version']}", str(b["n_notes"]),
                      str(b["n_videos"]), (b["committed_at"] or "")[:19].replace("T", " "))
    out.print(table)


@app.command("export", epilog=examples("apfd export --out snapshot", "apfd export --version 2026.12.13.2 --out v2"))
@one_line_errors
def export(out_dir: Annotated[Path, typer.Option("--out", help="empty or new folder for the snapshot")],
           version: Annotated[Optional[str], typer.Option(help="version name or Delta version (default: latest)")] = None,
           dataset: DatasetOption = None) -> None:
    """Write a plain Parquet snapshot of a version with a dataset card (README.md and its charts)."""
    from apfd import stop
    from apfd.config import settings
    from apfd.dataset.card import export_version

    with stop.on_signals():  # SIGTERM / SIGINT: the half-written snapshot folder is removed, one line
        r = export_version(dataset or settings().dataset_dir, version, out_dir)
    out.print(f"exported version {r['name']}: {r['n_notes']} notes of {r['n_videos']} videos -> {r['out']}")


@app.command("remove", epilog=examples("apfd remove bach-prelude --reason 'licence withdrawn'",
                                       "apfd remove take-3 take-4 --dataset data/apfd --reason 'bad recording'"))
@one_line_errors
def remove(video_ids: Annotated[list[str], typer.Argument(help="the videos to take out", metavar="VIDEO_ID...")],
           reason: Annotated[str, typer.Option(help="why, kept in the version's commit metadata")],
           dataset: DatasetOption = None, catalog: CatalogOption = None) -> None:
    """Take videos out of the dataset: a new version without their notes and rows (earlier versions keep
    them). Take them out of the catalog and the inbox too, or the next build adds them back."""
    from apfd.config import settings
    from apfd.dataset import tables as ds
    from apfd.dataset.catalog import load_catalog

    s = settings()
    listed = catalog or (s.catalog_file if s.catalog_file.is_file() else None)
    # read before the removal: a catalog that cannot be read fails the command before it changes anything
    still = sorted({e.video_id for e in load_catalog(Path(listed))} & set(video_ids)) if listed else []
    name, n_notes = ds.remove_videos(dataset or s.dataset_dir, list(video_ids), reason)
    out.print(f"removed {', '.join(video_ids)} ({n_notes} notes): version {name}", highlight=False)
    if still:
        err.print(f"{', '.join(still)} still in {listed}: the next build adds them back unless taken out there",
                  style="yellow", highlight=False)
