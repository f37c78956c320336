"""The survey pass's tracker mechanics: anchors a fixed number of frames apart, and a lost hand
looked for along the keyboard (``TrackerParams.sweep``; docs/speed.md)."""

from __future__ import annotations

import numpy as np

from apfd.hands.params import TrackerParams, survey_params
from apfd.hands.track import _next_gap, track_video
from apfd.keyboard.geometry import KeyboardGeometry, KeyboardLayout
from tests.test_hands_track import CountingDetector, hand_landmarks

#: a level 88-key keyboard 1,040 px wide (20 px a white key) below the hands
KEYBOARD = KeyboardGeometry(np.array([[100.0, 400.0], [1140.0, 400.0], [1140.0, 500.0], [100.0, 500.0]]),
                            KeyboardLayout(21, 88))


def test_the_motion_tracker_spreads_its_anchors_only_while_still() -> None:
    p = TrackerParams(anchor_every=3, stretch=2)
    assert [_next_gap(3, True, p), _next_gap(6, True, p), _next_gap(6, False, p)] == [6, 6, 3]


def test_survey_anchors_stay_survey_every_apart_whether_or_not_the_hands_move() -> None:
    p = survey_params(TrackerParams(survey_every=12))
    assert (p.anchor_every, p.stretch, p.sweep, p.glimpse) == (12, 1, True, 0.5)
    assert [_next_gap(12, still, p) for still in (False, True)] == [12, 12]


def _leaping(n: int, leap_at: int, leap_px: float) -> dict:
    """The left hand still; the right hand leaps ``leap_px`` along the keyboard at frame ``leap_at``
    (its region, 174 px square, finds the wrist up to ~70 px off along the keyboard)."""
    return {i: [(hand_landmarks((200.0, 300.0), False), 0.1),
                (hand_landmarks((600.0 + (leap_px if i >= leap_at else 0.0), 300.0), True), 0.9)] for i in range(n)}


def _track(script: dict, n: int, sweep: bool) -> tuple[np.ndarray, CountingDetector]:
    det = CountingDetector(script)
    frames = ((i, np.array([i])) for i in range(n))
    params = TrackerParams(anchor_every=1, sweep=sweep, glimpse=None)  # (the frames are not images)
    track = track_video(frames, n, KEYBOARD, det, params=params)  # type: ignore[arg-type]
    return track.landmarks[:, 1, 0, 0], det


def test_a_hand_that_leaps_along_the_keyboard_is_found_without_a_palm_search() -> None:
    n, leap = 10, 5
    for px in (90.0, 200.0, -200.0):  # found by the enlarged region, by the shifted ones
        x, det = _track(_leaping(n, leap, px), n, sweep=True)
        assert det.palm_calls == [0]  # only the first frame's search, to start the tracks
        assert x[leap - 1] == 600.0 and np.allclose(x[leap:], 600.0 + px, atol=3.0)  # (smoothed)
    script = _leaping(n, leap, 200.0)
    # without the sweep the region alone misses it and the palm model is searched
    x, det = _track(script, n, sweep=False)
    assert leap in det.palm_calls


def test_the_sweep_does_not_take_the_other_hand() -> None:
    n, leap = 8, 4
    # the right hand leaves at frame 4; a region shifted 1.2 sides to the left finds the left hand
    script = {i: [(hand_landmarks((400.0, 300.0), False), 0.1)]
              + ([(hand_landmarks((600.0, 300.0), True), 0.9)] if i < leap else []) for i in range(n)}
    det = CountingDetector(script)
    frames = ((i, np.array([i])) for i in range(n))
    track = track_video(frames, n, KEYBOARD, det, params=TrackerParams(anchor_every=1, sweep=True, glimpse=None))  # type: ignore[arg-type]
    seen = track.seen()
    assert seen[:, 0].all() and seen[:leap, 1].all() and not seen[leap:, 1].any()
    assert np.allclose(track.landmarks[:, 0, 0, 0], 400.0)
    assert any(f >= leap for f in det.palm_calls)  # the lost right hand is searched for
