"""Crash safety: a build killed with SIGKILL loses nothing that finished and leaves nothing
half-written.

- ``apfd build`` killed after the first video finished: nothing is committed, and the rerun
  takes the finished video's stages from the cache (Prefect logs ``Cached``), then commits
  every video's rows exactly once.
- a commit killed between the ``notes`` and the ``videos`` Delta commits: the previous version
  stays readable, the dataset's record (``videos``) still describes it, and the next commit
  converges to exactly-once rows.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import polars as pl
import pytest

from tests.builds import rows_exactly_once, small_catalog

pytestmark = pytest.mark.slow

SAMPLES = (("take-a", 4, 4.0), ("take-b", 0, 5.0), ("take-c", 2, 5.0))  # id, seed, seconds (all have notes)


def _env(tmp: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_API", "APFD_"))}
    env.update(PREFECT_HOME=str(tmp / "prefect"), PREFECT_LOCAL_STORAGE_PATH=str(tmp / "results"),
               PREFECT_RESULTS_PERSIST_BY_DEFAULT="true", PREFECT_SERVER_ANALYTICS_ENABLED="false",
               PREFECT_LOGGING_LEVEL="INFO", APFD_HOME=str(tmp), APFD_WORK=str(tmp / "work"))
    return env


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the child and what it started (Prefect's temporary API server), by process group."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def _build(tmp: Path, catalog: Path, dataset: Path, log: Path, *extra: str) -> subprocess.Popen:
    """``apfd build`` in its own session (``extra``: e.g. ``-v`` for Prefect's line per task run)."""
    cmd = [sys.executable, "-m", "apfd.cli", "build", "--catalog", str(catalog), "--dataset", str(dataset), *extra]
    with open(log, "wb") as f:
        return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=_env(tmp), cwd=tmp,
                                start_new_session=True)


