"""Flow ``extract``: one video + MIDI -> its results folder, one cached task per stage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from prefect import flow, get_run_logger, task
from prefect.artifacts import create_markdown_artifact

from apfd.outputs.charts import curve_png, data_uri
from apfd.pipeline.params import PipelineParams, VideoInputs
from apfd.pipeline.run import VideoResult, run_pipeline
from apfd.results import write_results
from apfd.tasks.cache import retry_on_io
from apfd.tasks.stages import run_stage_task


@task(name="write-outputs", task_run_name="write-outputs[{video_id}]", retries=2, retry_delay_seconds=1,
      retry_condition_fn=retry_on_io, persist_result=False)
def write_outputs(video_id: str, out_dir: Path, result: VideoResult) -> Path:
    write_results(out_dir, result.table, result.meta, result.track)
    return Path(out_dir)


def run_video(inputs: VideoInputs, params: PipelineParams, out_dir: Path) -> VideoResult:
    """The stage tasks of one video in order, its outputs written once, and its Markdown artifact.

    Runs inside a flow (``extract``) or inside a task (the build's ``process-video``, where the
    stages become nested task runs).
    """
    log = get_run_logger()
    result = run_pipeline(inputs, params, run_stage=run_stage_task)
    meta = result.meta
    log.info("%s: %d frames at %.2f fps, %d notes; keyboard of %d keys from pitch %d; offset %.3f s (%s)",
             meta.video_id, meta.n_frames, meta.fps, meta.n_notes, meta.keyboard.n_keys, meta.keyboard.lowest_pitch,
             meta.midi_to_video_offset_s, meta.alignment_method)
    write_outputs(inputs.video_id, Path(out_dir), result)
    create_markdown_artifact(key=f"video-{meta.video_id.lower().replace('_', '-').replace('.', '-')}"[:64],
                             markdown=video_report(result), description=f"APFD extraction of {meta.video_id}")
    return result


@flow(name="extract", flow_run_name="extract-{video_id}", log_prints=False)
def extract(video: Path, midi: Path | None, out_dir: Path, video_id: str | None = None, audio: Path | None = None,
            offset: float | None = None, mode: str = "improved", frame_step: int = 1,
            track_every: int | None = None, model_frames: str | None = None) -> dict:
    """Extract one video into ``out_dir``; returns its ``video.json`` as a dict. A SIGTERM (a worker's
    cancel) stops the stages at their next frame and goes on to Prefect's own bridge (``apfd.stop``)."""
    from apfd import stop
    from apfd.tasks.parameters import checked

    with stop.on_signals(chain=not stop.owned_by_cli()):
        video, midi, audio, out_dir = checked(video=video, midi=midi, audio=audio, out_dir=out_dir)
        inputs = VideoInputs.of(video, midi, video_id=video_id, audio=audio, offset=offset)
        params = PipelineParams.of(mode, frame_step, track_every, model_frames)
        return run_video(inputs, params, Path(out_dir)).meta.model_dump()


CHART_SPAN_S = 3.0  # the alignment chart's reach either side of the offset found


def video_report(result: VideoResult) -> str:
    """Markdown summary for the Prefect UI: what was found and how sure it is."""
    import polars as pl

    meta = result.meta
    df = pl.from_arrow(result.table)
    ok = df.filter(pl.col("status") == "ok")
    counts = ok.group_by("hand", "finger").len().sort("hand", "finger")
    rows = "\n".join(f"| {r['hand']} | {r['finger']} | {r['len']} |" for r in counts.iter_rows(named=True))
    status = df.group_by("status").len().sort("status")
    status_rows = ", ".join(f"{r['status']}: {r['len']}" for r in status.iter_rows(named=True))
    coverage = (ok["confidence"] > 0.5).sum() / max(len(df), 1)
    curve = np.array(meta.alignment.get("curve") or [], dtype=float).reshape(-1, 2)
    near = curve[np.abs(curve[:, 0] - meta.midi_to_video_offset_s) <= CHART_SPAN_S]  # the peak must show
    chart = ""
    if len(near) >= 2:
        png = curve_png(near[:, 0], near[:, 1], f"alignment score per offset (s), +-{CHART_SPAN_S:g} s around the peak",
                        meta.midi_to_video_offset_s)
        chart = f"\n![alignment curve]({data_uri(png)})\n"
    pairing = meta.alignment.get("pairing") or {}
    verdict = (f"- the MIDI {'belongs to the video' if pairing.get('verdict') == 'paired' else pairing.get('verdict')}: "
               f"{100 * (pairing.get('hit_share') or 0):.0f} % of the notes with a fingertip on their key at their "
               f"onset, {100 * (pairing.get('null_hit_share') or 0):.0f} % with the pitches shuffled\n"
               if pairing.get("hit_share") is not None else "")
    return (
        f"# {meta.video_id}\n\n"
        f"- {meta.n_notes} notes ({status_rows}); share with confidence > 0.5: {coverage:.1%}\n"
        f"- offset {meta.midi_to_video_offset_s:+.3f} s by `{meta.alignment_method}`\n{verdict}"
        f"- keyboard: {meta.keyboard.n_keys} keys from MIDI pitch {meta.keyboard.lowest_pitch}\n"
        f"- both hands seen in {meta.hands.get('both_seen_share', 0):.1%} of {meta.n_frames} frames\n"
        f"- mean log confidence {meta.mean_log_confidence:.3f}\n\n"
        f"{chart}\n| hand | finger | notes |\n|---|---|---|\n{rows}\n"
    )
