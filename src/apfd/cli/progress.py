"""What ``apfd build`` / ``refresh`` show while they run: a bar per video on a terminal, a line per video in logs.

The flows log through Prefect's run loggers; this module listens to them (a ``logging.Handler``
on the ``prefect`` logger, no change to the flows): every task run is named ``STAGE[VIDEO_ID]``,
so a finished ``hands[bach]`` moves bach's bar one step and names the next stage. Prefect's own
console lines (one per task run) show only at ``-v`` (``apfd.config.configure_prefect``).

- on a terminal: one rich bar per video (``bach  hands  3/7``), removed when the build ends,
  and one line per finished video kept above the bars;
- not on a terminal (a log, CI): only the line per finished video;
- ``--quiet``: nothing but errors and the final summary.
"""

from __future__ import annotations

import logging
import re
import time
from contextlib import contextmanager
from typing import Iterator

from rich.console import Console

#: the task runs of one video, in the order they finish
STEPS = ("fetch-inputs", "read-inputs", "keyboard", "hands-survey", "align", "hands", "assign-fingers",
         "write-outputs")
_RUN = re.compile(r"^(?P<stage>[\w.-]+)\[(?P<video>.+)\]$")
#: the per-video lines of the build flow's ``process-video`` task (flows/build_dataset.py)
_VIDEO_LINE = re.compile(r"^(?P<video>\S+?)(: | failed: )")
_SHORT_LINE = re.compile(r": \d+ notes extracted$|: unchanged since| failed: ")


class BuildProgress(logging.Handler):
    """Turns Prefect's run log records into per-video progress on ``console``."""

    def __init__(self, console: Console, video_ids: list[str], quiet: bool = False, verbose: bool = False) -> None:
        super().__init__(level=logging.INFO)
        self.console = console
        self.quiet = quiet
        #: with the bars on screen, Prefect's own console lines are printed here, above the bars
        self.echo_level = logging.ERROR if quiet else (logging.INFO if verbose else logging.WARNING)
        self.muted: list[tuple[logging.Handler, int]] = []
        self.started = time.monotonic()
        self.bar = None
        self.tasks: dict[str, int] = {}
        self.done: dict[str, set[str]] = {v: set() for v in video_ids}
        if not quiet and console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(TextColumn("{task.fields[video]:<18}"), TextColumn("{task.fields[stage]:<15}"),
                                BarColumn(bar_width=24), MofNCompleteColumn(), TimeElapsedColumn(),
                                console=console, transient=True)
            for v in video_ids:
                self.tasks[v] = self.bar.add_task(v, total=len(STEPS), video=v[:18], stage=STEPS[0])

    def emit(self, record: logging.LogRecord) -> None:
        try:
            name = getattr(record, "task_run_name", None)
            m = _RUN.match(name or "")
            msg = record.getMessage()
            if self.muted and record.levelno >= self.echo_level:
                self._echo(record)
            if m is None:  # the flow's own line for a video it had no need to run
                line = _VIDEO_LINE.match(msg)
                if line and "unchanged since" in msg:
                    self._video_line(line["video"], msg, record.levelno)
                return
            stage, video = m["stage"], m["video"]
            if stage == "process-video":
                self._video_line(video, msg, record.levelno)
            elif stage in STEPS and msg.startswith("Finished in state"):
                self._step(video, stage)
        except Exception:  # progress must never break a build
            pass

    def _echo(self, record: logging.LogRecord) -> None:
        who = getattr(record, "task_run_name", None) or getattr(record, "flow_run_name", None) or record.name
        when = time.strftime("%H:%M:%S", time.localtime(record.created))
        style = "red" if record.levelno >= logging.ERROR else ("yellow" if record.levelno >= logging.WARNING else "")
        from rich.text import Text

        self.console.print(Text(f"{when} | {record.levelname:<7} | {who} - {record.getMessage()}", style=style))

    def _step(self, video: str, stage: str) -> None:
        done = self.done.setdefault(video, set())
        done.add(stage)
        if self.bar is not None and video in self.tasks:
            nxt = next((s for s in STEPS if s not in done), "done")
            self.bar.update(self.tasks[video], completed=len(done), stage=nxt)

    def _video_line(self, video: str, msg: str, level: int) -> None:
        if not _VIDEO_LINE.match(msg) or not _SHORT_LINE.search(msg):
            return
        if self.bar is not None and video in self.tasks:
            self.bar.update(self.tasks[video], completed=len(STEPS),
                            stage="failed" if level >= logging.ERROR else "done")
        if level >= logging.ERROR:
            return  # an error line is Prefect's (or echoed above)
        if not self.quiet:
            self.console.print(f"{msg} [{time.monotonic() - self.started:.0f} s]", highlight=False, markup=False)

    @contextmanager
    def attached(self) -> Iterator["BuildProgress"]:
        """Listen to Prefect's loggers (after ``import prefect`` configured them) while the build runs."""
        logger = logging.getLogger("prefect")
        logger.addHandler(self)
        if self.bar is not None:  # Prefect's console handler would write through the bars: mute it, echo here
            from prefect.logging.handlers import PrefectConsoleHandler

            self.muted = [(h, h.level) for h in logging.getLogger().handlers if isinstance(h, PrefectConsoleHandler)]
            for h, _ in self.muted:
                h.setLevel(logging.CRITICAL + 1)
        try:
            if self.bar is not None:
                with self.bar:
                    yield self
            else:
                yield self
        finally:
            logger.removeHandler(self)
            for h, level in self.muted:
                h.setLevel(level)
            self.muted = []


def no_local_telemetry() -> None:
    """With ``DO_NOT_TRACK`` set, Prefect sends nothing and shows no notice, but on a terminal it still
    records "milestones" and a device id in ``PREFECT_HOME/.sdk_telemetry/`` (it checks the setting only
    before sending). Skip that too. Call before the flows are imported (defining a flow is a milestone)."""
    import os

    if os.environ.get("DO_NOT_TRACK", "").lower() not in ("1", "true", "yes"):
        return
    try:
        import prefect._internal.analytics as analytics

        analytics.try_mark_milestone = lambda *args, **kwargs: False
    except Exception:  # another Prefect: nothing to skip
        pass
