"""The same performance filmed turned and mirrored: does extraction give what the upright video gives?

    python scripts/orientation_check.py --synthetic [--case NAME ...] [--work DIR]
    python scripts/orientation_check.py VIDEO --midi MIDI [--truth FINGERING] [--angle DEG] [--work DIR]

Makes copies of each video turned 180° (filmed from the far side) and mirrored
(``apfd.synth.turn.turned_video``, into ``--work``, default /tmp/apfd-orientation: a real take's
copies are derivatives and stay out of the repository), runs the whole extraction on each with no
hint, and prints per copy: the orientation found, the share of notes with the upright video's
(hand, finger), the offset's difference from the upright one in frames, and the accuracy against
the truth (the synthetic suite's ``truth.parquet``, or ``--truth``). ``--synthetic``: the
experiments' synthetic suite (``apfd.synth.suite``, rendered into ``--work`` on first use).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import polars as pl

from apfd.assignment.evaluate import evaluate, load_fingering
from apfd.contract import read_notes
from apfd.keyboard.orientation import Orientation
from apfd.pipeline.params import VideoInputs
from apfd.pipeline.run import extract_video
from apfd.synth.turn import turned_video

TURNS = (("upright", Orientation()), ("turned 180°", Orientation(180)), ("mirrored", Orientation(0, True)))


def check(name: str, video: Path, midi: Path, truth: Path | None, work: Path, turns=TURNS) -> None:
    """One video: the upright run and each turned copy's, one printed row each."""
    base = None
    for label, turn in turns:
        src = video
        if not turn.is_identity:
            src = work / name / f"{label.split()[0]}.mp4"
            if not src.is_file():
                turned_video(video, src, turn)
        out = work / name / f"out-{label.split()[0]}"
        meta = extract_video(VideoInputs.of(src, midi, video_id=re.sub(r"[^A-Za-z0-9._-]", "", name)), out)
        notes = pl.from_arrow(read_notes(out / "notes.parquet"))
        acc = evaluate(load_fingering(out / "notes.parquet"), load_fingering(truth))["accuracy"] if truth else None
        if base is None:
            base = (notes, meta.midi_to_video_offset_s)
        same = (notes["hand"].eq_missing(base[0]["hand"]) & notes["finger"].eq_missing(base[0]["finger"])).mean()
        o = meta.keyboard.orientation
        acc_s = f"{acc:.3f}" if acc is not None else "-"
        print(f"| {name} | {label} | {o.rotation_deg:g}°{', mirrored' if o.mirrored else ''} | "
              f"{meta.keyboard.n_keys} from {meta.keyboard.lowest_pitch} | {same:.4f} | "
              f"{(meta.midi_to_video_offset_s - base[1]) * meta.fps:+.2f} | {acc_s} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("video", nargs="?", type=Path)
    ap.add_argument("--midi", type=Path)
    ap.add_argument("--truth", type=Path, help="the true fingering (fingering.jsonl or a notes table)")
    ap.add_argument("--synthetic", action="store_true", help="the synthetic suite instead of a video")
    ap.add_argument("--case", action="append", help="only these cases of the suite")
    ap.add_argument("--angle", type=float, help="also a copy turned this many degrees in-plane")
    ap.add_argument("--work", type=Path, default=Path("/tmp/apfd-orientation"))
    a = ap.parse_args()
    if not a.synthetic and (a.video is None or a.midi is None):
        ap.error("give VIDEO and --midi, or --synthetic")
    print("| video | copy | orientation found | keys | same (hand, finger) as upright | offset vs upright "
          "(frames) | accuracy vs truth |")
    print("|---|---|---|---|---|---|---|")
    turns = TURNS + (((f"in-plane {a.angle:g}°", Orientation(a.angle)),) if a.angle else ())
    if a.synthetic:
        from apfd.synth.suite import SUITE, render_case

        for case in a.case or SUITE:
            d, _ = render_case(a.work / "suite", case)
            check(d.name, d / "video.mp4", d / "midi.mid", d / "truth.parquet", a.work, turns)
    else:
        check(a.video.stem if a.video.stem != "video" else a.video.parent.name, a.video, a.midi, a.truth, a.work, turns)


if __name__ == "__main__":
    main()
