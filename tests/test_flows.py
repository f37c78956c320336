"""The Prefect flows under an isolated test API: build, cache hits, failures, versions."""

from pathlib import Path

import polars as pl
import pytest

import apfd.extract


@pytest.fixture
def catalog(tmp_path, sample_dir):
    text = (
        "videos:\n"
        f"  - {{video_id: synth-7, video: '{sample_dir / 'video.mp4'}', midi: '{sample_dir / 'midi.mid'}',"
        " title: synthetic, composer: apfd.synth, licence: CC0}\n"
        f"  - {{video_id: broken, video: '{tmp_path / 'missing.mp4'}', midi: '{sample_dir / 'midi.mid'}'}}\n"
    )
    path = tmp_path / "catalog.yaml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_build_commits_once_then_a_rebuild_is_all_cache_hits(prefect_harness, catalog, tmp_path, monkeypatch):
    from flows.build_dataset import build_dataset

    calls = []
    real = apfd.extract.track_hands
    monkeypatch.setattr(apfd.extract, "track_hands", lambda *a, **k: calls.append(1) or real(*a, **k))
    root, work = tmp_path / "apfd", tmp_path / "work"

    first = build_dataset(catalog=catalog, dataset=root, work=work)
    assert first["committed"] and first["version"] == 0
    assert (first["n_videos"], first["n_failed"]) == (2, 1)
    assert first["n_notes"] > 20 and len(calls) == 1

    videos = pl.read_delta(str(root / "videos")).sort("video_id")
    assert videos["status"].to_list() == ["failed", "ok"]
    assert "video not found" in videos["reason"][0]
    notes = pl.read_delta(str(root / "notes"))
    assert set(notes["video_id"].unique()) == {"synth-7"}
    assert notes["note_index"].n_unique() == notes.height

    second = build_dataset(catalog=catalog, dataset=root, work=work)
    assert not second["committed"] and second["version"] == 0 and second["n_notes"] == first["n_notes"]
    assert len(calls) == 1, "the hands stage ran again instead of hitting the cache"
    assert pl.read_delta(str(root / "notes"), version=0).height == first["n_notes"]


@pytest.mark.slow
def test_extract_flow_writes_contract_files(prefect_harness, sample_dir, tmp_path):
    from apfd.contract import read_notes, read_video_meta
    from flows.extract import extract

    meta = extract(video=sample_dir / "video.mp4", midi=sample_dir / "midi.mid", out_dir=tmp_path / "out",
                   video_id="synth-7")
    table = read_notes(tmp_path / "out" / "notes.parquet")
    assert table.num_rows == meta["n_notes"]
    assert read_video_meta(tmp_path / "out" / "video.json").video_id == "synth-7"
