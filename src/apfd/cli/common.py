"""What every command shares: the consoles, one-line errors, and the options that mean the same everywhere."""

from __future__ import annotations

import errno
import functools
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from apfd import stop
from apfd.errors import ApfdError

err = Console(stderr=True, soft_wrap=True)  # a line is a line: no hard wraps when piped
out = Console(soft_wrap=True)


#: sane ranges of numeric options, by parameter name (every command means the same by it); nan and
#: inf are refused for every float option, named here or not
NUMBER_RANGES: dict[str, tuple[float, float]] = {
    "seconds": (2.0, 3600.0), "offset": (-3600.0, 3600.0), "seed": (0, 2**32 - 1), "bpm": (10.0, 400.0),
    "threshold": (0.0, 1.0), "clip_seconds": (0.5, 3600.0), "small_width": (16, 7680), "crf": (0, 51),
    "frame_step": (1, 10), "track_every": (1, 10),
}


def check_numbers(values: dict) -> None:
    """A one-line ``InputError`` for a numeric option that is not finite or outside its range."""
    import math

    from apfd.errors import InputError

    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        option = "--" + name.replace("_", "-")
        if isinstance(v, float) and not math.isfinite(v):
            raise InputError(f"{option} must be a finite number, not {v}")
        lo, hi = NUMBER_RANGES.get(name, (None, None))
        if lo is not None and not lo <= v <= hi:
            raise InputError(f"{option} must be between {lo:g} and {hi:g}, not {v:g}" if isinstance(lo, float)
                             else f"{option} must be between {lo} and {hi}, not {v}")


def expand_paths(fn, values: dict) -> dict:
    """The path options and arguments read by the one path policy (``apfd.paths.expand``: ``~``
    expanded, a ``~user`` of nobody or a NUL refused in one line)."""
    from apfd.errors import InputError
    from apfd.paths import expand

    out = dict(values)
    for name, v in values.items():
        try:
            if isinstance(v, Path):
                out[name] = expand(v)
            elif isinstance(v, (list, tuple)) and v and all(isinstance(p, Path) for p in v):
                out[name] = type(v)(expand(p) for p in v)
        except ValueError as exc:
            raise InputError(f"{_option(fn, name)} {printable(str(exc))}") from None
    return out


def _option(fn, name: str) -> str:
    """How the user wrote ``fn``'s parameter ``name``: its first option (``--out``), else its name
    in capitals (an argument: ``VIDEO``)."""
    import inspect
    import typing

    hints = typing.get_type_hints(fn, include_extras=True)
    param = inspect.signature(fn).parameters.get(name)
    for meta in (*getattr(hints.get(name), "__metadata__", ()), getattr(param, "default", None)):
        # typer.Option("--out") keeps "--out" as its default inside Annotated, in param_decls outside it
        given = (getattr(meta, "default", None), *(getattr(meta, "param_decls", None) or ()))
        decls = [d for d in given if isinstance(d, str) and d.startswith("--")]
        if decls:
            return decls[0]
    return name.upper()


def one_line_errors(fn):
    """Turn expected failures into one stderr line + exit 2; anything else into exit 1."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            check_numbers(kwargs)
            return fn(*args, **expand_paths(fn, kwargs))
        except ApfdError as exc:
            print(f"apfd: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
            raise typer.Exit(exc.exit_code) from None
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except Exception as exc:
            if stop.requested():  # failed while stopping (a Prefect API call that raced the stop): it stopped
                print(f"apfd: error: {stop.message()}", file=sys.stderr)
                raise typer.Exit(stop.stopped().exit_code) from None
            if isinstance(exc, OSError) and exc.errno in PATH_ERRNOS and exc.filename is not None:
                # a path the user named that the system refuses (too long, not a folder, no permission)
                print(f"apfd: error: {exc.strerror}: {printable(str(exc.filename))}", file=sys.stderr)
                raise typer.Exit(2) from None
            raise _internal(exc) from None

    return wrapper


#: errors of a path the user named (the system's word for it is the message)
PATH_ERRNOS = frozenset({errno.ENAMETOOLONG, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM, errno.ENOENT,
                         errno.ELOOP, errno.EROFS, errno.ENOSPC, errno.EEXIST, errno.EBUSY, errno.EINVAL})


def printable(text: str) -> str:
    """``text`` with control characters written as escapes, so a message stays one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _internal(exc: BaseException) -> BaseException:
    """An unexpected failure: one line naming it and exit 1 (the traceback under APFD_DEBUG=1)."""
    if os.environ.get("APFD_DEBUG"):
        return exc
    first = (str(exc).splitlines() or [""])[0]
    print(f"apfd: internal error: {type(exc).__name__}: {first} (APFD_DEBUG=1 shows the traceback)", file=sys.stderr)
    return typer.Exit(1)


