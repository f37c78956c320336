"""The sequence decode and the per-video tip calibration (issue 20, docs/assignment.md)."""

import itertools

import numpy as np
import pytest

from apfd.assignment.assigner import AssignParams, FingerAssigner
from apfd.assignment.calibration import TipCalibration
from apfd.assignment.decode import decode, forward_backward, transition
from apfd.midi import Notes
from apfd.pipeline import stages
from tests.helpers import scenario


def test_forward_backward_matches_brute_force():
    rng = np.random.default_rng(3)
    m = 4
    emission = rng.normal(size=(m, 5))
    trans = [rng.normal(size=(5, 5)) for _ in range(m - 1)]
    marg = forward_backward(emission, trans)
    brute = np.zeros((m, 5))
    for path in itertools.product(range(5), repeat=m):
        w = sum(emission[i, f] for i, f in enumerate(path)) + sum(trans[i][a, b] for i, (a, b) in enumerate(zip(path, path[1:])))
        for i, f in enumerate(path):
            brute[i, f] += np.exp(w)
    np.testing.assert_allclose(marg, brute / brute.sum(axis=1, keepdims=True), atol=1e-9)


def _probs(rows):
    """[n, 10] from right-hand rows of 5."""
    p = np.zeros((len(rows), 10))
    p[:, 5:] = np.array(rows, dtype=float)
    return p / p.sum(axis=1, keepdims=True)


def test_alternating_keys_get_different_fingers():
    # E5 (clearly the little finger), then D#5 a fifth of a second later: a tie between 4 and 5
    notes = Notes.from_arrays([0.0, 0.2], [0.18, 0.38], [76, 75], [80, 80])
    probs = _probs([[0.001, 0.001, 0.001, 0.01, 0.987], [0.001, 0.001, 0.01, 0.494, 0.494]])
    centre = np.array([30.5, 30.0])
    out = decode(probs, notes, centre, np.ones(2, bool))
    assert out[1, 8] > 0.9  # R4
    np.testing.assert_allclose(out.sum(axis=1), 1.0)


def test_chord_notes_in_order_and_a_held_key_blocks_its_finger():
    notes = Notes.from_arrays([0.0, 0.0], [0.5, 0.5], [60, 64], [80, 80])
    lower_then_higher = transition(0, 1, notes, np.array([23.5, 25.5]), 1, 0.03)
    assert lower_then_higher[1, 0] < -5 and lower_then_higher[0, 0] < -5  # 2 then 1; 1 twice
    assert lower_then_higher[0, 2] == 0.0  # thumb below the middle finger
    held = Notes.from_arrays([0.0, 0.3], [1.0, 0.5], [60, 62], [80, 80])
    t = transition(0, 1, held, np.array([23.5, 24.5]), 1, 0.03)
    assert t[1, 1] < -5 and t[1, 2] == 0.0


def test_self_calibration_recovers_a_systematic_shift():
    kb, lm, notes, truth, fps, offset = scenario(seconds=12)
    shifted = lm.copy()
    for hand, dx in ((0, -0.3), (1, 0.3)):
        rect = kb.to_rectified(shifted[:, hand, :, :2].astype(np.float64))
        rect[..., 0] += dx
        shifted[:, hand, :, :2] = kb.to_image(rect)
    a = FingerAssigner(shifted, kb, fps, AssignParams())
    probs, _, status = a.distributions(notes, offset)
    assert a.calibration is not None
    assert a.calibration.hand_dx[0] == pytest.approx(-0.3, abs=0.06)
    assert a.calibration.hand_dx[1] == pytest.approx(0.3, abs=0.06)
    best = np.nanargmax(probs, axis=1)
    pig = np.where(best < 5, -(best % 5 + 1), best % 5 + 1)
    assert (pig == truth).mean() == 1.0


def test_assignment_reports_its_calibration_and_paper_mode_does_not_decode():
    kb, lm, notes, _, fps, offset = scenario(seconds=6)
    a = FingerAssigner(lm, kb, fps, AssignParams())
    result = stages.assign_fingers("v", notes, a, stages.find_offset(None, notes, a, offset, None))
    cal = result.calibration
    assert set(cal) >= {"hand_dx", "finger_dx", "finger_notes", "dy"}
    assert abs(cal["hand_dx"]["R"]) < 0.06
    paper = FingerAssigner(lm, kb, fps, AssignParams(mode="paper"))
    assert not (paper.params.sequence or paper.params.self_calibrate or paper.params.key_outline)
    paper.distributions(notes, offset)
    assert paper.calibration is None
    assert TipCalibration.none().to_json()["hand_dx"] == {"L": 0.0, "R": 0.0}


def test_an_unseen_hand_takes_a_key_no_seen_finger_is_near():
    kb, lm, notes, _, fps, offset = scenario(seconds=6.0)
    # hide the left hand and move the right one ten white keys away: every note is then the unseen
    # hand's (an open question among its fingers), not the far right hand's with certainty
    lm = lm.copy()
    lm[:, 0] = np.nan
    lm[:, 1, :, 0] += 10 * kb.width_px / kb.layout.n_white
    probs, _, status = FingerAssigner(lm, kb, fps, AssignParams()).distributions(notes, offset)
    ok = status == "ok"
    assert ok.sum() > 5 and (probs[ok, :5].sum(axis=1) > 0.9).all()
    probs, _, status = FingerAssigner(lm, kb, fps, AssignParams(hand_cues=False)).distributions(notes, offset)
    assert (probs[status == "ok", 5:].sum(axis=1) > 0.9).all()  # without the cue: the far hand


