"""Stopping a build on SIGTERM / SIGINT: within seconds, nothing committed half.

One process-wide flag. :func:`on_signals` (the CLI's ``build`` / ``refresh`` and the build flow's
body) turns SIGTERM and SIGINT into that flag plus, in the main thread, a :class:`Stopped`
exception (or the handler that was there before, e.g. Prefect's ``TerminationSignal`` bridge,
so a worker's cancel is still a cancel). The loops that take time (decoding frames, the
alignment search, between stages) call :func:`check`, so the extractions running in other
threads end at their next frame. Inside :func:`shielded` (the Delta commit) a signal only sets
the flag: the commit ends, then :func:`check` stops the build. A second signal while stopping
ends the process at once (``os._exit``), after stopping the temporary Prefect server.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from apfd.errors import ApfdError

_STOP = threading.Event()
_lock = threading.Lock()
_shield_depth = 0
_owner_depth = 0  # handlers that raise Stopped themselves (the CLI's), installed now
_signal_name: str | None = None
_raise_log_errors = logging.raiseExceptions
#: called on a second signal before the process exits (the temporary server's stop)
_on_exit: list[Callable[[], None]] = []


class Stopped(ApfdError):
    """The build was stopped by a signal: nothing was committed."""

    exit_code = 143


class _StopsInOneLine(logging.Filter):
    """A task run that ends in :class:`Stopped` is logged by Prefect's task engine with its traceback;
    the record keeps its one line (``Task run failed with exception: Stopped('stopped by SIGTERM…')``)
    and loses the traceback, which says nothing about a stop the user asked for."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], Stopped):
            record.exc_info, record.exc_text = None, None
        return True


#: the logger of Prefect's task runs (its engine logs a task's exception there)
logging.getLogger("prefect.task_runs").addFilter(_StopsInOneLine())


def requested() -> bool:
    return _STOP.is_set()


def request(name: str = "SIGTERM") -> None:
    """Note a stop. Log records that cannot be delivered from now on (the temporary Prefect server
    is going down under the log handler's feet) are dropped silently rather than printed as a
    ``--- Logging error ---`` traceback: the one line the user gets is :func:`message`."""
    global _signal_name
    _signal_name = _signal_name or name
    logging.raiseExceptions = False
    _STOP.set()


def reset() -> None:
    global _signal_name
    _signal_name = None
    logging.raiseExceptions = _raise_log_errors
    _STOP.clear()


def message() -> str:
    return f"stopped by {_signal_name or 'a signal'}: nothing committed, the dataset is unchanged"


def stopped() -> Stopped:
    """The exception to raise; its exit code is 128 + the signal's number (143 SIGTERM, 130 SIGINT)."""
    exc = Stopped(message())
    exc.exit_code = 128 + int(getattr(signal, _signal_name or "SIGTERM", signal.SIGTERM))
    return exc


def check() -> None:
    """Raise :class:`Stopped` once a stop was requested (call between units of work)."""
    if _STOP.is_set():
        raise stopped()


@contextmanager
def shielded() -> Iterator[None]:
    """A section a signal does not interrupt (it is noted and acted on afterwards)."""
    global _shield_depth
    with _lock:
        _shield_depth += 1
    try:
        yield
    finally:
        with _lock:
            _shield_depth -= 1


def owned_by_cli() -> bool:
    """Whether a command line's handler (raising :class:`Stopped`) is installed around this run."""
    return _owner_depth > 0


def at_exit(fn: Callable[[], None]) -> None:
    """Run ``fn`` before a hard exit on a second signal."""
    _on_exit.append(fn)


def _hard_exit(code: int) -> None:
    for fn in reversed(_on_exit):
        try:
            fn()
        except Exception:
            pass
    os._exit(code)


@contextmanager
def on_signals(chain: bool = False) -> Iterator[None]:
    """SIGTERM / SIGINT set the stop flag and raise :class:`Stopped` here (main thread only; elsewhere
    a no-op). ``chain``: call the handler installed before instead of raising (inside a Prefect flow,
    whose SIGTERM bridge reports the run as cancelled or crashed)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if chain and not owned_by_cli():
        reset()  # a new run in a process that was stopped before (a worker's earlier cancel)
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}

    def handler(signum: int, frame: object) -> None:
        name = signal.Signals(signum).name
        if _STOP.is_set() and _shield_depth == 0:
            _hard_exit(128 + signum)  # a second signal: no more waiting
        request(name)
        if _shield_depth:
            return  # the commit ends first; check() stops the build after it
        previous = before.get(signum)
        if chain and callable(previous):
            previous(signum, frame)
        raise stopped()

    global _owner_depth
    for sig in before:
        signal.signal(sig, handler)
    _owner_depth += 0 if chain else 1
    try:
        yield
    finally:
        _owner_depth -= 0 if chain else 1
        for sig, h in before.items():
            signal.signal(sig, h if h is not None else signal.SIG_DFL)
