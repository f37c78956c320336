import numpy as np
import pytest

from apfd.assignment.assigner import AssignParams, FingerAssigner, notes_table, piece_confidence
from apfd.contract import validate_notes
from apfd.midi import Notes
from tests.helpers import scenario


def pig_of(table):
    return np.array(table.column("pig_finger").to_pylist())


@pytest.mark.parametrize("mode", ["paper", "improved"])
def test_every_note_gets_the_finger_over_its_key(mode):
    kb, lm, notes, truth, fps, offset = scenario()
    assigner = FingerAssigner(lm, kb, fps, AssignParams(mode=mode))
    probs, n_frames, status = assigner.distributions(notes, offset)
    assert (status == "ok").all()
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-9)
    table = validate_notes(notes_table("v", notes, offset, probs, n_frames, status))
    assert (pig_of(table) == truth).mean() == 1.0
    # paper: neighbours one key width away keep ~1/(1 + 2 e^-1/2) = 0.45; improved: resting
    # fingertips in front of the keys are ruled out by the depth cue
    assert min(table.column("confidence").to_pylist()) > (0.35 if mode == "paper" else 0.8)


def test_gaussian_probability_matches_the_paper_formula():
    """One frame, two fingertips at 0 and 1 key widths from the key centre: p = N(0)/(N(0)+N(1))."""
    kb, lm, notes, _, fps, offset = scenario(seconds=4)
    lm = np.full((10, 2, 21, 3), np.nan, dtype=np.float32)
    layout = kb.layout
    pitch = 60
    cx = layout.centre_x(pitch)
    lm[:, 1, 8, :2] = kb.to_image(np.array([[cx, 0.8]]))[0]  # R2 on the key
    lm[:, 1, 12, :2] = kb.to_image(np.array([[cx + 1.0, 0.8]]))[0]  # R3 one key width away
    one = Notes.from_arrays([0.0], [1.0], [pitch], [80])
    per_note = dict(sequence=False, self_calibrate=False, key_outline=False, hand_cues=False)  # the per-frame Gaussians alone
    a = FingerAssigner(lm, kb, 25.0, AssignParams(mode="improved", window_frames=1, calibration_scale=1.0, **per_note))
    probs, _, _ = a.distributions(one, 0.0)
    expected = 1.0 / (1.0 + np.exp(-0.5))
    assert probs[0, 6] == pytest.approx(expected, abs=1e-6)
    assert probs[0, 7] == pytest.approx(1 - expected, abs=1e-6)
    # calibrated (the default): the same Gaussians with sigma x 0.35, i.e. a temperature
    probs, _, _ = FingerAssigner(lm, kb, 25.0, AssignParams(window_frames=1, **per_note)).distributions(one, 0.0)
    assert probs[0, 6] == pytest.approx(1.0 / (1.0 + np.exp(-0.5 / 0.35**2)), abs=1e-6)


def test_later_frames_weigh_less():
    kb, *_ = scenario(seconds=4)
    lm = np.full((10, 2, 21, 3), np.nan, dtype=np.float32)
    cx = kb.layout.centre_x(60)
    lm[0, 1, 8, :2] = kb.to_image(np.array([[cx, 0.8]]))[0]  # frame 0: R2 on the key
    lm[1:, 1, 12, :2] = kb.to_image(np.array([[cx, 0.8]]))[0]  # frames 1..: R3 on the key
    one = Notes.from_arrays([0.0], [1.0], [60], [80])
    params = AssignParams(half_life_frames=1.0, window_frames=2, sequence=False, self_calibrate=False, key_outline=False,
                          hand_cues=False)
    probs, n_frames, _ = FingerAssigner(lm, kb, 25.0, params).distributions(one, 0.0)
    assert probs[0, 6] == pytest.approx(1 / 1.5) and probs[0, 7] == pytest.approx(0.5 / 1.5)
    assert n_frames[0] == 2


