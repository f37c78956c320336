"""Fingering prediction (issue 17): PIG I/O, metrics, protocol, train/predict path, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from apfd.errors import InputError, ModelError
from apfd.fingering.api import finger_distribution, predict
from apfd.fingering.cli import app
from apfd.fingering.data import fingering_files, heldout_files, pig_dir, train_files
from apfd.fingering.features import MIRROR, is_black, key_x
from apfd.fingering.metrics import paired_bootstrap, piece_scores
from apfd.fingering.model import MANIFEST, MODEL_DIR, load_dir
from apfd.fingering.pig import parse_pig, pitch_from_name, read_pig
from apfd.fingering.train import check_protocol, first_finger

PIG = pig_dir()
_absent = pytest.mark.skipif(not (PIG / "FingeringFiles").is_dir(),
                             reason=f"PIG data not found at {PIG} (set APFD_SHARED_DATA)")


def needs_pig(fn):
    return pytest.mark.shared(_absent(fn))


runner = CliRunner()

RH_SCALE = [(60, 1), (62, 2), (64, 3), (65, 1), (67, 2), (69, 3), (71, 4), (72, 5)]
LH_SCALE = [(48, 5), (50, 4), (52, 3), (53, 2), (55, 1), (57, 3), (59, 2), (60, 1)]


def synthetic_pig(text_rows: int = 4, finger_col: bool = True) -> str:
    """A PIG-format piece: a right-hand C major scale over a left-hand one, repeated."""
    lines, t, k = ["//Version: PianoFingering_v170101"], 0.0, 0
    for _ in range(text_rows):
        for (rp, rf), (lp, lf) in zip(RH_SCALE, LH_SCALE):
            for pitch, f, ch in ((lp, -lf, 1), (rp, rf, 0)):
                name = ["C", "C#", "D", "Eb", "E", "F", "F#", "G", "G#", "A", "Bb", "B"][pitch % 12] + str(pitch // 12 - 1)
                cols = [str(k), f"{t:.6f}", f"{t + 0.2:.6f}", name, "64", "80", str(ch)]
                lines.append("\t".join(cols + ([str(f)] if finger_col else [])))
                k += 1
            t += 0.25
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def synth_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pig")
    (root / "FingeringFiles").mkdir()
    for name in ("001-1", "001-2", "031-1", "032-1", "126-1"):
        (root / "FingeringFiles" / f"{name}_fingering.txt").write_text(synthetic_pig())
    return root


@pytest.fixture(scope="module")
def tiny_model(synth_root, tmp_path_factory) -> Path:
    """A small CRF trained through the CLI on the synthetic pieces (the full train path)."""
    pytest.importorskip("jax", reason="the train extra (jax, optax) is not installed")
    out = tmp_path_factory.mktemp("model")
    res = runner.invoke(app, ["train", "--pig", str(synth_root), "--out", str(out), "--steps", "60", "--seeds", "1"])
    assert res.exit_code == 0, res.output
    return out


# -- PIG text ---------------------------------------------------------------------------------------

def test_pitch_names():
    assert [pitch_from_name(n) for n in ("C4", "C#4", "Eb3", "B-1", "A0")] == [60, 61, 51, 11, 21]


def test_parse_7_and_8_columns_and_substitution():
    notes = parse_pig("//Version\n0\t0.1\t0.2\tC4\t64\t80\t0\t3_1\n1\t0.2\t0.3\tD4\t64\t80\t1\n")
    assert notes.fingers == ["3_1", ""] and notes.hand.tolist() == [0, 1] and notes.pitch.tolist() == [60, 62]
    assert first_finger("-3_-1") == 2 and first_finger("0") == -1


@pytest.mark.parametrize("text", ["", "//Version only\n", "0\t0.1\tC4\n", "0\tx\t0.2\tC4\t64\t80\t0\t1\n",
                                  "0\t0.1\t0.2\tH9\t64\t80\t0\t1\n"])
def test_bad_pig_is_a_one_line_input_error(text):
    with pytest.raises(InputError) as exc:
        parse_pig(text)
    assert "\n" not in str(exc.value)


# -- geometry ---------------------------------------------------------------------------------------

def test_mirror_keeps_the_black_white_layout():
    p = np.arange(21, 109)
    assert (is_black(p) == is_black(MIRROR - p)).all()
    assert np.allclose(key_x(p[1:]) - key_x(p[:-1]), -(key_x(MIRROR - p[1:]) - key_x(MIRROR - p[:-1])))


# -- metrics (hand-computed) --------------------------------------------------------------------------

def test_metrics_by_hand():
    pred = ["1", "2", "3", "4"]
    truths = [["1", "2", "3", "5"], ["2", "2", "4", "4"]]
    s = piece_scores(pred, truths)
    # annotator A: 3/4, B: 2/4 -> gen 62.5, high 75; every note matches someone -> soft 100;
    # recombined: A may switch to B only after note 2 (they agree on '2') -> A,A,B,B = 3/4 ... or A,A,A,A = 3/4
    assert s == pytest.approx({"M_gen": 62.5, "M_high": 75.0, "M_soft": 100.0, "M_rec": 75.0})


def test_recombination_switches_only_where_annotators_agree():
    pred = ["1", "2", "3", "4"]
    agree = piece_scores(pred, [["1", "2", "5", "5"], ["5", "2", "3", "4"]])
    assert agree["M_rec"] == 100.0  # A for 1-2, switch after the shared '2', B for 3-4
    disagree = piece_scores(pred, [["1", "2", "5", "5"], ["5", "1", "3", "4"]])
    assert disagree["M_rec"] == 50.0 and disagree["M_soft"] == 100.0
    assert piece_scores(["3"], [["3_1"]])["M_gen"] == 0.0  # a substitution is its own string


def test_paired_bootstrap_interval_contains_the_mean():
    mean, lo, hi = paired_bootstrap([70, 72, 68, 71], [60, 61, 62, 59])
    assert mean == pytest.approx(9.75) and lo <= mean <= hi and lo > 0


# -- protocol -----------------------------------------------------------------------------------------

def test_protocol_split_on_synthetic_names(synth_root):
    names = [p.name[:3] for p in train_files(synth_root)]
    assert names == ["031", "032", "126"] and [p.name[:3] for p in heldout_files(synth_root)] == ["001", "001"]
    with pytest.raises(ValueError):
        check_protocol(fingering_files(synth_root))


@needs_pig
def test_training_list_excludes_test_pieces():
    files = train_files(PIG)
    assert files and all(int(p.name[:3]) >= 31 for p in files)
    assert len(heldout_files(PIG)) == 150
    manifest = json.loads((MODEL_DIR / MANIFEST).read_text())
    assert manifest["pig_files"] and not any(int(n[:3]) <= 30 for n in manifest["pig_files"])


# -- the train -> predict path --------------------------------------------------------------------------

def test_tiny_model_predicts_every_line(tiny_model, synth_root, tmp_path):
    src = tmp_path / "in.txt"
    src.write_text(synthetic_pig(finger_col=False).replace("\t0\n", "\t0\t0\n").replace("\t1\n", "\t1\t0\n"))
    out = tmp_path / "out.txt"
    res = runner.invoke(app, ["predict", str(src), "--out", str(out), "--model", str(tiny_model)])
    assert res.exit_code == 0, res.output
    lines_in = [ln.split("\t") for ln in src.read_text().splitlines()[1:]]
    lines_out = [ln.split("\t") for ln in out.read_text().splitlines()[1:]]
    assert len(lines_in) == len(lines_out)
    for a, b in zip(lines_in, lines_out):
        assert a[:7] == b[:7] and b[7] in ({"1", "2", "3", "4", "5"} if a[6] == "0" else {"-1", "-2", "-3", "-4", "-5"})
    truth = read_pig(synth_root / "FingeringFiles" / "031-1_fingering.txt")
    got = [ln[7] for ln in lines_out]
    assert np.mean([g == t for g, t in zip(got, truth.fingers)]) > 0.6  # it learned the scale


def test_distribution_and_manifest_check(tiny_model):
    model = load_dir(tiny_model)
    p = [p for p, _ in RH_SCALE]
    dist = finger_distribution(p, np.arange(8) * 0.25, np.arange(8) * 0.25 + 0.2, "R", model=model)
    assert dist.shape == (8, 5) and np.allclose(dist.sum(1), 1.0)
    left = finger_distribution(p, np.arange(8) * 0.25, np.arange(8) * 0.25 + 0.2, ["L"] * 8, model=model)
    assert left.shape == (8, 5)
    manifest = json.loads((tiny_model / MANIFEST).read_text())
    manifest["sha256"] = "0" * 64
    (tiny_model / "bad").mkdir()
    (tiny_model / "bad" / MANIFEST).write_text(json.dumps(manifest))
    (tiny_model / "bad" / manifest["file"]).write_bytes((tiny_model / manifest["file"]).read_bytes())
    with pytest.raises(ModelError):
        load_dir(tiny_model / "bad")


def test_musicxml_round_trip(tiny_model, synth_root, tmp_path):
    import music21

    src = synth_root / "FingeringFiles" / "031-1_fingering.txt"
    out, xml = tmp_path / "out.txt", tmp_path / "out.musicxml"
    res = runner.invoke(app, ["predict", str(src), "--out", str(out), "--musicxml", str(xml), "--model", str(tiny_model)])
    assert res.exit_code == 0, res.output
    pred = read_pig(out)
    # the score's tempo is estimated from the notes: compare by each hand's n-th onset
    expected = {}
    for h in (0, 1):
        starts = sorted(set(pred.onset[pred.hand == h].tolist()))
        for i in np.flatnonzero(pred.hand == h):
            expected[(h, starts.index(pred.onset[i]), int(pred.pitch[i]))] = abs(int(pred.fingers[i]))
    parsed = music21.converter.parse(str(xml))
    got = {}
    for hand, part in enumerate(parsed.parts):
        els = [el for el in part.recurse().notes if el.tie is None or el.tie.type == "start"]
        starts = sorted({float(el.getOffsetInHierarchy(part)) for el in els})
        for el in els:
            fingers = [a.fingerNumber for a in el.articulations if isinstance(a, music21.articulations.Fingering)]
            for pitch, f in zip(el.pitches, fingers):
                got[(hand, starts.index(float(el.getOffsetInHierarchy(part))), pitch.midi)] = int(f)
    assert got == expected
    assert parsed.metadata.bestTitle == "031-1 fingering"
    # MusicXML in: the fingered score reads back with the PIG output's fingers on its notes
    out2, xml2 = tmp_path / "again.txt", tmp_path / "again.musicxml"
    res = runner.invoke(app, ["predict", str(xml), "--out", str(out2), "--musicxml", str(xml2), "--model", str(tiny_model)])
    assert res.exit_code == 0, res.output
    again = read_pig(out2)
    back = music21.converter.parse(str(xml2))
    by_note = {}
    for hand, part in enumerate(back.parts):
        for el in part.recurse().notes:
            if el.tie is not None and el.tie.type != "start":
                continue  # a tied continuation is no key press
            fingers = [a.fingerNumber for a in el.articulations if isinstance(a, music21.articulations.Fingering)]
            assert len(fingers) == len(el.pitches)  # the score's old fingerings were replaced
            for pitch, f in zip(el.pitches, fingers):
                by_note[(hand, pitch.midi, float(el.getOffsetInHierarchy(part)) * 0.5)] = int(f)
    assert len(again) == len(pred) == len(by_note)
    for i in range(len(again)):
        assert by_note[(int(again.hand[i]), int(again.pitch[i]), float(again.onset[i]))] == abs(int(again.fingers[i]))


def test_midi_hands_from_tracks(tiny_model, tmp_path):
    import pretty_midi

    pm = pretty_midi.PrettyMIDI()
    for pitches in ([p for p, _ in RH_SCALE], [p for p, _ in LH_SCALE]):
        inst = pretty_midi.Instrument(0)
        inst.notes = [pretty_midi.Note(80, p, i * 0.25, i * 0.25 + 0.2) for i, p in enumerate(pitches)]
        pm.instruments.append(inst)
    pm.write(str(tmp_path / "s.mid"))
    out = tmp_path / "s.txt"
    res = runner.invoke(app, ["predict", str(tmp_path / "s.mid"), "--out", str(out), "--model", str(tiny_model)])
    assert res.exit_code == 0, res.output
    notes = read_pig(out)
    assert len(notes) == 16 and ((notes.hand == 1) == (np.array([int(f) for f in notes.fingers]) < 0)).all()
    assert set(notes.pitch[notes.hand == 1].tolist()) == {p for p, _ in LH_SCALE}


@pytest.mark.parametrize("content,suffix", [(b"", ".txt"), (b"garbage\n", ".txt"), (b"not midi", ".mid"),
                                            (b"<score-partwise/>", ".musicxml")])
def test_bad_scores_give_one_line_errors(tmp_path, content, suffix):
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(content)
    res = runner.invoke(app, ["predict", str(bad), "--out", str(tmp_path / "o.txt")])
    assert isinstance(res.exception, InputError) and "\n" not in str(res.exception)
    assert not (tmp_path / "o.txt").exists()


def test_pretraining_sequences_from_a_dataset_frame():
    import polars as pl

    from apfd.fingering.pretrain import dataset_sequences

    df = pl.DataFrame({"video_id": ["v"] * 6, "note_index": list(range(6)), "pitch": [60, 62, 64, 48, 50, 52],
                       "onset_s": [0.0, 0.5, 1.0, 0.0, 0.5, 1.0], "offset_s": [0.4, 0.9, 1.4, 0.4, 0.9, 1.4],
                       "hand": ["R", "R", "R", "L", "L", "L"], "finger": [1, 2, 3, 5, 4, 3],
                       "confidence": [0.9, 0.9, 0.2, 0.9, 0.9, 0.9]})
    seqs = dataset_sequences(df)
    assert sorted((s.left, y.tolist()) for s, y in seqs) == [(False, [0, 1]), (True, [4, 3, 2])]


# -- the shipped model on the real data --------------------------------------------------------------

@needs_pig
def test_shipped_model_on_pig_files_with_zero_fingers(tmp_path):
    for src in heldout_files(PIG)[::50]:
        rows = [ln.split("\t") for ln in src.read_text(encoding="utf-8-sig").splitlines() if not ln.startswith("//")]
        zeroed = tmp_path / src.name
        zeroed.write_text("\n".join("\t".join(r[:7] + ["0"]) for r in rows) + "\n")
        out = tmp_path / f"{src.stem}.out"
        res = runner.invoke(app, ["predict", str(zeroed), "--out", str(out)])
        assert res.exit_code == 0, res.output
        lines = [ln.split("\t") for ln in out.read_text().splitlines() if not ln.startswith("//")]
        assert len(lines) == len(rows) and all(ln[7] in {"1", "2", "3", "4", "5", "-1", "-2", "-3", "-4", "-5"}
                                              and (ln[7].startswith("-")) == (ln[6] == "1") for ln in lines)
    assert len(predict(read_pig(heldout_files(PIG)[0]))) == len(read_pig(heldout_files(PIG)[0]))


@needs_pig
def test_evaluate_shipped_model_json():
    res = runner.invoke(app, ["evaluate", "--pig", str(PIG), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["notes"] == 10225 and out["files"] == 150 and out["overall"]["M_gen"] >= 66.8


def test_apfd_fingering_errors_are_one_line_through_the_main_cli(tmp_path):
    from apfd.cli import app as main_app

    bad = tmp_path / "bad.txt"
    bad.write_bytes(b"garbage\n")
    res = CliRunner().invoke(main_app, ["fingering", "predict", str(bad), "--out", str(tmp_path / "o.txt")])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and lines[0].startswith("apfd: error:"), res.output
    assert not (tmp_path / "o.txt").exists()


@pytest.mark.parametrize("make_pig", [lambda d: d / "missing", lambda d: d])
def test_train_without_pig_files_is_a_one_line_error(tmp_path, make_pig):
    from apfd.cli import app as main_app

    res = CliRunner().invoke(main_app, ["fingering", "train", "--pig", str(make_pig(tmp_path)),
                                        "--out", str(tmp_path / "model")])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and lines[0].startswith("apfd: error:"), res.output
    assert not (tmp_path / "model").exists()
