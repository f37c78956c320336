"""Commands to see and use a video's results: overlay video, PIG/MusicXML/MIDI exports, review page."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from apfd.cli.common import err, examples, one_line_errors, out

app = typer.Typer()
# module level: annotations are strings resolved in this module's globals
dir_arg = typer.Argument(help="an 'apfd extract --out' folder (or a build's data/work/videos/VIDEO_ID)",
                         metavar="DIR")
video_opt = typer.Option("--video", help="the performance video (default: the one video.json names, "
                                         "else DIR/video.mp4)")


def _video_of(video_dir: Path, video: Path | None) -> Path:
    """``--video``, else ``DIR/video.mp4``, else the source video ``video.json`` records."""
    from apfd.results import source_video

    if video is None and not (Path(video_dir) / "video.mp4").is_file():
        recorded = _meta(video_dir).get("source_video")
        if recorded and Path(recorded).is_file():
            return Path(recorded)
    return source_video(video_dir, video)


def _meta(video_dir: Path) -> dict:
    try:
        return json.loads((Path(video_dir) / "video.json").read_text())
    except (OSError, ValueError):
        return {}


def _catalog_facts(video_id: str | None) -> dict:
    """Title and composer of ``video_id`` as the dataset's latest build recorded them from the catalog."""
    if not video_id:
        return {}
    try:
        import polars as pl

        from apfd.config import settings
        from apfd.dataset import tables as ds

        root = settings().dataset_dir
        if not ds.videos_path(root).exists():
            return {}
        rows = pl.read_delta(str(ds.videos_path(root)), columns=["video_id", "title", "composer"]).filter(
            pl.col("video_id") == video_id)
        return rows.row(0, named=True) if rows.height else {}
    except Exception:  # facts for a title page only: never a reason to fail an export
        return {}


@app.command(epilog=examples("apfd overlay out/", "apfd overlay out/ --video take.mp4 --preview p.png --clip c.mp4 "
                             "--small-width 960"))
@one_line_errors
def overlay(video_dir: Annotated[Path, dir_arg],
            video: Annotated[Optional[Path], video_opt] = None,
            out_path: Annotated[Optional[Path], typer.Option("--out", help="mp4 (default: DIR/overlay.mp4)")]
            = None,
            preview: Annotated[Optional[Path], typer.Option(help="also write a preview PNG here (the frame with "
                                                                 "the most fingered keys down)")] = None,
            clip: Annotated[Optional[Path], typer.Option(help="also write a short mp4 clip here (where the most "
                                                              "fingered notes start)")] = None,
            clip_seconds: Annotated[float, typer.Option(min=0.5, help="length of the clip in seconds")] = 5.0,
            small_width: Annotated[Optional[int], typer.Option(min=16, help="scale preview and clip to this width")]
            = None,
            crf: Annotated[int, typer.Option(min=0, max=51, help="H.264 quality (lower = better, bigger)")] = 23) -> None:
    """Draw keyboard, hands and each pressed key in its finger's colour (with a legend) into an H.264 mp4."""
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TimeRemainingColumn

    from apfd.outputs.overlay import render_overlay

    src = _video_of(video_dir, video)
    target = out_path if out_path is not None else Path(video_dir) / "overlay.mp4"
    with Progress(BarColumn(), TaskProgressColumn(), TimeRemainingColumn(), console=err, transient=True) as bar:
        task = bar.add_task("overlay", total=None)
        res = render_overlay(src, video_dir, target, preview=preview, clip=clip, clip_seconds=clip_seconds,
                             small_width=small_width, crf=crf,
                             progress=lambda done, total: bar.update(task, completed=done, total=total))
    extra = "".join(f", {p}" for p in (res.preview, res.clip) if p is not None)
    out.print(f"wrote {target} ({res.n_frames} frames){extra}", highlight=False)


@app.command("export-pig", epilog=examples("apfd export-pig out/ --out piece_fingering.txt"))
@one_line_errors
def export_pig(video_dir: Annotated[Path, dir_arg],
               out_path: Annotated[Path, typer.Option("--out", help="PIG fingering text file")]) -> None:
    """Write the fingering as a PIG file (notes without a finger are left out)."""
    from apfd.results import load_notes
    from apfd.outputs.exports.pig import export_pig as run

    n, skipped = run(load_notes(video_dir), out_path)
    out.print(f"wrote {out_path}: {n} notes" + (f" ({skipped} without a finger left out)" if skipped else ""),
              highlight=False)


