"""MIDI-to-video alignment: ``video_time = midi_time + offset``.

Four ways, recorded in ``video.json`` as ``alignment_method``:
- ``given``: the caller's ``--offset``;
- ``audio``: the paper's method: the first audio onset above a threshold is the
  first MIDI onset, then the offset is refined within +-1 s in frame steps by how
  well the fingertips sit on the pressed keys;
- ``audio_clock``: the notes were transcribed from the sound aligned with the video: offset 0,
  refined within +-0.5 s by the same score (:func:`align_from_clock`);
- ``video_search``: no usable audio: the same score searched over every offset
  that puts some note inside the video (the video may start before the MIDI's
  first note or after it: a clip from the middle of a performance), coarse on a
  subsample of notes (all of them when the video is short against the MIDI), then
  fine on all of them.

``reliable`` means the peak stands out: its margin over the best rival more than 0.5 s away,
per note inside the video, is at least ``MIN_RELIABLE_MARGIN``, at least ``MIN_RELIABLE_NOTES``
notes fall inside the video there, and the peak is not at the edge of the searched range.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apfd.assignment.assigner import FingerAssigner, KeyTargets, key_targets
from apfd.errors import InputError
from apfd.midi import Notes

MIN_RELIABLE_MARGIN = 0.05  # score units between the peak and the best rival >0.5 s away (Bach: 0.10, synthetic: ~1)
MIN_RELIABLE_NOTES = 8  # fewer notes inside the video than this: no offset is reliable
SEARCH_BUDGET = 4_000_000  # coarse offsets x notes scored at most (the step widens beyond)


@dataclass
class Alignment:
    offset: float
    method: str
    score: float | None = None
    peak_margin: float | None = None
    curve: list[tuple[float, float]] = field(default_factory=list)
    audio_onset_s: float | None = None
    drift: dict | None = None
    notes_in_video: int | None = None  # notes whose onset falls inside the video at this offset
    at_edge: bool = False  # the peak is at an end of the searched range
    #: the offset found on the survey pass's track, before :func:`refined` (None: not refined)
    survey_offset: float | None = None

    @property
    def reliable(self) -> bool | None:
        if self.peak_margin is None:
            return None if self.notes_in_video is None else False
        if self.notes_in_video is not None and self.notes_in_video < MIN_RELIABLE_NOTES:
            return False
        return self.peak_margin >= MIN_RELIABLE_MARGIN and not self.at_edge

    @property
    def ambiguous(self) -> bool:
        """Another offset fits about as well, or the best is at the edge of the range (the number of
        notes, which ``reliable`` also asks for, is the pairing test's to judge)."""
        if self.method == "audio_clock":  # the offset is the sound's own clock: the search only refines it
            return False
        return self.at_edge or (self.peak_margin is not None and self.peak_margin < MIN_RELIABLE_MARGIN)

    def ambiguity(self) -> str:
        """Why the offset is ambiguous, in one phrase."""
        if self.at_edge:
            return f"the best offset {self.offset:+.3f} s is at the edge of the searched range"
        margin = "none" if self.peak_margin is None else f"{self.peak_margin:.3f}"
        return (f"no offset stands out (the best, {self.offset:+.3f} s, beats the best more than 0.5 s away "
                f"by {margin} per note; {MIN_RELIABLE_MARGIN} needed)")

    def to_json(self) -> dict:
        return {
            "method": self.method,
            "offset_s": round(self.offset, 4),
            "score": self.score,
            "peak_margin": self.peak_margin,
            "reliable": self.reliable,
            "audio_onset_s": self.audio_onset_s,
            "notes_in_video": self.notes_in_video,
            "survey_offset_s": None if self.survey_offset is None else round(self.survey_offset, 4),
            "drift": self.drift,
            "curve": [[round(o, 4), round(s, 4)] for o, s in self.curve],
        }


def load_audio(path: Path, sr: int = 22050) -> np.ndarray | None:
    """Mono audio of a video's audio track or of an audio file; None if there is none."""
    import av

    try:
        with av.open(str(path)) as container:
            streams = [s for s in container.streams if s.type == "audio"]
            if not streams:
                return None
            resampler = av.AudioResampler(format="flt", layout="mono", rate=sr)
            chunks = []
            for frame in container.decode(streams[0]):
                for out in resampler.resample(frame):
                    chunks.append(out.to_ndarray().reshape(-1))
    except Exception as exc:
        raise InputError(f"unreadable audio in {path}: {type(exc).__name__}") from None
    if not chunks:
        return None
    return np.concatenate(chunks).astype(np.float32)


def first_audio_onset(y: np.ndarray, sr: int = 22050, threshold: float = 0.1) -> float | None:
    """Time of the first onset whose loudness exceeds ``threshold`` x the peak loudness."""
    import librosa

    if y is None or len(y) < sr // 10 or not np.any(y):
        return None
    hop = 256
    rms = librosa.feature.rms(y=y, hop_length=hop)[0]
    if rms.max() <= 1e-4:
        return None
    loud = np.flatnonzero(rms >= threshold * rms.max())
    onsets = librosa.onset.onset_detect(y=y, sr=sr, hop_length=hop, backtrack=True, units="frames")
    first_loud = int(loud[0])
    # the onset (backtracked to its start) nearest before the first loud frame
    before = onsets[onsets <= first_loud + 2]
    frame = int(before[-1]) if len(before) else first_loud
    return float(librosa.frames_to_time(frame, sr=sr, hop_length=hop))


def _scan(assigner: FingerAssigner, notes: Notes, offsets: np.ndarray) -> np.ndarray:
    """``assigner.fit`` at every offset, each on the notes near the video there (the rest score the
    floor): the cost follows the notes the video can show, not the MIDI's length."""
    from apfd import stop

    targets = key_targets(notes.pitch, assigner.keyboard, assigner.params)
    order = np.argsort(notes.onset, kind="stable")
    onset = notes.onset[order]
    n_keyboard = int(targets.on_keyboard.sum())
    margin = 2.0 / assigner.fps
    duration = assigner.n_frames / assigner.fps
    scores = np.empty(len(offsets))
    for i, o in enumerate(offsets):
        if i % 256 == 0:
            stop.check()
        lo, hi = np.searchsorted(onset, [-o - margin, duration - o + margin])
        idx = order[lo:hi]
        sub = KeyTargets(targets.centre[idx], targets.sigma[idx], targets.y_lo[idx], targets.y_hi[idx],
                         targets.on_keyboard[idx])
        scores[i] = assigner.fit(_take(notes, idx), float(o), sub, n_keyboard)
    return scores


def notes_inside(notes: Notes, offset: float, duration_s: float) -> int:
    """How many notes start inside the video at ``offset``."""
    t = notes.onset + offset
    return int(((t >= 0) & (t < duration_s)).sum())


def _peak(scores: np.ndarray, tol: float = 1e-6) -> int:
    """Index of the best offset; the earliest of a flat top.

    A finger that stays on its key while the note sounds makes the score flat for
    offsets up to the note's length *later* than the truth, never earlier (it was
    not there before it pressed), so the left edge of a plateau is the press.
    """
    return int(np.flatnonzero(scores >= scores.max() - tol)[0])


def _subsample(notes: Notes, n: int) -> Notes:
    if len(notes) <= n:
        return notes
    idx = np.unique(np.linspace(0, len(notes) - 1, n).round().astype(int))
    return Notes(notes.onset[idx], notes.offset[idx], notes.pitch[idx], notes.velocity[idx])


def _take(notes: Notes, mask: np.ndarray) -> Notes:
    return Notes(notes.onset[mask], notes.offset[mask], notes.pitch[mask], notes.velocity[mask])


def _margin(offsets: np.ndarray, scores: np.ndarray, best: float, exclude_s: float = 0.5) -> float | None:
    rivals = scores[np.abs(offsets - best) > exclude_s]
    return float(scores.max() - rivals.max()) if len(rivals) else None


def refine(assigner: FingerAssigner, notes: Notes, centre: float, radius_s: float) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Best offset within ``centre +- radius_s``: frame steps, then quarter frames."""
    step = 1.0 / assigner.fps
    offsets = centre + np.arange(-radius_s, radius_s + 1e-9, step)
    scores = _scan(assigner, notes, offsets)
    best = float(offsets[_peak(scores)])
    fine = best + np.arange(-1.0, 1.0 + 1e-9, 0.25) * step
    fine_scores = _scan(assigner, notes, fine)
    k = _peak(fine_scores)
    return float(fine[k]), float(fine_scores[k]), offsets, scores


def search_offset(assigner: FingerAssigner, notes: Notes, duration_s: float,
                  coarse_notes: int = 160, coarse_step_frames: int = 2) -> Alignment:
    """Video-only search over every offset that puts some note inside the video: from the last
    note at the video's start (a clip from the middle or the end) to the first note at its end.

    The score is the mean over *all* notes (those outside the video score the floor), so an offset
    that covers more of the piece wins over one that covers a lucky few. The margin that makes it
    ``reliable`` is taken per note inside the video, and the peak needs ``MIN_RELIABLE_NOTES`` of them.
    """
    first, last = float(notes.onset[0]), float(notes.onset[-1])
    step = coarse_step_frames / assigner.fps
    lo, hi = -last, duration_s - first
    # the video covers most of the MIDI: a subsample scores every offset; else every note is needed
    coarse = _subsample(notes, coarse_notes) if duration_s >= 0.5 * (last - first) else notes
    n_offsets = max(1, int(np.ceil((hi - lo) / step)))
    # each offset scores the notes near the video there (``_scan``): about this many
    per_offset = len(coarse) * min(1.0, (duration_s + 1.0) / max(last - first, 1e-9))
    if n_offsets * per_offset > SEARCH_BUDGET:
        step *= int(np.ceil(n_offsets * per_offset / SEARCH_BUDGET))
    offsets = np.arange(lo, hi, step)
    if len(offsets) == 0:
        offsets = np.array([-first])
    scores = _scan(assigner, coarse, offsets)
    # the usual case first: of a flat top (no hands seen: all of it), the earliest offset that keeps
    # the first note inside the video; only a peak outside that range moves the video past it
    usual = (offsets >= -first - 1e-9) & (offsets < duration_s - first)
    top = scores >= scores.max() - 1e-6
    k = int(np.flatnonzero(top & usual)[0]) if (top & usual).any() else _peak(scores)
    centre = float(offsets[k])
    radius = max(2 * step, 2.0 / assigner.fps)
    # refined on the notes well inside the video at the coarse peak: a note cut by the video's start
    # still "fits" a later offset while its key is held, which would pull the peak late
    t = notes.onset + centre
    inner = (t >= radius + 0.25) & (t < duration_s - radius - 0.25)
    fine_notes = _take(notes, inner) if inner.sum() >= MIN_RELIABLE_NOTES else notes
    best, score, _, _ = refine(assigner, fine_notes, centre, radius_s=radius)
    curve = list(zip(offsets.tolist(), scores.tolist()))
    inside = notes_inside(notes, best, duration_s)
    margin = _margin(offsets, scores, centre)
    if margin is not None:
        margin *= len(coarse) / max(1, notes_inside(coarse, centre, duration_s))  # per note inside the video
    edge = len(offsets) > 2 and k in (0, len(offsets) - 1)
    return Alignment(best, "video_search", score, margin, curve, notes_in_video=inside, at_edge=edge)


def align_from_audio(assigner: FingerAssigner, notes: Notes, audio_onset_s: float,
                     radius_s: float = 1.0) -> Alignment:
    """The paper's method: first audio onset = first MIDI onset, refined within +-1 s."""
    start = audio_onset_s - float(notes.onset[0])
    best, score, offsets, scores = refine(assigner, notes, start, radius_s)
    curve = list(zip(offsets.tolist(), scores.tolist()))
    duration_s = assigner.n_frames / assigner.fps
    return Alignment(best, "audio", score, _margin(offsets, scores, best, exclude_s=0.2), curve,
                     audio_onset_s=audio_onset_s, notes_in_video=notes_inside(notes, best, duration_s))


CLOCK_RADIUS_S = 0.5  # a sound track's lag behind its picture, searched around 0


def align_from_clock(assigner: FingerAssigner, notes: Notes, radius_s: float = CLOCK_RADIUS_S) -> Alignment:
    """Notes transcribed from the video's own sound (or an audio file aligned with it) are on the
    video's clock: offset 0, refined within +-``radius_s`` by the fingertips (the track's lag)."""
    best, score, offsets, scores = refine(assigner, notes, 0.0, radius_s)
    curve = list(zip(offsets.tolist(), scores.tolist()))
    duration_s = assigner.n_frames / assigner.fps
    return Alignment(best, "audio_clock", score, _margin(offsets, scores, best, exclude_s=0.2), curve,
                     notes_in_video=notes_inside(notes, best, duration_s))


def estimate_drift(assigner: FingerAssigner, notes: Notes, offset: float, n_segments: int = 4,
                   radius_s: float = 0.3) -> dict | None:
    """Tempo drift between the MIDI's clock and the video's: the offset refined on each
    quarter of the piece, and a linear fit offset(t) = a + b t over them.

    Reported, not applied: ``drift_s`` is how far the fitted offset moves over the piece;
    more than a frame means a single offset misplaces the ends of the piece.
    """
    if len(notes) < 8 * n_segments:
        return None
    bounds = np.linspace(0, len(notes), n_segments + 1).round().astype(int)
    mids, offs = [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        seg = Notes(notes.onset[a:b], notes.offset[a:b], notes.pitch[a:b], notes.velocity[a:b])
        best, _, _, _ = refine(assigner, seg, offset, radius_s)
        mids.append(float(np.median(seg.onset)))
        offs.append(best)
    if np.ptp(mids) <= 0:  # every segment at one instant (a chord struck at once): no clock to fit
        return None
    slope, intercept = np.polyfit(mids, offs, 1)
    span = float(notes.onset[-1] - notes.onset[0])
    return {
        "segments": [[round(m, 3), round(o, 4)] for m, o in zip(mids, offs)],
        "slope_s_per_s": float(slope),
        "drift_s": float(slope * span),
        "significant": bool(abs(slope * span) > 1.0 / assigner.fps),
    }


def refined(assigner: FingerAssigner, notes: Notes, survey: Alignment, radius_frames: int = 2) -> Alignment:
    """``survey`` (found on the survey pass's track) refined on the final track within
    +-``radius_frames`` frames, in frame steps, then quarter frames, on the notes well inside the
    video. A given offset stays; the curve, margin and drift stay the survey's (the final track's
    model frames are where the survey's offset put the presses)."""
    if survey.method == "given":
        return survey
    duration_s = assigner.n_frames / assigner.fps
    radius = radius_frames / assigner.fps
    t = notes.onset + survey.offset
    inner = (t >= radius + 0.25) & (t < duration_s - radius - 0.25)
    fine = _take(notes, inner) if inner.sum() >= MIN_RELIABLE_NOTES else notes
    best, score, _, _ = refine(assigner, fine, survey.offset, radius_s=radius)
    return dataclasses.replace(survey, offset=best, score=score, survey_offset=survey.offset,
                               notes_in_video=notes_inside(notes, best, duration_s))
