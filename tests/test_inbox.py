"""Inbox files without their partner: listed as waiting with how long, failed rows after APFD_INBOX_MAX_WAIT_S."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import pytest

from apfd.dataset.inbox import human_age, inbox_failures, read_inbox, scan_inbox

HOUR = 3600.0


def _drop(inbox, *names, age_s: float = 0.0):
    inbox.mkdir(exist_ok=True)
    for name in names:
        (inbox / name).write_bytes(b"x")
    return max(os.stat(inbox / n).st_ctime for n in names) + age_s  # "now", age_s after the last arrival


def test_pairs_are_entries_and_lone_files_wait_with_their_age(tmp_path):
    inbox = tmp_path / "inbox"
    now = _drop(inbox, "a.mp4", "a.mid", "v.mp4", "m.mid", "bad name.mp4", age_s=600)
    state = read_inbox(inbox, max_wait_s=HOUR, now=now)
    assert [e.video_id for e in state.entries] == ["a"]
    assert [(w.file.name, w.wants) for w in state.waiting] == [("v.mp4", "v.mid"),
                                                               ("m.mid", "m.mp4 (or .mov, .mkv, .webm, .avi, .m4v)")]
    assert all(599 <= w.waited_s <= 601 for w in state.waiting) and not state.expired


def test_waiting_files_are_said_with_how_long(tmp_path, caplog, monkeypatch):
    monkeypatch.setenv("APFD_INBOX_MAX_WAIT_S", str(2 * HOUR))
    inbox = tmp_path / "inbox"
    now = _drop(inbox, "v.mp4", "m.mid", age_s=180)
    with caplog.at_level(logging.WARNING, logger="apfd"):
        assert scan_inbox(inbox, now=now) == []
    assert "inbox: v.mp4 has no v.mid beside it: it waits for its MIDI (3 min so far; after 2.0 h" in caplog.text
    assert "inbox: m.mid has no m.mp4 (or .mov" in caplog.text and "it waits for its video" in caplog.text


def test_a_file_that_waited_too_long_is_a_failed_row_once(tmp_path, monkeypatch):
    monkeypatch.setenv("APFD_INBOX_MAX_WAIT_S", str(HOUR))
    inbox = tmp_path / "inbox"
    now = _drop(inbox, "v.mp4", "m.mid", "held.mp4", age_s=2 * HOUR)
    rows = inbox_failures(inbox, {"held": ("k", "ok")}, set(), now=now)
    assert [(r["video_id"], r["status"]) for r in rows] == [("v", "failed"), ("m", "failed")]
    assert rows[0]["reason"] == ("inbox: v.mp4 waited longer than 60 min (APFD_INBOX_MAX_WAIT_S) for v.mid: "
                                 "add it to the inbox, or take v.mp4 out")
    held = {"held": ("k", "ok"), **{r["video_id"]: (r["extract_key"], "failed") for r in rows}}
    assert inbox_failures(inbox, held, set(), now=now + HOUR) == []  # the same files: nothing new to commit
    assert inbox_failures(inbox, {}, {"v", "m", "held"}, now=now) == []  # the catalog has them: not the inbox's to fail
    assert len(inbox_failures(inbox, {}, set(), now=now - 1.5 * HOUR)) == 0  # not yet too long


@pytest.mark.parametrize("seconds, text", [(5, "5 s"), (600, "10 min"), (5400, "1.5 h"), (3 * 86400, "3.0 days")])
def test_ages_read_as_people_say_them(seconds, text):
    assert human_age(seconds) == text


@pytest.mark.slow
def test_refresh_commits_the_failed_row_with_its_reason_then_nothing(tmp_path):
    inbox = tmp_path / "inbox"
    _drop(inbox, "s.mp4")
    env = {**os.environ, "APFD_HOME": str(tmp_path / "home"), "APFD_INBOX_MAX_WAIT_S": "0",
           "PREFECT_HOME": str(tmp_path / "prefect")}
    cmd = [sys.executable, "-m", "apfd.cli", "refresh", "--inbox", str(inbox), "--dataset", str(tmp_path / "ds")]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert first.returncode == 0, first.stderr
    assert "1 inbox files waited too long for their partner: committing their failed rows (s)" in first.stderr
    assert "s failed: inbox: s.mp4 waited longer than 0 s (APFD_INBOX_MAX_WAIT_S) for s.mid" in first.stdout + first.stderr
    assert "notes: 0 from 1 videos (1 failed)" in first.stdout and "new version committed" in first.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0 and "nothing to do, no Prefect run started" in again.stderr, again.stderr
    import polars as pl

    videos = pl.read_delta(str(tmp_path / "ds" / "videos"))
    assert videos["status"].to_list() == ["failed"] and "waited longer" in videos["reason"][0]
