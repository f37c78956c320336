"""Issue 29 ("Sure means right"): the musical prior in the sequence decode, the thumb / index swap
where the landmark model draws the thumb under the index, and the real Fuer Elise's targets."""

import numpy as np
import polars as pl
import pytest

from apfd.assignment.assigner import AssignParams, FingerAssigner, notes_table
from apfd.assignment.decode import decode
from apfd.assignment.doubts import unsure_notes
from apfd.assignment.evaluate import evaluate, load_fingering, match
from apfd.assignment.features import thumb_crossing
from apfd.assignment.prior import hand_prior
from apfd.midi import Notes
from apfd.synth.pose_faults import finger_shift, thumb_under_index
from apfd.synth.suite import hard_landmarks

#: the default before issue 29: no prior, no swap, the fingertip itself
BEFORE = AssignParams(prior_weight=0.0, swap_max=0.0, dip_blend=0.0)


def scored(lm, kb, fps, notes, offset, truth, params: AssignParams) -> dict:
    probs, n_frames, status = FingerAssigner(lm, kb, fps, params).distributions(notes, offset)
    pred = pl.from_arrow(notes_table("x", notes, offset, probs, n_frames, status))
    return outcome(pred.select("pitch", "onset_s", "hand", "finger", "confidence"), truth)


def outcome(pred: pl.DataFrame, truth: pl.DataFrame) -> dict:
    r = evaluate(pred, truth)
    m = match(pred, truth)
    wrong = ~((m["hand_pred"] == m["hand"]) & (m["finger_pred"] == m["finger"])).fill_null(False).to_numpy()
    conf = m["confidence_pred"].fill_null(-1.0).to_numpy()
    at = {t["threshold"]: t for t in r["table"]}
    return {"accuracy": r["accuracy"], "wrong": int(wrong.sum()), "wrong_sure": int((wrong & (conf > 0.9)).sum()),
            "precision_05": at[0.5]["precision"], "recall_05": at[0.5]["recall"],
            "wrong_rows": sorted(int(i) for i in m["pred_row"].to_numpy()[wrong])}


def test_thumb_crossing_is_measured_on_each_hand_s_own_side():
    x = np.full((2, 10), np.nan)
    x[0, :5] = [20.0, 21.0, 19.5, 18.5, 17.5]  # left hand: thumb 1 white key past the index (lower)
    x[0, 5:] = [30.0, 31.0, 32.0, 33.0, 34.0]  # right hand as it should be
    x[1, 5:] = [31.6, 31.0, 32.0, 33.0, 34.0]  # right thumb 0.6 past its index (higher); left unseen
    np.testing.assert_allclose(thumb_crossing(x), [[1.0, 0.0], [0.0, 0.6]])


def test_unsure_notes_say_why():
    n = 3
    evidence = np.zeros((n, 10))
    evidence[0, 5:7] = [0.55, 0.45]  # R1 / R2: a close call
    evidence[1, 6] = 1.0
    evidence[2, 7] = 1.0
    probs = evidence.copy()
    probs[1, 6:8] = [0.7, 0.3]  # the decode made it unsure
    ll = np.log(np.maximum(np.repeat(evidence[:, None, :], 2, axis=1), 1e-9))
    ll[1, 1] = np.log(np.maximum(np.roll(evidence[1], 1), 1e-9))  # its second frame points at R3
    crossed = np.zeros((n, 2, 2), bool)
    crossed[0, 1, 1] = True  # the right thumb past the index in note 0's second frame
    prior = np.full((n, 5), 0.2)
    prior[1] = [0.1, 0.1, 0.6, 0.1, 0.1]  # the prior would play note 1 with R3
    out = unsure_notes(evidence, probs, np.ones(n, bool), ll, np.ones((n, 2), bool), crossed, prior)
    assert out == [{"note_index": 0, "confidence": 0.55, "reasons": ["close_call", "thumb_index_swap"]},
                   {"note_index": 1, "confidence": 0.7, "reasons": ["prior_disagrees", "frames_disagree"]}]


def test_the_offset_search_scores_the_tips_not_the_blended_point():
    # the point halfway to the joint below the tip reaches the key later: it pulled Bach's offset late
    kb, lm, notes, truth, fps, offset = hard_landmarks("fuer elise")
    blended, tip = FingerAssigner(lm, kb, fps, AssignParams()), FingerAssigner(lm, kb, fps, AssignParams(dip_blend=0.0))
    assert blended.params.dip_blend == 0.5 and not np.allclose(blended.tip_x, tip.tip_x, equal_nan=True)
    np.testing.assert_allclose(blended.search_x, tip.tip_x)
    assert blended.fit(notes, offset) == tip.fit(notes, offset)


def test_the_prior_breaks_a_tie_but_never_overrules_clear_evidence():
    # the left hand's broken chord E2-E3-G#3 played 5-2-1: the model's chain knows the top note's thumb
    notes = Notes.from_arrays([0.0, 0.15, 0.3], [0.14, 0.29, 0.6], [40, 52, 56], [80, 80, 80])
    rows = np.arange(3)
    prior = hand_prior(notes, rows, left=True)
    assert sorted(prior.order.tolist()) == [0, 1, 2] and prior.emit.shape == (3, 5)
    np.testing.assert_allclose(np.exp(prior.emit).sum(axis=1), 1.0)
    centre = np.array([11.5, 18.5, 20.96])
    clear = np.zeros((3, 10))
    clear[0, 4], clear[1, 1] = 1.0, 1.0  # L5, L2
    tie = clear.copy()
    tie[2, :2] = 0.5  # G#3: L1 or L2
    out = decode(tie, notes, centre, np.ones(3, bool), prior_weight=0.5)
    assert out[2, 0] > 0.6  # the thumb
    sure = clear.copy()
    sure[2, :2] = [0.002, 0.998]  # the picture says the index, clearly
    out = decode(sure, notes, centre, np.ones(3, bool), prior_weight=0.5)
    assert out[2, 1] > 0.9
    np.testing.assert_allclose(decode(tie, notes, centre, np.ones(3, bool), prior_weight=0.0),
                               decode(tie, notes, centre, np.ones(3, bool)))


