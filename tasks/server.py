"""The temporary Prefect server a build starts: it dies with the build, even a SIGKILLed one.

Prefect starts its ephemeral API as a ``uvicorn`` child process and stops it at exit
(``atexit``); a SIGKILL skips that and left the server running. :func:`guard_temporary_server`
(called when the build flow's module is imported without a PREFECT_API_URL, i.e. before Prefect
starts its temporary server) makes every temporary server

- get SIGKILL from the kernel when the process that started it dies (Linux ``PR_SET_PDEATHSIG``),
- and leave a record ``PREFECT_HOME/apfd-servers/PID.json`` (its pid, its parent's pid), so the
  next build stops a server whose parent is gone (other systems, or a record left behind).
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

_MARK = "prefect.server.api.server:create_app"
_patched = False


def _records_dir() -> Path:
    home = os.environ.get("PREFECT_HOME") or str(Path.home() / ".prefect")
    return Path(home) / "apfd-servers"


def _die_with_parent(parent: int) -> None:
    """In the child, before exec: SIGKILL when the parent dies (and at once if it already has)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os._exit(1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _is_prefect_server(pid: int) -> bool:
    try:
        return _MARK in Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return False


def stop_orphans() -> list[int]:
    """Stop temporary servers whose build is gone; returns their pids."""
    stopped = []
    d = _records_dir()
    if not d.is_dir():
        return stopped
    for record in d.glob("*.json"):
        try:
            info = json.loads(record.read_text())
            pid, parent = int(info["server"]), int(info["parent"])
        except (OSError, ValueError, KeyError, TypeError):
            record.unlink(missing_ok=True)
            continue
        if _alive(parent) and parent != os.getpid():
            continue  # another build's server, still in use
        if _alive(pid) and _is_prefect_server(pid):
            os.kill(pid, signal.SIGTERM)
            for _ in range(50):
                if not _alive(pid):
                    break
                time.sleep(0.1)
            else:
                os.kill(pid, signal.SIGKILL)
            stopped.append(pid)
        record.unlink(missing_ok=True)
    return stopped


class _Subprocess:
    """``subprocess`` as Prefect's server module sees it: ``Popen`` with the guard."""

    def __getattr__(self, name: str) -> Any:
        return getattr(subprocess, name)

    @staticmethod
    def Popen(*args: Any, **kwargs: Any) -> subprocess.Popen:  # noqa: N802 (subprocess's name)
        parent = os.getpid()
        if os.name == "posix" and "preexec_fn" not in kwargs:
            kwargs["preexec_fn"] = lambda: _die_with_parent(parent)
        proc = subprocess.Popen(*args, **kwargs)
        try:
            d = _records_dir()
            d.mkdir(parents=True, exist_ok=True)
            part = d / f".{proc.pid}.json.part"  # renamed when whole: a reader never sees a half-written record
            part.write_text(json.dumps({"server": proc.pid, "parent": parent}))
            os.replace(part, d / f"{proc.pid}.json")
        except OSError:
            pass
        return proc


def guard_temporary_server() -> None:
    """Stop orphaned temporary servers, and guard the ones Prefect starts from now on (idempotent)."""
    global _patched
    stop_orphans()
    if _patched:
        return
    from prefect.server.api import server as server_module

    server_module.subprocess = _Subprocess()  # only that module's Popen: the ephemeral server's
    original_stop = server_module.SubprocessASGIServer.stop

    def stop(self: Any) -> None:
        proc = getattr(self, "server_process", None)
        original_stop(self)
        if proc is not None:
            (_records_dir() / f"{proc.pid}.json").unlink(missing_ok=True)

    server_module.SubprocessASGIServer.stop = stop
    _patched = True


def deliver_queued_to_server(timeout_s: float = 5.0) -> None:
    """Send the log records and events Prefect has queued, and wait up to ``timeout_s`` for them,
    while the temporary server still takes them. Call before :func:`stop_temporary_servers` on a
    stop: a client that has reached the server retries a refused connection with back-off
    (``PREFECT_CLIENT_MAX_RETRIES``, about a minute), and the process waits for it at exit. What is
    logged afterwards goes through new clients that never reached the server, which give up at once."""
    import sys

    if "prefect.server.api.server" not in sys.modules:
        return  # no temporary server: a running one outlives us and takes the records at exit
    from prefect.events.worker import EventsWorker
    from prefect.logging.handlers import APILogWorker

    for service in (APILogWorker, EventsWorker):
        service.drain_all(timeout=timeout_s)


def stop_temporary_servers(grace_s: float = 2.0) -> None:
    """Stop the temporary servers this process started, now (a stopped build, a hard exit): SIGTERM,
    then SIGKILL after ``grace_s`` (Prefect's own stop at exit waits up to 5 s)."""
    import sys

    module = sys.modules.get("prefect.server.api.server")
    if module is None:
        return  # Prefect never started one
    for server in list(module.SubprocessASGIServer._instances.values()):
        proc = getattr(server, "server_process", None)
        try:
            if proc is not None and proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=grace_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            server.stop()
        except Exception:
            pass