def test_a_tucked_finger_is_not_pressing():
    from apfd.assignment.assigner import finger_extension

    lm = np.zeros((4, 2, 21, 3))
    lm[:, :, 5, 0], lm[:, :, 8, 0] = 0.0, 10.0  # the index: knuckle to tip 10 px
    lm[3, 1, 8, 0] = 4.0  # the right index tucked in, in the last frame
    ext = finger_extension(lm)
    assert ext[0, 6] == pytest.approx(1.0) and ext[3, 6] == pytest.approx(0.4)


def test_the_same_finger_is_unlikely_on_a_neighbouring_key_less_so_when_the_hand_shifts():
    from apfd.assignment.decode import SAME_FINGER_FAST, SAME_FINGER_SLOW

    def same_finger(pitches, centres):
        notes = Notes.from_arrays([0.0, 0.2], [0.18, 0.38], pitches, [80, 80])
        return transition(0, 1, notes, np.array(centres), 1, 0.03)

    assert same_finger([76, 75], [30.5, 30.0])[4, 4] == -SAME_FINGER_FAST  # E5-D#5: an alternation
    shift = same_finger([81, 85], [33.5, 35.8])  # A5 then C#6: the little finger, the hand shifting
    assert shift[4, 4] == -SAME_FINGER_SLOW
    leap = same_finger([72, 88], [30.5, 39.5])  # C5 then E6: the hand leaps, any finger may take it
    assert leap[4, 4] == 0.0 and leap[3, 1] == 0.0


def _one_note_hand(kb, tips_x, frames=12, depth=0.8):
    """Landmarks with only the right hand's five tips seen, at rectified x ``tips_x`` [frames, 5]."""
    lm = np.full((frames, 2, 21, 3), np.nan)
    for f in range(5):
        pts = np.stack([tips_x[:, f], np.full(frames, depth)], axis=1)
        lm[:, 1, (4, 8, 12, 16, 20)[f], :2] = kb.to_image(pts)
    return lm


def test_two_far_tips_are_not_a_sure_answer():
    # the key lies 1.5 white keys from the index and 1.75 from the middle finger: neither is on it,
    # the landmark model has misplaced one; the nearer is no longer certain (it was 0.98)
    kb, *_ = scenario(seconds=4)
    c = kb.layout.centre_x(60)
    tips = np.tile(np.array([c - 5.0, c - 1.5, c + 1.75, c + 5.0, c + 6.0]), (12, 1))
    lm = _one_note_hand(kb, tips)
    notes = Notes.from_arrays([0.2], [0.35], [60], [80])
    plain = {"sequence": False, "self_calibrate": False, "hand_cues": False, "jitter_scale": 0.0, "disorder_scale": 0.0}
    sure = FingerAssigner(lm, kb, 25.0, AssignParams(robust_weight=0.0, **plain)).distributions(notes, 0.0)[0]
    robust = FingerAssigner(lm, kb, 25.0, AssignParams(**plain)).distributions(notes, 0.0)[0]
    assert sure[0].max() > 0.95 and sure[0].argmax() == 6
    assert robust[0].argmax() == 6 and robust[0].max() < 0.75


def test_a_jumping_landmark_and_a_reversed_hand_are_not_trusted():
    from apfd.assignment.assigner import hand_disorder, tip_jitter

    x = np.zeros((6, 10))
    x[3, 7] = 2.0  # one frame's jump
    x[:, 2] = [0, 0, 3, 3, 3, 3]  # a finger arriving on its key and staying
    j = tip_jitter(x)
    assert j[3, 7] == 2.0 and j[2, 2] == 0.0 and j[0].sum() == 0.0
    ordered = np.tile(np.array([4.0, 3.0, 2.0, 1.0, 0.0, 10.0, 11.0, 12.0, 13.0, 14.0]), (2, 1))
    assert (hand_disorder(ordered) == 0).all()
    reversed_right = ordered.copy()
    reversed_right[1, 6:] = [13.0, 12.8, 12.6, 12.4]  # the right hand's long fingers bunched, reversed
    d = hand_disorder(reversed_right)
    assert (d[1, 5:] > 1.0).all() and (d[1, :5] == 0).all() and (d[0] == 0).all()


def test_the_doubts_column_says_why_each_unsure_note_is_unsure():
    from apfd.assignment.doubts import doubts_column

    confidence = np.array([0.99, 0.6, 0.8, np.nan, 0.95, 0.7])
    measured = np.array([True, True, True, False, True, True])
    unsure = [{"note_index": 1, "confidence": 0.6, "reasons": ["close_call", "prior_disagrees"]}]
    support = np.array([1.0, 1.0, 0.5, 1.0, 1.0, 1.0])  # note 2's window fits the clock worse
    transcribed = np.array([1.0, 0.95, 1.0, 1.0, 1.0, 0.3])  # note 5: the transcription doubts it
    assert doubts_column(confidence, measured, unsure, support, transcribed) == [
        [], ["close_call", "prior_disagrees"], ["weak_alignment"], None, [], ["unsure_note"]]
    # without a decode (paper mode), a pairing or a transcription: unsure notes with no reason known
    assert doubts_column(confidence, measured, None, None, None) == [[], [], [], None, [], []]
