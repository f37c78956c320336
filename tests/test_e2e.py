"""End to end on rendered performances (known answers) and on the real Bach video."""

import json

import numpy as np
import polars as pl
import pytest

from apfd.contract import read_notes, read_video_meta
from apfd.evaluate import evaluate, load_fingering
from apfd.extract import extract_video


@pytest.mark.slow
def test_synthetic_sample_hand_and_finger_accuracy(sample_dir, tmp_path):
    meta = extract_video(sample_dir / "video.mp4", sample_dir / "midi.mid", tmp_path, video_id="synth-7")
    truth_meta = json.loads((sample_dir / "meta.json").read_text())
    # the offset was found from the video alone (the sample has no audio track)
    assert meta.alignment_method == "video_search"
    assert abs(meta.midi_to_video_offset_s - truth_meta["midi_to_video_offset_s"]) <= 1.0 / meta.fps + 1e-6
    result = evaluate(load_fingering(tmp_path / "notes.parquet"), load_fingering(sample_dir / "truth.parquet"))
    assert result["accuracy"] >= 0.90, result
    corners = np.array(truth_meta["keyboard"]["corners"])
    width = np.linalg.norm(corners[1] - corners[0])
    assert np.abs(np.array(meta.keyboard.corners) - corners).max() <= 0.01 * width


@pytest.mark.slow
@pytest.mark.shared
def test_bach_with_known_offset_writes_contract_valid_files(shared_data, tmp_path):
    bach = shared_data / "pianoray-bach"
    meta = extract_video(bach / "video.mp4", bach / "midi.mid", tmp_path, offset=-6.089, video_id="pianoray-bach")
    table = read_notes(tmp_path / "notes.parquet")
    assert table.num_rows == meta.n_notes == 545
    assert read_video_meta(tmp_path / "video.json").alignment_method == "given"
    df = pl.from_arrow(table)
    assert (df["status"] == "ok").mean() > 0.8
    truth = load_fingering(bach / "fingering.jsonl")
    result = evaluate(pl.from_arrow(table).select("pitch", "onset_s", "hand", "finger", "confidence"), truth)
    print("bach", json.dumps(result))
    assert result["hand_accuracy"] > 0.8
