"""One video through the pipeline with tracker settings `apfd extract` does not expose: per stage
its wall time, CPU time (all threads) and cores busy, the landmark crops (survey / presses / a
note), the offset, and, given the truth, the accuracy. For measuring a tracker variant against the
default in one process (docs/speed.md); the settings are `TrackerParams` fields.

    .venv/bin/python scripts/tracker_variant.py VIDEO MIDI [--model-frames notes]
        [--set survey_motion=99 ...] [--offset S] [--truth TRUTH] [--against NOTES] [--out DIR]

TRUTH: a truth.parquet (`apfd sample`) or fingering.jsonl; NOTES: another run's notes.parquet of
the same video (the notes whose hand or finger differ are listed); DIR gets notes.parquet.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import polars as pl

from apfd.assignment.evaluate import evaluate, load_fingering
from apfd.contract import read_notes, write_notes
from apfd.errors import ApfdError
from apfd.hands.params import with_settings
from apfd.pipeline.params import PipelineParams, VideoInputs
from apfd.pipeline.run import call_stage, run_pipeline


def timed(rows: list[dict]):
    """A stage runner for :func:`run_pipeline` that adds each stage's wall / CPU seconds to ``rows``."""

    def run_stage(stage, video_id, values, progress):
        w0, c0 = time.perf_counter(), time.process_time()
        out = call_stage(stage, video_id, values, progress)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        rows.append({"stage": stage.name, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                     "cores": round(cpu / wall, 2) if wall > 0.05 else None})
        return out

    return run_stage


def crop_cpu_ms(n: int = 60) -> float:
    """CPU ms of one landmark crop on one thread (the two model threads' setting), measured now:
    with the run's crops, the model's share of its CPU time."""
    import numpy as np

    from apfd.models import load_session

    sess = load_session("hand_landmark_full.onnx", threads=1)
    x = np.random.default_rng(0).random((1, 224, 224, 3), dtype=np.float32)
    name = sess.get_inputs()[0].name
    for _ in range(10):
        sess.run(None, {name: x})
    c0 = time.process_time()
    for _ in range(n):
        sess.run(None, {name: x})
    return (time.process_time() - c0) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("midi", type=Path)
    ap.add_argument("--model-frames", choices=("motion", "notes"), default="motion")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a TrackerParams field")
    ap.add_argument("--offset", type=float, default=None)
    ap.add_argument("--truth", type=Path, default=None)
    ap.add_argument("--against", type=Path, default=None,
                    help="a notes.parquet of the same video: the notes whose hand or finger differ from it")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    base = PipelineParams.of(model_frames=args.model_frames)
    try:
        tracker = with_settings(base.tracker, args.set)
    except ValueError as e:
        sys.exit(f"tracker_variant: {e}")
    for path in (args.truth, args.against):
        if path is not None and not path.is_file():
            sys.exit(f"tracker_variant: not found: {path}")
    t0, c0 = time.perf_counter(), time.process_time()
    rows: list[dict] = []
    try:
        result = run_pipeline(VideoInputs.of(args.video, args.midi, offset=args.offset),
                              replace(base, tracker=tracker), run_stage=timed(rows))
    except ApfdError as e:  # a missing or unreadable input: one line
        sys.exit(f"tracker_variant: {e}")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    hands, table = result.meta.hands, result.table
    report = {"settings": args.set, "model_frames": args.model_frames, "wall_s": round(wall, 2),
              "cpu_s": round(cpu, 2), "cores": round(cpu / wall, 2), "stages": rows,
              "landmark_crops": hands.get("landmark_crops"), "survey_crops": hands.get("survey_crops"),
              "press_crops": hands.get("press_crops"),
              "crops_per_note": round(hands.get("landmark_crops", 0) / max(result.meta.n_notes, 1), 2),
              "offset_s": round(result.meta.midi_to_video_offset_s, 4)}
    ms = crop_cpu_ms()
    report["crop_cpu_ms_one_thread"] = round(ms, 2)
    report["landmark_cpu_s_estimate"] = round(report["landmark_crops"] * ms / 1e3, 2)
    if args.truth is not None:
        truth = load_fingering(args.truth)
        pred = pl.from_arrow(table).select("pitch", "onset_s", "hand", "finger", "confidence")
        report["accuracy"] = round(evaluate(pred, truth)["accuracy"], 4)
    if args.against is not None:
        other = pl.from_arrow(read_notes(args.against)).select("note_index", "hand", "finger")
        joined = pl.from_arrow(table).select("note_index", "hand", "finger").join(other, on="note_index", suffix="_b")
        differ = joined.filter((pl.col("hand") != pl.col("hand_b")) | (pl.col("finger") != pl.col("finger_b")))
        report["differ_from_against"] = differ["note_index"].to_list()
    if args.out is not None:
        write_notes(table, args.out / "notes.parquet")
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
