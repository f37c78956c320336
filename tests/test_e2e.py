"""End to end on rendered performances (known answers) and on the real Bach video."""

import json

import numpy as np
import polars as pl
import pytest

from apfd.contract import read_notes, read_video_meta
from apfd.assignment.evaluate import evaluate, load_fingering
from apfd.pipeline.params import VideoInputs
from apfd.pipeline.run import extract_video


@pytest.mark.slow
def test_synthetic_sample_hand_and_finger_accuracy(sample_dir, tmp_path):
    meta = extract_video(VideoInputs.of(sample_dir / "video.mp4", sample_dir / "midi.mid", video_id="synth-7"), tmp_path)
    truth_meta = json.loads((sample_dir / "meta.json").read_text())
    # the offset was found from the video alone (the sample has no audio track)
    assert meta.alignment_method == "video_search"
    assert abs(meta.midi_to_video_offset_s - truth_meta["midi_to_video_offset_s"]) <= 1.0 / meta.fps + 1e-6
    result = evaluate(load_fingering(tmp_path / "notes.parquet"), load_fingering(sample_dir / "truth.parquet"))
    assert result["accuracy"] >= 0.90, result
    assert 0.2 < meta.hands["model_frame_share"] < 1.0  # the landmark model skipped frames
    assert meta.hands["track_every"] == 3 and meta.hands["fill_motion"] == 0.25
    corners = np.array(truth_meta["keyboard"]["corners"])
    width = np.linalg.norm(corners[1] - corners[0])
    assert np.abs(np.array(meta.keyboard.corners) - corners).max() <= 0.01 * width
    # every unsure note says why in the table as in video.json; a sure one has no doubts
    rows = read_notes(tmp_path / "notes.parquet").to_pylist()
    listed = {u["note_index"]: u["reasons"] for u in meta.model_extra["assignment"]["unsure"]}
    for r in rows:
        if r["status"] != "ok":
            assert r["doubts"] is None
        elif r["confidence"] > 0.9:
            assert r["doubts"] == []
        else:
            assert set(listed.get(r["note_index"], [])) <= set(r["doubts"])


@pytest.mark.slow
def test_track_every_one_runs_the_landmark_model_on_every_frame(sample_dir, tmp_path):
    from typer.testing import CliRunner

    from apfd.cli import app

    r = CliRunner().invoke(app, ["extract", str(sample_dir / "video.mp4"), "--midi", str(sample_dir / "midi.mid"),
                                 "--out", str(tmp_path), "--track-every", "1"])
    assert r.exit_code == 0, r.output
    meta = read_video_meta(tmp_path / "video.json")
    assert meta.hands["model_frame_share"] == 1.0 and meta.hands["track_every"] == 1
    result = evaluate(load_fingering(tmp_path / "notes.parquet"), load_fingering(sample_dir / "truth.parquet"))
    assert result["accuracy"] >= 0.90, result


@pytest.fixture(scope="module")
def bach_run(shared_data, tmp_path_factory):
    """`apfd extract` on the real Bach video with the known offset, once for the module."""
    bach = shared_data / "pianoray-bach"
    out = tmp_path_factory.mktemp("bach")
    meta = extract_video(VideoInputs.of(bach / "video.mp4", bach / "midi.mid", offset=-6.089, video_id="pianoray-bach"),
                         out)
    return bach, out, meta


@pytest.mark.slow
@pytest.mark.shared
def test_bach_with_known_offset_writes_contract_valid_files(bach_run):
    bach, out, meta = bach_run
    table = read_notes(out / "notes.parquet")
    assert table.num_rows == meta.n_notes == 545
    assert read_video_meta(out / "video.json").alignment_method == "given"
    assert (pl.from_arrow(table)["status"] == "ok").mean() > 0.8
    result = evaluate(load_fingering(out / "notes.parquet"), load_fingering(bach / "fingering.jsonl"))
    print("bach", json.dumps(result))
    assert result["table"][0]["f1"] >= 0.95  # the paper reports 0.97 on its own videos


@pytest.mark.slow
@pytest.mark.shared
def test_bach_offset_is_found_from_the_video_alone(bach_run):
    """The same fingertips, no hint: the video-only search lands within 40 ms of the hand-set offset."""
    from apfd import align
    from apfd.assignment.assigner import AssignParams, FingerAssigner
    from apfd.hands.result import HandTrack
    from apfd.keyboard.geometry import KeyboardGeometry
    from apfd.midi import read_midi

    bach, out, meta = bach_run
    track = HandTrack.load(out / "hands.npz")
    keyboard = KeyboardGeometry.from_json(meta.keyboard.model_dump())
    assigner = FingerAssigner(track.landmarks, keyboard, meta.fps, AssignParams())
    found = align.search_offset(assigner, read_midi(bach / "midi.mid"), meta.n_frames / meta.fps)
    assert abs(found.offset - (-6.089)) <= 0.040, found.offset


@pytest.mark.slow
@pytest.mark.shared
def test_bach_offset_from_audio_the_papers_way(bach_run):
    """The paper's audio path on real piano audio: ``audio.mp3`` (rendered from the MIDI, so on
    the MIDI's clock) cut to the video's clock with the hand-set offset; its first loud onset
    plus the +-1 s refinement by fit must give back that offset within 40 ms."""
    from apfd import align
    from apfd.assignment.assigner import AssignParams, FingerAssigner
    from apfd.hands.result import HandTrack
    from apfd.keyboard.geometry import KeyboardGeometry
    from apfd.midi import read_midi

    bach, out, meta = bach_run
    sr = 22050
    y = align.load_audio(bach / "audio.mp3", sr=sr)
    assert y is not None
    notes = read_midi(bach / "midi.mid")
    assert abs(align.first_audio_onset(y, sr=sr) - notes.onset.min()) <= 0.06  # on the MIDI's clock
    on_video_clock = y[int(round(6.089 * sr)):]  # video_time = midi_time - 6.089
    onset = align.first_audio_onset(on_video_clock, sr=sr)
    track = HandTrack.load(out / "hands.npz")
    keyboard = KeyboardGeometry.from_json(meta.keyboard.model_dump())
    found = align.align_from_audio(FingerAssigner(track.landmarks, keyboard, meta.fps, AssignParams()), notes, onset)
    assert found.method == "audio"
    assert abs(found.offset - (-6.089)) <= 0.040, found.offset
