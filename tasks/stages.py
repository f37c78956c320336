"""Prefect tasks: one per stage of one video, thin wrappers over ``apfd.extract``.

Each is cached on content (``ContentCache``), named after its video, and
retried only on I/O errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from prefect import task

from apfd import extract as stages
from apfd.assign import AssignParams
from apfd.keys import KeyboardGeometry
from apfd.midi import Notes
from apfd.video import VideoInfo
from tasks.cache import ContentCache, retry_on_io

# video_id only labels these stages' runs: the same content under another id reuses the result
_LABEL = ("video_id",)


def _cache(stage: str, label_only: bool = True) -> ContentCache:
    return ContentCache(stage=stage, ignore=_LABEL if label_only else ())


@task(name="read-inputs", task_run_name="read-inputs[{video_id}]", cache_policy=_cache("read-inputs"),
      retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io)
def read_inputs(video_id: str, video: Path, midi: Path) -> tuple[VideoInfo, Notes]:
    return stages.read_inputs(video, midi)


@task(name="keyboard", task_run_name="keyboard[{video_id}]", cache_policy=_cache("keyboard"))
def find_keyboard(video_id: str, info: VideoInfo, notes: Notes, n_frames: int = 24, seed: int = 0) -> KeyboardGeometry:
    return stages.find_keyboard(info, notes, n_frames, seed)


@task(name="hands", task_run_name="hands[{video_id}]", cache_policy=_cache("hands"))
def track_hands(video_id: str, info: VideoInfo, keyboard: KeyboardGeometry):
    """Hand tracking, with a progress artifact the UI shows while frames are processed."""
    from prefect.artifacts import create_progress_artifact, update_progress_artifact

    artifact = create_progress_artifact(0.0, description=f"hand tracking of {video_id}: share of frames done")
    step = max(1, info.n_frames // 50)

    def progress(stage: str, done: int, total: int) -> None:
        if done % step == 0 or done == total:
            update_progress_artifact(artifact, 100.0 * done / max(total, 1))

    return stages.track_hands(info, keyboard, progress)


@task(name="align", task_run_name="align[{video_id}]", cache_policy=_cache("align"))
def align(video_id: str, info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry, landmarks: np.ndarray,
          offset: float | None, audio: Path | None, params: AssignParams):
    return stages.align(info, notes, keyboard, landmarks, offset, audio, params)


@task(name="assign-fingers", task_run_name="assign-fingers[{video_id}]", cache_policy=_cache("assign", label_only=False))
def assign(video_id: str, info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry, landmarks: np.ndarray,
           offset: float, params: AssignParams) -> stages.Assignment:
    return stages.assign(video_id, info, notes, keyboard, landmarks, offset, params)


@task(name="write-outputs", task_run_name="write-outputs[{video_id}]", retries=2, retry_delay_seconds=1,
      retry_condition_fn=retry_on_io, persist_result=False)
def write_outputs(video_id: str, out_dir: Path, assignment: stages.Assignment, meta, track=None) -> Path:
    stages.write_outputs(out_dir, assignment.table, meta, track)
    return Path(out_dir)
