"""The Prefect flows under an isolated test API: build, cache hits, failures, versions."""


import polars as pl
import pytest

import dataclasses

import apfd.pipeline.stages as pipeline


def count_calls(monkeypatch, fn_name: str) -> list:
    """Record each real run of the stage whose function is ``fn_name`` (a cache hit does not run it)."""
    calls: list = []

    def counted(stage):
        if stage.fn.__name__ != fn_name:
            return stage
        real = stage.fn

        def fn(**kwargs):
            calls.append(1)
            return real(**kwargs)

        fn.__name__ = real.__name__
        return dataclasses.replace(stage, fn=fn)

    monkeypatch.setattr(pipeline, "STAGES", tuple(counted(s) for s in pipeline.STAGES))
    return calls


@pytest.fixture
def catalog(tmp_path, sample_dir, monkeypatch):
    monkeypatch.setenv("APFD_ALLOWED_ROOTS", f'["{sample_dir}"]')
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
    from apfd.flows.build_dataset import build_dataset

    calls = count_calls(monkeypatch, "track_hands")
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

    # a reviewer's correction is merged as a gold label in a new version, without re-extracting
    import json

    note = notes.sort("note_index").row(0, named=True)
    fixes = tmp_path / "corrections"
    fixes.mkdir()
    (fixes / "synth-7.json").write_text(json.dumps({"video_id": "synth-7", "corrections": [
        {"note_index": 0, "pitch": note["pitch"], "onset_s": note["onset_s"], "hand": "L", "finger": 5}]}))
    monkeypatch.setenv("APFD_CORRECTIONS", str(fixes))
    third = build_dataset(catalog=catalog, dataset=root, work=work)
    assert third["committed"] and third["version"] == 1 and len(calls) == 1
    fixed = pl.read_delta(str(root / "notes")).filter(pl.col("note_index") == 0).row(0, named=True)
    assert (fixed["status"], fixed["hand"], fixed["finger"], fixed["pig_finger"]) == ("human", "L", 5, -5)


@pytest.mark.slow
def test_extract_flow_writes_contract_files_and_hits_the_cache_on_rerun(prefect_harness, sample_dir, tmp_path,
                                                                         monkeypatch):
    from apfd.contract import read_notes, read_video_meta
    from apfd.flows.extract import extract

    calls = count_calls(monkeypatch, "find_keyboard")
    kwargs = dict(video=sample_dir / "video.mp4", midi=sample_dir / "midi.mid", video_id="synth-7")
    meta = extract(out_dir=tmp_path / "out", **kwargs)
    table = read_notes(tmp_path / "out" / "notes.parquet")
    assert table.num_rows == meta["n_notes"]
    assert read_video_meta(tmp_path / "out" / "video.json").video_id == "synth-7"
    assert (tmp_path / "out" / "hands.npz").is_file()
    again = extract(out_dir=tmp_path / "again", **kwargs)
    assert {k: v for k, v in again.items() if k != "timings_s"} == {k: v for k, v in meta.items() if k != "timings_s"}
    assert len(calls) <= 1  # the second run is all cache hits (0 if an earlier test cached the keyboard)
    assert read_notes(tmp_path / "again" / "notes.parquet").equals(table)

    # another frame step is another hands result, not a cache hit; video.json says which
    from apfd.hands.result import HandTrack

    hands = count_calls(monkeypatch, "track_hands")
    strided = extract(out_dir=tmp_path / "strided", frame_step=2, **kwargs)
    assert len(hands) == 1 and strided["hands"]["frame_step"] == 2 and meta["hands"]["frame_step"] == 1
    seen = HandTrack.load(tmp_path / "strided" / "hands.npz").frame_seen
    assert not seen[1::2].any() and seen[::2].any()  # the models saw even frames only

    # so is another tracker step (--track-every 1: the landmark model on every frame)
    every = extract(out_dir=tmp_path / "every", track_every=1, **kwargs)
    assert len(hands) == 2 and every["hands"]["track_every"] == 1 and every["hands"]["model_frame_share"] == 1.0
    assert every["hands"]["model_hand_share"] == 1.0 and "plan" not in every["hands"]
    assert meta["hands"]["track_every"] == 3 and meta["hands"]["model_frame_share"] < 1.0  # the motion tracker
    assert 0 < meta["hands"]["landmark_crops"] < every["hands"]["landmark_crops"]


