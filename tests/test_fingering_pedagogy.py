"""The pedagogy suite (issue 32): passages well formed, readings as the books print them, scoring."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from apfd.fingering.cli import app
from apfd.fingering.features import is_black
from apfd.fingering.pedagogy import (
    arpeggio_passage,
    chromatic_passage,
    evaluate_suite,
    scale_passage,
    score_passage,
    suite,
    triad_passage,
)


def _first(p):
    return [min(s) for s in p.readings[0]]


def test_every_passage_is_well_formed():
    ps = suite()
    assert len(ps) > 400 and len({p.name for p in ps}) == len(ps)
    families = {p.family for p in ps}
    assert {"scales", "chromatic", "arpeggios", "block triads", "broken triads", "accompaniment",
            "repeated notes", "octaves", "five-finger"} <= families
    for p in ps:
        n = len(p.pitch)
        assert n == len(p.onset) == len(p.offset) and n >= 8
        assert all(len(r) == n and all(s and s <= {1, 2, 3, 4, 5} for s in r) for r in p.readings)
        assert 21 <= min(p.pitch) and max(p.pitch) <= 108
        assert np.all(np.diff(p.onset) >= 0)


def test_all_24_keys_both_hands_2_and_4_octaves():
    scales = [p for p in suite() if p.family == "scales"]
    assert len(scales) == 24 * 2 * 2
    assert {len(p.pitch) for p in scales} == {29, 57}


def test_scale_fingerings_as_printed():
    # the books' one-octave fingerings, up and down
    assert _first(scale_passage(60, False, 0, 1)) == [1, 2, 3, 1, 2, 3, 4, 5, 4, 3, 2, 1, 3, 2, 1]
    assert _first(scale_passage(48, False, 1, 1)) == [5, 4, 3, 2, 1, 3, 2, 1, 2, 3, 1, 2, 3, 4, 5]
    assert _first(scale_passage(53, False, 1, 1))[:8] == [5, 4, 3, 2, 1, 3, 2, 1]  # LH F major
    assert _first(scale_passage(65, False, 0, 1))[:8] == [1, 2, 3, 4, 1, 2, 3, 4]  # RH F major
    assert _first(scale_passage(62, False, 0, 1))[:8] == [1, 2, 3, 1, 2, 3, 4, 5]  # RH D major
    assert _first(scale_passage(70, False, 0, 1))[:8] == [2, 1, 2, 3, 1, 2, 3, 4]  # RH Bb major
    assert _first(scale_passage(66, False, 0, 1))[:8] == [2, 3, 4, 1, 2, 3, 1, 2]  # RH F# major
    # two octaves: the thumb passes under, 5 only at the top
    rh = _first(scale_passage(60, False, 0, 2))
    assert rh[:15] == [1, 2, 3, 1, 2, 3, 4, 1, 2, 3, 1, 2, 3, 4, 5] and rh[-1] == 1
    # every scale fingering puts the thumb on white keys only
    for p in suite():
        if p.family == "scales":
            for r in p.readings:
                assert not any(is_black(q) and 1 in s for q, s in zip(p.pitch, r)), p.name


def test_chromatic_3_on_black_thumb_on_white():
    p = chromatic_passage(60, 0)
    f = _first(p)
    assert f[1:13] == [3, 1, 3, 1, 2, 3, 1, 3, 1, 3, 1, 2]
    assert score_passage(p, [1] + f[1:-1] + [1])[1] and score_passage(p, f)[1]  # C starts with 1 or 2
    lh = _first(chromatic_passage(48, 1))
    assert lh[:13] == [1, 3, 1, 3, 2, 1, 3, 1, 3, 1, 3, 2, 1]  # the mirror: 2 on E and B


def test_arpeggio_and_triad_fingerings():
    assert _first(arpeggio_passage(60, False, 0, 0, octaves=1)) == [1, 2, 3, 5, 3, 2, 1]
    assert _first(arpeggio_passage(48, False, 0, 1, octaves=1)) == [5, 4, 2, 1, 2, 4, 5]
    block = triad_passage(60, False, 0, broken=False)
    assert _first(block) == [1, 3, 5, 1, 2, 5, 1, 3, 5, 1, 3, 5]
    assert len(set(block.onset[:3])) == 1  # a block chord sounds at once


def test_scoring_counts_the_best_reading_and_exact_passages():
    p = scale_passage(68, False, 0, 1)  # Ab major: the top note 3 or 4
    a, b = (_first(p), [min(s) for s in p.readings[1]])
    assert a != b
    assert score_passage(p, a) == (len(a), True) and score_passage(p, b) == (len(b), True)
    wrong = list(a)
    wrong[0] = 5
    assert score_passage(p, wrong) == (len(a) - 1, False)


def test_a_perfect_predictor_scores_100_and_a_constant_one_far_less():
    ps = suite()
    it = iter(ps)

    def oracle(notes):
        p = next(it)
        assert np.array_equal(notes.pitch, p.pitch)
        return _first(p)

    res = evaluate_suite(oracle, ps)
    assert res["overall"]["notes"] == 100.0 and res["overall"]["passages"] == 100.0 and not res["failures"]
    const = evaluate_suite(lambda notes: [1] * len(notes), ps)
    assert const["overall"]["notes"] < 40 and const["overall"]["passages"] == 0.0


def test_pedagogy_command_on_the_shipped_model():
    res = CliRunner().invoke(app, ["pedagogy", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["overall"]["n_passages"] == len(suite())
    assert 0 <= out["overall"]["notes"] <= 100
    text = CliRunner().invoke(app, ["pedagogy", "--failures", "2"])
    assert text.exit_code == 0 and "% of passages right" in text.output


def test_training_material_never_holds_a_suite_passage():
    from apfd.fingering.pedagogy import labelled_passages, training_passages

    held = {(tuple(p.pitch), p.hand) for p in suite()}
    train = training_passages()
    assert train and not any((tuple(p.pitch), p.hand) in held for p in train)
    seq, y = labelled_passages(train[:1])[0]
    assert len(seq) == len(y) and set(y.tolist()) <= {0, 1, 2, 3, 4}
    # labels follow the model's order of the notes (the left hand mirrored, chords by pitch)
    p = train[0]
    assert (y == np.array([min(s) - 1 for s in p.readings[0]])[seq.index]).all()