FrameStep = Annotated[int, typer.Option("--frame-step", min=1, max=10,
                                        help="run the hand models on every k-th frame, interpolating "
                                             "between (faster, less exact: docs/speed.md)")]
TrackEvery = Annotated[Optional[int], typer.Option(
    "--track-every", min=1, max=10,
    help="the hand tracker steps on every n-th frame and runs the landmark model between only where "
         "a hand moved, came or went (default: 3; 1: the model on every frame; docs/speed.md)")]

ModelFrames = Annotated[Optional[str], typer.Option(
    "--model-frames", metavar="<motion|notes>", autocompletion=lambda: ["motion", "notes"],
    help="where the landmark model runs: motion (the default: the tracker above) or notes (a survey of the "
         "hands, then each note's onset frame for the hand over its key: 1.3x faster on the real video, 1.7-2.3x "
         "on the synthetic renders, the real video's notes the same, 1-2 notes fewer right on some synthetic "
         "cases; docs/speed.md)")]


MODES = ("improved", "paper")
# a plain string shown with its choices (and completed from them): a wrong value is then apfd's one-line
# error (from PipelineParams), not click's usage box
ModeOption = Annotated[str, typer.Option(
    metavar="<" + "|".join(MODES) + ">", autocompletion=lambda: list(MODES),
    help="finger assignment: improved (distances on the rectified keyboard, per-key width, a depth cue) "
         "or paper (the paper's Gaussian on image x)")]
DatasetOption = Annotated[Optional[Path], typer.Option(envvar="APFD_DATASET",
                                                       help="dataset folder (default: APFD_HOME/data/apfd)")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="print only errors and the final summary")]
Verbose = Annotated[bool, typer.Option("--verbose", "-v", help="also print Prefect's line per flow and task run")]


def examples(*lines: str) -> str:
    """A command's epilog: its examples, one per line (typer keeps the line breaks of an epilog)."""
    return "Examples:\n\n" + "\n\n".join(f"  $ {line}" for line in lines)


def _plain_flags() -> None:
    """This typer prints every flag as ``--json <bool>`` and a required argument as ``{video}``: say
    ``--json`` and ``VIDEO``, as click and every other tool does (display only; parsing is untouched)."""
    from typer import core

    option_type = getattr(core.TyperOption, "display_type_rich", None)
    if option_type is not None and not getattr(option_type, "_apfd", False):
        def display_type_rich(self, ctx):
            return None if self.is_flag else option_type(self, ctx)

        display_type_rich._apfd = True
        core.TyperOption.display_type_rich = display_type_rich
    usage = getattr(core.TyperArgument, "_usage_display_name", None)
    if usage is not None and not getattr(usage, "_apfd", False):
        def _usage_display_name(self):
            name = self.display_name_raw.upper()
            name = name if self.required else f"[{name}]"
            return name + ("..." if self.nargs != 1 else "")

        _usage_display_name._apfd = True
        core.TyperArgument._usage_display_name = _usage_display_name


_plain_flags()


def _one_line_usage_errors() -> None:
    """A bad option value (``--threshold 7``, ``--bpm abc``) or a missing option is one line too,
    ``apfd: error: Invalid value for '--threshold': ...``, exit 2, as every other error: not click's
    usage box."""
    from typer import rich_utils

    original = rich_utils.rich_format_error
    if getattr(original, "_apfd", False):
        return

    def rich_format_error(exc) -> None:
        if exc.__class__.__name__ == "NoArgsIsHelpError":
            return original(exc)
        ctx = getattr(exc, "ctx", None)
        hint = f" (apfd {ctx.command_path.split(' ', 1)[-1]} --help)" if ctx is not None and " " in ctx.command_path \
            else ""
        print(f"apfd: error: {' '.join(exc.format_message().split())}{hint}", file=sys.stderr)

    rich_format_error._apfd = True
    rich_utils.rich_format_error = rich_format_error


_one_line_usage_errors()
