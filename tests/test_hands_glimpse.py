"""A moved hand's region re-found by its patch (``apfd.hands.glimpse``): the match itself, and the
survey and the press looks finding a hand that glided past its region without walking the gap,
sweeping the keyboard or searching palms."""

from __future__ import annotations

import numpy as np
import pytest

from apfd.hands.glimpse import SCALE, Patch, small_grey
from apfd.hands.params import TrackerParams, survey_params
from apfd.hands.planned import planned_pass
from apfd.hands.result import RIGHT
from apfd.hands.roi import Roi
from apfd.hands.track import track_video
from apfd.keyboard.geometry import KeyboardGeometry, KeyboardLayout
from test_hands_track import ScriptedDetector, hand_landmarks

#: a level 88-key keyboard 1,040 px wide (20 px a white key) below the hands
KB = KeyboardGeometry(np.array([[100.0, 400.0], [1140.0, 400.0], [1140.0, 500.0], [100.0, 500.0]]),
                      KeyboardLayout(21, 88))
H, W = 560, 1280
_RNG = np.random.default_rng(7)
#: the hand's look: a fixed random texture (what a real hand's back and fingers give the match)
SKIN = _RNG.integers(60, 200, (130, 130, 3), dtype=np.uint8)


def keyboard_background() -> np.ndarray:
    img = np.full((H, W, 3), 90, np.uint8)
    img[400:500, 100:1140] = 235
    img[400:500, 100:1140:20] = 40  # the gaps between white keys
    return img


