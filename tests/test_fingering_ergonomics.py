"""The hand's rules (issue 32): the books' fingerings break none, impossible moves are penalised."""

from __future__ import annotations

import json
import shutil

import numpy as np

from apfd.fingering.ergonomics import _step_penalty, penalties
from apfd.fingering.features import hand_sequence
from apfd.fingering.model import MODEL_DIR, load_dir
from apfd.fingering.pedagogy import scale_passage, suite


def _cost(passage, fingers) -> float:
    seq = hand_sequence(np.asarray(passage.pitch), np.asarray(passage.onset), np.asarray(passage.offset),
                        passage.hand == 1)
    emit, trans = penalties(seq)
    f = np.asarray(fingers)[seq.index] - 1
    return float(emit[np.arange(len(f)), f].sum() + trans[np.arange(1, len(f)), f[:-1], f[1:]].sum())


def test_the_books_scales_arpeggios_and_chords_break_no_rule():
    for p in suite():
        if p.family in ("scales", "arpeggios", "chromatic", "block triads"):
            assert _cost(p, [min(s) for s in p.readings[0]]) == 0.0, p.name
        elif p.family == "five-finger":  # a black key under 5 (D-flat position) is only a soft cost
            assert _cost(p, [min(s) for s in p.readings[0]]) <= 1.0, p.name


def test_impossible_fingerings_cost():
    p = scale_passage(60, False, 0, 1)  # C major, RH
    books = [min(s) for s in p.readings[0]]
    assert _cost(p, books) == 0.0
    assert _cost(p, [1, 2, 3, 4, 5, 1, 2, 3] + books[8:]) > 0  # the thumb under 5
    assert _cost(p, [1, 2, 3, 2, 3, 4, 5, 5] + books[8:]) > 0  # 3 over 2 going up, 5 twice on two keys
    assert _cost(p, [1] * len(books)) > 0  # one finger on every key, 0.125 s apart


def test_the_weight_comes_from_the_manifest(tmp_path):
    for name in ("fingering.npz", "manifest.json"):
        shutil.copy(MODEL_DIR / name, tmp_path / name)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    manifest["decode"] = {"ergonomics": 50.0}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    strong = load_dir(tmp_path)
    assert strong.ergonomics == 50.0
    manifest["decode"] = {"ergonomics": 0.0}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    plain = load_dir(tmp_path)
    # a huge weight leaves no violation in a C major scale; the scores of the prior change with it
    p = scale_passage(60, False, 0, 2)
    assert _cost(p, strong.predict(p.notes())) == 0.0
    seq = hand_sequence(np.asarray(p.pitch), np.asarray(p.onset), np.asarray(p.offset), False)
    assert not np.allclose(strong.hand_scores(seq)[1], plain.hand_scores(seq)[1])
    # the video prior asks for the learned chain alone: the rules' weight does not reach it
    assert np.array_equal(strong.hand_scores(seq, rules=False)[1], plain.hand_scores(seq)[1])


def test_all_steps_at_once_as_step_by_step():
    rng = np.random.default_rng(3)
    pitch = 60 + np.cumsum(rng.integers(-7, 8, 300)).clip(-30, 30)
    onset = np.cumsum(rng.choice([0.0, 0.01, 0.1, 0.2, 0.5], 300))
    seq = hand_sequence(pitch, onset, onset + 0.1, bool(rng.integers(2)))
    _, trans = penalties(seq)
    for i in range(1, len(seq)):
        ref = _step_penalty(float(seq.pitch[i] - seq.pitch[i - 1]), float(seq.onset[i] - seq.onset[i - 1]),
                            bool(seq.chord[i] == seq.chord[i - 1]))
        assert np.allclose(trans[i], ref), i
