"""What one extraction is run on and with: the inputs of a video and every knob, in two frozen objects.

Every entry point (``apfd extract``, the flows, ``apfd build`` / ``refresh``, the scripts) builds
these once; the stages read their part of them, and the build's ``extract_key`` and each stage's
cache key are computed from them, so a knob cannot reach one place and miss another.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from apfd.assignment.assigner import AssignParams
from apfd.errors import InputError
from apfd.hands.params import MODEL_FRAMES, TrackerParams

VIDEO_ID = re.compile(r"[A-Za-z0-9._-]{1,128}")


def is_safe_id(name: str) -> bool:
    """The one id policy: 1-128 of A-Z a-z 0-9 . _ - and the whole string (``$`` would let a trailing
    newline through), never ``.`` or ``..``; every id that reaches a file name, a table or a page."""
    return isinstance(name, str) and VIDEO_ID.fullmatch(name) is not None and name not in (".", "..")

KEYBOARD_FRAMES = 24  # frames combined to find the keyboard
MAX_STEP = 10  # largest --frame-step / --track-every
MAX_OFFSET_S = 3600.0  # largest |offset| (as the catalog's)


#: file stems that name no video: the id is then the parent folder's name (``take-3/video.mp4`` -> ``take-3``)
GENERIC_STEMS = frozenset({"video", "performance", "recording", "input", "movie", "clip", "take", "out", "output"})


def safe_video_id(video_id: str | None, video: Path) -> str:
    """``video_id``, or one made from the file name; InputError if it is not a safe folder name."""
    if video_id is None:  # a generic stem (``video.mp4``) says nothing: the folder it is in names the video
        path = Path(video)
        name = path.resolve().parent.name if path.stem.lower() in GENERIC_STEMS and path.resolve().parent.name \
            else path.stem
        vid = re.sub(r"[^A-Za-z0-9._-]+", "_", name)[:128]
    else:
        vid = video_id
    if not is_safe_id(vid):
        raise InputError(f"invalid video id {vid!r}: use 1-128 of A-Z a-z 0-9 . _ -")
    return vid


@dataclass(frozen=True)
class VideoInputs:
    """One performance: its files and what is known about it (``offset``: MIDI-to-video, if known).
    Without ``midi`` the notes are transcribed from the sound (``audio``, else the video's track)."""

    video_id: str
    video: Path
    midi: Path | None
    audio: Path | None = None
    offset: float | None = None

    @classmethod
    def of(cls, video: Path, midi: Path | None, *, video_id: str | None = None, audio: Path | None = None,
           offset: float | None = None) -> "VideoInputs":
        if offset is not None and not (math.isfinite(float(offset)) and abs(float(offset)) <= MAX_OFFSET_S):
            raise InputError(f"offset must be a finite number of seconds within +-{MAX_OFFSET_S:g}, not {offset}")
        return cls(safe_video_id(video_id, Path(video)), Path(video), Path(midi) if midi is not None else None,
                   Path(audio) if audio is not None else None, None if offset is None else float(offset))


@dataclass(frozen=True)
class PipelineParams:
    """Every knob of an extraction. ``frame_step``: the tracker sees every k-th frame (the rest are
    interpolated); ``tracker.anchor_every`` is ``--track-every``."""

    assign: AssignParams = field(default_factory=AssignParams)
    tracker: TrackerParams = field(default_factory=TrackerParams)
    frame_step: int = 1
    keyboard_frames: int = KEYBOARD_FRAMES
    seed: int = 0
    allow_unreliable_keyboard: bool = False  # go on with a keyboard fit that fails verification (marked)
    #: go on when the MIDI fails the pairing test or the offset is ambiguous (every note ``unaligned``)
    allow_unreliable_alignment: bool = False

    def __post_init__(self) -> None:
        if not 1 <= int(self.frame_step) <= MAX_STEP:
            raise InputError(f"frame_step must be 1-{MAX_STEP}, not {self.frame_step}")
        if int(self.keyboard_frames) < 1:
            raise InputError(f"keyboard_frames must be at least 1, not {self.keyboard_frames}")

    @classmethod
    def of(cls, mode: str = "improved", frame_step: int = 1, track_every: int | None = None,
           model_frames: str | None = None, **kwargs) -> "PipelineParams":
        """From the command line's options: ``--mode``, ``--frame-step``, ``--track-every``,
        ``--model-frames``."""
        return cls(assign=AssignParams(mode=mode), tracker=tracker_params(track_every, model_frames),
                   frame_step=int(frame_step), **kwargs)


def tracker_params(track_every: int | None = None, model_frames: str | None = None) -> TrackerParams:
    """The tracker's defaults (the motion tracker), the motion tracker stepping on every
    ``track_every``-th frame (1: the model on every frame), or note-planned frames
    (``model_frames`` "notes")."""
    if model_frames is not None and model_frames not in MODEL_FRAMES:
        raise InputError(f"model_frames must be one of {', '.join(MODEL_FRAMES)}, not {model_frames!r}")
    if model_frames == "notes" and track_every is not None:
        raise InputError("track_every sets the motion tracker: it does not go with model_frames notes")
    if track_every is None:
        return TrackerParams(model_frames=model_frames or "motion")
    if not 1 <= int(track_every) <= MAX_STEP:
        raise InputError(f"track_every must be 1-{MAX_STEP}, not {track_every}")
    return TrackerParams(anchor_every=int(track_every))
