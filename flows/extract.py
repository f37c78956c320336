"""Flow: one video + MIDI -> ``notes.parquet`` and ``video.json``, one cached task per stage."""

from __future__ import annotations

import time
from pathlib import Path

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact

import numpy as np

from apfd import extract as stages
from apfd.charts import curve_png, data_uri
from apfd.assign import AssignParams
from apfd.models import model_sha256s
from tasks import stages as t


@flow(name="extract", flow_run_name="extract-{video_id}", log_prints=False)
def extract(video: Path, midi: Path, out_dir: Path, video_id: str | None = None, audio: Path | None = None,
            offset: float | None = None, mode: str = "improved", keyboard_frames: int = 24,
            seed: int = 0, frame_step: int = 1, track_every: int | None = None) -> dict:
    """Extract one video; returns its ``video.json`` as a dict."""
    return run_stages(video, midi, out_dir, video_id=video_id, audio=audio, offset=offset, mode=mode,
                      keyboard_frames=keyboard_frames, seed=seed, frame_step=frame_step,
                      track_every=track_every)


def run_stages(video: Path, midi: Path, out_dir: Path, video_id: str | None = None, audio: Path | None = None,
               offset: float | None = None, mode: str = "improved", keyboard_frames: int = 24,
               seed: int = 0, frame_step: int = 1, track_every: int | None = None) -> dict:
    """The stage tasks of one video in order, then its outputs and its Markdown artifact.

    Runs inside a flow (``extract``) or inside a task (the build's ``extract-video``, where
    the stages become nested task runs); returns ``video.json`` as a dict.
    """
    log = get_run_logger()
    vid = stages.safe_video_id(video_id, Path(video))
    params = AssignParams(mode=mode)
    tracker = stages.tracker_params(track_every)
    timings: dict[str, float] = {}

    def timed(stage: str, fn, *args):
        t0 = time.perf_counter()
        out = fn(*args)
        timings[stage] = time.perf_counter() - t0
        return out

    info, notes = timed("probe", t.read_inputs, vid, Path(video), Path(midi))
    log.info("%s: %d frames at %.2f fps, %d notes", vid, info.n_frames, info.fps, len(notes))
    keyboard = timed("keyboard", t.find_keyboard, vid, info, notes, keyboard_frames, seed)
    log.info("%s: keyboard of %d keys from pitch %d", vid, keyboard.n_keys, keyboard.lowest_pitch)
    track = timed("hands", t.track_hands, vid, info, keyboard, frame_step, tracker)
    timings.update(stages.hands_parts(track))
    al = timed("alignment", t.align, vid, info, notes, keyboard, track.landmarks, offset,
               Path(audio) if audio else None, params)
    log.info("%s: offset %.3f s (%s)", vid, al.offset, al.method)
    result = timed("assignment", t.assign, vid, info, notes, keyboard, track.landmarks, al.offset, params)
    meta = stages.build_meta(vid, info, notes, keyboard, al, result, track, model_sha256s(),
                             timings, params, frame_step)
    t.write_outputs(vid, Path(out_dir), result, meta, track)
    create_markdown_artifact(key=f"video-{vid.lower().replace('_', '-').replace('.', '-')}"[:64],
                             markdown=video_report(meta, result), description=f"APFD extraction of {vid}")
    return meta.model_dump()


def video_report(meta, result: stages.Assignment) -> str:
    """Markdown summary for the Prefect UI: what was found and how sure it is."""
    import polars as pl

    df = pl.from_arrow(result.table)
    ok = df.filter(pl.col("status") == "ok")
    counts = ok.group_by("hand", "finger").len().sort("hand", "finger")
    rows = "\n".join(f"| {r['hand']} | {r['finger']} | {r['len']} |" for r in counts.iter_rows(named=True))
    status = df.group_by("status").len().sort("status")
    status_rows = ", ".join(f"{r['status']}: {r['len']}" for r in status.iter_rows(named=True))
    coverage = (ok["confidence"] > 0.5).sum() / max(len(df), 1)
    curve = meta.alignment.get("curve") or []
    chart = ""
    if curve:
        xs, ys = zip(*curve)
        png = curve_png(np.array(xs), np.array(ys), "alignment score per offset (s)", meta.midi_to_video_offset_s)
        chart = f"\n![alignment curve]({data_uri(png)})\n"
    return (
        f"# {meta.video_id}\n\n"
        f"- {meta.n_notes} notes ({status_rows}); share with confidence > 0.5: {coverage:.1%}\n"
        f"- offset {meta.midi_to_video_offset_s:+.3f} s by `{meta.alignment_method}`\n"
        f"- keyboard: {meta.keyboard.n_keys} keys from MIDI pitch {meta.keyboard.lowest_pitch}\n"
        f"- both hands seen in {meta.hands.get('both_seen_share', 0):.1%} of {meta.n_frames} frames\n"
        f"- mean log confidence {meta.mean_log_confidence:.3f}\n\n"
        f"{chart}\n| hand | finger | notes |\n|---|---|---|\n{rows}\n"
    )
