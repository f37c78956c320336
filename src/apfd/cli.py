"""The ``apfd`` command line. Errors are one line on stderr and a non-zero exit."""

from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn
from rich.table import Table

from apfd.errors import ApfdError

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, no_args_is_help=True,
                  help="Extract piano fingering from performance videos and build the APFD dataset.")
err = Console(stderr=True)
out = Console()


def one_line_errors(fn):
    """Turn expected failures into one stderr line + exit 2; anything else into exit 1."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except ApfdError as exc:
            print(f"apfd: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
            raise typer.Exit(exc.exit_code) from None
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except Exception as exc:
            if os.environ.get("APFD_DEBUG"):
                raise
            first = (str(exc).splitlines() or [""])[0]
            print(f"apfd: internal error: {type(exc).__name__}: {first} (APFD_DEBUG=1 shows the traceback)",
                  file=sys.stderr)
            raise typer.Exit(1) from None

    return wrapper


@app.command()
@one_line_errors
def sample(out_dir: Annotated[Path, typer.Option("--out", help="folder to write the sample into")],
           seed: Annotated[int, typer.Option(help="random seed of the performance")] = 0,
           seconds: Annotated[float, typer.Option(help="length of the performance")] = 20.0) -> None:
    """Render a synthetic performance: video.mp4, midi.mid, truth.parquet, meta.json."""
    from apfd.synth.sample import render_sample

    with err.status(f"rendering {seconds:g} s sample (seed {seed})"):
        meta = render_sample(out_dir, seed=seed, seconds=seconds)
    out.print(f"wrote {out_dir}/video.mp4, midi.mid, truth.parquet, meta.json "
              f"({meta.get('n_notes', '?')} notes, offset {meta['midi_to_video_offset_s']:+.3f} s)")


FrameStep = Annotated[int, typer.Option("--frame-step", min=1, max=10,
                                        help="run the hand models on every k-th frame, interpolating "
                                             "between (faster, less exact: docs/speed.md)")]
TrackEvery = Annotated[Optional[int], typer.Option(
    "--track-every", min=1, max=10,
    help="the hand tracker steps on every n-th frame and runs the landmark model between only where "
         "a hand moved, came or went (default 3; 1: the model on every frame; docs/speed.md)")]


@app.command()
@one_line_errors
def extract(video: Annotated[Path, typer.Argument(help="performance video (top-down view)")],
            midi: Annotated[Path, typer.Option("--midi", help="MIDI recorded with the video")],
            out_dir: Annotated[Path, typer.Option("--out", help="folder for notes.parquet and video.json")],
            audio: Annotated[Optional[Path], typer.Option(help="audio aligned with the video")] = None,
            offset: Annotated[Optional[float], typer.Option(help="known MIDI-to-video offset in seconds")] = None,
            video_id: Annotated[Optional[str], typer.Option("--video-id", help="id (default: file name)")] = None,
            mode: Annotated[str, typer.Option(help="finger assignment: improved or paper")] = "improved",
            overlay: Annotated[Optional[Path], typer.Option(help="also write an overlay video (mp4) here")] = None,
            frame_step: FrameStep = 1,
            track_every: TrackEvery = None,
            ) -> None:
    """Assign a finger distribution to every note of one video."""
    from apfd.assign import AssignParams
    from apfd.extract import extract_video, tracker_params

    columns = (TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), TimeRemainingColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        tasks: dict[str, int] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)

        meta = extract_video(video, midi, out_dir, audio=audio, offset=offset, video_id=video_id,
                             params=AssignParams(mode=mode), frame_step=frame_step, progress=progress,
                             tracker=tracker_params(track_every))
        if overlay is not None:
            from apfd.overlay import render_overlay

            render_overlay(video, out_dir, overlay, progress=lambda done, total: progress("overlay", done, total))
    out.print(f"{meta.video_id}: {meta.n_notes} notes, offset {meta.midi_to_video_offset_s:+.3f} s "
              f"({meta.alignment_method}), mean log confidence {meta.mean_log_confidence:.3f} -> {out_dir}")


@app.command()
@one_line_errors
def hands(images: Annotated[list[Path], typer.Argument(help="images to find hands in")]) -> None:
    """Print one JSON object per image with its (at most two) labelled hands."""
    from apfd.hands.detect import HandDetector
    from apfd.video import load_image

    detector = HandDetector()
    for path in images:
        found = detector.detect(load_image(path))
        print(json.dumps({"image": str(path), "hands": [h.to_json() for h in found]}))


@app.command()
@one_line_errors
def keyboard(source: Annotated[Path, typer.Argument(help="a video or an image")],
             debug_image: Annotated[Optional[Path], typer.Option(help="write the debug drawing here")] = None) -> None:
    """Print the keyboard's corners, size, lowest pitch and every key's polygon as JSON."""
    from apfd.keyboard import detect_keyboard, detect_keyboard_in_video, draw_keyboard
    from apfd.video import check_file, load_image

    check_file(source, "input")
    image_suffixes = {".png", ".jpg", ".jpeg", ".bmp", ".webp"}
    if source.suffix.lower() in image_suffixes:
        frame = load_image(source)
        geometry = detect_keyboard([frame])
    else:
        from apfd.video import probe, read_frames

        geometry = detect_keyboard_in_video(source)
        frame = next(iter(read_frames(source, [probe(source).n_frames // 2]).values()))
    if debug_image:
        import cv2

        cv2.imwrite(str(debug_image), draw_keyboard(frame, geometry))
    keys = [{"pitch": p, "polygon": [[round(float(x), 1), round(float(y), 1)] for x, y in poly]}
            for p, poly in geometry.key_polygons().items()]
    print(json.dumps({**geometry.to_json(), "keys": keys}))


@app.command()
@one_line_errors
def build(catalog: Annotated[Optional[Path], typer.Option(help="catalog YAML (default: built-in sample)")] = None,
          dataset: Annotated[Optional[Path], typer.Option(help="dataset folder (default: data/apfd)")] = None,
          mode: Annotated[str, typer.Option(help="finger assignment: improved or paper")] = "improved",
          frame_step: FrameStep = 1, track_every: TrackEvery = None) -> None:
    """Run the build flow: extract every catalog video, commit the Delta tables once."""
    from apfd.assign import AssignParams
    from apfd.config import configure_prefect

    AssignParams(mode=mode)  # a bad mode is one line here, not a failed row per video
    configure_prefect()
    from flows.build_dataset import build_dataset

    _print_summary(build_dataset(catalog=catalog, dataset=dataset, mode=mode, frame_step=frame_step,
                                 track_every=track_every))


def _print_summary(summary: dict) -> None:
    change = "new version committed" if summary["committed"] else "nothing changed, no new version"
    out.print(f"dataset: {summary['location']}\nversion: {summary['name']} (Delta version {summary['version']}; "
              f"{change})\nnotes: {summary['n_notes']} from {summary['n_videos']} videos "
              f"({summary['n_failed']} failed)")


@app.command()
@one_line_errors
def refresh(catalog: Annotated[Optional[Path], typer.Option(help="catalog YAML (default: ./catalog.yaml)")] = None,
            inbox: Annotated[Optional[Path], typer.Option(help="inbox folder (default: data/inbox)")] = None,
            dataset: Annotated[Optional[Path], typer.Option(help="dataset folder (default: data/apfd)")] = None,
            frame_step: FrameStep = 1, track_every: TrackEvery = None) -> None:
    """Extract new or changed videos of the catalog and the inbox; one commit, or none."""
    from apfd.config import configure_prefect

    configure_prefect()
    from flows.refresh import refresh as run

    _print_summary(run(catalog=catalog, inbox=inbox, dataset=dataset, frame_step=frame_step,
                       track_every=track_every))


@app.command()
@one_line_errors
def versions(dataset: Annotated[Optional[Path], typer.Option(help="dataset folder (default: data/apfd)")] = None,
             as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """List the dataset's named versions with their counts."""
    from apfd import dataset as ds
    from apfd.config import settings

    builds = ds.versions(dataset or settings().dataset_dir)
    if as_json:
        print(json.dumps(builds))
        return
    table = Table("version", "Delta (notes/videos)", "notes", "videos", "committed at (UTC)")
    for b in builds:
        table.add_row(b["name"], f"{b['notes_version']}/{b['videos_version']}", str(b["n_notes"]),
                      str(b["n_videos"]), b["committed_at"] or "")
    out.print(table)