@pytest.mark.slow
def test_refresh_picks_up_inbox_videos_and_commits_only_on_change(prefect_harness, sample_dir, tmp_path,
                                                                   monkeypatch):
    import shutil

    from apfd.flows.refresh import refresh, watch_inbox

    calls = count_calls(monkeypatch, "track_hands")
    inbox, root, work = tmp_path / "inbox", tmp_path / "apfd", tmp_path / "work"
    inbox.mkdir()
    shutil.copy(sample_dir / "video.mp4", inbox / "take-1.mp4")
    shutil.copy(sample_dir / "midi.mid", inbox / "take-1.mid")
    assert watch_inbox(inbox=inbox, dataset=root) == ["take-1"]

    first = refresh(inbox=inbox, dataset=root, work=work)
    assert first["committed"] and first["n_videos"] == 1
    assert watch_inbox(inbox=inbox, dataset=root) == []
    again = refresh(inbox=inbox, dataset=root, work=work)
    assert not again["committed"] and again["version"] == first["version"]

    # a second take with identical content: a new row, but the hands stage is a cache hit
    shutil.copy(sample_dir / "video.mp4", inbox / "take-2.mp4")
    shutil.copy(sample_dir / "midi.mid", inbox / "take-2.mid")
    third = refresh(inbox=inbox, dataset=root, work=work)
    assert third["committed"] and third["version"] == first["version"] + 1 and third["n_videos"] == 2
    assert len(calls) <= 1  # content-keyed: take-2 reused take-1's hands (0 if an earlier test cached them)
    notes = pl.read_delta(str(root / "notes"))
    assert notes.group_by("video_id").len()["len"].n_unique() == 1


def test_extract_key_depends_on_the_tracker_step(tmp_path) -> None:
    from apfd.dataset.catalog import CatalogEntry
    from apfd.dataset.plan import extract_key
    from apfd.errors import InputError
    from apfd.pipeline.params import PipelineParams

    video, midi = tmp_path / "v.mp4", tmp_path / "m.mid"
    video.write_bytes(b"video")
    midi.write_bytes(b"midi")
    entry = CatalogEntry(video_id="v", video=str(video), midi=str(midi))
    files = {"video": video, "midi": midi}

    def key(track_every):
        return extract_key(files, entry, PipelineParams.of(track_every=track_every), None)

    assert key(None) == key(3)  # the default is every 3rd frame
    assert key(1) != key(3)
    notes = extract_key(files, entry, PipelineParams.of(model_frames="notes"), None)
    assert notes != key(None)
    with pytest.raises(InputError, match="track_every"):
        key(0)


@pytest.mark.slow
def test_build_with_note_planned_model_frames_extracts_anew_and_says_so(prefect_harness, catalog, tmp_path):
    """`apfd build --model-frames notes` (the flow's ``model_frames``) reaches the extraction: its
    video.json names the plan, and going back to the motion tracker extracts the video again (the
    stages' own cache may hold the motion tracker's hands from another test: the video is still
    recomputed and committed, as its extract_key changed)."""
    import json

    from apfd.errors import InputError
    from apfd.flows.build_dataset import build_dataset

    root, work = tmp_path / "apfd", tmp_path / "work"
    planned = build_dataset(catalog=catalog, dataset=root, work=work, model_frames="notes")
    assert planned["committed"] and planned["n_notes"] > 20 and "synth-7" in planned["recomputed"]
    meta = json.loads((work / "videos" / "synth-7" / "video.json").read_text())
    assert meta["hands"]["plan"] == "notes"
    again = build_dataset(catalog=catalog, dataset=root, work=work, model_frames="notes")
    assert not again["committed"] and again["version"] == 0
    motion = build_dataset(catalog=catalog, dataset=root, work=work)
    assert motion["committed"] and motion["version"] == 1 and "synth-7" in motion["recomputed"]
    meta = json.loads((work / "videos" / "synth-7" / "video.json").read_text())
    assert "plan" not in meta["hands"]
    with pytest.raises(InputError, match="model_frames must be one of"):
        build_dataset(catalog=catalog, dataset=root, work=work, model_frames="every")