@pytest.fixture(scope="module")
def samples(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("crash")
    return root, small_catalog(root, SAMPLES)


def test_killed_build_reruns_from_cache_and_commits_once(samples, tmp_path):
    root, catalog = samples
    dataset, first = tmp_path / "apfd", tmp_path / "work" / "videos" / SAMPLES[0][0] / "video.json"

    proc = _build(tmp_path, catalog, dataset, tmp_path / "first.log", "-v")
    try:
        deadline = time.monotonic() + 150
        while not first.is_file():
            assert proc.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "the first video never finished"
            time.sleep(0.05)
        assert proc.poll() is None, "the build ended before it could be killed"
    finally:
        _kill_group(proc)
    assert proc.returncode == -signal.SIGKILL
    killed_log = (tmp_path / "first.log").read_text()
    assert "commit-dataset" not in killed_log
    assert not (dataset / "videos").exists(), "a killed build committed"
    first_run = json.loads(first.read_text())  # complete: written atomically, never half

    rerun = _build(tmp_path, catalog, dataset, tmp_path / "rerun.log", "-v")
    try:
        rc = rerun.wait(timeout=240)
    finally:
        _kill_group(rerun)
    log = (tmp_path / "rerun.log").read_text()
    assert rc == 0, log[-3000:]
    a, c = SAMPLES[0][0], SAMPLES[-1][0]
    for stage in ("read-inputs", "keyboard", "hands-survey", "align", "hands", "assign-fingers"):
        assert f"Task run '{stage}[{a}]' - Finished in state Cached" in log, (stage, log[-3000:])
    assert f"Task run 'hands-survey[{c}]' - Finished in state Completed" in log  # not started before the kill
    again = json.loads(first.read_text())
    # the tracking (the motion tracker's, in hands-survey) was read back, not run again
    assert again["timings_s"]["hands-survey"] < first_run["timings_s"]["hands-survey"]
    assert {k: v for k, v in again.items() if k != "timings_s"} == {k: v for k, v in first_run.items()
                                                                    if k != "timings_s"}
    rows_exactly_once(dataset, [s[0] for s in SAMPLES])


CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import apfd.dataset.tables as ds
    from tests.test_crash import commit_inputs

    real = ds._replace
    def replace(path, rows, ids, props):
        real(path, rows, ids, props)
        if Path(path).name == "notes":  # notes committed, videos not yet
            print("NOTES-COMMITTED", flush=True)
            time.sleep(120)
    ds._replace = replace
    ds.commit_build(Path(sys.argv[1]), *commit_inputs(int(sys.argv[2])), {"flow_run_id": "child"})
    print("FINISHED", flush=True)
""")


def commit_inputs(generation: int):
    """Rows of a build: videos v1, v2 (and v3 from generation 1 on) with 3 + generation notes each."""
    import pyarrow as pa

    from apfd.contract import NOTES_SCHEMA, VIDEOS_SCHEMA

    ids = ["v1", "v2"] + (["v3"] if generation else [])
    rows, tables = [], []
    for vid in ids:
        n = 3 + generation
        row = {name: None for name in VIDEOS_SCHEMA.names}
        row.update(video_id=vid, status="ok", extract_key=f"{vid}-gen{generation}", n_notes=n)
        rows.append(row)
        tables.append(pa.Table.from_pydict({
            "video_id": [vid] * n, "note_index": list(range(n)), "pitch": [60 + i for i in range(n)],
            "onset_s": [0.5 * i for i in range(n)], "offset_s": [0.5 * i + 0.4 for i in range(n)],
            "video_time_s": [0.5 * i + 1 for i in range(n)], "velocity": [80] * n, "hand": [None] * n,
            "finger": [None] * n, "pig_finger": [None] * n, "confidence": [None] * n, "probs": [None] * n,
            "n_frames": [0] * n, "status": ["no_hand"] * n, "transcription_confidence": [None] * n,
             "doubts": [None] * n},
            schema=NOTES_SCHEMA))
    return rows, tables


def test_kill_between_the_two_table_commits_keeps_the_previous_version(tmp_path):
    from deltalake import DeltaTable

    from apfd.dataset import tables as ds

    root = tmp_path / "apfd"
    assert ds.commit_build(root, *commit_inputs(0), {"flow_run_id": "first"}) is not None
    before_notes = pl.read_delta(str(root / "notes")).sort("video_id", "note_index")
    before_keys = ds.current_keys(root)

    child = subprocess.Popen([sys.executable, "-c", CHILD, str(root), "1"], stdout=subprocess.PIPE, text=True,
                             cwd=Path(__file__).resolve().parents[1], start_new_session=True)
    try:
        line = child.stdout.readline()
        assert line.strip() == "NOTES-COMMITTED", line
    finally:
        _kill_group(child)
    assert child.returncode == -signal.SIGKILL

    # the notes table moved on, the record of the dataset did not: the build is not counted
    assert DeltaTable(str(root / "notes")).version() == 1
    assert DeltaTable(str(root / "videos")).version() == 0
    assert ds.current_keys(root) == before_keys
    old = pl.read_delta(str(root / "notes"), version=0).sort("video_id", "note_index")
    assert old.equals(before_notes)
    assert pl.read_delta(str(root / "videos")).height == 2

    # the next build redoes the interrupted one: every video's rows exactly once
    assert ds.commit_build(root, *commit_inputs(1), {"flow_run_id": "rerun"}) is not None
    notes = pl.read_delta(str(root / "notes"))
    counts = dict(notes.group_by("video_id").len().iter_rows())
    assert counts == {"v1": 4, "v2": 4, "v3": 4}
    assert notes.group_by("video_id").agg(pl.col("note_index").n_unique())["note_index"].to_list() == [4, 4, 4]
    keys = ds.current_keys(root)
    assert keys == {v: (f"{v}-gen1", "ok") for v in ("v1", "v2", "v3")}
    assert pl.read_delta(str(root / "notes"), version=0).sort("video_id", "note_index").equals(before_notes)
    # and a further identical build commits nothing
    assert ds.commit_build(root, *commit_inputs(1), {"flow_run_id": "again"}) is None


def test_half_committed_build_is_not_the_latest_version(tmp_path):
    from apfd.dataset import tables as ds

    root = tmp_path / "apfd"
    ds.commit_build(root, *commit_inputs(0), {"flow_run_id": "first"}, version_name="2026.12.13")
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(root), "1"], stdout=subprocess.PIPE, text=True,
                             cwd=Path(__file__).resolve().parents[1], start_new_session=True)
    try:
        assert child.stdout.readline().strip() == "NOTES-COMMITTED"
    finally:
        _kill_group(child)
    latest = ds.resolve_version(root, None)
    notes, videos = ds.read_version(root, latest)
    assert latest["name"] == "2026.12.13"
    assert set(notes["video_id"]) == set(videos["video_id"]) == {"v1", "v2"}


# ------------------------------------------------------------------ signals (issue 19)

LONG = (("long-take", 1, 30.0),)  # a video whose extraction runs long enough to be stopped midway


@pytest.fixture(scope="module")
def long_catalog(tmp_path_factory) -> Path:
    return small_catalog(tmp_path_factory.mktemp("signals"), LONG)


def _server_records(tmp: Path) -> list[dict]:
    d = tmp / "prefect" / "apfd-servers"
    return [json.loads(p.read_text()) for p in d.glob("*.json")] if d.is_dir() else []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _wait_for_extraction(proc: subprocess.Popen, tmp: Path, log: Path, settle_s: float = 8.0) -> list[dict]:
    """Until the build's temporary server is up, then ``settle_s`` more (the video's stages run)."""
    deadline = time.monotonic() + 240
    while not _server_records(tmp):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, "the temporary server never started"
        time.sleep(0.1)
    time.sleep(settle_s)
    assert proc.poll() is None, "the build ended before it could be stopped: " + log.read_text()[-2000:]
    return _server_records(tmp)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_running_build_within_seconds(long_catalog, tmp_path, sig):
    """SIGTERM (``timeout``, a container stop) or SIGINT (Ctrl-C) to ``apfd build`` mid-extraction:
    it exits within seconds with 128 + the signal and one line, commits nothing, and its temporary
    Prefect server is gone."""
    dataset, log = tmp_path / "apfd", tmp_path / "build.log"
    proc = _build(tmp_path, long_catalog, dataset, log)
    try:
        servers = _wait_for_extraction(proc, tmp_path, log)
        t0 = time.monotonic()
        os.kill(proc.pid, sig)  # the process only, as `timeout` does: not its group
        rc = proc.wait(timeout=60)
        took = time.monotonic() - t0
    finally:
        _kill_group(proc)
    text = log.read_text()
    print(f"\n{sig.name} to exit: {took:.2f} s")
    assert rc == 128 + sig, text[-3000:]
    assert took < 15, (took, text[-3000:])
    errors = [ln for ln in text.splitlines() if ln.startswith("apfd: error:")]
    assert errors == [f"apfd: error: stopped by {sig.name}: nothing committed, the dataset is unchanged"], text[-3000:]
    assert "Traceback" not in text, text[-3000:]
    assert not (dataset / "videos").exists() and not (dataset / "notes").exists()
    deadline = time.monotonic() + 10
    while any(_alive(s["server"]) for s in servers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(s["server"]) for s in servers), "the temporary server outlived the build"


LOGS_THEN_STOPS = textwrap.dedent("""
    import sys, time
    from apfd.tasks.server import deliver_queued_to_server, guard_temporary_server, stop_temporary_servers
    guard_temporary_server()
    from prefect import flow, get_run_logger

    @flow(name="logs-then-stops")
    def logs():
        get_run_logger().info("first record")
        time.sleep(3)  # its batch is delivered: the log client has reached the server
        get_run_logger().info("a record still queued when the server stops")

    logs()
    deliver_queued_to_server()  # what a stopped build does before it stops the server
    stop_temporary_servers()
    print("STOPPED", flush=True)
