"""Run :data:`apfd.pipeline.stages.STAGES` over one video, then describe and write its results.

The runner is a parameter: the CLI calls each stage's function directly; the flows pass one that
runs it as the stage's cached Prefect task. Either way the values pass in memory from stage to
stage and the results folder is written once, at the end.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apfd.contract import VideoMeta
from apfd.pipeline.params import PipelineParams, VideoInputs
from apfd.pipeline import stages as pipeline
from apfd.pipeline.stages import Assignment, Progress, Stage

#: run_stage(stage, video_id, values, progress) -> the stage's output
StageRunner = Callable[[Stage, str, dict[str, Any], "Progress | None"], Any]


def call_stage(stage: Stage, video_id: str, values: dict[str, Any], progress: Progress | None = None) -> Any:
    """The plain runner: the stage's function, in this process."""
    return stage.fn(**values, **({"progress": progress} if stage.progress else {}))


@dataclass
class VideoResult:
    """One extraction, in memory: what the results folder and the dataset get."""

    meta: VideoMeta
    assignment: Assignment
    track: Any  # HandTrack

    @property
    def table(self):
        return self.assignment.table


def initial_values(inputs: VideoInputs, params: PipelineParams) -> dict[str, Any]:
    """The values the first stage can read: the inputs' and the parameters' fields."""
    return {f.name: getattr(obj, f.name) for obj in (inputs, params) for f in dataclasses.fields(obj)}


def run_pipeline(inputs: VideoInputs, params: PipelineParams = PipelineParams(), *,
                 run_stage: StageRunner = call_stage, progress: Progress | None = None) -> VideoResult:
    """Every stage in order; returns the results (nothing is written)."""
    from apfd.memory import map_large_buffers
    from apfd.models import model_sha256s

    map_large_buffers()
    values = initial_values(inputs, params)
    timings: dict[str, float] = {}
    for stage in pipeline.STAGES:  # read at call time, so a test can wrap a stage
        t0 = time.perf_counter()
        out = run_stage(stage, inputs.video_id, {name: values[name] for name in stage.reads}, progress)
        timings[stage.name] = time.perf_counter() - t0
        values.update(zip(stage.adds, out if len(stage.adds) > 1 else (out,)))
    track = values["track"]
    timings.update({f"hands.{k}": v for k, v in track.timings.items()})
    meta = describe_video(values, params, model_sha256s(), timings)
    return VideoResult(meta, values["assignment"], track)


def hands_summary(track, frame_step: int = 1) -> dict:
    """``video.json``'s ``hands``: how often each hand was found, how many crops the landmark model
    ran on, on what share of the frames it ran and on what share of the (frame, hand) pairs it
    looked for a hand (the rest were interpolated)."""
    seen = track.seen()  # [frames, 2]
    n = max(len(seen), 1)
    looked = track.raw.ran.sum() if track.raw is not None else 2 * track.frame_seen.sum()
    return {
        "frame_step": int(frame_step),
        **track.sampling,
        "landmark_crops": int(track.crops),
        "model_frame_share": round(float(track.frame_seen.sum() / n), 4),
        "model_hand_share": round(float(looked / (2 * n)), 4),
        "left_seen_share": round(float(seen[:, 0].sum() / n), 4),
        "right_seen_share": round(float(seen[:, 1].sum() / n), 4),
        "both_seen_share": round(float(seen.all(axis=1).sum() / n), 4),
    }


def describe_video(values: dict[str, Any], params: PipelineParams, models: dict[str, str],
                   timings: dict[str, float]) -> VideoMeta:
    """``video.json`` from the stages' values."""
    info, al, result = values["info"], values["alignment"], values["assignment"]
    transcription = values.get("transcription")
    return VideoMeta(
        video_id=values["video_id"],
        fps=info.fps,
        n_frames=info.n_frames,
        width=info.width,
        height=info.height,
        midi_to_video_offset_s=round(al.offset, 4),
        alignment_method=al.method,
        alignment={**al.to_json(), "pairing": values["pairing"].to_json()},
        keyboard=values["keyboard"].to_json(),
        n_notes=len(values["notes"]),
        piece_confidence=result.piece_confidence,
        mean_log_confidence=result.mean_log_confidence,
        models=models,
        timings_s={k: round(v, 3) for k, v in timings.items()},
        hands=hands_summary(values["track"], params.frame_step),
        assignment={**dataclasses.asdict(params.assign), "calibration": result.calibration,
                    "unsure": result.unsure},
        source_video=str(Path(values["video"]).resolve()),  # so `apfd overlay DIR` / `review DIR` find it
        midi_source="recorded" if transcription is None else "transcribed",
        transcription=None if transcription is None else transcription.info,
    )


def extract_video(inputs: VideoInputs, out_dir: Path, params: PipelineParams = PipelineParams(), *,
                  progress: Progress | None = None) -> VideoMeta:
    """``apfd extract``: run the pipeline in this process and write the results folder."""
    from apfd.results import write_results

    result = run_pipeline(inputs, params, progress=progress)
    write_results(out_dir, result.table, result.meta, result.track)
    return result.meta
