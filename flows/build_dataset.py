"""Flow: extract every video of a catalog, then commit the dataset's Delta tables once."""

from __future__ import annotations

from pathlib import Path

from prefect import flow, get_run_logger, task
from prefect.artifacts import create_markdown_artifact
from prefect.runtime import flow_run

import apfd
from apfd import dataset as ds
from apfd.assign import AssignParams
from apfd.catalog import CatalogEntry, load_catalog
from apfd.config import settings
from apfd.contract import read_notes, read_video_meta
from apfd.errors import ApfdError
from apfd.fingerprint import code_version, file_sha256, fingerprint
from apfd.models import model_sha256s
from flows.extract import extract
from tasks.cache import retry_on_io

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
    return CatalogEntry(video_id=out_dir.name, video=out_dir / "video.mp4", midi=out_dir / "midi.mid",
                        title=f"Synthetic performance (seed {seed})", composer="apfd.synth", licence="CC0")


@task(name="commit-dataset", task_run_name="commit-dataset[{n_videos} videos]", retries=3,
      retry_delay_seconds=2, retry_condition_fn=retry_on_io, persist_result=False)
def commit(root: Path, rows: list[dict], tables: list, metadata: dict, n_videos: int) -> str | None:
    return ds.commit_build(root, rows, tables, metadata)


def extract_key(entry: CatalogEntry, params: AssignParams) -> str:
    """What a video's rows depend on; unchanged key = unchanged rows."""
    return fingerprint(entry.video, entry.midi, entry.audio, entry.offset, params, model_sha256s(), code_version())


def _reason(exc: BaseException) -> str:
    if isinstance(exc, ApfdError):
        return str(exc)
    first = (str(exc).splitlines() or [""])[0]
    return f"{type(exc).__name__}: {first}"[:500]


@flow(name="build-dataset", flow_run_name="build-dataset")
def build_dataset(catalog: Path | None = None, dataset: Path | None = None, work: Path | None = None,
                  mode: str = "improved") -> dict:
    """Build (or refresh) the dataset; prints and returns its location, version and counts."""
    log = get_run_logger()
    s = settings()
    root = Path(dataset) if dataset else s.dataset_dir
    work_dir = Path(work) if work else s.work_dir
    if catalog:
        entries = load_catalog(Path(catalog))
    else:
        entries = [render_sample(work_dir / "samples" / f"sample-{SAMPLE_SEED}", SAMPLE_SEED, SAMPLE_SECONDS)]
    params = AssignParams(mode=mode)
    held = ds.current_keys(root)
    rows, tables = [], []
    for entry in entries:
        key = extract_key(entry, params)
        out_dir = work_dir / "videos" / entry.video_id
        try:
            extract(video=entry.video, midi=entry.midi, out_dir=out_dir, video_id=entry.video_id,
                    audio=entry.audio, offset=entry.offset, mode=mode)
            tables.append(read_notes(out_dir / "notes.parquet"))
            meta = read_video_meta(out_dir / "video.json")
            rows.append(ds.video_row(meta, video_id=entry.video_id, extract_key=key,
                                     video_sha256=file_sha256(entry.video), midi_sha256=file_sha256(entry.midi),
                                     catalog=entry.model_dump()))
            state = "unchanged" if held.get(entry.video_id) == (key, "ok") else "new or changed"
            log.info("%s: %d notes (%s)", entry.video_id, meta.n_notes, state)
        except Exception as exc:  # one video's failure never stops the build
            log.error("%s failed: %s", entry.video_id, _reason(exc))
            rows.append(ds.video_row(None, video_id=entry.video_id, extract_key=key, video_sha256=None,
                                     midi_sha256=None, reason=_reason(exc), catalog=entry.model_dump()))
    metadata = {"flow_run_id": str(flow_run.get_id() or ""), "code_version": code_version(),
                "apfd_version": apfd.__version__, "models": model_sha256s()}
    name = commit(root, rows, tables, metadata, len(rows))
    info = ds.info(root)
    if name is None:
        log.info("nothing changed: dataset stays at version %s (Delta %s); nothing recomputed", info.name, info.version)
    else:
        log.info("committed dataset version %s (Delta %s)", name, info.version)
    summary = {"location": str(info.location.resolve()), "version": info.version, "name": info.name,
               "committed": name is not None, "n_notes": info.n_notes, "n_videos": info.n_videos,
               "n_failed": info.n_failed}
    create_markdown_artifact(key="apfd-dataset", description="APFD dataset after this build", markdown=(
        f"# APFD dataset {info.name}\n\n| | |\n|---|---|\n| location | `{summary['location']}` |\n"
        f"| Delta version | {info.version} |\n| new commit | {'yes' if name else 'no (nothing changed)'} |\n"
        f"| videos | {info.n_videos} ({info.n_failed} failed) |\n| notes | {info.n_notes} |\n"))
    return summary