""")


def test_a_stopped_server_does_not_hold_the_exit_on_queued_log_records(tmp_path):
    """A stopped build stops its temporary server itself, then exits. Log records still queued went
    to a server that is gone, through a client that had reached it, which retries with back-off: the
    exit waited ~70 s (seen in CI as a SIGTERM'd build that did not end). Delivered first, it does not."""
    proc = subprocess.Popen([sys.executable, "-c", LOGS_THEN_STOPS], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=_env(tmp_path), cwd=tmp_path,
                            start_new_session=True)
    try:
        out = []
        for line in proc.stdout:
            out.append(line)
            if line.strip() == "STOPPED":
                break
        t0 = time.monotonic()
        rc = proc.wait(timeout=30)
        took = time.monotonic() - t0
    finally:
        _kill_group(proc)
    print(f"\nexit after the server stopped: {took:.2f} s")
    assert rc == 0 and out and out[-1].strip() == "STOPPED", "".join(out)[-3000:]
    assert took < 10, took


def test_a_sigkilled_build_leaves_no_server_running(long_catalog, tmp_path):
    """SIGKILL to the build alone (not its group): the kernel ends its temporary server with it
    (PR_SET_PDEATHSIG), and a record left behind is cleared by the next build."""
    from apfd.tasks import server

    dataset, log = tmp_path / "apfd", tmp_path / "build.log"
    proc = _build(tmp_path, long_catalog, dataset, log)
    try:
        servers = _wait_for_extraction(proc, tmp_path, log, settle_s=2.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 10
        while any(_alive(s["server"]) for s in servers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(s["server"]) for s in servers), "an orphaned temporary server is running"
    finally:
        _kill_group(proc)
        for s in servers:
            if _alive(s["server"]):
                os.kill(s["server"], signal.SIGKILL)
    os.environ["PREFECT_HOME"], before = str(tmp_path / "prefect"), os.environ.get("PREFECT_HOME")
    try:
        server.stop_orphans()
    finally:
        os.environ["PREFECT_HOME"] = before or ""
    assert not _server_records(tmp_path)


def test_sigterm_to_a_flow_run_outside_the_cli_stops_it_too(long_catalog, tmp_path):
    """The flow run by a Prefect worker (here: in a plain Python process, as `prefect flow-run execute`
    runs it) gets SIGTERM on a cancel: Prefect's own SIGTERM bridge still runs (the run ends as
    cancelled or crashed, not completed), and the extractions stop with it instead of running on."""
    dataset, log = tmp_path / "apfd", tmp_path / "flow.log"
    code = ("import sys; from pathlib import Path; from apfd.config import configure_prefect; configure_prefect(); "
            "from apfd.flows.build_dataset import build_dataset; "
            "build_dataset(catalog=Path(sys.argv[1]), dataset=Path(sys.argv[2]))")
    with open(log, "wb") as f:
        proc = subprocess.Popen([sys.executable, "-c", code, str(long_catalog), str(dataset)], stdout=f,
                                stderr=subprocess.STDOUT, env=_env(tmp_path), cwd=tmp_path, start_new_session=True)
    try:
        _wait_for_extraction(proc, tmp_path, log)
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGTERM)
        rc = proc.wait(timeout=60)
        took = time.monotonic() - t0
    finally:
        _kill_group(proc)
    print(f"\nSIGTERM to exit (flow outside the CLI): {took:.2f} s")
    assert rc != 0 and took < 15, (rc, took, log.read_text()[-3000:])
    assert not (dataset / "videos").exists()
