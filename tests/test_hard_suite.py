"""The hard suite (issue 20) on the drawn landmarks (no video, no landmark model: seconds).

The renderer's truth is the contact point; the drawn fingertip sits on the nail, a seeded offset
away, and fingers that played recently hover over their keys. The full suite, through the video
and the landmark model, is ``scripts/hard_suite.py`` (docs/assignment.md)."""

from dataclasses import replace

import numpy as np
import pytest

from apfd.assignment.assigner import AssignParams, FingerAssigner, notes_table
from apfd.assignment.evaluate import evaluate
from apfd.hands.topology import TIPS
from apfd.synth.render import Performer, RenderOptions, make_camera, tip_offsets
from apfd.synth.sample import make_notes
from apfd.keyboard.geometry import parse_pitch
from apfd.synth.score import HARD_SCORES, hard_score
from apfd.synth.suite import HARD_SUITE, hard_landmarks

PREVIOUS = AssignParams(sequence=False, self_calibrate=False, key_outline=False)


def accuracy(name: str, params: AssignParams) -> tuple[float, float]:
    import polars as pl

    kb, lm, notes, truth, fps, offset = hard_landmarks(name)
    probs, n_frames, status = FingerAssigner(lm, kb, fps, params).distributions(notes, offset)
    table = notes_table("x", notes, offset, probs, n_frames, status)
    r = evaluate(pl.from_arrow(table).select("pitch", "onset_s", "hand", "finger", "confidence"), truth)
    return r["accuracy"], next(t for t in r["table"] if t["threshold"] == 0.5)["precision"]


def test_pitch_names_and_playable_hard_scores():
    assert (parse_pitch("E5"), parse_pitch("D#5"), parse_pitch("Bb3"), parse_pitch("C4")) == (76, 75, 58, 60)
    for name in HARD_SCORES:
        notes = hard_score(name)
        assert len(notes) >= 20
        for a in notes:  # a finger never holds two keys
            for b in notes:
                if a is not b and a.hand == b.hand and a.finger == b.finger and a.pitch != b.pitch:
                    assert a.offset <= b.onset or b.offset <= a.onset


def test_drawn_tip_is_offset_from_the_contact_point_only_when_asked():
    seed, score, opts = HARD_SUITE["fuer elise"]
    for scale in (0.0, 1.0):
        o = RenderOptions(**{**opts, "tip_offset": scale})
        notes, off = make_notes(seed, 14.0, o, score)
        vn = [replace(n, onset=n.onset + off, offset=n.offset + off) for n in notes]
        cam = make_camera(o, seed)
        perf = Performer.create(vn, cam, o, seed)
        n = vn[10]
        tip = perf.skeletons(n.onset, cam)[n.hand][0].joints[TIPS[n.finger - 1]]
        drawn = cam.image.to_rectified(tip[None])[0]
        contact = perf.plans[n.hand].target(n)
        expected = contact + scale * tip_offsets(n.hand, seed)[n.finger - 1]
        np.testing.assert_allclose(drawn, expected, atol=1e-6)


def test_the_previous_default_fails_where_the_new_one_holds():
    # the failure of issue 20, reproduced: alternations on white-black pairs
    before, _ = accuracy("trills white-black", PREVIOUS)
    after, precision = accuracy("trills white-black", AssignParams())
    assert before < 0.9 and after >= 0.98 and precision >= 0.98


@pytest.mark.parametrize("name,least", [("fuer elise", 0.98), ("thumb under", 0.95),
                                        ("broken chords, thumb on black", 0.98)])
def test_new_default_on_hard_cases(name, least):
    # "thumb under" at 0.95 since issue 29: on these drawn landmarks the musical prior breaks one
    # near tie the wrong way (the left D#3, L3 at 0.60 against L2 at 0.25 from the picture, L2 at 0.69
    # after the prior; 29 of 30 right); through the video (scripts/hard_suite.py) the case is 1.000
    acc, precision = accuracy(name, AssignParams())
    assert acc >= least and precision >= least
    if name == "thumb under":
        assert accuracy(name, AssignParams(prior_weight=0.0))[0] >= 0.98


def test_two_hands_never_share_a_key_in_the_hard_render():
    # a free finger over a key the other hand presses curls in (its tip off the key's front part),
    # and the hand that crossed over is drawn on top
    seed, score, opts = HARD_SUITE["hands close and crossing"]
    o = RenderOptions(**opts)
    notes, off = make_notes(seed, 12.0, o, score)
    vn = [replace(n, onset=n.onset + off, offset=n.offset + off) for n in notes]
    perf = Performer.create(vn, make_camera(o, seed), o, seed)
    crossed = 0
    for n in vn:
        t = n.onset + 0.02
        contacts = perf.contacts(t)
        other = "R" if n.hand == "L" else "L"
        tips, press = contacts[other]
        x = perf.plans[n.hand].target(n)[0]
        free = (press <= 0) & (np.abs(tips[:, 0] - x) < 0.5)
        assert (tips[free, 1] > 1.0).all()
        crossed += perf.on_top(t) == "L"
    assert crossed >= 2  # the left hand over the right at its crossing notes


def test_new_default_on_the_crossing_case():
    acc, precision = accuracy("hands close and crossing", AssignParams())
    before, _ = accuracy("hands close and crossing", replace(PREVIOUS, hand_cues=False))  # issue 5's default
    assert acc >= 0.95 and precision >= 0.95 and before < acc


def test_a_hovering_finger_never_stretches_the_hand():
    # a finger left over its last key must not hold the hand back when the others leap (the left
    # thumb was drawn 14 white keys from its index finger at the crossing)
    from apfd.synth.hands import REACH
    from apfd.synth.suite import hard_seconds

    for name, (seed, score, opts) in HARD_SUITE.items():
        o = RenderOptions(**opts)
        notes, off = make_notes(seed, hard_seconds(seed, score), o, score)
        vn = [replace(n, onset=n.onset + off, offset=n.offset + off) for n in notes]
        perf = Performer.create(vn, make_camera(o, seed), o, seed)
        for plan in perf.plans.values():
            for g in plan.groups:
                gaps = np.abs(np.diff(g.pos[:, 0]))
                assert abs(g.pos[4, 0] - g.pos[0, 0]) <= sum(REACH) + 1e-6, name
                assert gaps[1:].max() <= max(REACH[1:]) + 0.8, name


def test_an_experiments_saved_track_is_named_by_the_tracker_it_came_from(tmp_path):
    from apfd.hands.params import TrackerParams
    from apfd.synth.suite import track_file

    motion, notes = track_file(tmp_path, TrackerParams()), track_file(tmp_path, TrackerParams(model_frames="notes"))
    assert motion == track_file(tmp_path, TrackerParams()) and motion.parent == tmp_path
    assert len({motion, notes, track_file(tmp_path, TrackerParams(survey_glimpse=None))}) == 3
