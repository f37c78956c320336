"""The note-planned pass: the landmark model on the frames the notes' presses need, and nowhere else.

The survey pass (:func:`apfd.hands.track.track_video` with :func:`~apfd.hands.params.survey_params`)
has followed both hands with anchors ``survey_every`` frames apart, and the offset has been found
from it. Each note's press is then looked at on its first ``press_frames`` frames, for the hand
whose survey landmarks lie within ``cover_margin`` white keys of the key (both where both do or
where neither does), in regions interpolated from the survey's anchors on both sides. The looks
join the survey's model frames, the whole is smoothed once, and the frames between model frames
are interpolated as the motion tracker's are. Measured effects: docs/speed.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import numpy as np

from apfd.hands.detect import HandDetector
from apfd.hands.glimpse import small_grey
from apfd.hands.params import TrackerParams
from apfd.hands.result import LEFT, RIGHT, HandTrack, RawTrack
from apfd.hands.roi import Roi, roi_from_landmarks
from apfd.hands.slots import without_other_slots
from apfd.hands.smoothing import smooth
from apfd.hands.track import crops_run
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.video import LazyFrame, as_bgr

#: crops sent to the model at once: both cores busy (crops of neighbouring frames share a call)
BATCH = 4
#: frame -> the slots (``LEFT``, ``RIGHT``) whose hand the model looks at there
PressPlan = dict[int, tuple[int, ...]]


def press_plan(survey: HandTrack, keyboard: KeyboardGeometry, onset_frames: np.ndarray, pitches: np.ndarray,
               params: TrackerParams) -> PressPlan:
    """The (frame, hand) looks the notes need: the first ``press_frames`` frames from each onset
    frame, for the hands near the key in the survey (see the module's docstring), but for those
    the survey's model already saw there."""
    layout = keyboard.layout
    _, key_cx, _ = layout.key_arrays()
    idx = np.asarray(pitches, np.int64) - layout.lowest_pitch
    n = survey.n_frames
    frames = (np.asarray(onset_frames, np.int64)[:, None] + np.arange(params.press_frames)[None, :])
    wanted = np.unique(frames[(frames >= 0) & (frames < n)])
    # each hand's extent across the keys (rectified x, white keys) in the frames the notes need
    x = np.full((n, 2, 2), np.nan)
    if len(wanted):
        rect = keyboard.to_rectified(survey.landmarks[wanted, :, :, :2].astype(np.float64))[..., 0]
        x[wanted, :, 0] = rect.min(axis=2) - params.cover_margin
        x[wanted, :, 1] = rect.max(axis=2) + params.cover_margin
    plan: dict[int, set[int]] = {}
    for i, row in enumerate(frames):
        if not 0 <= idx[i] < layout.n_keys:
            continue
        cx = float(key_cx[idx[i]])
        for f in row:
            if not 0 <= f < n:
                continue
            present = [s for s in (LEFT, RIGHT) if np.isfinite(x[f, s, 0])]
            cover = [s for s in present if x[f, s, 0] <= cx <= x[f, s, 1]]
            if present:
                plan.setdefault(int(f), set()).update(cover or present)
    # a hand the survey's model already saw in that frame is not looked at again
    seen = survey.raw.ran & (survey.raw.owner >= 0) if survey.raw is not None else np.zeros((n, 2), bool)
    plan = {f: {s for s in slots if not seen[f, s]} for f, slots in plan.items()}
    return {f: tuple(sorted(s)) for f, s in sorted(plan.items()) if s}


def planned_pass(frames: Iterable[tuple[int, np.ndarray | LazyFrame]], plan: PressPlan, survey: HandTrack,
                 params: TrackerParams, detector: HandDetector | None = None,
                 progress: Callable[[int], None] | None = None) -> HandTrack:
    """The survey's track with the model's landmarks added at ``plan``'s looks (``frames`` must
    give at least the planned frames), smoothed and interpolated again."""
    if survey.raw is None:
        raise ValueError("the survey track has no raw landmarks to add to")
    det = detector if detector is not None else HandDetector()
    raw = survey.raw.copy()
    owner = _owners(raw)
    seen = [np.flatnonzero(raw.ran[:, s] & (raw.owner[:, s] >= 0)) for s in (LEFT, RIGHT)]
    clock = {"decode": 0.0, "convert": 0.0, "landmarks": 0.0}
    batch: list[tuple[int, int, np.ndarray, Roi]] = []
    looked = 0
    source = iter(frames)
    while True:
        t0 = time.perf_counter()
        item = next(source, None)
        t1 = time.perf_counter()
        clock["decode"] += t1 - t0
        if item is None:
            break
        idx, frame = item
        slots = plan.get(idx)
        if slots:
            image = as_bgr(frame)
            small = small_grey(image) if survey.glimpses is not None else None
            batch += [(idx, s, image, _region(survey, idx, s, small, seen[s])) for s in slots]
            looked += len(slots)
            t2 = time.perf_counter()
            clock["convert"] += t2 - t1
            if len(batch) >= BATCH:
                _look(det, batch, survey, raw, owner, params)
                batch = []
            clock["landmarks"] += time.perf_counter() - t2
        if progress is not None:
            progress(idx + 1)
    t0 = time.perf_counter()
    _look(det, batch, survey, raw, owner, params)
    clock["landmarks"] += time.perf_counter() - t0
    out = smooth(raw, params.fps)
    fill_between_model_frames(out, raw)
    out.raw = raw
    out.crops = survey.crops + crops_run(det)
    out.timings = {**{f"survey.{k}": v for k, v in survey.timings.items()}, **clock}
    out.sampling = {"plan": "notes", "track_every": params.survey_every, "press_frames": params.press_frames,
                    "cover_margin": params.cover_margin, "planned_looks": looked,
                    "survey_crops": survey.crops, "press_crops": crops_run(det)}
    return out


def _region(survey: HandTrack, frame: int, slot: int, small: np.ndarray | None, seen: np.ndarray) -> Roi:
    """Where to look for ``slot``'s hand in ``frame``: the survey's region there, moved to where the
    hand's patch from the nearest frame the survey's model saw it in went (:mod:`apfd.hands.glimpse`)."""
    expected = survey.landmarks[frame, slot]
    roi = roi_from_landmarks(expected)
    if survey.glimpses is None:
        return roi
    return roi.moved(survey.glimpses.far_shift(survey.glimpses.nearest(frame, slot, seen), small, expected))


def _look(det: HandDetector, batch: list[tuple[int, int, np.ndarray, Roi]], survey: HandTrack, raw: RawTrack,
          owner: np.ndarray, params: TrackerParams) -> None:
    """Run the model on ``batch``'s regions (one call) and record the hands it finds."""
    if not batch:
        return
    found = det.follow_many([(image, roi) for _, _, image, roi in batch])

    def held(f: int, s: int) -> np.ndarray | None:
        lm = survey.landmarks[f, s]
        return lm if np.isfinite(lm).all() else None

    found = without_other_slots([(f, s) for f, s, _, _ in batch], found, held, params.same_hand_iou,
                                float(getattr(det, "box_margin", 0.05)))
    for (f, s, _, _), hand in zip(batch, found):
        if hand is not None:
            raw.ran[f, s] = True
            raw.set(f, s, hand, int(owner[f, s]))


def _owners(raw: RawTrack) -> np.ndarray:
    """[n_frames, 2] the track each frame's hand belongs to: the owner of the nearest model frame
    before it that saw the hand (after it, for frames before the first)."""
    n = len(raw.owner)
    out = np.full((n, 2), -1, np.int64)
    for s in (LEFT, RIGHT):
        seen = np.flatnonzero(raw.ran[:, s] & (raw.owner[:, s] >= 0))
        if not len(seen):
            continue
        pos = np.searchsorted(seen, np.arange(n), side="right") - 1
        out[:, s] = raw.owner[seen[np.clip(pos, 0, None)], s]
    return out


def fill_between_model_frames(track: HandTrack, raw: RawTrack) -> None:
    """Each hand's frames between two model frames of the same track, linearly between them."""
    for s in (LEFT, RIGHT):
        seen = np.flatnonzero(raw.ran[:, s] & (raw.owner[:, s] >= 0))
        for a, b in zip(seen[:-1], seen[1:]):
            if b - a > 1 and raw.owner[a, s] == raw.owner[b, s]:
                track.fill_line(s, int(a), int(b))
