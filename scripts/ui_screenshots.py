"""Screenshots of the Prefect UI for docs/service.md: the runs list, a refresh run's summary artifact and a
video's alignment chart, taken with headless Chromium from a temporary server (its own PREFECT_HOME and
APFD_HOME under a temporary folder) after two refreshes of a rendered sample.

    .venv/bin/python scripts/ui_screenshots.py [--out docs/img]

Needs `chromium` (Debian's package; .ci/run installs it). Writes ui-runs.png, ui-refresh-summary.png and
ui-alignment-chart.png.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def api_post(api: str, path: str, body: dict) -> list[dict]:
    req = urllib.request.Request(f"{api}{path}", data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def wait_healthy(api: str, proc: subprocess.Popen, timeout: float = 180) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"prefect server exited with {proc.returncode}")
        try:
            with urllib.request.urlopen(f"{api}/health", timeout=2):
                return
        except OSError:
            time.sleep(1)
    raise SystemExit("prefect server did not become healthy")


def shoot(chromium: str, url: str, out: Path, tmp: Path, size: str = "1400,900", budget_ms: int = 20000) -> None:
    cmd = [chromium, "--headless", "--disable-gpu", "--hide-scrollbars", f"--window-size={size}",
           f"--virtual-time-budget={budget_ms}", f"--user-data-dir={tmp / 'chromium'}", f"--screenshot={out}", url]
    if os.geteuid() == 0:
        cmd.insert(1, "--no-sandbox")
    subprocess.run(cmd, check=True, capture_output=True, timeout=180)
    print(f"{out}  <-  {url}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "img")
    args = ap.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if chromium is None:
        raise SystemExit("chromium not found (Debian: apt-get install chromium)")
    tmp = Path(tempfile.mkdtemp(prefix="apfd-ui-"))
    port = free_port()
    ui, api = f"http://127.0.0.1:{port}", f"http://127.0.0.1:{port}/api"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("APFD_", "PREFECT_"))}
    env.update(APFD_HOME=str(tmp / "home"), PREFECT_HOME=str(tmp / "prefect"), PREFECT_SERVER_ANALYTICS_ENABLED="false",
               PREFECT_SERVER_UI_SHOW_PROMOTIONAL_CONTENT="false", DO_NOT_TRACK="1", PREFECT_SERVER_UI_API_URL=api)
    log = open(tmp / "server.log", "w")
    server = subprocess.Popen([str(BIN / "prefect"), "server", "start", "--host", "127.0.0.1", "--port", str(port)],
                              env=env, stdout=log, stderr=log, start_new_session=True)
    try:
        wait_healthy(api, server)
        client = {**env, "PREFECT_API_URL": api, "APFD_INBOX_MAX_WAIT_S": "0"}
        inbox = tmp / "home" / "data" / "inbox"
        subprocess.run([str(BIN / "apfd"), "sample", "--out", str(tmp / "s"), "--seconds", "8"], env=client, check=True)
        inbox.mkdir(parents=True)
        shutil.copy(tmp / "s" / "video.mp4", inbox / "etude.mp4")
        shutil.copy(tmp / "s" / "midi.mid", inbox / "etude.mid")
        (inbox / "late.mp4").write_bytes((tmp / "s" / "video.mp4").read_bytes())  # its MIDI never comes
        subprocess.run([str(BIN / "apfd"), "refresh", "-q"], env=client, check=True)
        shutil.copy(tmp / "s" / "video.mp4", inbox / "etude-2.mp4")
        shutil.copy(tmp / "s" / "midi.mid", inbox / "etude-2.mid")
        subprocess.run([str(BIN / "apfd"), "refresh", "-q"], env=client, check=True)
        arts = api_post(api, "/artifacts/filter", {"sort": "CREATED_DESC", "limit": 50})
        refresh = [a for a in arts if a.get("key") == "apfd-refresh"][-1]  # the first: a new video and a failed one
        video = next(a for a in arts if (a.get("key") or "").startswith("video-"))
        args.out.mkdir(parents=True, exist_ok=True)
        shoot(chromium, f"{ui}/runs", args.out / "ui-runs.png", tmp, size="1400,1000", budget_ms=60000)
        shoot(chromium, f"{ui}/artifacts/artifact/{refresh['id']}", args.out / "ui-refresh-summary.png", tmp)
        shoot(chromium, f"{ui}/artifacts/artifact/{video['id']}", args.out / "ui-alignment-chart.png", tmp,
              size="1400,1300")
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