def test_depth_cue_rejects_a_fingertip_in_front_of_the_keys():
    kb, *_ = scenario(seconds=4)
    lm = np.full((4, 2, 21, 3), np.nan, dtype=np.float32)
    cx = kb.layout.centre_x(60)
    lm[:, 1, 8, :2] = kb.to_image(np.array([[cx, 1.6]]))[0]  # R2 exactly above in x but in front of the keys
    lm[:, 1, 12, :2] = kb.to_image(np.array([[cx + 0.8, 0.8]]))[0]  # R3 close, on the keys
    one = Notes.from_arrays([0.0], [0.1], [60], [80])
    improved, _, _ = FingerAssigner(lm, kb, 25.0, AssignParams("improved")).distributions(one, 0.0)
    paper, _, _ = FingerAssigner(lm, kb, 25.0, AssignParams("paper")).distributions(one, 0.0)
    assert improved[0].argmax() == 7 and paper[0].argmax() == 6


def test_statuses_for_unseen_hands_outside_video_and_keyboard():
    kb, lm, *_ = scenario(seconds=4)
    lm[:] = np.nan
    notes = Notes.from_arrays([1.0, 100.0, 1.0], [1.2, 100.2, 1.2], [60, 60, 10], [80, 80, 80])
    probs, n_frames, status = FingerAssigner(lm, kb, 25.0).distributions(notes, 0.0)
    by_pitch = dict(zip(zip(notes.pitch.tolist(), notes.onset.tolist()), status.tolist()))
    assert by_pitch[(60, 1.0)] == "no_hand"
    assert by_pitch[(60, 100.0)] == "outside_video"
    assert by_pitch[(10, 1.0)] == "outside_keyboard"
    table = validate_notes(notes_table("v", notes, 0.0, probs, n_frames, status))
    assert table.column("probs").null_count == 3


def test_piece_confidence_is_product_of_maxima():
    pc, mlc = piece_confidence(np.array([0.5, 0.8, np.nan]))
    assert pc == pytest.approx(0.4)
    assert mlc == pytest.approx(np.log(0.4) / 2)


def test_chord_notes_get_different_fingers() -> None:
    from apfd.assignment.chords import chords, exclusive_marginals

    onsets = np.array([0.0, 0.01, 0.02, 1.0, 2.0, 2.005])
    ok = np.array([True, True, True, True, True, False])
    groups = chords(onsets, ok, 0.03)
    assert [list(g) for g in groups] == [[0, 1, 2]]  # note 5 is not measured, note 3 and 4 are alone
    probs = np.full((6, 10), 0.01)
    probs[0, 6] = probs[1, 6] = 0.9  # two notes both lean to R2 ...
    probs[0, 7] = 0.5  # ... the first less surely (its runner-up is R3)
    probs[2, 8] = 0.9
    probs /= probs.sum(axis=1, keepdims=True)
    out = exclusive_marginals(probs, groups)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    assert out[1].argmax() == 6 and out[0].argmax() == 7 and out[2].argmax() == 8
    np.testing.assert_array_equal(out[3:], probs[3:])  # notes outside chords untouched
    # brute force: the marginal of note 0 over injective assignments of the 3-note chord
    import itertools

    brute = np.zeros(10)
    for a, b, c in itertools.product(range(10), repeat=3):
        if len({a, b, c}) == 3:
            brute[a] += probs[0, a] * probs[1, b] * probs[2, c]
    np.testing.assert_allclose(out[0], brute / brute.sum())


def test_dip_blend_moves_the_finger_point_towards_the_joint() -> None:
    from apfd.assignment.assigner import fingertips

    lm = np.zeros((1, 2, 21, 3))
    lm[0, 1, 8, :2] = (100.0, 50.0)  # R2 tip
    lm[0, 1, 7, :2] = (100.0, 70.0)  # R2 DIP
    assert fingertips(lm)[0, 6].tolist() == [100.0, 50.0]
    assert fingertips(lm, 0.25)[0, 6].tolist() == [100.0, 55.0]