@pytest.mark.parametrize("name", ["fuer elise", "broken chords, thumb on black"])
def test_the_thumb_drawn_under_the_index_fails_the_old_default_not_the_new(name):
    # the real failure of Fuer Elise's left hand drawn into a hard case: the index's tip where the
    # thumb presses, the thumb's under the index
    kb, lm, notes, truth, fps, offset = hard_landmarks(name)
    bad = thumb_under_index(lm, kb, truth["onset_s"].to_numpy() + offset, truth["hand"].to_numpy(),
                            truth["finger"].to_numpy(), "L", fps)
    clean = scored(lm, kb, fps, notes, offset, truth, AssignParams())
    assert clean["accuracy"] >= 0.98
    before = scored(bad, kb, fps, notes, offset, truth, BEFORE)
    assert before["wrong_sure"] >= 3 and before["accuracy"] < 0.9  # read as the index, sure
    after = scored(bad, kb, fps, notes, offset, truth, AssignParams())
    assert after["accuracy"] >= 0.98 and after["wrong_sure"] == 0


def _shifted_passage():
    """The hard "fuer elise" case with the right hand one finger off through its second E5-D#5
    figure (E5 D#5 E5 D#5 E5 B4 D5 C5 A4, 8.76-10.36 s of video)."""
    kb, lm, notes, truth, fps, offset = hard_landmarks("fuer elise")
    video_onsets = truth["onset_s"].to_numpy() + offset
    passage = (video_onsets > 8.7) & (video_onsets < 10.4) & (truth["hand"].to_numpy() == "R")
    assert passage.sum() == 9
    bad = finger_shift(lm, int(round(8.66 * fps)), int(round(10.46 * fps)), "R")
    return bad, kb, fps, notes, offset, truth


def test_a_passage_one_finger_off_is_read_one_finger_off():
    # the second real take's failure, reproduced: the shifted passage is read a finger high, sure
    r = scored(*_shifted_passage(), BEFORE)
    assert r["wrong"] >= 5 and r["wrong_sure"] >= 2
    assert scored(*_shifted_passage(), AssignParams())["wrong_sure"] >= 1  # and still today


@pytest.mark.xfail(strict=True, reason="issue 29 part 3 not built: no calibration within the video follows "
                   "a passage's shift (the default still reads 4 of the 9 notes a finger high, 1 with c > 0.9)")
def test_a_passage_one_finger_off_is_not_read_sure():
    r = scored(*_shifted_passage(), AssignParams())
    assert r["wrong_sure"] == 0 and r["accuracy"] >= 0.95


# -- the real Fuer Elise (../shared/data/pianoray-furelise), no hint ---------------------------------

@pytest.fixture(scope="module")
def fuer_elise(shared_data, tmp_path_factory):
    """`apfd extract` on the real Fuer Elise without an offset, once for the module."""
    from apfd.contract import read_video_meta
    from apfd.pipeline.params import VideoInputs
    from apfd.pipeline.run import extract_video

    src = shared_data / "pianoray-furelise"
    out = tmp_path_factory.mktemp("furelise")
    extract_video(VideoInputs.of(src / "video.mp4", src / "midi.mid", video_id="pianoray-furelise"), out)
    pred = load_fingering(out / "notes.parquet")
    return outcome(pred, load_fingering(src / "fingering.jsonl")), read_video_meta(out / "video.json")


@pytest.mark.slow
@pytest.mark.shared
def test_fuer_elise_every_wrong_note_is_listed_unsure_with_a_reason(fuer_elise):
    r, meta = fuer_elise
    unsure = {u["note_index"]: u["reasons"] for u in meta.model_extra["assignment"]["unsure"]}
    assert r["wrong_rows"] and all(unsure.get(i) for i in r["wrong_rows"]), (r["wrong_rows"], unsure)


@pytest.mark.slow
@pytest.mark.shared
def test_fuer_elise_offset_within_a_frame(fuer_elise):
    _, meta = fuer_elise
    assert abs(meta.midi_to_video_offset_s - (-15.982)) <= 1 / 30


@pytest.mark.slow
@pytest.mark.shared
def test_fuer_elise_no_wrong_note_is_sure(fuer_elise):
    r, _ = fuer_elise
    assert r["wrong_sure"] == 0, r


@pytest.mark.slow
@pytest.mark.shared
def test_fuer_elise_accuracy(fuer_elise):
    r, _ = fuer_elise
    assert r["accuracy"] >= 0.98, r


@pytest.mark.slow
@pytest.mark.shared
@pytest.mark.xfail(strict=True, reason="issue 29 not reached: the 2 wrong notes (E3, the left index read as the "
                   "thumb) keep confidences of about 0.55 and 0.8, so precision at c > 0.5 is 0.989 (the target 0.99)")
def test_fuer_elise_precision_when_fairly_sure(fuer_elise):
    r, _ = fuer_elise
    assert r["precision_05"] >= 0.99 and r["recall_05"] >= 0.90, r
