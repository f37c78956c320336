"""The ``apfd`` command line: one Typer app made of a module per concern.

``extract`` (the pipeline's stages on inputs), ``dataset`` (build, refresh, versions, export),
``evaluate`` (a stage against truth), ``home`` (where the state lives), ``view`` (overlay, exports, review page), and the
``fingering`` group (``apfd.fingering.cli``: prediction from the notes alone). Errors are one
line on stderr and a non-zero exit (``apfd.cli.common.one_line_errors``).
"""

from __future__ import annotations

import copy
from typing import Annotated

import typer

from apfd.cli import dataset, evaluate, extract, home, view
from apfd.cli.common import one_line_errors
from apfd.fingering.cli import app as fingering_app

SETTINGS_HELP = (
    "Settings (environment variables; docs: README.md, 'The dataset as a service'):\n\n"
    "  APFD_HOME: the one folder of the state (default: the checkout when run from one, else "
    "~/.local/share/apfd; `apfd home` prints it)\n\n"
    "  APFD_DATASET, APFD_WORK, APFD_CATALOG, APFD_INBOX, APFD_CORRECTIONS: where things live "
    "(default: HOME/data/apfd, HOME/data/work, ./catalog.yaml or HOME/catalog.yaml, HOME/data/inbox, "
    "HOME/data/corrections)\n\n"
    "  APFD_TASK_RUNNER (threads|dask), APFD_DASK_ADDRESS, APFD_MAX_WORKERS: how a build runs its videos\n\n"
    "  APFD_MAX_DURATION_S, APFD_MAX_PIXELS, APFD_MAX_FRAMES, APFD_MIN_FREE_MB, APFD_ALLOWED_ROOTS: limits on inputs\n\n"
    "  APFD_MODELS_DIR: other ONNX models; APFD_SHARED_DATA: the real data (default ../shared/data); "
    "APFD_DEBUG=1: tracebacks for internal errors\n\n"
    "Start: apfd sample --out s && apfd extract s/video.mp4 --midi s/midi.mid --out s/out"
)

app = typer.Typer(add_completion=True, pretty_exceptions_enable=False, no_args_is_help=True,
                  help="Extract piano fingering from performance videos and build the APFD dataset.",
                  epilog=SETTINGS_HELP)


def _version(value: bool) -> None:
    if value:
        import apfd

        print(f"apfd {apfd.__version__}")
        raise typer.Exit()


@app.callback()
def main(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                               help="print the version and exit")] = False) -> None:
    """Extract piano fingering from performance videos and build the APFD dataset."""


for part in (extract, dataset, evaluate, view, home):
    for command in part.app.registered_commands:
        app.registered_commands.append(command)
# the fingering group, its commands copied with the CLI's one-line errors (apfd.fingering.cli's own app,
# which scripts and tests use as it is, is left untouched)
fingering = typer.Typer(help=fingering_app.info.help, no_args_is_help=True)
for command in fingering_app.registered_commands:
    fingering.registered_commands.append(copy.copy(command))
    fingering.registered_commands[-1].callback = one_line_errors(command.callback)
app.add_typer(fingering, name="fingering")
