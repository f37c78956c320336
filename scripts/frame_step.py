"""Accuracy and cost of running the hand models on every k-th frame (issue 7's frame-step lever).

For each video of the synthetic suite of ``scripts/assignment_variants.py`` (rendered into
data/variants/ on first use) and, when present, the real Bach video, runs the whole
extraction with no offset hint at each frame step and prints accuracy (hand+finger), F1 at
confidence > 0, the offset error and the hand stage's time. Writes data/variants/frame_step.json.

    .venv/bin/python scripts/frame_step.py [STEPS...]      # default: 1 2 3
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from apfd.evaluate import evaluate, load_fingering
from apfd.extract import extract_video
from apfd.synth.render import RenderOptions
from apfd.synth.sample import render_sample

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from assignment_variants import SUITE  # noqa: E402


def cases() -> list[tuple[str, Path, Path, Path, float]]:
    out = []
    for name, (seed, options) in SUITE.items():
        d = ROOT / "data" / "variants" / name.replace(" ", "-").replace("+", "and")
        if not (d / "meta.json").is_file():
            render_sample(d, seed=seed, seconds=20.0, options=RenderOptions(**options))
        meta = json.loads((d / "meta.json").read_text())
        out.append((name, d / "video.mp4", d / "midi.mid", d / "truth.parquet", meta["midi_to_video_offset_s"]))
    bach = Path(os.environ.get("APFD_SHARED_DATA", ROOT.parent / "shared" / "data")) / "pianoray-bach"
    if (bach / "video.mp4").is_file():
        meta = json.loads((bach / "meta.json").read_text())
        out.append(("Bach (real)", bach / "video.mp4", bach / "midi.mid", bach / "fingering.jsonl",
                    meta["alignment"]["midi_to_video_offset_s"]))
    return out


def main(steps: list[int]) -> None:
    rows = []
    print("| video | step | accuracy | F1 (conf > 0) | offset error | hands stage |")
    print("|---|---|---|---|---|---|")
    for name, video, midi, truth, offset in cases():
        for step in steps:
            out = ROOT / "data" / "variants" / "frame-step" / f"{video.parent.name}-{step}"
            meta = extract_video(video, midi, out, frame_step=step)
            r = evaluate(load_fingering(out / "notes.parquet"), load_fingering(truth))
            row = {"video": name, "step": step, "accuracy": r["accuracy"], "f1": r["table"][0]["f1"],
                   "offset_error_ms": abs(meta.midi_to_video_offset_s - offset) * 1e3,
                   "hands_s": meta.timings_s["hands"]}
            rows.append(row)
            print(f"| {name} | {step} | {row['accuracy']:.3f} | {row['f1']:.3f} | "
                  f"{row['offset_error_ms']:.0f} ms | {row['hands_s']:.1f} s |", flush=True)
    (ROOT / "data" / "variants" / "frame_step.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1, 2, 3])
