"""One video + its MIDI -> per-note finger distributions (``notes.parquet``) and ``video.json``.

Each stage is a plain function so the CLI can run them in order and the Prefect
tasks in ``tasks/`` can wrap, cache and retry them one by one.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from apfd import align as alignment
from apfd.assign import AssignParams, FingerAssigner, notes_table, piece_confidence
from apfd.contract import VideoMeta, atomic_write_bytes, validate_notes
from apfd.errors import InputError
from apfd.keys import KeyboardGeometry
from apfd.midi import Notes, read_midi
from apfd.video import VideoInfo, check_file, iter_lazy_frames, prefetch, probe

VIDEO_ID = re.compile(r"^[A-Za-z0-9._-]{1,128}$")

#: progress(stage, done, total): lets the CLI draw bars and flows log.
Progress = Callable[[str, int, int], None]


def safe_video_id(video_id: str | None, video: Path) -> str:
    vid = video_id if video_id is not None else re.sub(r"[^A-Za-z0-9._-]+", "_", Path(video).stem)[:128]
    if not VIDEO_ID.match(vid) or vid in (".", ".."):
        raise InputError(f"invalid video id {vid!r}: use 1-128 of A-Z a-z 0-9 . _ -")
    return vid


def read_inputs(video: Path, midi: Path) -> tuple[VideoInfo, Notes]:
    """Probe the video (within the configured limits) and read the MIDI."""
    from apfd.config import settings

    s = settings()
    info = probe(video)
    if info.duration_s > s.max_duration_s:
        raise InputError(f"video is {info.duration_s:.0f} s long, over the limit of {s.max_duration_s:.0f} s "
                         f"(APFD_MAX_DURATION_S): {video}")
    if info.width * info.height > s.max_pixels:
        raise InputError(f"video frames are {info.width}x{info.height}, over the limit of {s.max_pixels} pixels "
                         f"(APFD_MAX_PIXELS): {video}")
    return info, read_midi(midi)


def check_free_space(folder: Path) -> None:
    import shutil

    from apfd.config import settings

    need = settings().min_free_mb
    probe_dir = next((p for p in [Path(folder), *Path(folder).parents] if p.exists()), Path("."))
    free_mb = shutil.disk_usage(probe_dir).free / 2**20
    if free_mb < need:
        raise InputError(f"only {free_mb:.0f} MB free in {probe_dir}, need {need} MB (APFD_MIN_FREE_MB)")


def find_keyboard(info: VideoInfo, notes: Notes, n_frames: int = 24, seed: int = 0) -> KeyboardGeometry:
    from apfd.keyboard import detect_keyboard_in_video

    return detect_keyboard_in_video(info.path, n_frames=n_frames, seed=seed, pitch_range=notes.pitch_range,
                                    info=info)


def tracker_params(track_every: int | None = None):
    """The tracker's ``TrackerParams``: its defaults, or stepping on every ``track_every``-th
    frame (``--track-every``; 1 = the landmark model on every frame)."""
    from apfd.hands.track import TrackerParams

    if track_every is None:
        return TrackerParams()
    if not 1 <= int(track_every) <= 10:
        raise InputError(f"track_every must be 1-10, not {track_every}")
    return TrackerParams(anchor_every=int(track_every))


def track_hands(info: VideoInfo, keyboard: KeyboardGeometry, progress: Progress | None = None,
                frame_step: int = 1, tracker=None):
    """Hand landmarks for every frame (``HandTrack``): the tracker sees every ``frame_step``-th
    frame (and calls the models on the ones its ``TrackerParams`` pick); the frames between
    are interpolated."""
    from apfd.hands.track import track_video

    report = (lambda done: progress("hands", done, info.n_frames)) if progress else None
    # decoded frames queued ahead: enough for the tracker's widest anchor gap (6) and the model
    # calls at an anchor, within ~100 MB (4 at 4K)
    depth = int(np.clip(100e6 // max(1, info.width * info.height * 3), 4, 12))
    frames = prefetch(iter_lazy_frames(info.path, step=frame_step), depth=depth)
    with _opencv_threads(1):
        track = track_video(frames, info.n_frames, keyboard, progress=report, params=tracker)
    return track.interpolated(frame_step) if frame_step > 1 else track


@contextmanager
def _opencv_threads(n: int):
    """OpenCV's own thread pool limited while the models' threads and the decoder use the cores:
    its warps and conversions are small, and splitting them only competes (Bach: 2-4 % less CPU)."""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def align(info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry, landmarks: np.ndarray,
          offset: float | None = None, audio: Path | None = None,
          params: AssignParams = AssignParams()) -> alignment.Alignment:
    """The MIDI-to-video offset: given, from the audio's first onset, or searched from the video."""
    if offset is not None:
        return alignment.Alignment(float(offset), "given")
    assigner = FingerAssigner(landmarks, keyboard, info.fps, params)
    source = check_file(audio, "audio file") if audio is not None else (info.path if info.has_audio else None)
    result = None
    if source is not None:
        onset = alignment.first_audio_onset(alignment.load_audio(source))
        if onset is not None:
            result = alignment.align_from_audio(assigner, notes, onset)
    if result is None:
        result = alignment.search_offset(assigner, notes, info.duration_s)
    result.drift = alignment.estimate_drift(assigner, notes, result.offset)
    return result


