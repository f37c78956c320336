"""Accuracy and cost of the ways to run the hand models on fewer frames (issue 7's levers).

A variant is ``STEP[:ANCHOR[:MOTION]]``: the tracker sees every STEP-th frame (``--frame-step``),
runs on every ANCHOR-th of those, and between anchors runs the landmark model only where a wrist
or fingertip moved more than MOTION white-key widths (``TrackerParams.anchor_every`` /
``fill_motion``; ANCHOR 1 = the model on every frame it sees). For each video of the synthetic
suite of ``scripts/assignment_variants.py`` (rendered into data/variants/ on first use) and,
when present, the real Bach video, runs the whole extraction with no offset hint per variant and
prints accuracy (hand+finger), F1 at confidence > 0, the offset error, the share of frames the
landmark model ran on, and the hand stage's time. Writes data/variants/hand_sampling.json.

    .venv/bin/python scripts/hand_sampling.py [VARIANTS...]   # default: 1:1 1:3:0.25 notes

A variant ``notes[:P[:S]]`` is the note-planned default (P press frames, a survey every S frames).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from apfd.config import settings
from apfd.assignment.evaluate import evaluate, load_fingering
from apfd.hands.params import TrackerParams
from apfd.pipeline.params import PipelineParams, VideoInputs
from apfd.pipeline.run import extract_video
from apfd.synth.suite import SUITE, render_case

ROOT = Path(__file__).resolve().parents[1]


def cases() -> list[tuple[str, Path, Path, Path, float]]:
    out = []
    for name in SUITE:
        d, offset = render_case(ROOT / "data" / "variants", name)
        out.append((name, d / "video.mp4", d / "midi.mid", d / "truth.parquet", offset))
    bach = settings().shared_data_dir / "pianoray-bach"
    if (bach / "video.mp4").is_file():
        meta = json.loads((bach / "meta.json").read_text())
        out.append(("Bach (real)", bach / "video.mp4", bach / "midi.mid", bach / "fingering.jsonl",
                    meta["alignment"]["midi_to_video_offset_s"]))
    return out


def parse(variant: str) -> tuple[int, TrackerParams]:
    """``notes[:P[:S]]``: note-planned frames (P press frames, a survey every S frames; the
    default); ``K:A:M``: the motion tracker at frame step K, anchors every A, fill motion M."""
    parts = variant.split(":")
    if parts[0] == "notes":
        base = TrackerParams()
        return 1, TrackerParams(model_frames="notes", press_frames=int(parts[1]) if len(parts) > 1 else base.press_frames,
                                survey_every=int(parts[2]) if len(parts) > 2 else base.survey_every)
    step = int(parts[0])
    anchor = int(parts[1]) if len(parts) > 1 else 1
    base = TrackerParams()
    motion = float(parts[2]) if len(parts) > 2 else base.fill_motion
    return step, TrackerParams(anchor_every=anchor, fill_motion=motion, model_frames="motion")


def main(variants: list[str]) -> None:
    rows = []
    print("| video | variant | accuracy | F1 (conf > 0) | offset error | model frames | hands stage |")
    print("|---|---|---|---|---|---|---|")
    for name, video, midi, truth, offset in cases():
        for variant in variants:
            step, tracker = parse(variant)
            out = ROOT / "data" / "variants" / "hand-sampling" / f"{video.parent.name}-{variant.replace(':', '-')}"
            meta = extract_video(VideoInputs.of(video, midi), out, PipelineParams(tracker=tracker, frame_step=step))
            r = evaluate(load_fingering(out / "notes.parquet"), load_fingering(truth))
            row = {"video": name, "variant": variant, "accuracy": r["accuracy"], "f1": r["table"][0]["f1"],
                   "offset_error_ms": abs(meta.midi_to_video_offset_s - offset) * 1e3,
                   "model_frame_share": meta.hands["model_frame_share"],
                   "hands_s": meta.timings_s["hands"] + meta.timings_s.get("hands-survey", 0.0)}
            rows.append(row)
            print(f"| {name} | {variant} | {row['accuracy']:.3f} | {row['f1']:.3f} | "
                  f"{row['offset_error_ms']:.0f} ms | {row['model_frame_share']:.2f} | {row['hands_s']:.1f} s |",
                  flush=True)
    (ROOT / "data" / "variants" / "hand_sampling.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:] or ["1:1", "1:3:0.25", "notes"])