@app.command("export")
@one_line_errors
def export(out_dir: Annotated[Path, typer.Option("--out", help="empty or new folder for the snapshot")],
           version: Annotated[Optional[str], typer.Option(help="version name or Delta version (default: latest)")] = None,
           dataset: Annotated[Optional[Path], typer.Option(help="dataset folder (default: data/apfd)")] = None) -> None:
    """Write a plain Parquet snapshot of a version with a dataset card (README.md)."""
    from apfd.card import export_version
    from apfd.config import settings

    r = export_version(dataset or settings().dataset_dir, version, out_dir)
    out.print(f"exported version {r['name']}: {r['n_notes']} notes of {r['n_videos']} videos -> {r['out']}")


@app.command("eval")
@one_line_errors
def evaluate(pred: Annotated[Path, typer.Argument(help="predicted notes.parquet")],
             truth: Annotated[Path, typer.Argument(help="truth notes (.parquet or .jsonl)")],
             as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """Accuracy and precision/recall/F1 at confidence thresholds 0, 0.5, 0.9 (paper's Table 1)."""
    from apfd.evaluate import evaluate as run, load_fingering

    result = run(load_fingering(pred), load_fingering(truth))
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


@app.command("eval-hands")
@one_line_errors
def eval_hands(folder: Annotated[Path, typer.Argument(help="frames with Pascal VOC XML (objects left/right)")],
               no_keyboard: Annotated[bool, typer.Option("--no-keyboard", help="tile the lower frame only")] = False,
               as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """Hand detection: precision and recall at IoU >= 0.5, recall on frames with <= 2 hands, left/right."""
    from apfd.hands.evaluate import evaluate_folder

    if not folder.is_dir():
        raise ApfdError(f"not a folder: {folder}")
    r = evaluate_folder(folder, use_keyboard=not no_keyboard)
    if as_json:
        print(json.dumps(r))
        return
    table = Table("frames", "hands", "precision", "recall", "recall (<=2 hands)", "left/right", "mean IoU")
    table.add_row(str(r["n_images"]), str(r["n_gt"]), f"{r['precision']:.3f}", f"{r['recall']:.3f}",
                  f"{r['recall_le2']:.3f}", f"{r['lr_accuracy']:.3f}", f"{r['mean_iou']:.3f}")
    out.print(table)


@app.command("eval-keyboard")
@one_line_errors
def eval_keyboard(source: Annotated[Path, typer.Argument(help="a folder with keyboards.json, or a video")],
                  meta: Annotated[Optional[Path], typer.Option(help="truth for a video (default: meta.json beside it)")] = None,
                  as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """Keyboard detection: mean IoU over annotated frames, or corner error / keys / lowest pitch on a video."""
    from apfd.keyboard_eval import evaluate_frames, evaluate_video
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


from apfd.cli_view import register as _register_view  # noqa: E402  (commands that need the app)

_register_view(app)

if __name__ == "__main__":
    app()
