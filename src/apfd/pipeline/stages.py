"""The stages of one video's extraction, in order, defined once.

Each stage is a plain function of named values; :data:`STAGES` says which values it reads
and which it adds. :func:`apfd.pipeline.run.run_pipeline` runs the list directly (the CLI),
and the flows run the same list through one content-cached Prefect task per stage
(``apfd.tasks.stages``). To add a stage: write its function here and put a
:class:`Stage` at its place in :data:`STAGES`.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from apfd import align as alignment
from apfd import pairing
from apfd.assignment.assigner import AssignParams, FingerAssigner, notes_table, piece_confidence
from apfd.assignment.doubts import doubts_column
from apfd.contract import MEASURED, validate_notes
from apfd.errors import InputError, UnpairedMidiError
from apfd.hands.params import TrackerParams
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.midi import Notes, read_midi
from apfd.pairing import Pairing
from apfd.hands.result import HandTrack
from apfd.sparse_decode import iter_needed_frames
from apfd.video import VideoInfo, check_file, iter_lazy_frames, prefetch, probe

#: progress(stage, done, total): lets the CLI draw bars and the flows update an artifact.
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class Stage:
    """One step: ``fn(**{name: value for name in reads})`` gives the value(s) named ``adds``.

    ``cached``: run as a content-cached task in the flows (False for cheap derived values);
    ``io``: its failures may be transient I/O, so the flows retry it.
    ``progress``: ``fn`` takes a ``progress`` callback (never part of a cache key).
    """

    name: str
    fn: Callable[..., Any]
    reads: tuple[str, ...]
    adds: tuple[str, ...]
    cached: bool = True
    io: bool = False
    progress: bool = False


@dataclass
class Assignment:
    """The assignment stage's result: the contract's notes table and the piece's confidence."""

    table: pa.Table
    piece_confidence: float
    mean_log_confidence: float
    #: the per-video fingertip -> contact calibration (``TipCalibration.to_json``), None if not estimated
    calibration: dict | None = None
    #: the unsure notes and why (``apfd.assignment.doubts``), None without the sequence decode
    unsure: list[dict] | None = None


def transcribe_sound(video: Path, midi: Path | None, audio: Path | None,
                     progress: Progress | None = None):
    """Without a MIDI: the notes transcribed from the sound (``audio``, else the video's own track;
    ``apfd.transcribe``); with one: None. InputError when there is no sound to transcribe."""
    if midi is not None:
        return None
    from apfd.transcribe.run import transcribe

    source = check_file(audio, "audio file") if audio is not None else check_file(video, "video")
    report = (lambda done, total: progress("transcribe", int(done), max(1, int(round(total))))) if progress else None
    return transcribe(source, progress=report)


def read_inputs(video: Path, midi: Path | None, transcription=None) -> tuple[VideoInfo, Notes]:
    """Probe the video (within the configured limits) and read the MIDI (or take the transcription's
    notes)."""
    from apfd.config import settings

    s = settings()
    info = probe(video)
    if info.duration_s > s.max_duration_s:
        raise InputError(f"video is {info.duration_s:.0f} s long, over the limit of {s.max_duration_s:.0f} s "
                         f"(APFD_MAX_DURATION_S): {video}")
    if info.width * info.height > s.max_pixels:
        raise InputError(f"video frames are {info.width}x{info.height}, over the limit of {s.max_pixels} pixels "
                         f"(APFD_MAX_PIXELS): {video}")
    if midi is None:
        if transcription is None or not len(transcription):
            raise InputError(f"no MIDI given and no note could be transcribed from the sound of {video}")
        return info, transcription.notes
    return info, read_midi(midi)


def find_keyboard(info: VideoInfo, notes: Notes, keyboard_frames: int, seed: int,
                  allow_unreliable_keyboard: bool = False) -> KeyboardGeometry:
    """The keyboard's quad and keys from ``keyboard_frames`` sampled frames, verified: an
    unreliable fit raises ``KeyboardFitError`` unless ``allow_unreliable_keyboard`` (then
    ``video.json``'s ``keyboard.fit.verdict`` says so)."""
    from apfd.keyboard.detect import detect_keyboard_in_video

    return detect_keyboard_in_video(info.path, n_frames=keyboard_frames, seed=seed, pitch_range=notes.pitch_range,
                                    info=info, allow_unreliable=allow_unreliable_keyboard)