def paint(index: int, wrists: list[tuple[float, float]]) -> np.ndarray:
    """A frame with a hand texture over each wrist, the frame index written in its first pixel."""
    img = keyboard_background()
    for x, y in wrists:
        x0, y0 = int(x) - 65, int(y) - 110
        cut = max(0, -x0)  # a hand reaching past the left edge
        img[y0 : y0 + 130, x0 + cut : x0 + 130] = SKIN[:, cut:]
    img[0, 0] = (index % 256, index // 256, 0)
    return img


def _index(image: np.ndarray) -> int:
    return int(image[0, 0, 0]) + 256 * int(image[0, 0, 1])


class PaintedDetector(ScriptedDetector):
    """The scripted detector on painted frames (the index read from the first pixel); counts crops."""

    def __init__(self, script: dict) -> None:
        super().__init__(script)
        self.crops = 0

    def palm_rois(self, image, keyboard=None, plan=None):
        return super().palm_rois(np.array([_index(image)]), keyboard, plan)

    def hands_from_rois(self, image, rois):
        self.crops += len(rois)
        return super().hands_from_rois(np.array([_index(image)]), rois)

    def follow_many(self, crops):
        self.crops += len(crops)
        return super().follow_many([(np.array([_index(image)]), r) for image, r in crops])


def glide(n: int, at: int, px: float) -> dict[int, list[tuple[float, float]]]:
    """Wrists per frame: the left hand still; the right hand glides ``px`` along the keyboard over
    the three frames from ``at`` (far past what its region reaches, ~87 px off centre)."""
    out = {}
    for i in range(n):
        t = min(max((i - at) / 3.0, 0.0), 1.0)
        out[i] = [(250.0, 380.0), (650.0 + px * t, 380.0)]
    return out


def script_of(wrists: dict) -> dict:
    return {i: [(hand_landmarks(w[0], False), 0.1), (hand_landmarks(w[1], True), 0.9)] for i, w in wrists.items()}


def test_a_patch_is_found_where_the_hand_moved_and_not_where_it_is_gone() -> None:
    before, after = paint(0, [(600.0, 380.0)]), paint(1, [(680.0, 384.0)])
    at = hand_landmarks((600.0, 380.0), True)
    patch = Patch.cut(small_grey(before), at)
    assert patch is not None
    shift = patch.shift(small_grey(after), at)
    assert shift is not None and np.allclose(shift, (80.0, 4.0), atol=1.0 / SCALE)
    assert np.allclose(patch.shift(small_grey(before), at), (0.0, 0.0))
    assert patch.shift(small_grey(keyboard_background()), at) is None  # nothing like it there: unsure


def test_a_hand_reaching_past_the_frames_edge_is_not_taken_to_have_moved() -> None:
    at = hand_landmarks((30.0, 380.0), True)  # its box reaches ~18 px past the left edge
    frame = paint(0, [(40.0, 380.0)])
    patch = Patch.cut(small_grey(frame), at)
    assert patch is not None and patch.dx > 0  # cut at the edge
    shift = patch.shift(small_grey(frame), at)
    assert shift is not None and np.allclose(shift, (0.0, 0.0), atol=1.0 / SCALE)
    moved = paint(1, [(100.0, 380.0)])
    shift = patch.shift(small_grey(moved), at)
    assert shift is not None and abs(shift[0] - 60.0) <= 1.0 / SCALE + 1.0


def run_survey(wrists: dict, n: int, glimpse: float | None):
    det = PaintedDetector(script_of(wrists))
    frames = ((i, paint(i, wrists[i])) for i in range(n))
    params = survey_params(TrackerParams(survey_glimpse=glimpse))
    return track_video(frames, n, KB, det, params=params), det  # type: ignore[arg-type]


def run_motion(wrists: dict, n: int, glimpse: float | None):
    det = PaintedDetector(script_of(wrists))
    frames = ((i, paint(i, wrists[i])) for i in range(n))
    return track_video(frames, n, KB, det, params=TrackerParams(glimpse=glimpse)), det  # type: ignore[arg-type]


@pytest.mark.parametrize("px", [100.0, -100.0])
def test_the_survey_finds_a_glided_hand_by_its_patch_without_walking_the_gap(px: float) -> None:
    n, at = 40, 16  # anchors 12 frames apart: the glide lies between 12 and 24
    wrists = glide(n, at, px)
    track, det = run_survey(wrists, n, glimpse=0.5)
    without, det_without = run_survey(wrists, n, glimpse=None)
    truth = np.array([w[1][0] for w in wrists.values()])
    for t in (track, without):  # both follow the hand through the glide
        np.testing.assert_allclose(t.landmarks[:, RIGHT, 0, 0], truth, atol=2.0)
    looked = np.flatnonzero(track.raw.ran[:, RIGHT]).tolist()
    assert not {13, 14, 22, 23} & set(looked)  # the gap is bisected where the hand moved, not walked
    assert set(range(12, 25)) <= set(np.flatnonzero(without.raw.ran[:, RIGHT]))  # walked
    assert det.palm_calls == det_without.palm_calls == [0]  # no palm search after the first frame's
    assert det.crops < det_without.crops
    assert track.glimpses is not None and (24, RIGHT) in track.glimpses.by_frame
    assert without.glimpses is None


def test_the_motion_tracker_finds_a_hand_that_leapt_between_anchors_without_a_search() -> None:
    n = 30
    # the right hand leaps 100 px along the keyboard between frames 9 and 10 (anchors 3 frames apart)
    wrists = {i: [(250.0, 380.0), (650.0 + (100.0 if i >= 10 else 0.0), 380.0)] for i in range(n)}
    track, det = run_motion(wrists, n, glimpse=0.5)
    without, det_without = run_motion(wrists, n, glimpse=None)
    truth = np.array([w[1][0] for w in wrists.values()])
    np.testing.assert_allclose(track.landmarks[:, RIGHT, 0, 0], truth, atol=2.0)
    assert det.palm_calls == [0] and det.crops < det_without.crops
    assert np.isfinite(without.landmarks[:, RIGHT, 0, 0]).all()  # found again without it, at more cost
    # off in the motion tracker by default (its notes stay as they were), on in the survey's
    assert TrackerParams().glimpse is None and survey_params(TrackerParams()).glimpse == 0.5


def test_a_press_is_looked_at_where_the_hands_patch_went_since_the_survey_saw_it() -> None:
    n, press = 40, 17
    still = {i: [(250.0, 380.0), (650.0, 380.0)] for i in range(n)}
    survey, _ = run_survey(still, n, glimpse=0.5)
    assert not survey.raw.ran[press].any() and survey.landmarks[press, RIGHT, 0, 0] == pytest.approx(650.0)
    # in the press frame the right hand is 100 px along the keyboard: past its region's reach
    moved = {**still, press: [(250.0, 380.0), (750.0, 380.0)]}

    def look(glimpses):
        survey.glimpses = glimpses
        frames = ((i, paint(i, moved[i])) for i in range(n))
        return planned_pass(frames, {press: (RIGHT,)}, survey, TrackerParams(),  # type: ignore[arg-type]
                            PaintedDetector(script_of(moved)))

    kept = survey.glimpses
    assert look(kept).raw.landmarks[press, RIGHT, 0, 0] == pytest.approx(750.0)
    assert not look(None).raw.ran[press, RIGHT]  # the survey's region alone misses it


def test_a_region_moves_by_a_shift_and_stays_without_one() -> None:
    roi = Roi(1.0, 2.0, 3.0, 0.5)
    assert roi.moved(np.array([1.0, -2.0])) == Roi(2.0, 0.0, 3.0, 0.5) and roi.moved(None) is roi
