"""Commands that run the pipeline's stages on inputs: sample, extract, hands, keyboard."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer
from apfd.cli.common import FrameStep, ModelFrames, ModeOption, TrackEvery, err, examples, one_line_errors, out

app = typer.Typer()


@app.command(epilog=examples("apfd sample --out sample", "apfd sample --out s7 --seed 7 --seconds 5"))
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


@app.command(epilog=examples("apfd extract sample/video.mp4 --midi sample/midi.mid --out sample/out",
                             "apfd extract recital.mp4 --out out   # no MIDI: the notes are transcribed from its sound",
                             "apfd extract take.mp4 --midi take.mid --audio take.wav --out out --overlay out/overlay.mp4"))
@one_line_errors
def extract(video: Annotated[Path, typer.Argument(help="performance video (top-down view)", metavar="VIDEO")],
            out_dir: Annotated[Path, typer.Option("--out", help="folder for notes.parquet and video.json")],
            midi: Annotated[Optional[Path], typer.Option("--midi", help="MIDI recorded with the video (without it: "
                                                        "the notes are transcribed from --audio or the video's sound)")] = None,
            audio: Annotated[Optional[Path], typer.Option(help="audio aligned with the video")] = None,
            offset: Annotated[Optional[float], typer.Option(help="known MIDI-to-video offset in seconds")] = None,
            video_id: Annotated[Optional[str], typer.Option("--video-id", help="id (default: the file name; "
                                                            "the folder's for video.mp4 and such)")] = None,
            mode: ModeOption = "improved",
            overlay: Annotated[Optional[Path], typer.Option(help="also write an overlay video here (OUT.mp4), "
                                                                 "its preview OUT-preview.png and a 5-s clip "
                                                                 "OUT-clip.mp4")] = None,
            frame_step: FrameStep = 1,
            track_every: TrackEvery = None,
            model_frames: ModelFrames = None,
            allow_unreliable_keyboard: Annotated[bool, typer.Option(
                "--allow-unreliable-keyboard", help="go on when the keyboard fit fails verification "
                                                    "(video.json's keyboard.fit says so)")] = False,
            allow_unreliable_alignment: Annotated[bool, typer.Option(
                "--allow-unreliable-alignment", help="go on when the MIDI fails the pairing test or no offset "
                                                     "stands out (every measured note's status is 'unaligned')")] = False,
            ) -> None:
    """Assign a finger distribution to every note of one video. A MIDI that does not match the video
    (another piece or take, another video's MIDI) is refused. Without --midi the notes are transcribed
    from the sound (--audio, else the video's sound track; video.json's midi_source says 'transcribed')."""
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn

    from apfd.pipeline.params import PipelineParams, VideoInputs
    from apfd.pipeline.run import extract_video

    inputs = VideoInputs.of(video, midi, video_id=video_id, audio=audio, offset=offset)
    if midi is None:
        check_transcribable(video, audio)
    params = PipelineParams.of(mode, frame_step, track_every, model_frames,
                               allow_unreliable_keyboard=allow_unreliable_keyboard,
                               allow_unreliable_alignment=allow_unreliable_alignment)
    columns = (TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), TimeRemainingColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        tasks: dict[str, int] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)

        meta = extract_video(inputs, out_dir, params, progress=progress)
        if overlay is not None:
            from apfd.outputs.overlay import render_overlay

            preview, clip = overlay_companions(overlay)
            render_overlay(video, out_dir, overlay, preview=preview, clip=clip, small_width=960,
                           progress=lambda done, total: progress("overlay", done, total))
    out.print(f"{meta.video_id}: {meta.n_notes} notes, offset {meta.midi_to_video_offset_s:+.3f} s "
              f"({meta.alignment_method}), mean log confidence {meta.mean_log_confidence:.3f} -> {out_dir}", highlight=False)
    if overlay is not None:
        out.print(f"wrote {overlay}, {', '.join(map(str, overlay_companions(overlay)))}", highlight=False)


def check_transcribable(video: Path, audio: Path | None) -> None:
    """Without a MIDI the sound is transcribed: InputError (one line) when there is none, or the
    transcription model is not installed."""
    from apfd.errors import InputError
    from apfd.transcribe.audio import has_sound
    from apfd.transcribe.model import available, current
    from apfd.video import check_file

    source = check_file(audio, "audio file") if audio is not None else check_file(video, "video")
    if not has_sound(source):
        raise InputError(f"no --midi given and {source} has no sound track to transcribe the notes from "
                         "(pass --midi, or --audio with the performance's sound)")
    if not available():
        t = current()
        raise InputError(f"no --midi given and the transcription model ({t.name}) is not installed in "
                         f"{t.directory()} (pass --midi, or run {t.exporter})")


def overlay_companions(overlay: Path) -> tuple[Path, Path]:
    """``--overlay OUT.mp4``'s preview and clip: ``OUT-preview.png``, ``OUT-clip.mp4`` beside it."""
    return overlay.with_name(f"{overlay.stem}-preview.png"), overlay.with_name(f"{overlay.stem}-clip.mp4")


@app.command(epilog=examples("apfd hands frame1.png frame2.png"))
@one_line_errors
def hands(images: Annotated[list[Path], typer.Argument(help="images to find hands in")]) -> None:
    """Print one JSON object per image with its (at most two) labelled hands."""
    from apfd.hands.detect import HandDetector
    from apfd.video import load_image

    detector = HandDetector()
    for path in images:
        found = detector.detect(load_image(path))
        print(json.dumps({"image": str(path), "hands": [h.to_json() for h in found]}))


@app.command(epilog=examples("apfd keyboard take.mp4", "apfd keyboard frame.png --debug-image keys.png",
                             "apfd keyboard cut-still.jpg --allow-unreliable-keyboard"))
@one_line_errors
def keyboard(source: Annotated[Path, typer.Argument(help="a video or an image")],
             debug_image: Annotated[Optional[Path], typer.Option(help="write the debug drawing here (key "
                                                                       "names, the worst residual)")] = None,
             allow_unreliable_keyboard: Annotated[bool, typer.Option(
                 "--allow-unreliable-keyboard", help="print a fit that fails verification (marked)")] = False,
             ) -> None:
    """Print the keyboard's corners, size, lowest pitch, orientation, the fit's verification and
    every key's polygon as JSON (the fit's summary on stderr). Corners and polygons are pixels of
    the upright frame (the input turned by ``orientation``). A still is printed whatever the
    verdict: where the fit is unreliable (most often both ends cut: the octave is unknown), with
    ``lowest_pitch`` and each key's ``pitch`` null, its pitch class, ``reliable`` false and the
    reasons; a video's unreliable fit is an error, as in ``apfd extract``."""
    from apfd.keyboard.detect import combine_frames, detect_keyboard_in_video, find_oriented
    from apfd.keyboard.draw import draw_keyboard
    from apfd.keyboard.geometry import NOTE_NAMES
    from apfd.keyboard.verify import check
    from apfd.video import check_file, load_image

    check_file(source, "input")
    image_suffixes = {".png", ".jpg", ".jpeg", ".bmp", ".webp"}
    still = source.suffix.lower() in image_suffixes
    if still:
        frame = load_image(source)
        geometry = find_oriented(combine_frames([frame]), 1)  # judged below: a still is printed anyway
        if allow_unreliable_keyboard:
            check(geometry.fit, allow_unreliable=True)  # marks the fit: names printed
    else:
        from apfd.sparse_decode import read_frames
        from apfd.video import probe

        geometry = detect_keyboard_in_video(source, allow_unreliable=allow_unreliable_keyboard)
        frame = next(iter(read_frames(source, [probe(source).n_frames // 2]).values()))
    if debug_image:
        from apfd.outputs.overlay import write_png

        # its folder made, written whole or not at all
        write_png(debug_image, draw_keyboard(geometry.orientation.apply(frame), geometry))
    fit = geometry.fit
    reliable = fit is None or fit.reliable
    if fit is not None:
        err.print(f"keyboard: {geometry.n_keys} keys from {geometry.lowest_pitch}, {geometry.orientation.describe()}, "
                  f"fit {fit.summary()}", markup=False, highlight=False)
    named = reliable or allow_unreliable_keyboard  # key names need a fit the image bears out
    out = {**geometry.to_json(), "reliable": reliable}
    if not reliable:
        out["reasons"] = list(fit.reasons)
    if not named:
        out["lowest_pitch"] = None
    keys = [{"pitch": p if named else None, "pitch_class": NOTE_NAMES[p % 12],
             "polygon": [[round(float(x), 1), round(float(y), 1)] for x, y in poly]}
            for p, poly in geometry.key_polygons().items()]
    print(json.dumps({**out, "keys": keys}))