def survey_hands(info: VideoInfo, keyboard: KeyboardGeometry, frame_step: int, tracker: TrackerParams,
                 progress: Progress | None = None) -> HandTrack:
    """Both hands over the whole video. With note-planned model frames (``--model-frames notes``): the survey
    pass, anchors ``tracker.survey_every`` frames apart, the frames no anchor needs left undecoded
    where nothing depends on them; the offset is found from it and :func:`track_hands` adds the
    presses. Otherwise (the default) the motion tracker's
    final track: it sees every ``frame_step``-th frame (and calls the models on the ones its
    ``TrackerParams`` pick), the frames between interpolated."""
    from apfd.hands.params import plans_notes, survey_params
    from apfd.hands.track import track_video

    planned = plans_notes(tracker, frame_step)
    stage = "hands-survey" if planned else "hands"
    report = (lambda done: progress(stage, done, info.n_frames)) if progress else None
    if planned:
        frames = prefetch(iter_needed_frames(info.path, _nothing, keyboard.orientation), depth=_queue_depth(info))
        with _opencv_threads(1):
            survey = track_video(frames, info.n_frames, keyboard, progress=report, params=survey_params(tracker))
        survey.sampling["survey"] = True
        return survey
    light = np.full((info.n_frames, keyboard.n_keys), np.nan, np.float16)  # an hour at 30 fps: 19 MB
    frames = prefetch(_measuring_keys(iter_lazy_frames(info.path, step=frame_step, orientation=keyboard.orientation),
                                      keyboard, light), depth=_queue_depth(info))
    with _opencv_threads(1):
        track = track_video(frames, info.n_frames, keyboard, progress=report, params=tracker, spacing=frame_step)
    track.glimpses = None  # the hands' patches serve a survey's press looks only (not kept in the cache)
    track.key_light = light
    return track.interpolated(frame_step) if frame_step > 1 else track


def _measuring_keys(frames, keyboard: KeyboardGeometry, light: np.ndarray):
    """``frames`` as they are, each key's brightness written into ``light`` on the way (in the
    decoding thread, from the frame's luma: ~0.07 ms a frame; ``apfd.keyboard.presses``)."""
    from apfd.keyboard.presses import KeyLightMeter

    meter = KeyLightMeter(keyboard)
    for i, frame in frames:
        if 0 <= i < len(light):
            light[i] = meter(frame.grey())
        yield i, frame


def track_hands(info: VideoInfo, keyboard: KeyboardGeometry, notes: Notes, survey: HandTrack,
                survey_alignment: alignment.Alignment, tracker: TrackerParams,
                progress: Progress | None = None) -> HandTrack:
    """Hand landmarks for every frame (``HandTrack``): with note-planned model frames, the survey's
    track plus the landmark model on the first ``tracker.press_frames`` frames of every note's
    press at the survey's offset, for the hand(s) over its key (only those frames are decoded
    where nothing else depends on them). After the motion tracker its track is the track."""
    from apfd.hands.planned import planned_pass, press_plan

    if not survey.sampling.get("survey"):
        return survey
    onset = np.rint((notes.onset + survey_alignment.offset) * info.fps).astype(np.int64)
    plan = press_plan(survey, keyboard, onset, notes.pitch, tracker)
    report = (lambda done: progress("hands", done, info.n_frames)) if progress else None
    frames = prefetch(iter_needed_frames(info.path, plan.__contains__, keyboard.orientation),
                      depth=_queue_depth(info))
    with _opencv_threads(1):
        return planned_pass(frames, plan, survey, tracker, progress=report)


def hands_and_alignment(info: VideoInfo, keyboard: KeyboardGeometry, notes: Notes, tracker: TrackerParams,
                        offset: float | None = None, audio: Path | None = None, frame_step: int = 1,
                        assign: AssignParams = AssignParams()) -> tuple[HandTrack, alignment.Alignment]:
    """:data:`STAGES` from ``hands-survey`` to ``refine-offset``, as the pipeline runs them, for the
    scripts and experiments that want a video's hands (on a keyboard of their own) without the
    rest of the pipeline."""
    values: dict[str, Any] = dict(info=info, keyboard=keyboard, notes=notes, tracker=tracker, offset=offset,
                                  audio=audio, frame_step=frame_step, assign=assign, transcription=None)
    names = [s.name for s in STAGES]
    for stage in STAGES[names.index("hands-survey") : names.index("refine-offset") + 1]:
        out = stage.fn(**{name: values[name] for name in stage.reads})
        values.update(zip(stage.adds, out if len(stage.adds) > 1 else (out,)))
    return values["track"], values["alignment"]


def _nothing(index: int) -> bool:
    """The survey needs no frame in particular (its anchors take the frames that get decoded)."""
    return False


