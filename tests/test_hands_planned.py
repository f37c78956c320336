"""Note-planned model frames: the plan of looks, the planned pass over a survey, the decoder that
leaves unneeded frames undecoded, and the stages end to end on a rendered performance."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from apfd.hands.params import TrackerParams, survey_params
from apfd.hands.planned import planned_pass, press_plan
from apfd.hands.result import LEFT, RIGHT, HandTrack
from apfd.hands.track import track_video
from apfd.keyboard.geometry import KeyboardGeometry, KeyboardLayout
from test_hands_track import ScriptedDetector, hand_landmarks

#: a 1040-px keyboard of 52 white keys: 20 px a white key, x = 20 * white index + 100
KB = KeyboardGeometry(np.array([[100, 200], [1140, 200], [1140, 300], [100, 300]], float), KeyboardLayout(21, 88))
LEFT_X, RIGHT_X = 300.0, 800.0  # wrists: white keys ~10 and ~35 (the hands span ~2 keys either side)


def white_pitch(white_index: int) -> int:
    """The pitch of the white key ``white_index`` (0 = A0) of the 88-key layout."""
    return [p for p in KB.layout.pitches if p % 12 in (0, 2, 4, 5, 7, 9, 11)][white_index]


def still_hands(n: int, right_from: int = 0) -> dict[int, list[tuple[np.ndarray, float]]]:
    """Both hands still over the keys; the right one appears at frame ``right_from``."""
    return {i: [(hand_landmarks((LEFT_X, 320.0), False, size=40), 0.1)]
            + ([(hand_landmarks((RIGHT_X, 320.0), True, size=40), 0.9)] if i >= right_from else [])
            for i in range(n)}


def survey_of(script: dict, n: int, params: TrackerParams) -> tuple[HandTrack, ScriptedDetector]:
    det = ScriptedDetector(script)
    frames = ((i, np.array([i])) for i in range(n))
    return track_video(frames, n, None, det, params=survey_params(params)), det  # type: ignore[arg-type]


def test_the_survey_steps_every_survey_every_frames_and_keeps_its_raw_landmarks():
    params = TrackerParams()
    survey, _ = survey_of(still_hands(60), 60, params)
    anchors = np.flatnonzero(survey.raw.ran.any(axis=1))
    assert anchors.tolist() == list(range(0, 60, params.survey_every)) + [59]
    assert survey.seen().all()  # the frames between are interpolated
    assert survey.crops == 0  # the scripted detector runs no model


def test_the_plan_looks_at_each_press_for_the_hand_over_its_key_only():
    params = TrackerParams(press_frames=2, cover_margin=1.0)
    survey, _ = survey_of(still_hands(60, right_from=30), 60, params)
    under_left, under_right, between = white_pitch(10), white_pitch(35), white_pitch(22)
    onsets = np.array([5, 40, 41, 50, 20])
    plan = press_plan(survey, KB, onsets, np.array([under_left, under_right, under_left, between, between]), params)
    assert plan[5] == (LEFT,) and plan[6] == (LEFT,)  # both press frames
    assert plan[40] == (RIGHT,) and plan[41] == (LEFT, RIGHT)
    assert plan[42] == (LEFT,)  # the second frame of the left hand's press at 41
    assert plan[50] == (LEFT, RIGHT)  # no hand near the key: both are looked at
    assert plan[20] == (LEFT,)  # ... but only the hands that are there
    assert set(plan) == {5, 6, 20, 21, 40, 41, 42, 50, 51}


def test_a_press_on_a_frame_the_survey_looked_at_is_not_looked_at_again():
    params = TrackerParams(press_frames=2)
    survey, _ = survey_of(still_hands(60), 60, params)
    assert survey.raw.ran[24].all()  # an anchor: the survey saw both hands there
    plan = press_plan(survey, KB, np.array([24]), np.array([white_pitch(10)]), params)
    assert plan == {25: (LEFT,)}  # only the press's second frame is looked at


def test_a_key_off_the_keyboard_or_a_frame_past_the_end_plans_nothing():
    params = TrackerParams(press_frames=3)
    survey, _ = survey_of(still_hands(20), 20, params)
    plan = press_plan(survey, KB, np.array([3, 18, -5]), np.array([10, white_pitch(10), white_pitch(10)]), params)
    assert plan == {18: (LEFT,)}  # (frame 19, the last, is an anchor the survey saw; 20 is past the end)


def test_the_planned_pass_adds_the_models_landmarks_where_planned_and_interpolates_between():
    n, params = 40, TrackerParams()
    script = still_hands(n)
    survey, _ = survey_of(script, n, params)
    # the left hand moves 10 px at frame 17 only: a look there sees it, the survey's interpolation cannot
    moved = {i: list(v) for i, v in script.items()}
    moved[17] = [(hand_landmarks((LEFT_X + 10, 320.0), False, size=40), 0.1), script[17][1]]
    det = ScriptedDetector(moved)
    plan = {17: (LEFT,), 30: (LEFT, RIGHT)}
    track = planned_pass(((i, np.array([i])) for i in (17, 30)), plan, survey, params, det)  # type: ignore[arg-type]
    assert track.raw.ran[17].tolist() == [True, False] and track.raw.ran[30].all()
    assert track.landmarks[17, LEFT, 0, 0] > survey.landmarks[17, LEFT, 0, 0] + 3  # the look's hand, smoothed
    assert track.landmarks[15, LEFT, 0, 0] < track.landmarks[16, LEFT, 0, 0] < track.landmarks[17, LEFT, 0, 0]
    assert np.isfinite(track.landmarks[:, :, 0, 0]).all()
    assert track.sampling["planned_looks"] == 3 and track.sampling["plan"] == "notes"


def test_a_look_that_finds_the_other_slots_hand_is_a_miss():
    n, params = 30, TrackerParams()
    survey, _ = survey_of(still_hands(n), n, params)
    # at frame 14 the right hand's region shows only the left hand (it moved under it)
    script = {14: [(hand_landmarks((LEFT_X, 320.0), False, size=40), 0.1)]}

    class Confused(ScriptedDetector):
        def follow_many(self, crops):
            return [self._hand(*script[14][0]) for _ in crops]

    track = planned_pass([(14, np.array([14]))], {14: (RIGHT,)}, survey, params, Confused(script))  # type: ignore[arg-type]
    assert not track.raw.ran[14, RIGHT]
    assert np.allclose(track.landmarks[14, RIGHT], survey.landmarks[14, RIGHT], atol=1.0)


def _video_with_b_frames(path: Path, n: int = 48) -> Path:
    import av

    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=Fraction(25))
        s.width, s.height, s.pix_fmt = 96, 64, "yuv420p"
        s.options = {"bframes": "3", "b-pyramid": "none", "g": "24"}
        for i in range(n):
            img = np.full((64, 96, 3), (i * 5) % 255, np.uint8)
            img[10:20, (i * 2) % 80 : (i * 2) % 80 + 10] = 255
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(p)
        for p in s.encode():
            out.mux(p)
    return path


def test_frames_no_one_needs_are_not_decoded_and_the_needed_ones_are_the_same_pixels(tmp_path):
    from apfd.sparse_decode import iter_needed_frames
    from apfd.video import iter_lazy_frames

    video = _video_with_b_frames(tmp_path / "b.mp4")
    every = {i: f.bgr() for i, f in iter_lazy_frames(video)}
    needed = {3, 10, 11, 30, 47}
    got = {i: f.bgr() for i, f in iter_needed_frames(video, needed.__contains__)}
    assert needed <= set(got) and len(got) < len(every)  # the B frames no one needs were skipped
    for i, image in got.items():
        assert np.array_equal(image, every[i]), i
    nothing = [i for i, _ in iter_needed_frames(video, lambda i: False)]
    assert nothing == sorted(nothing) and len(nothing) < len(every)


@pytest.mark.slow
def test_note_planned_frames_keep_the_notes_of_the_motion_tracker_on_a_rendered_performance(sample_dir, tmp_path):
    from apfd.pipeline.params import PipelineParams, VideoInputs
    from apfd.pipeline.run import run_pipeline

    import json

    offset = json.loads((sample_dir / "meta.json").read_text())["midi_to_video_offset_s"]
    inputs = VideoInputs.of(sample_dir / "video.mp4", sample_dir / "midi.mid", offset=offset)
    planned = run_pipeline(inputs, PipelineParams.of(model_frames="notes"))
    motion = run_pipeline(inputs, PipelineParams.of(track_every=3))
    a, b = planned.table, motion.table
    same = [(h1, f1) == (h2, f2) for h1, f1, h2, f2 in zip(a.column("hand").to_pylist(), a.column("finger").to_pylist(),
                                                         b.column("hand").to_pylist(), b.column("finger").to_pylist())]
    assert np.mean(same) >= 0.95
    assert planned.meta.midi_to_video_offset_s == motion.meta.midi_to_video_offset_s == offset
    hands = planned.meta.hands
    assert hands["plan"] == "notes" and "plan" not in motion.meta.hands
    assert hands["landmark_crops"] < motion.meta.hands["landmark_crops"]
    assert set(planned.meta.timings_s) >= {"hands-survey", "hands", "align"}


@pytest.mark.slow
def test_note_planned_frames_with_no_offset_are_searched_on_the_survey_and_refined(sample_dir):
    from apfd.pipeline.params import PipelineParams, VideoInputs
    from apfd.pipeline.run import run_pipeline

    import json

    truth = json.loads((sample_dir / "meta.json").read_text())["midi_to_video_offset_s"]
    r = run_pipeline(VideoInputs.of(sample_dir / "video.mp4", sample_dir / "midi.mid"),
                     PipelineParams.of(model_frames="notes"))
    al = r.meta.alignment
    assert r.meta.hands["plan"] == "notes" and al["method"] == "video_search"
    assert abs(al["survey_offset_s"] - al["offset_s"]) <= 3.0 / r.meta.fps + 1e-9  # two frames, then up to one in quarters
    # the survey's search is coarse on a clip this short (8 s, 40 notes): 160 ms here, 8-120 ms on the
    # 20-s renders of scripts/hand_sampling.py (docs/speed.md); the motion tracker's is within a frame
    assert abs(al["offset_s"] - truth) <= 0.2


def test_a_track_is_fingerprinted_by_its_content_not_its_track_ids_or_timings():
    from apfd.fingerprint import fingerprint

    params = TrackerParams()
    a, _ = survey_of(still_hands(30), 30, params)
    b, _ = survey_of(still_hands(30), 30, params)  # new tracks: new ids from the process-wide counter
    b.timings = {k: v + 1.0 for k, v in b.timings.items()}
    assert not np.array_equal(a.raw.owner, b.raw.owner) and fingerprint(a) == fingerprint(b)
    b.landmarks[3, 0, 0, 0] += 1.0
    assert fingerprint(a) != fingerprint(b)
