"""PostgreSQL as the Prefect server's database: a real PostgreSQL in a temporary folder on loopback, a
Prefect server on it, flows run through it, everything stopped after. Skipped, with the reason, where
PostgreSQL is not installed (.ci/run installs Debian's package)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.pgserver import free_port, start_cluster, why_not
from tests.test_deploy import stop, wait_healthy

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
pytestmark = [pytest.mark.slow, pytest.mark.skipif(why_not() is not None, reason=str(why_not()))]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """(env for clients, the server's log file, the cluster) of a Prefect server on a fresh PostgreSQL."""
    tmp = tmp_path_factory.mktemp("pg-server")
    cluster = start_cluster()
    port = free_port()
    api = f"http://127.0.0.1:{port}/api"
    env = {k: v for k, v in os.environ.items() if not k.startswith("APFD_")}
    env.update(PREFECT_HOME=str(tmp / "prefect"), PREFECT_API_URL=api, PREFECT_SERVER_ANALYTICS_ENABLED="false",
               PREFECT_LOCAL_STORAGE_PATH=str(tmp / "results"), APFD_HOME=str(tmp / "home"))
    server_env = {**env, "PREFECT_API_DATABASE_CONNECTION_URL": cluster.url, "PREFECT_SERVER_LOGGING_LEVEL": "INFO"}
    server_env.pop("PREFECT_API_URL")
    log_path = tmp / "server.log"
    log = open(log_path, "w")
    proc = subprocess.Popen([str(BIN / "prefect"), "server", "start", "--host", "127.0.0.1", "--port", str(port)],
                            env=server_env, cwd=tmp, stdout=log, stderr=log, start_new_session=True)
    try:
        wait_healthy(api, proc, timeout=180)
        yield env, log_path, cluster, tmp
    finally:
        stop(proc)
        log.close()
        cluster.stop()
    assert proc.poll() is not None


def _inbox(folder: Path, sample_dir: Path | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "lone.mp4").write_bytes(b"x")  # waits for its MIDI; with APFD_INBOX_MAX_WAIT_S=0 a failed row at once
    if sample_dir is not None:
        shutil.copy(sample_dir / "video.mp4", folder / "take-1.mp4")
        shutil.copy(sample_dir / "midi.mid", folder / "take-1.mid")
    return folder


def test_a_prefect_server_on_postgresql_runs_a_flow(server):
    env, log_path, cluster, tmp = server
    inbox = _inbox(tmp / "inbox-1")
    r = subprocess.run([str(BIN / "apfd"), "refresh", "--inbox", str(inbox), "--dataset", str(tmp / "ds-1")],
                       env={**env, "APFD_INBOX_MAX_WAIT_S": "0"}, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "notes: 0 from 1 videos (1 failed)" in r.stdout
    runs = cluster.psql("select flow.name, flow_run.state_type from flow_run join flow on flow.id = flow_run.flow_id")
    assert "refresh|COMPLETED" in runs and "build-dataset|COMPLETED" in runs, runs
    assert not list((tmp / "prefect").glob("*.db")), "the server wrote a SQLite database"


def test_two_refreshes_and_an_event_trigger_at_once_lock_nothing(server, sample_dir):
    env, log_path, cluster, tmp = server
    inbox = _inbox(tmp / "inbox-2", sample_dir)
    run_env = {**env, "APFD_INBOX": str(inbox), "APFD_DATASET": str(tmp / "ds-2"), "APFD_WORK": str(tmp / "work"),
               "APFD_INBOX_MAX_WAIT_S": "0", "APFD_REPO": str(ROOT)}  # and no catalog (the checkout has no catalog.yaml)
    logs = open(tmp / "worker.log", "w")
    prefect = [str(BIN / "prefect")]
    subprocess.run([*prefect, "work-pool", "create", "apfd-process", "--type", "process", "--overwrite"],
                   env=run_env, cwd=ROOT, capture_output=True, text=True, timeout=120, check=True)
    subprocess.run([*prefect, "--no-prompt", "deploy", "--prefect-file", "deploy/prefect.yaml", "--name", "nightly"],
                   env=run_env, cwd=ROOT, capture_output=True, text=True, timeout=180, check=True)
    worker = subprocess.Popen([*prefect, "worker", "start", "--pool", "apfd-process", "--type", "process"],
                              env=run_env, cwd=ROOT, stdout=logs, stderr=logs, start_new_session=True)
    try:
        refreshes = [subprocess.Popen([str(BIN / "apfd"), "refresh", "-q"], env=run_env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True) for _ in range(2)]
        subprocess.run([sys.executable, "-c", "from prefect.events import emit_event; emit_event("
                        "event='apfd.video.discovered', resource={'prefect.resource.id': 'apfd.video.take-1'})"],
                       env=run_env, check=True, timeout=120)
        outputs = [p.communicate(timeout=400)[0] for p in refreshes]
        assert [p.returncode for p in refreshes] == [0, 0], outputs
        query = ("select flow_run.state_type from flow_run join deployment on deployment.id = flow_run.deployment_id"
                 " where deployment.name = 'nightly'")
        deadline = time.time() + 300
        while time.time() < deadline and "COMPLETED" not in cluster.psql(query):
            time.sleep(2)
        assert "COMPLETED" in cluster.psql(query), (tmp / "worker.log").read_text()[-3000:]
    finally:
        stop(worker)
        logs.close()
    for text in (log_path.read_text(), (tmp / "worker.log").read_text(), *outputs):
        assert "database is locked" not in text
    assert "Traceback" not in log_path.read_text(), log_path.read_text()[-3000:]
