"""``apfd home``: where the state lives (APFD_HOME and its folders), or the environment for Prefect's
server and worker that puts theirs there too (``--env``, used by ``make server`` / ``make worker``)."""

from __future__ import annotations

import shlex
from typing import Annotated

import typer

from apfd.cli.common import examples, one_line_errors, out

app = typer.Typer()


@app.command(epilog=examples("apfd home", 'eval "$(apfd home --env)" && prefect worker start --pool apfd-process'))
@one_line_errors
def home(env: Annotated[bool, typer.Option("--env", help="print `export NAME=value` lines for a shell "
                                                         "(Prefect's home, results and cache records in APFD_HOME)")]
         = False) -> None:
    """Print the folder of APFD's state (APFD_HOME) and where each part of it is, whatever the working folder."""
    from apfd.config import prefect_locations, settings

    s = settings()
    if env:
        for key, value in prefect_locations(s).items():
            print(f"export {key}={shlex.quote(value)}")
        return
    locations = prefect_locations(s)
    rows = [("home (APFD_HOME)", s.home), ("dataset", s.dataset_dir), ("work", s.work_dir),
            ("inbox", s.inbox_dir), ("corrections", s.corrections_dir), ("catalog", s.catalog_file),
            ("prefect home", locations["PREFECT_HOME"]), ("results and caches", locations["PREFECT_LOCAL_STORAGE_PATH"])]
    for name, path in rows:
        out.print(f"{name + ':':20} {path}", highlight=False, soft_wrap=True)
