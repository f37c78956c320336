"""The pairing test (issue 31): a MIDI recorded with the video is accepted, anything else refused."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from apfd import align
from apfd.assignment.assigner import AssignParams, FingerAssigner
from apfd.contract import validate_notes
from apfd.errors import UnpairedMidiError
from apfd.midi import Notes
from apfd.pairing import check_pairing, shuffled_within
from apfd.pipeline import stages
from apfd.synth.retime import VARIANTS
from tests.helpers import scenario


@pytest.fixture(scope="module")
def performance():
    kb, lm, notes, _, fps, offset = scenario(seconds=40, offset=1.3, seed=3)
    return FingerAssigner(lm, kb, fps, AssignParams()), notes, offset


@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_variant_is_judged_as_it_should_be(performance, name):
    """The recorded MIDI, a clock 0.1 % fast or slow and the first half are accepted at the true
    offset; every re-timed take, a skipped or repeated passage and a transposition are refused."""
    assigner, notes, offset = performance
    variant, accept = VARIANTS[name]
    midi = variant(notes)
    found = align.search_offset(assigner, midi, 40.0)
    pairing = check_pairing(assigner, midi, found.offset)
    assert pairing.paired is accept, pairing.to_json()
    if accept:
        assert abs(found.offset - offset) <= 1.0 / assigner.fps
        assert (pairing.support == 1.0).all()
    else:
        assert pairing.reasons and pairing.support.min() < 0.5


def test_another_performances_midi_is_refused_and_the_reason_names_the_evidence(performance):
    assigner, _, _ = performance
    other = scenario(seconds=40, offset=1.3, seed=4)[2]
    found = align.search_offset(assigner, other, 40.0)
    with pytest.raises(UnpairedMidiError) as exc:
        stages.check_alignment(other, assigner, found)
    message = str(exc.value)
    assert message.startswith("the MIDI does not match the video: ")
    assert "with the pitches shuffled" in message and "--allow-unreliable-alignment" in message
    assert "\n" not in message


def test_a_wrong_midi_allowed_marks_every_measured_note_unaligned_and_caps_its_confidence(performance):
    assigner, notes, _ = performance
    midi = VARIANTS["another take 1"][0](notes)
    found = align.search_offset(assigner, midi, 40.0)
    pairing = stages.check_alignment(midi, assigner, found, allow_unreliable_alignment=True)
    assert not pairing.accepted
    table = validate_notes(stages.assign_fingers("v", midi, assigner, found, pairing).table)
    statuses = set(table.column("status").to_pylist())
    assert "unaligned" in statuses and "ok" not in statuses
    conf = np.array([c for c in table.column("confidence").to_pylist() if c is not None])
    assert conf.max() <= max(0.0, pairing.excess) + 0.1 + 1e-6  # mixed toward uniform by its support


def test_a_right_pair_keeps_its_distributions_exactly(performance):
    assigner, notes, offset = performance
    found = align.Alignment(offset, "given")
    pairing = stages.check_alignment(notes, assigner, found)
    assert pairing.paired and pairing.accepted
    with_test = stages.assign_fingers("v", notes, assigner, found, pairing).table
    without = stages.assign_fingers("v", notes, assigner, found).table
    assert with_test.equals(without)


def test_a_drifting_clock_is_accepted_and_its_notes_keep_their_fingers():
    """A MIDI clock 0.25 % slow over 40 s (0.1 s at the end) is still this video's MIDI: accepted,
    within the allowed drift, every note on the finger that played it."""
    kb, lm, notes, truth, fps, offset = scenario(seconds=40, offset=1.3, seed=3)
    assigner = FingerAssigner(lm, kb, fps, AssignParams())
    first = notes.onset[0]
    slow = Notes.from_arrays(first + (notes.onset - first) / 1.0025, first + (notes.offset - first) / 1.0025,
                             notes.pitch, notes.velocity)
    found = align.search_offset(assigner, slow, 40.0)
    pairing = stages.check_alignment(slow, assigner, found)
    assert pairing.paired and abs(pairing.drift_s_per_s) <= 0.003
    table = stages.assign_fingers("v", slow, assigner, found, pairing).table
    pig = np.array(table.column("pig_finger").to_pylist())
    assert (pig == truth).mean() == 1.0


def test_too_few_notes_are_untested_and_a_found_offset_is_then_refused(performance):
    assigner, notes, offset = performance
    few = Notes(notes.onset[:3], notes.offset[:3], notes.pitch[:3], notes.velocity[:3])
    assert check_pairing(assigner, few, offset).verdict == "untested"
    assert stages.check_alignment(few, assigner, align.Alignment(offset, "given")).accepted
    with pytest.raises(UnpairedMidiError, match="only 3 notes"):
        stages.check_alignment(few, assigner, align.Alignment(offset, "video_search", peak_margin=1.0))


def test_the_null_model_keeps_each_spans_pitches():
    rng = np.random.default_rng(0)
    onset = np.sort(rng.uniform(0, 20, 200))
    notes = Notes(onset, onset + 0.2, rng.integers(40, 80, 200).astype(np.int16), np.full(200, 80, np.int16))
    shuffled = shuffled_within(notes, np.random.default_rng(1))
    assert not np.array_equal(shuffled.pitch, notes.pitch)
    block = np.floor((onset - onset[0]) / 4.0)
    for b in np.unique(block):
        assert sorted(shuffled.pitch[block == b]) == sorted(notes.pitch[block == b])


def _transposed(src, dst, semitones: int) -> None:
    import pretty_midi

    pm = pretty_midi.PrettyMIDI(str(src))
    for inst in pm.instruments:
        for n in inst.notes:
            n.pitch = min(127, n.pitch + semitones)
    pm.write(str(dst))


def test_extract_refuses_a_transposed_midi_in_one_line_and_writes_nothing(sample_dir, tmp_path):
    midi = tmp_path / "transposed.mid"
    _transposed(sample_dir / "midi.mid", midi, 12)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "apfd.cli", "extract", str(sample_dir / "video.mp4"), "--midi", str(midi),
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("apfd: error: the MIDI does not match the video: "), r.stderr
    assert not out.exists()


def test_extract_allowed_writes_the_pairing_into_video_json(sample_dir, tmp_path):
    midi = tmp_path / "transposed.mid"
    _transposed(sample_dir / "midi.mid", midi, 12)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "apfd.cli", "extract", str(sample_dir / "video.mp4"), "--midi", str(midi),
                        "--out", str(out), "--allow-unreliable-alignment"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    pairing = json.loads((out / "video.json").read_text())["alignment"]["pairing"]
    assert pairing["verdict"] == "unpaired" and not pairing["accepted"] and pairing["reasons"]


@pytest.mark.shared
def test_scarlatti_with_bachs_midi_is_refused(shared_data, tmp_path):
    """The issue's case: a real video with its sound, another performance's MIDI (audio alignment)."""
    out = tmp_path / "x"
    r = subprocess.run([sys.executable, "-m", "apfd.cli", "extract", str(shared_data / "scarlatti" / "video.mp4"),
                        "--midi", str(shared_data / "pianoray-bach" / "midi.mid"), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().startswith("apfd: error: the MIDI does not match the video: ")
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