def _queue_depth(info: VideoInfo) -> int:
    """Decoded frames queued ahead: enough for the tracker's widest anchor gap and the model calls
    at an anchor, within ~100 MB (4 at 4K)."""
    return int(np.clip(100e6 // max(1, info.width * info.height * 3), 4, 12))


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


def build_assigner(info: VideoInfo, keyboard: KeyboardGeometry, track, assign: AssignParams) -> FingerAssigner:
    """The fingertip scorer of the final track, built once and shared by the offset's refinement
    and the assignment."""
    return FingerAssigner(track.landmarks, keyboard, info.fps, assign, key_light=getattr(track, "key_light", None))


def build_survey_assigner(info: VideoInfo, keyboard: KeyboardGeometry, survey, assign: AssignParams) -> FingerAssigner:
    """The fingertip scorer of the survey's track, for the offset search: a survey's sparse model
    frames are its only evidence (``FingerAssigner.evidence_weight``)."""
    sparse = survey.raw.ran.any(axis=1) if survey.sampling.get("survey") and survey.raw is not None else None
    return FingerAssigner(survey.landmarks, keyboard, info.fps, assign, model_frames=sparse)


def find_survey_offset(info: VideoInfo, notes: Notes, survey_assigner: FingerAssigner, offset: float | None,
                       audio: Path | None, transcription=None) -> alignment.Alignment:
    """:func:`find_offset` on the survey's track; of transcribed notes, the sure ones
    (``pairing.MIN_TRANSCRIPTION_CONFIDENCE``: a false note has no finger to place it)."""
    if transcription is not None:
        sure = transcription.confidence >= pairing.MIN_TRANSCRIPTION_CONFIDENCE
        if sure.sum() >= alignment.MIN_RELIABLE_NOTES:
            notes = Notes(notes.onset[sure], notes.offset[sure], notes.pitch[sure], notes.velocity[sure])
    return find_offset(info, notes, survey_assigner, offset, audio, transcribed=transcription is not None)


def refine_offset(notes: Notes, assigner: FingerAssigner, survey_alignment: alignment.Alignment,
                  track: HandTrack) -> alignment.Alignment:
    """The survey's offset refined on the final track (within two frames, then quarter frames; a
    given one is kept); after the motion tracker the survey's alignment is the alignment."""
    if track.sampling.get("plan") != "notes":
        return survey_alignment
    return alignment.refined(assigner, notes, survey_alignment)


def find_offset(info: VideoInfo, notes: Notes, assigner: FingerAssigner, offset: float | None,
                audio: Path | None, transcribed: bool = False) -> alignment.Alignment:
    """The MIDI-to-video offset: given, from the audio's first onset, or searched from the video.
    Transcribed notes are on the sound's own clock: offset 0, refined by the video
    (``alignment.align_from_clock``)."""
    if offset is not None:
        return alignment.Alignment(float(offset), "given")
    if transcribed:
        result = alignment.align_from_clock(assigner, notes)
        result.drift = alignment.estimate_drift(assigner, notes, result.offset)
        return result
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


def check_alignment(notes: Notes, assigner: FingerAssigner, alignment: alignment.Alignment,
                    allow_unreliable_alignment: bool = False, transcription=None) -> Pairing:
    """The pairing test (``apfd.pairing``) at the found offset: a MIDI that fails it, or an offset
    the search could not single out, raises ``UnpairedMidiError`` unless ``allow_unreliable_alignment``
    (then ``assign_fingers`` marks every note ``unaligned``). A found offset needs the test's evidence;
    a given one with too few notes to test is taken as given. Of transcribed notes the test looks at the
    sure ones (``pairing.MIN_TRANSCRIPTION_CONFIDENCE``)."""
    tested = None if transcription is None else transcription.confidence >= pairing.MIN_TRANSCRIPTION_CONFIDENCE
    result = pairing.check_pairing(assigner, notes, alignment.offset, tested=tested)
    problems = [result.describe()] if result.verdict == "unpaired" else []
    if alignment.method != "given" and (result.verdict == "untested" or alignment.ambiguous):
        problems.append(result.describe() if result.verdict == "untested" else alignment.ambiguity())
    if problems and not allow_unreliable_alignment:
        what = ("the MIDI does not match the video: " if transcription is None else
                "the notes transcribed from the sound do not match the video (a sound track of another take?): ")
        raise UnpairedMidiError(what + "; ".join(problems)
                                + " (--allow-unreliable-alignment goes on and marks every note)")
    result.accepted = not problems
    return result


def assign_fingers(video_id: str, notes: Notes, assigner: FingerAssigner,
                   alignment: alignment.Alignment, pairing: Pairing | None = None,
                   transcription=None) -> Assignment:
    """Every note's distribution over the ten fingers at the found offset (on the fitted clock line
    where the drift is worth a frame), as the contract's table; with the pairing test's result, a
    note's confidence is capped by its alignment support, and with an alignment that failed the
    test every measured note is ``unaligned``. Transcribed notes carry their
    ``transcription_confidence``, and a note's finger confidence is multiplied by it (the finger
    is only as sure as the note it belongs to)."""
    drifts = pairing is not None and pairing.drift_matters(assigner.fps)
    offsets = pairing.offsets(notes) if drifts else alignment.offset
    probs, n_frames, status = assigner.distributions(notes, offsets)
    if pairing is not None:
        probs, status = pairing.apply(probs, status)
    table = notes_table(video_id, notes, offsets, probs, n_frames, status)
    if transcription is not None:
        table = with_transcription_confidence(table, transcription.confidence)
    conf = np.array([np.nan if c is None else c for c in table.column("confidence").to_pylist()], dtype=np.float64)
    doubts = doubts_column(conf, np.isin(status, MEASURED), assigner.unsure,
                           pairing.support if pairing is not None else None,
                           transcription.confidence if transcription is not None else None)
    column = pa.array(doubts, table.schema.field("doubts").type)
    table = validate_notes(table.set_column(table.schema.get_field_index("doubts"), "doubts", column))
    pc, mlc = piece_confidence(conf)
    calibration = assigner.calibration.to_json() if assigner.calibration is not None else None
    return Assignment(table, pc, mlc, calibration, assigner.unsure)


def with_transcription_confidence(table: pa.Table, note_conf: np.ndarray) -> pa.Table:
    """The table with ``transcription_confidence`` set and ``confidence`` multiplied by it."""
    note_conf = np.asarray(note_conf, np.float32)
    conf = table.column("confidence").to_numpy(zero_copy_only=False).astype(np.float64)
    joint = pa.array([None if np.isnan(c) else float(c * t) for c, t in zip(conf, note_conf)], pa.float32())
    table = table.set_column(table.schema.get_field_index("confidence"), "confidence", joint)
    col = pa.array(note_conf, pa.float32())
    if "transcription_confidence" in table.column_names:
        return table.set_column(table.schema.get_field_index("transcription_confidence"),
                                "transcription_confidence", col)
    return table.append_column("transcription_confidence", col)


#: The pipeline. Values available before the first stage: the fields of ``VideoInputs``
#: (video_id, video, midi, audio, offset) and of ``PipelineParams`` (assign, tracker,
#: frame_step, keyboard_frames, seed).
STAGES: tuple[Stage, ...] = (
    Stage("transcribe", transcribe_sound, reads=("video", "midi", "audio"), adds=("transcription",), io=True,
          progress=True),
    Stage("read-inputs", read_inputs, reads=("video", "midi", "transcription"), adds=("info", "notes"), io=True),
    Stage("keyboard", find_keyboard, reads=("info", "notes", "keyboard_frames", "seed", "allow_unreliable_keyboard"),
          adds=("keyboard",)),
    Stage("hands-survey", survey_hands, reads=("info", "keyboard", "frame_step", "tracker"), adds=("survey",),
          progress=True),
    Stage("survey-scorer", build_survey_assigner, reads=("info", "keyboard", "survey", "assign"),
          adds=("survey_assigner",), cached=False),
    Stage("align", find_survey_offset, reads=("info", "notes", "survey_assigner", "offset", "audio", "transcription"),
          adds=("survey_alignment",)),
    Stage("hands", track_hands, reads=("info", "keyboard", "notes", "survey", "survey_alignment", "tracker"),
          adds=("track",), progress=True),
    Stage("assigner", build_assigner, reads=("info", "keyboard", "track", "assign"), adds=("assigner",),
          cached=False),
    Stage("refine-offset", refine_offset, reads=("notes", "assigner", "survey_alignment", "track"),
          adds=("alignment",), cached=False),
    Stage("pairing", check_alignment, reads=("notes", "assigner", "alignment", "allow_unreliable_alignment",
                                             "transcription"),
          adds=("pairing",), cached=False),
    Stage("assign-fingers", assign_fingers, reads=("video_id", "notes", "assigner", "alignment", "pairing",
                                                   "transcription"),
          adds=("assignment",)),
)