@dataclass
class Assignment:
    table: pa.Table
    piece_confidence: float
    mean_log_confidence: float


def assign(video_id: str, info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry,
           landmarks: np.ndarray, offset: float, params: AssignParams = AssignParams()) -> Assignment:
    assigner = FingerAssigner(landmarks, keyboard, info.fps, params)
    probs, n_frames, status = assigner.distributions(notes, offset)
    table = validate_notes(notes_table(video_id, notes, offset, probs, n_frames, status))
    conf = np.array([np.nan if c is None else c for c in table.column("confidence").to_pylist()], dtype=np.float64)
    pc, mlc = piece_confidence(conf)
    return Assignment(table, pc, mlc)


def hands_parts(track) -> dict[str, float]:
    """The hand stage's wall time by part (``hands.decode`` = waiting for frames), for ``timings_s``."""
    return {f"hands.{k}": v for k, v in track.timings.items()}


def hands_summary(track, frame_step: int = 1) -> dict:
    """``video.json``'s ``hands``: how often each hand was found, and on what share of the
    frames the landmark model ran (the rest were interpolated)."""
    seen = track.seen()  # [frames, 2]
    n = max(len(seen), 1)
    return {
        "frame_step": int(frame_step),
        **track.sampling,
        "model_frame_share": round(float(track.frame_seen.sum() / n), 4),
        "left_seen_share": round(float(seen[:, 0].sum() / n), 4),
        "right_seen_share": round(float(seen[:, 1].sum() / n), 4),
        "both_seen_share": round(float(seen.all(axis=1).sum() / n), 4),
    }


def write_outputs(out_dir: Path, table: pa.Table, meta: VideoMeta, track=None) -> None:
    """Write ``hands.npz`` (the per-frame landmarks, for overlays and review), ``notes.parquet``
    and last ``video.json``, each atomically: a reader never sees a half-written file, and a
    ``video.json`` always comes with the notes it describes. The time of the first two is
    recorded in ``meta.timings_s['writing']``."""
    import pyarrow.parquet as pq

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    check_free_space(out_dir)
    sink = pa.BufferOutputStream()
    pq.write_table(validate_notes(table), sink, compression="zstd")
    notes_bytes = sink.getvalue().to_pybytes()
    if track is not None:
        atomic_write_bytes(out_dir / "hands.npz", track.to_bytes())
    atomic_write_bytes(out_dir / "notes.parquet", notes_bytes)
    meta.timings_s["writing"] = round(time.perf_counter() - t0, 3)
    atomic_write_bytes(out_dir / "video.json", (meta.model_dump_json(indent=2) + "\n").encode())


def build_meta(video_id: str, info: VideoInfo, notes: Notes, keyboard: KeyboardGeometry,
               al: alignment.Alignment, result: Assignment, track,
               models: dict[str, str], timings: dict[str, float], params: AssignParams,
               frame_step: int = 1) -> VideoMeta:
    return VideoMeta(
        video_id=video_id,
        fps=info.fps,
        n_frames=info.n_frames,
        width=info.width,
        height=info.height,
        midi_to_video_offset_s=round(al.offset, 4),
        alignment_method=al.method,
        alignment=al.to_json(),
        keyboard=keyboard.to_json(),
        n_notes=len(notes),
        piece_confidence=result.piece_confidence,
        mean_log_confidence=result.mean_log_confidence,
        models=models,
        timings_s={k: round(v, 3) for k, v in timings.items()},
        hands=hands_summary(track, frame_step),
        assignment=dataclasses.asdict(params),
    )


class _Timer:
    def __init__(self) -> None:
        self.timings: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str):
        t0 = time.perf_counter()
        yield
        self.timings[stage] = self.timings.get(stage, 0.0) + time.perf_counter() - t0


def extract_video(video: Path, midi: Path, out_dir: Path, *, audio: Path | None = None,
                  offset: float | None = None, video_id: str | None = None,
                  params: AssignParams = AssignParams(), keyboard_frames: int = 24, seed: int = 0,
                  frame_step: int = 1, progress: Progress | None = None, tracker=None) -> VideoMeta:
    """Run every stage in order and write the output files (``tracker``: ``TrackerParams``
    for experiments; the defaults otherwise)."""
    from apfd.models import model_sha256s

    timer = _Timer()
    vid = safe_video_id(video_id, video)
    models = model_sha256s()
    with timer("probe"):
        info, notes = read_inputs(video, midi)
    with timer("keyboard"):
        keyboard = find_keyboard(info, notes, keyboard_frames, seed)
    with timer("hands"):
        track = track_hands(info, keyboard, progress, frame_step, tracker)
    timer.timings.update(hands_parts(track))
    with timer("alignment"):
        al = align(info, notes, keyboard, track.landmarks, offset, audio, params)
    with timer("assignment"):
        result = assign(vid, info, notes, keyboard, track.landmarks, al.offset, params)
    meta = build_meta(vid, info, notes, keyboard, al, result, track, models, timer.timings, params,
                      frame_step)
    write_outputs(out_dir, result.table, meta, track)
    return meta
