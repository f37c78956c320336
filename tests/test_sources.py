"""Catalog sources: inbox discovery, URL schemes, the downloader, allowed roots."""

import os

import pytest

from apfd.dataset.catalog import load_catalog, merge_sources
from apfd.dataset.inbox import scan_inbox
from apfd.errors import InputError
from apfd.dataset.fetch import Downloader


def test_inbox_registers_pairs_only(tmp_path):
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    for name in ("a.mp4", "a.mid", "b.mp4", "c.mid", "bad name.mp4", "bad name.mid"):
        (inbox / name).write_bytes(b"x")
    entries = scan_inbox(inbox)
    assert [e.video_id for e in entries] == ["a"]
    assert entries[0].midi.endswith("a.mid")


def test_catalog_wins_over_inbox_on_the_same_id(tmp_path):
    (tmp_path / "c.yaml").write_text("videos:\n  - {video_id: a, video: x.mp4, midi: x.mid}\n")
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    (inbox / "a.mp4").write_bytes(b"x")
    (inbox / "a.mid").write_bytes(b"x")
    (inbox / "b.mp4").write_bytes(b"x")
    (inbox / "b.mid").write_bytes(b"x")
    merged = merge_sources(load_catalog(tmp_path / "c.yaml"), scan_inbox(inbox))
    assert [(e.video_id, os.path.basename(e.video)) for e in merged] == [("a", "x.mp4"), ("b", "b.mp4")]


@pytest.mark.parametrize("location, message", [
    ("ftp://example.org/v.mp4", "scheme 'ftp' not allowed"),
    ("javascript://alert(1)", "not allowed"),
    ("https:///nohost.mp4", "no host"),
    ("../../etc/passwd", "outside the allowed folders"),
    ("/etc/passwd", "outside the allowed folders"),
    ("file:///etc/passwd", "outside the allowed folders"),
])
def test_hostile_locations_are_refused(tmp_path, location, message):
    (tmp_path / "c.yaml").write_text(f"videos:\n  - {{video_id: a, video: '{location}', midi: m.mid}}\n")
    with pytest.raises(InputError, match=message):
        load_catalog(tmp_path / "c.yaml")


def test_symlink_escaping_the_catalog_folder_is_refused(tmp_path):
    d = tmp_path / "cat"
    d.mkdir()
    outside = tmp_path / "secret.mp4"
    outside.write_bytes(b"x")
    (d / "link.mp4").symlink_to(outside)
    (d / "c.yaml").write_text("videos:\n  - {video_id: a, video: link.mp4, midi: m.mid}\n")
    with pytest.raises(InputError, match="outside the allowed folders"):
        load_catalog(d / "c.yaml")


def test_downloader_fetches_file_urls_once(tmp_path):
    src = tmp_path / "src.mp4"
    src.write_bytes(b"video bytes")
    d = Downloader(tmp_path / "dl")
    first = d.fetch(src.as_uri(), "video")
    assert first.read_bytes() == b"video bytes" and first.name == "video.mp4"
    src.write_bytes(b"changed")
    assert d.fetch(src.as_uri(), "video") == first  # reused, not fetched again


def test_offline_download_is_one_clear_line(tmp_path):
    with pytest.raises(InputError) as exc:
        Downloader(tmp_path / "dl").fetch("https://www.youtube.com/watch?v=aaaaaaaaaaa", "video")
    msg = str(exc.value)
    assert msg.startswith("cannot download https://www.youtube.com/watch?v=aaaaaaaaaaa") and "\n" not in msg
    assert not list((tmp_path / "dl").glob("*"))
