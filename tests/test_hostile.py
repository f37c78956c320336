"""Hostile inputs (issue 19), the fast checks: catalog escapes in every spelling, stale downloads,
stage results never cached over changed input, costs from headers, corrections checked field by
field, a clip from the middle of a performance. The hostile *files* are in the bad-input corpus
(tests/badinputs.py); signals are in tests/test_crash.py."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from apfd.dataset.catalog import CatalogEntry, load_catalog
from apfd.dataset.fetch import Downloader, check_url, file_url_path, is_url
from apfd.errors import InputError

# ------------------------------------------------------------------ 1. no escape from the catalog

ESCAPES = [
    "FILE:///etc/passwd", "File:///etc/passwd", "fIlE:///etc/passwd", "file:/etc/passwd", "FILE:/etc/passwd",
    "file://localhost/etc/passwd", "FILE://LOCALHOST/etc/passwd", "file:///%65tc/passwd", "file:%2Fetc%2Fpasswd",
    "file:///%2e%2e/%2e%2e/%2e%2e/etc/passwd", " file:///etc/passwd", "file:../../../../etc/passwd",
    "file:%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/etc/passwd", "../../../../etc/passwd",
]


@pytest.mark.parametrize("location", ESCAPES)
def test_every_spelling_of_an_outside_path_is_refused(tmp_path, location):
    (tmp_path / "c.yaml").write_text(f"videos:\n  - {{video_id: a, video: {json.dumps(location)}, midi: m.mid}}\n")
    with pytest.raises(InputError, match="outside the allowed folders") as exc:
        load_catalog(tmp_path / "c.yaml")
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("location, message", [
    ("FILE://evil.example.org/etc/passwd", "must be local"),
    ("FTP://example.org/v.mp4", "'ftp' not allowed"),
    ("JavaScript://alert(1)", "not allowed"),
    ("HTTPS:///nohost.mp4", "no host"),
])
def test_other_urls_are_normalised_before_their_checks(tmp_path, location, message):
    (tmp_path / "c.yaml").write_text(f"videos:\n  - {{video_id: a, video: {json.dumps(location)}, midi: m.mid}}\n")
    with pytest.raises(InputError, match=message):
        load_catalog(tmp_path / "c.yaml")


def test_file_urls_inside_become_local_paths_and_https_is_lower_cased(tmp_path):
    (tmp_path / "v.mp4").write_bytes(b"x")
    (tmp_path / "c.yaml").write_text(
        "videos:\n"
        f"  - {{video_id: a, video: 'FILE://{tmp_path.as_posix()}/v%2Emp4', midi: m.mid}}\n"
        "  - {video_id: b, video: 'HTTPS://WWW.Example.org/Watch?v=A', midi: m.mid}\n")
    a, b = load_catalog(tmp_path / "c.yaml")
    assert a.video == str((tmp_path / "v.mp4").resolve()) and not is_url(a.video)
    assert b.video == "https://www.example.org/Watch?v=A"
    assert is_url("File:x.mp4") and not is_url("C:x.mp4") and not is_url("videos/a:b.mp4")
    assert file_url_path("FILE:///a/%2e%2e/b") == Path("/a/../b")  # decoded, then resolved by the caller
    assert check_url("Http://Host.Org/x") == "http://host.org/x"


def test_a_symlink_swapped_after_loading_is_refused_when_the_build_reads_it(tmp_path):
    from apfd.flows.build_dataset import fetch_inputs

    d = tmp_path / "cat"
    d.mkdir()
    (d / "v.mp4").write_bytes(b"video")
    (d / "m.mid").write_bytes(b"midi")
    (d / "c.yaml").write_text("videos:\n  - {video_id: a, video: v.mp4, midi: m.mid}\n")
    [entry] = load_catalog(d / "c.yaml")
    secret = tmp_path / "secret.mp4"
    secret.write_bytes(b"secret")
    (d / "v.mp4").unlink()
    (d / "v.mp4").symlink_to(secret)  # after the catalog was checked
    with pytest.raises(InputError, match="outside the allowed folders"):
        fetch_inputs.fn(entry, tmp_path / "downloads", [d])


def test_a_file_url_download_is_held_to_the_roots(tmp_path):
    secret = tmp_path / "secret.mp4"
    secret.write_bytes(b"secret")
    with pytest.raises(InputError, match="outside the allowed folders"):
        Downloader(tmp_path / "dl", roots=[tmp_path / "cat"]).fetch("FILE://" + secret.as_posix(), "video")
    assert not (tmp_path / "dl" / "video.mp4").exists()


# ------------------------------------------------------------------ 2. no poisoned cache, no stale download


def test_a_changed_url_is_fetched_again_not_reused(tmp_path):
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    a.write_bytes(b"first video")
    b.write_bytes(b"second video")
    d = Downloader(tmp_path / "dl")
    assert d.fetch(a.as_uri(), "video").read_bytes() == b"first video"
    assert d.fetch(a.as_uri(), "video").read_bytes() == b"first video"  # same URL: reused
    assert d.fetch(b.as_uri(), "video").read_bytes() == b"second video"  # the catalog's URL changed


def test_a_changed_url_changes_the_extract_key(tmp_path):
    from apfd.dataset.plan import extract_key
    from apfd.pipeline.params import PipelineParams

    f = tmp_path / "v.mp4"
    f.write_bytes(b"same bytes")
    files = {"video": f, "midi": f}
    one = CatalogEntry(video_id="a", video="https://example.org/1", midi=str(f))
    two = CatalogEntry(video_id="a", video="https://example.org/2", midi=str(f))
    assert extract_key(files, one, PipelineParams(), None) != extract_key(files, two, PipelineParams(), None)


def _video(tmp_path: Path) -> Path:
    from tests.badinputs import keyboard_frame, steady_video

    return steady_video(tmp_path / "v.mp4", 1.0, keyboard_frame((320, 180)))


def test_a_stage_whose_input_changed_under_it_fails_and_is_not_cached(tmp_path):
    """The stage task's body re-checks the bytes it read: a video changed in place while a stage
    ran (here: truncated from inside the stage) fails the task, so Prefect caches nothing."""
    from apfd.pipeline.stages import Stage
    from apfd.tasks.stages import stage_task
    from apfd.video import probe

    video = _video(tmp_path)
    info = probe(video)
    whole = video.read_bytes()

    def truncating(info):
        video.write_bytes(whole[: len(whole) // 2])
        return 1

    task = stage_task(Stage("hostile-truncate", truncating, reads=("info",), adds=("x",)))
    with pytest.raises(InputError, match="changed while stage hostile-truncate read it"):
        task.fn(video_id="v", values={"info": info})
    video.write_bytes(whole)
    untouched = stage_task(Stage("hostile-ok", lambda info: 2, reads=("info",), adds=("x",)))
    assert untouched.fn(video_id="v", values={"info": info}) == 2
    # the file changed between read-inputs and this stage: refused too
    video.write_bytes(whole + b"\0")
    with pytest.raises(InputError, match="changed while"):
        untouched.fn(video_id="v", values={"info": info})


def test_the_build_refuses_rows_of_a_file_that_changed_during_the_extraction(tmp_path):
    from apfd.flows.build_dataset import _check_snapshot, _snapshot

    f = tmp_path / "m.mid"
    f.write_bytes(b"one")
    snap = _snapshot({"midi": f}, None)
    _check_snapshot(snap)
    f.write_bytes(b"two")
    with pytest.raises(InputError, match="changed while the build read it"):
        _check_snapshot(snap)


# ------------------------------------------------------------------ 3. costs from what is there


def test_an_image_is_checked_against_the_limits_before_it_is_decoded(tmp_path, monkeypatch):
    import time

    from apfd.video import load_image

    cv2.imwrite(str(tmp_path / "strip.png"), np.zeros((10, 10000, 3), np.uint8))
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="10000x10: not a picture"):
        load_image(tmp_path / "strip.png")
    assert time.perf_counter() - t0 < 2.0
    cv2.imwrite(str(tmp_path / "big.png"), np.zeros((300, 400, 3), np.uint8))
    monkeypatch.setenv("APFD_MAX_PIXELS", "1000")
    calls = []
    monkeypatch.setattr(cv2, "imread", lambda *a, **k: calls.append(a))
    with pytest.raises(InputError, match="400x300, over the limit of 1000 pixels"):
        load_image(tmp_path / "big.png")
    assert not calls  # refused from the header: never decoded


def test_the_frame_count_is_the_packets_there_not_rate_times_duration(tmp_path):
    from apfd.video import probe
    from tests.badinputs import timed_video

    # 40 frames at 10 fps that OpenCV would count as rate x duration of the container: here the same
    info = probe(timed_video(tmp_path / "ok.mkv", 10, list(range(40)), fmt="matroska"))
    assert info.n_frames == 40 and info.fps == 10
    with pytest.raises(InputError, match="APFD_MAX_FRAMES"):
        os.environ["APFD_MAX_FRAMES"] = "10"
        try:
            probe(tmp_path / "ok.mkv")
        finally:
            del os.environ["APFD_MAX_FRAMES"]


# ------------------------------------------------------------------ 6. corrections, field by field


def _corr(**kw) -> dict:
    return {"note_index": 0, "pitch": 60, "onset_s": 0.2, "hand": "R", "finger": 1, **kw}


@pytest.mark.parametrize("entry, message", [
    (_corr(note_index=1.5), "note_index 1.5"), (_corr(note_index=True), "note_index True"),
    (_corr(note_index=-1), "note_index -1"), (_corr(note_index="0"), "note_index '0'"),
    (_corr(pitch=60.5), "pitch 60.5"), (_corr(pitch=128), "pitch 128"),
    (_corr(onset_s="0.2"), "onset_s '0.2'"), (_corr(onset_s=1e300), "onset_s"),
    (_corr(finger=2.7), "finger 2.7"), (_corr(finger=0), "finger 0"), (_corr(hand="r"), "hand 'r'"),
    ({"note_index": 0}, "lacks pitch/onset_s/hand/finger"), ([1, 2], "is not an object"),
])
def test_a_corrections_entry_is_checked_field_by_field(tmp_path, entry, message):
    from apfd.corrections import CorrectionsError, read_corrections

    path = tmp_path / "v.json"
    path.write_text(json.dumps({"video_id": "v", "corrections": [entry]}))
    with pytest.raises(CorrectionsError, match="entry 0") as exc:
        read_corrections(path)
    assert message in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("text, message", [
    ('{"video_id": "v", "corrections": [{"note_index": NaN, "pitch": 60, "onset_s": 0, "hand": "R", '
     '"finger": 1}]}', "ValueError"),
    ('{"video_id": "v", "corrections": [{"note_index": Infinity}]}', "ValueError"),
    (json.dumps({"video_id": "v", "corrections": [_corr(), _corr(finger=2)]}), "corrects note 0 again"),
    (json.dumps({"video_id": 7, "corrections": []}), "video_id 7"),
])
def test_a_corrections_file_is_refused_whole(tmp_path, text, message):
    from apfd.corrections import CorrectionsError, read_corrections

    path = tmp_path / "v.json"
    path.write_text(text)
    with pytest.raises(CorrectionsError, match=message):
        read_corrections(path)


def test_a_bad_corrections_file_fails_the_video_and_keeps_its_committed_notes(tmp_path):
    import polars as pl

    from apfd.corrections import CorrectionsError
    from apfd.dataset import tables as ds
    from apfd.dataset.plan import failed_row, with_corrections
    from tests.test_contract import make_notes

    root = tmp_path / "apfd"
    ok = ds.video_row(None, video_id="a", extract_key="k1", video_sha256="v", midi_sha256="m")
    ok["status"] = "ok"
    notes = make_notes(3, video_id=["a"] * 3)
    ds.commit_build(root, [ok], [notes], {})
    bad = tmp_path / "a.json"
    bad.write_text(json.dumps({"video_id": "a", "corrections": [_corr(finger=2.7)]}))
    with pytest.raises(CorrectionsError) as exc:
        with_corrections(notes, bad)
    other = tmp_path / "b.json"
    other.write_text(json.dumps({"video_id": "b", "corrections": []}))
    with pytest.raises(CorrectionsError, match="is for video 'b', not 'a'"):
        with_corrections(notes, other)
    entry = CatalogEntry(video_id="a", video="v.mp4", midi="m.mid")
    assert ds.commit_build(root, [failed_row(entry, "k2", exc.value)], [], {}) is not None
    videos = pl.read_delta(str(root / "videos"))
    assert videos["status"].to_list() == ["failed"] and "finger 2.7" in videos["reason"][0]
    assert pl.read_delta(str(root / "notes")).height == 3  # kept, not dropped
    # an input failure (not the review's) still leaves a failed video without notes
    assert ds.commit_build(root, [failed_row(entry, "k3", InputError("video not found: v.mp4"))], [], {})
    assert pl.read_delta(str(root / "notes")).height == 0


# ------------------------------------------------------------------ 7. a clip from the middle


@pytest.mark.parametrize("start, length", [(20.0, 5.0), (44.0, 8.0), (0.0, 60.0)])
def test_the_offset_is_found_when_the_video_starts_after_the_first_note(start, length):
    from apfd import align
    from apfd.assignment.assigner import AssignParams, FingerAssigner
    from tests.helpers import scenario

    kb, lm, notes, _, fps, offset = scenario(seconds=60, offset=1.3)
    a0, a1 = int(start * fps), int((start + length) * fps)
    result = align.search_offset(FingerAssigner(lm[a0:a1], kb, fps, AssignParams()), notes, duration_s=length)
    assert abs(result.offset - (offset - a0 / fps)) <= 1.0 / fps, result.offset
    assert result.reliable and result.notes_in_video >= align.MIN_RELIABLE_NOTES


def test_reliable_means_it_no_hands_or_too_few_notes_is_not_reliable():
    from apfd import align
    from apfd.assignment.assigner import AssignParams, FingerAssigner
    from tests.helpers import scenario

    kb, lm, notes, _, fps, _ = scenario(seconds=60, offset=1.3)
    blind = FingerAssigner(np.full_like(lm[:125], np.nan), kb, fps, AssignParams())
    assert align.search_offset(blind, notes, duration_s=5.0).reliable is False
    few = align.Alignment(0.0, "video_search", 0.0, peak_margin=9.0, notes_in_video=3)
    assert few.reliable is False and few.to_json()["reliable"] is False


# ------------------------------------------------------------------ 4. no orphaned server


def test_the_next_build_stops_a_server_whose_build_is_gone(tmp_path, monkeypatch):
    import subprocess
    import sys

    from apfd.tasks import server

    monkeypatch.setenv("PREFECT_HOME", str(tmp_path))
    dead = subprocess.Popen(["true"])
    dead.wait()
    fake = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)",
                             "prefect.server.api.server:create_app"])
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])  # not a Prefect server
    try:
        records = tmp_path / "apfd-servers"
        records.mkdir()
        (records / f"{fake.pid}.json").write_text(json.dumps({"server": fake.pid, "parent": dead.pid}))
        (records / f"{other.pid}.json").write_text(json.dumps({"server": other.pid, "parent": dead.pid}))
        (records / "junk.json").write_text("{")
        assert server.stop_orphans() == [fake.pid]
        assert fake.wait(timeout=10) is not None
        assert other.poll() is None  # never a process that is not a Prefect server
        assert not list(records.glob("*.json"))
    finally:
        for p in (fake, other):
            p.kill()
            p.wait()


@pytest.mark.slow
def test_a_video_changed_during_its_build_poisons_no_cache(prefect_harness, tmp_path, monkeypatch):
    """Issue 19's case end to end: the video is changed in place while its hands stage runs (the stage
    still succeeds: before, its result was cached under the key of the content hashed before), then
    restored. That build fails the video (no rows) and caches no hands result; the next build
    computes the video from its real content."""
    import dataclasses

    import polars as pl

    from apfd.flows.build_dataset import build_dataset
    from apfd.pipeline import stages as pipeline
    from tests.badinputs import _kb_video, good_midi

    # 23 frames: content no other test has, so no earlier build's cache record answers for it
    video, midi = _kb_video(tmp_path, seconds=2.3, name="own.mp4"), good_midi(tmp_path / "ok.mid")
    whole = video.read_bytes()
    (tmp_path / "c.yaml").write_text(f"videos:\n  - {{video_id: v, video: {video.name}, midi: {midi.name}, "
                                     "offset: 0.0}\n")
    real = pipeline.STAGES

    def damaging(hands):
        def fn(**kw):
            video.write_bytes(whole + b"\0" * 4096)  # changed in place mid-stage (still decodable)
            return hands.fn(**kw)
        return dataclasses.replace(hands, fn=fn)

    monkeypatch.setattr(pipeline, "STAGES", tuple(damaging(s) if s.name == "hands" else s for s in real))
    first = build_dataset(catalog=tmp_path / "c.yaml", dataset=tmp_path / "apfd", work=tmp_path / "work")
    videos = pl.read_delta(str(tmp_path / "apfd" / "videos"))
    assert first["n_failed"] == 1 and "changed while stage hands read it" in videos["reason"][0]
    assert pl.read_delta(str(tmp_path / "apfd" / "notes")).height == 0

    monkeypatch.setattr(pipeline, "STAGES", real)
    video.write_bytes(whole)  # restored
    second = build_dataset(catalog=tmp_path / "c.yaml", dataset=tmp_path / "apfd", work=tmp_path / "work")
    videos = pl.read_delta(str(tmp_path / "apfd" / "videos"))
    assert second["n_failed"] == 0 and videos["status"].to_list() == ["ok"] and second["n_notes"] == 4
    meta = json.loads(videos["video_json"][0])
    assert meta["n_frames"] == 23


def test_a_signal_raises_stopped_but_waits_for_a_shielded_commit():
    import signal
    import time

    from apfd import stop

    sigint_before = signal.getsignal(signal.SIGINT)  # SIG_IGN when pytest was started in the background
    stop.reset()
    try:
        with stop.on_signals():
            with stop.shielded():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler ran: noted, nothing raised inside the commit
                assert stop.requested()
            with pytest.raises(stop.Stopped) as exc:
                stop.check()
            assert exc.value.exit_code == 143 and "stopped by SIGTERM" in str(exc.value)
        stop.reset()
        with pytest.raises(stop.Stopped) as exc:
            with stop.on_signals():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1)
        assert exc.value.exit_code == 130
        assert signal.getsignal(signal.SIGINT) is sigint_before  # restored
    finally:
        stop.reset()


def test_an_error_while_stopping_is_reported_as_the_stop(capsys):
    """A signal's stop can race a call that then fails (the temporary server's API, under load): the
    command still ends with the stop's one line and 128 + the signal, not an internal error."""
    import typer

    from apfd import stop
    from apfd.cli.common import one_line_errors

    @one_line_errors
    def command() -> None:
        stop.request("SIGINT")
        raise RuntimeError("Failed to reach API at http://127.0.0.1:1/api/")

    @one_line_errors
    def broken() -> None:
        raise RuntimeError("a bug")

    stop.reset()
    try:
        with pytest.raises(typer.Exit) as exc:
            command()
        assert exc.value.exit_code == 130
        assert capsys.readouterr().err.strip() == f"apfd: error: {stop.message()}"
        stop.reset()
        with pytest.raises(typer.Exit) as exc:  # without a stop it is still an internal error
            broken()
        assert exc.value.exit_code == 1 and "internal error: RuntimeError: a bug" in capsys.readouterr().err
    finally:
        stop.reset()


