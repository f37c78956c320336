"""Commands that measure a stage against truth: eval, eval-hands, eval-keyboard."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from apfd.cli.common import examples, one_line_errors, out
from apfd.errors import InputError

app = typer.Typer()


@app.command("eval", epilog=examples("apfd eval out/notes.parquet sample/truth.parquet", "apfd eval pred.parquet truth.jsonl --json"))
@one_line_errors
def evaluate(pred: Annotated[Path, typer.Argument(help="predicted notes.parquet", metavar="PRED")],
             truth: Annotated[Path, typer.Argument(help="truth notes (.parquet or .jsonl)", metavar="TRUTH")],
             as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
             truth_offset: Annotated[Optional[float], typer.Option(
                 "--truth-offset", help="seconds added to the truth's onsets before matching: a recorded "
                                        "MIDI's truth against notes transcribed from the video's sound "
                                        "(whose onset_s is the sound's clock): the MIDI-to-video offset")] = None,
             ) -> None:
    """Accuracy and precision/recall/F1 at confidence thresholds 0, 0.5, 0.9 (paper's Table 1), and the
    reliability diagram's bins (notes, mean confidence, accuracy per tenth of confidence)."""
    from apfd.assignment.evaluate import evaluate as run, load_fingering
    from apfd.errors import InputError

    if pred.suffix.lower() == ".jsonl" and truth.suffix.lower() != ".jsonl":
        raise InputError(f"PRED {pred.name} is a JSON-lines truth file and TRUTH {truth.name} is not: "
                         "the two are swapped? (apfd eval PRED_NOTES TRUTH_NOTES)")
    if truth_offset is None:
        result = run(load_fingering(pred), load_fingering(truth))
    else:
        import polars as pl

        shifted = load_fingering(truth).with_columns(pl.col("onset_s") + float(truth_offset))
        result = run(load_fingering(pred), shifted)
    if as_json:
        print(json.dumps(result))
        return
    out.print(f"notes: {result['truth_notes']} truth, {result['matched']} matched; "
              f"accuracy (hand+finger) {result['accuracy']:.3f}, hand {result['hand_accuracy']:.3f}; "
              f"calibration error (ECE) {result['calibration_error']:.3f}")
    table = Table("confidence >", "precision", "recall", "F1", "notes")
    for r in result["table"]:
        table.add_row(f"{r['threshold']:g}", f"{r['precision']:.3f}", f"{r['recall']:.3f}", f"{r['f1']:.3f}",
                      str(r["notes"]))
    out.print(table)
    bins = Table("confidence bin", "notes", "mean confidence", "accuracy", title="reliability diagram")
    for b in result["reliability"]:
        bins.add_row(f"{b['lo']:.1f}-{b['hi']:.1f}", str(b["notes"]), f"{b['mean_confidence']:.3f}",
                     f"{b['accuracy']:.3f}")
    out.print(bins)


@app.command("eval-hands", epilog=examples("apfd eval-hands frames/", "apfd eval-hands frames/ --no-keyboard --json"))
@one_line_errors
def eval_hands(folder: Annotated[Path, typer.Argument(help="frames with Pascal VOC XML (objects left/right)")],
               no_keyboard: Annotated[bool, typer.Option("--no-keyboard", help="tile the lower frame only")] = False,
               as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """Hand detection: precision and recall at IoU >= 0.5, recall on frames with <= 2 hands, left/right."""
    from apfd.hands.evaluate import evaluate_folder

    if not folder.is_dir():
        raise InputError(f"not a folder: {folder}")
    r = evaluate_folder(folder, use_keyboard=not no_keyboard)
    if as_json:
        print(json.dumps(r))
        return
    table = Table("frames", "hands", "precision", "recall", "recall (<=2 hands)", "left/right", "mean IoU")
    table.add_row(str(r["n_images"]), str(r["n_gt"]), f"{r['precision']:.3f}", f"{r['recall']:.3f}",
                  f"{r['recall_le2']:.3f}", f"{r['lr_accuracy']:.3f}", f"{r['mean_iou']:.3f}")
    out.print(table)


@app.command("eval-keyboard", epilog=examples("apfd eval-keyboard frames/", "apfd eval-keyboard sample/video.mp4"))
@one_line_errors
def eval_keyboard(source: Annotated[Path, typer.Argument(help="a folder with keyboards.json, or a video")],
                  meta: Annotated[Optional[Path], typer.Option(help="truth for a video (default: meta.json beside it)")] = None,
                  as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """Keyboard detection: mean IoU over annotated frames, or corner error / keys / lowest pitch on a video."""
    from apfd.keyboard.evaluate import evaluate_frames, evaluate_video
    from apfd.video import check_file

    if source.is_dir():
        check_file(source / "keyboards.json", "keyboards.json")
        r = evaluate_frames(source)
        if as_json:
            print(json.dumps(r))
            return
        out.print(f"{r['n_frames']} frames: mean IoU {r['mean_iou']:.3f}, {r['n_iou_below_0.9']} below 0.9")
        for f in r["failures"]:
            out.print(f"  {f}")
        return
    truth = check_file(meta or source.parent / "meta.json", "truth file")
    r = evaluate_video(check_file(source, "video"), json.loads(truth.read_text()))
    print(json.dumps(r)) if as_json else out.print(json.dumps(r, indent=1))