@app.command("export-musicxml", epilog=examples("apfd export-musicxml out/ --out piece.musicxml --svg piece.svg",
                                                 'apfd export-musicxml out/ --out p.musicxml --bpm 72 '
                                                 '--title "Prelude in C" --composer "J.S. Bach"'))
@one_line_errors
def export_musicxml(video_dir: Annotated[Path, dir_arg],
                    out_path: Annotated[Path, typer.Option("--out", help="MusicXML file")],
                    bpm: Annotated[Optional[float], typer.Option(min=10, max=400, help="quantising tempo "
                                                                 "(default: estimated from the onsets)")] = None,
                    title: Annotated[Optional[str], typer.Option(help="title (default: the catalog's, else the "
                                                                     "video id)")] = None,
                    composer: Annotated[Optional[str], typer.Option(help="composer (default: the catalog's)")]
                    = None,
                    svg: Annotated[Optional[Path], typer.Option(help="also engrave the score (verovio) into "
                                                                    "this SVG; more pages: NAME-2.svg, ...")]
                    = None) -> None:
    """Write a grand-staff MusicXML score with fingering marks: key signature, full bars, beams."""
    from apfd.results import load_notes
    from apfd.outputs.exports.musicxml import export_musicxml as run, render_score

    notes = load_notes(video_dir)
    vid = notes.column("video_id")[0].as_py() if notes.num_rows else None
    facts = _catalog_facts(vid)
    n = run(notes, out_path, bpm=bpm, title=title or facts.get("title") or vid,
            composer=composer or facts.get("composer"))
    pages = render_score(out_path, svg) if svg is not None else []
    out.print(f"wrote {out_path}: {notes.num_rows} notes, {n} fingering marks"
              + (f"; {', '.join(map(str, pages))}" if pages else ""), highlight=False)


@app.command("export-midi", epilog=examples("apfd export-midi out/ --out piece-fingered.mid"))
@one_line_errors
def export_midi(video_dir: Annotated[Path, dir_arg],
                out_path: Annotated[Path, typer.Option("--out", help="MIDI file")]) -> None:
    """Write MIDI with a track per hand and the fingering as lyric events (E4:R3)."""
    from apfd.results import load_notes
    from apfd.outputs.exports.midi_marks import export_midi_marks

    notes = load_notes(video_dir)
    n = export_midi_marks(notes, out_path)
    out.print(f"wrote {out_path}: {notes.num_rows} notes, {n} finger marks", highlight=False)


@app.command(epilog=examples("apfd review data/work/videos/bach --out review.html",
                             "apfd review out/ --video take.mp4 --out review.html --threshold 0.8"))
@one_line_errors
def review(video_dir: Annotated[Path, dir_arg],
           out_path: Annotated[Path, typer.Option("--out", help="HTML page to write")],
           video: Annotated[Optional[Path], video_opt] = None,
           threshold: Annotated[float, typer.Option(min=0.0, max=1.0, help="list notes below this confidence")]
           = 0.5) -> None:
    """Write a single-file HTML page to correct the doubtful notes; it saves data/corrections/VIDEO_ID.json."""
    from apfd.outputs.review import write_review

    n = write_review(_video_of(video_dir, video), video_dir, out_path, threshold)
    if n == 0:  # say what the page would need: the least sure note, and the option that reaches it
        from apfd.results import load_notes

        conf = [c for c in load_notes(video_dir).column("confidence").to_pylist() if c is not None]
        lowest = f"the least sure note has confidence {min(conf):.3f}" if conf else "no note has a distribution"
        out.print(f"wrote {out_path}: no note is below confidence {threshold:g} ({lowest}); "
                  f"--threshold {min(1.0, round(min(conf) + 0.05, 2)) if conf else 1.0:g} lists it", highlight=False)
        return
    out.print(f"wrote {out_path}: {n} notes to review; open it in a browser, pick fingers, save, and put the "
              f"saved file in data/corrections/ (APFD_CORRECTIONS): the next build merges it", highlight=False)
