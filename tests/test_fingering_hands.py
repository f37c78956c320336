"""The hand separator (issue 32): chord splits, training, one-track MIDI, PIG and Bach figures."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from apfd.errors import InputError
from apfd.fingering.cli import app
from apfd.fingering.data import heldout_files, pig_dir
from apfd.fingering.hands import (
    MAX_SPAN,
    HandModel,
    assign_hands,
    default_hands,
    evaluate_hands,
    hand_features,
    split_at_c4,
    split_chords,
    train_hands,
)
from apfd.fingering.pig import read_pig

runner = CliRunner()
PIG = pig_dir()
needs_pig = pytest.mark.skipif(not (PIG / "FingeringFiles").is_dir(), reason=f"PIG data not found at {PIG}")


def test_a_chord_is_split_once_lower_notes_left():
    # one chord of four notes, the network unsure in the middle: the split is monotone in pitch
    logit = np.array([3.0, -0.5, 0.5, -3.0])
    out = split_chords(logit, np.zeros(4, dtype=int))
    assert out.tolist() in ([1, 1, 0, 0], [1, 0, 0, 0], [1, 1, 1, 0])
    assert all(out[i] >= out[i + 1] for i in range(3))


def test_the_split_leaves_no_hand_more_than_a_tenth():
    pitch = np.array([36.0, 48.0, 64.0, 72.0])  # C2 C3 E4 C5: C3 with the right hand spans 24
    logit = np.array([5.0, -0.2, -5.0, -5.0])
    assert split_chords(logit, np.zeros(4, dtype=int)).tolist() == [1, 0, 0, 0]
    with_span = split_chords(logit, np.zeros(4, dtype=int), pitch)
    assert with_span.tolist() == [1, 1, 0, 0]
    assert np.ptp(pitch[with_span == 0]) <= MAX_SPAN


def _two_voices(seed: int, n: int = 60):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.25
    hi = 72 + np.cumsum(rng.integers(-2, 3, n)).clip(-8, 8)
    lo = 45 + np.cumsum(rng.integers(-2, 3, n)).clip(-8, 8)
    pitch = np.concatenate([hi, lo])
    onset = np.concatenate([t, t + 0.01])
    hand = np.concatenate([np.zeros(n, int), np.ones(n, int)])
    return pitch, onset, hand


def test_a_trained_model_separates_two_voices_and_is_deterministic():
    xs, ys = [], []
    for seed in range(4):
        pitch, onset, hand = _two_voices(seed)
        x, order, _ = hand_features(pitch, onset)
        xs.append(x)
        ys.append(hand[order])
    params = train_hands(xs, ys, hidden=8, iters=60)
    again = train_hands(xs, ys, hidden=8, iters=60)
    assert all(np.array_equal(params[k], again[k]) for k in params)
    pitch, onset, hand = _two_voices(9)
    pred = HandModel(params).hands(pitch, onset)
    assert (pred == hand).mean() > 0.95
    assert assign_hands(pitch, onset, "split-at-C4").tolist() == split_at_c4(pitch).tolist()
    with pytest.raises(ValueError):
        assign_hands(pitch, onset, "by-guess")


def _one_track_midi(path, pitches, onsets):
    import pretty_midi

    pm = pretty_midi.PrettyMIDI()
    inst = pretty_midi.Instrument(0)
    inst.notes = [pretty_midi.Note(80, int(p), float(t), float(t) + 0.2) for p, t in zip(pitches, onsets)]
    pm.instruments.append(inst)
    pm.write(str(path))


def test_one_track_midi_uses_the_separator_or_the_old_rule(tmp_path):
    # a right-hand melody that dips below middle C over a low left hand: the rule cuts the melody
    t = np.arange(16) * 0.25
    rh = [64, 62, 60, 59, 57, 59, 60, 62, 64, 62, 60, 59, 57, 59, 60, 64]
    lh = [36, 43, 40, 43] * 4
    _one_track_midi(tmp_path / "one.mid", rh + lh, np.concatenate([t, t]))
    got = {}
    for mode in ("model", "split-at-C4"):
        out = tmp_path / f"{mode}.txt"
        res = runner.invoke(app, ["predict", str(tmp_path / "one.mid"), "--out", str(out), "--hands", mode])
        assert res.exit_code == 0, res.output
        got[mode] = read_pig(out)
    rule = got["split-at-C4"]
    assert (rule.hand == (rule.pitch < 60)).all()
    learned = got["model"]
    assert set(learned.pitch[learned.hand == 1].tolist()) == {36, 40, 43}
    bad = runner.invoke(app, ["predict", str(tmp_path / "one.mid"), "--out", str(tmp_path / "x.txt"),
                              "--hands", "guess"])
    assert isinstance(bad.exception, InputError)


@pytest.mark.shared
@needs_pig
def test_shipped_separator_on_pig_test_pieces():
    res = evaluate_hands(default_hands(), heldout_files(PIG))
    assert res["files"] == 150
    assert res["model"] >= 95.0 and res["model"] > res["split-at-C4"] + 10


def _problems(notes, fingers):
    """Same finger on two different keys within 0.3 s; one hand's chord (struck within 60 ms) wider than a tenth."""
    repeats = stretches = 0
    for h in (0, 1):
        idx = np.flatnonzero(notes.hand == h)
        idx = idx[np.lexsort((notes.pitch[idx], notes.onset[idx]))]
        for a, i in enumerate(idx):
            for j in idx[a + 1:]:
                if notes.onset[j] - notes.onset[i] > 0.3:
                    break
                repeats += int(fingers[i] == fingers[j] and notes.pitch[i] != notes.pitch[j])
                if notes.onset[j] - notes.onset[i] <= 0.06 and abs(int(notes.pitch[j]) - int(notes.pitch[i])) > MAX_SPAN:
                    stretches += 1
    return repeats, stretches


@pytest.mark.shared
def test_bach_one_track_midi_fingered_without_repeats_or_stretches(shared_data):
    from apfd.fingering.model import default_model
    from apfd.fingering.scores import load_score

    path = shared_data / "pianoray-bach" / "midi.mid"
    if not path.exists():
        pytest.skip("pianoray-bach/midi.mid absent")
    score = load_score(path)
    fingers = default_model().predict(score.notes)
    assert _problems(score.notes, fingers) == (0, 0)
    # the rule before (split at C4) and the network alone: the same finger on neighbouring keys
    from apfd.fingering.model import FingeringModel

    old = load_score(path, "split-at-C4")
    assert _problems(old.notes, FingeringModel(default_model().members).predict(old.notes))[0] > 0


def test_one_staff_musicxml_is_split_by_the_separator(tmp_path):
    import music21

    part = music21.stream.Part()
    for k in range(8):  # a melody above middle C over a bass far below: one staff
        part.insert(k * 1.0, music21.note.Note(72 + (k % 3), quarterLength=1.0))
        part.insert(k * 1.0, music21.note.Note(40 + (k % 2) * 7, quarterLength=1.0))
    score = music21.stream.Score([part])
    src = tmp_path / "one.musicxml"
    score.write("musicxml", fp=str(src))
    from apfd.fingering.scores import load_score

    loaded = load_score(src)
    assert set(loaded.notes.pitch[loaded.notes.hand == 1].tolist()) == {40, 47}
    assert (load_score(src, "split-at-C4").notes.hand == (loaded.notes.pitch < 60)).all()
