import polars as pl

from apfd import dataset as ds
from tests.test_contract import make_notes


def row(video_id, key, status="ok"):
    r = ds.video_row(None, video_id=video_id, extract_key=key, video_sha256="v", midi_sha256="m")
    r["status"] = status
    return r


def test_build_commits_once_and_unchanged_build_makes_no_version(tmp_path):
    root = tmp_path / "apfd"
    notes_a, notes_b = make_notes(3, video_id=["a"] * 3), make_notes(2, video_id=["b"] * 2)
    name = ds.commit_build(root, [row("a", "k1"), row("b", "k1")], [notes_a, notes_b], {"flow_run_id": "r1"})
    assert name is not None
    info = ds.info(root)
    assert (info.version, info.n_notes, info.n_videos) == (0, 5, 2)
    assert ds.commit_build(root, [row("a", "k1"), row("b", "k1")], [notes_a, notes_b], {}) is None
    assert ds.info(root).version == 0


def test_changed_video_replaces_only_its_rows_and_versions_stay_readable(tmp_path):
    root = tmp_path / "apfd"
    ds.commit_build(root, [row("a", "k1"), row("b", "k1")],
                    [make_notes(3, video_id=["a"] * 3), make_notes(2, video_id=["b"] * 2)], {})
    second = ds.commit_build(root, [row("a", "k2"), row("b", "k1")],
                             [make_notes(4, video_id=["a"] * 4), make_notes(2, video_id=["b"] * 2)], {})
    assert second.endswith(".2")
    now = pl.read_delta(str(root / "notes"))
    assert now.group_by("video_id").len().sort("video_id")["len"].to_list() == [4, 2]
    assert pl.read_delta(str(root / "notes"), version=0).height == 5
    history = ds.version_names(root)
    assert [v for v, _ in history] == [0, 1]
    assert pl.read_delta(str(root / "videos")).height == 2


def test_failed_video_has_a_row_and_no_notes(tmp_path):
    root = tmp_path / "apfd"
    ds.commit_build(root, [row("a", "k1")], [make_notes(3, video_id=["a"] * 3)], {})
    failed = ds.video_row(None, video_id="a", extract_key="k2", video_sha256=None, midi_sha256=None,
                          reason="no keyboard found in 24 sampled frames")
    ds.commit_build(root, [failed], [], {})
    videos = pl.read_delta(str(root / "videos"))
    assert videos["status"].to_list() == ["failed"]
    assert videos["reason"].to_list() == ["no keyboard found in 24 sampled frames"]
    assert pl.read_delta(str(root / "notes")).height == 0


def test_probs_query_with_polars(tmp_path):
    root = tmp_path / "apfd"
    ds.commit_build(root, [row("a", "k1")], [make_notes(3, video_id=["a"] * 3)], {})
    df = pl.read_delta(str(root / "notes"))
    assert df["probs"].list.len().to_list() == [10, 10, 10]
    assert df.group_by("hand", "finger").len()["len"].to_list() == [3]
