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


# A cache needs its results written. Said explicitly because, nested in the build's
# extract-video task (persist_result=False), a stage would otherwise inherit "do not persist".
_PERSIST = True


@task(name="read-inputs", task_run_name="read-inputs[{video_id}]", cache_policy=_cache("read-inputs"),
      persist_result=_PERSIST, retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io)
def read_inputs(video_id: str, video: Path, midi: Path) -> tuple[VideoInfo, Notes]:
    return stages.read_inputs(video, midi)


@task(name="keyboard", task_run_name="keyboard[{video_id}]", cache_policy=_cache("keyboard"), persist_result=_PERSIST)
def find_keyboard(video_id: str, info: VideoInfo, notes: Notes, n_frames: int = 24, seed: int = 0) -> KeyboardGeometry:
    return stages.find_keyboard(info, notes, n_frames, seed)


@task(name="hands", task_run_name="hands[{video_id}]", cache_policy=_cache("hands"), persist_result=_PERSIST)
def track_hands(video_id: str, info: VideoInfo, keyboard: KeyboardGeometry, frame_step: int = 1,
                tracker=None):
    """Hand tracking, with a progress artifact the UI shows while frames are processed."""
    from prefect.artifacts import create_progress_artifact, update_progress_artifact

    artifact = create_progress_artifact(0.0, description=f"hand tracking of {video_id}: share of frames done")
    every = max(1, info.n_frames // 50)
    last = [0]

    def progress(stage: str, done: int, total: int) -> None:
        if done - last[0] >= every or done >= total:
            last[0] = done
            update_progress_artifact(artifact, 100.0 * done / max(total, 1))

    return stages.track_hands(info, keyboard, progress, frame_step, tracker)


@task(name="align", task_run_name="align[{video_id}]", cache_policy=_cache("align"), persist_result=_PERSIST)
def align(video_id: str, info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry, landmarks: np.ndarray,
          offset: float | None, audio: Path | None, params: AssignParams):
    return stages.align(info, notes, keyboard, landmarks, offset, audio, params)


@task(name="assign-fingers", task_run_name="assign-fingers[{video_id}]", cache_policy=_cache("assign", label_only=False),
      persist_result=_PERSIST)
def assign(video_id: str, info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry, landmarks: np.ndarray,
           offset: float, params: AssignParams) -> stages.Assignment:
    return stages.assign(video_id, info, notes, keyboard, landmarks, offset, params)


@task(name="write-outputs", task_run_name="write-outputs[{video_id}]", retries=2, retry_delay_seconds=1,
      retry_condition_fn=retry_on_io, persist_result=False)
def write_outputs(video_id: str, out_dir: Path, assignment: stages.Assignment, meta, track=None) -> Path:
    stages.write_outputs(out_dir, assignment.table, meta, track)
    return Path(out_dir)