def test_log_records_that_cannot_be_delivered_while_stopping_print_no_traceback(capsys):
    """Once a stop is requested the temporary Prefect server goes down under the API log handler:
    a record it cannot deliver is dropped, not printed as ``--- Logging error ---`` with a traceback
    (the user's one line is the stop message). Before a stop, and after reset, such errors still print."""
    import logging

    from apfd import stop

    class Unreachable(logging.Handler):
        def emit(self, record):
            try:
                raise ConnectionError("All connection attempts failed")
            except Exception:
                self.handleError(record)

    log = logging.getLogger("apfd.test.unreachable")
    log.propagate = False
    log.addHandler(Unreachable())
    try:
        stop.reset()
        log.warning("%d videos on %s", 3, "a server")
        assert "Traceback" in capsys.readouterr().err
        stop.request("SIGTERM")
        log.warning("%d videos on %s", 3, "a server")
        assert capsys.readouterr().err == ""
        stop.reset()
        log.warning("%d videos on %s", 3, "a server")
        assert "Traceback" in capsys.readouterr().err
    finally:
        stop.reset()
        log.handlers.clear()


def test_a_task_run_stopped_by_a_signal_is_logged_in_one_line(caplog):
    """A Stopped raised in a task (a signal arrived before its first frame) is logged by Prefect's
    task engine with ``exc_info``: the record keeps its one line and drops the traceback. Any other
    exception keeps its traceback."""
    import logging
    import sys

    from apfd import stop

    log = logging.getLogger("prefect.task_runs")
    for exc in (stop.stopped(), ValueError("a real bug")):
        try:
            raise exc
        except Exception:
            with caplog.at_level(logging.ERROR, logger="prefect.task_runs"):
                log.error("Task run failed with exception: %r", exc, exc_info=True)
            assert sys.exc_info()[1] is exc
    stopped_rec, bug_rec = caplog.records[-2:]
    assert stopped_rec.exc_info is None and "Stopped('stopped by a signal" in stopped_rec.getMessage()
    assert bug_rec.exc_info is not None and bug_rec.exc_info[1].args == ("a real bug",)
