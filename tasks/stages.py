"""The pipeline's stages as Prefect tasks: one generic wrapper, one task per cached stage.

Each task is named after its stage and its run after the video (``hands[bach-prelude]``), is
cached on content (``ContentCache``: the values it reads, hashed, plus models and code; the
video id only labels the run unless the stage reads it), and is retried only where the stage
does I/O, and only on I/O errors. A stage whose input file changed while it ran (its bytes
re-hashed after it, against the video's hash taken once by ``read-inputs``) fails instead of
caching a result under a key of other content; a stop request (``apfd.stop``) ends it first.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

from prefect import Task, task

from apfd import stop
from apfd.errors import InputError
from apfd.pipeline.stages import Progress, Stage
from apfd.video import VideoInfo, content_sha256
from apfd.tasks.cache import ContentCache, retry_on_io


def _hands_progress(video_id: str, stage_name: str = "hands") -> Progress:
    """A progress artifact the UI shows while a video's frames (or its sound) are processed."""
    from prefect.artifacts import create_progress_artifact, update_progress_artifact

    what = "transcription" if stage_name == "transcribe" else "hand tracking"
    unit = "seconds of sound" if stage_name == "transcribe" else "frames"
    artifact = create_progress_artifact(0.0, description=f"{what} of {video_id}: share of {unit} done")
    last = [0]

    def progress(stage: str, done: int, total: int) -> None:
        if done - last[0] >= max(1, total // 50) or done >= total:
            last[0] = done
            update_progress_artifact(artifact, 100.0 * done / max(total, 1))

    return progress


def _files_read(values: dict[str, Any]) -> dict[Path, str]:
    """The files a stage reads and the content it must find there: a probed video's ``sha256`` (hashed
    once, by ``read-inputs``), other files' hashed now. The cache key was computed from the same content."""
    out: dict[Path, str] = {}
    for v in values.values():
        if isinstance(v, VideoInfo) and v.sha256 is not None:
            out[Path(v.path)] = v.sha256
        elif isinstance(v, Path) and v.is_file():
            out[v] = content_sha256(v)
    return out


def _unchanged(stage: str, reference: dict[Path, str], out: Any) -> None:
    """InputError when a file the stage read changed under it (or differs from what was probed)."""
    outputs = out if isinstance(out, tuple) else (out,)
    for info in (o for o in outputs if isinstance(o, VideoInfo) and o.sha256 is not None):
        if reference.setdefault(Path(info.path), info.sha256) != info.sha256:
            raise InputError(f"{info.path} changed while stage {stage} read it: its result is not cached")
    for path, digest in reference.items():
        if not path.is_file() or content_sha256(path) != digest:
            raise InputError(f"{path} changed while stage {stage} read it: its result is not cached")


@cache
def stage_task(stage: Stage) -> Task:
    """The cached task of ``stage``: ``task(video_id=..., values={name: value})``."""
    ignore = () if "video_id" in stage.reads else ("video_id",)

    def run(video_id: str, values: dict[str, Any]) -> Any:
        stop.check()
        extra = {"progress": _hands_progress(video_id, stage.name)} if stage.progress else {}
        reference = _files_read(values)
        out = stage.fn(**values, **extra)
        _unchanged(stage.name, reference, out)  # else the task fails: its result is never cached
        return out

    run.__name__ = run.__qualname__ = stage.fn.__name__
    run.__doc__ = stage.fn.__doc__
    retries = {"retries": 2, "retry_delay_seconds": 1, "retry_condition_fn": retry_on_io} if stage.io else {}
    # persist_result: a cache needs its results written; said explicitly because, nested in the
    # build's per-video task (persist_result=False), a stage would otherwise inherit "do not persist"
    return task(run, name=stage.name, task_run_name=f"{stage.name}[{{video_id}}]",
                cache_policy=ContentCache(stage=stage.name, ignore=ignore), persist_result=True, **retries)


def run_stage_task(stage: Stage, video_id: str, values: dict[str, Any], progress: Progress | None = None) -> Any:
    """``apfd.pipeline.run``'s runner for the flows: cached stages as tasks, the rest in line."""
    if not stage.cached:
        return stage.fn(**values)
    return stage_task(stage)(video_id=video_id, values=values)
