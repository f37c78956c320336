"""Where APFD keeps its state when ``APFD_HOME`` is not set: one folder, whatever the working folder.

- Run from a checkout (the ``apfd`` package imported from ``<checkout>/src/apfd``, beside the
  project's ``pyproject.toml``; ``make install`` installs it that way): the checkout itself, so
  ``make run``, ``apfd build`` from any folder, the server and the worker share ``.prefect/``,
  ``.apfd-cache/`` and ``data/`` of the checkout (all gitignored).
- Installed as a package: the per-user data folder, ``$XDG_DATA_HOME/apfd`` (``~/.local/share/apfd``).

``APFD_HOME`` overrides both; ``APFD_DATASET``, ``APFD_WORK``, ``APFD_CACHE``, ``APFD_PREFECT_HOME``
(and Prefect's own ``PREFECT_HOME`` / ``PREFECT_LOCAL_STORAGE_PATH``) override single folders in it.
"""

from __future__ import annotations

import os
from pathlib import Path


def checkout_root(package_file: str | os.PathLike[str] | None = None) -> Path | None:
    """The project checkout the ``apfd`` package is imported from, or None for an installed package."""
    here = Path(package_file or __file__).resolve()
    if len(here.parents) < 3 or here.parent.parent.name != "src":
        return None
    root = here.parents[2]
    try:
        project = (root / "pyproject.toml").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    return root if 'name = "apfd"' in project else None


def user_data_home(environ: dict[str, str] | None = None) -> Path:
    """``$XDG_DATA_HOME/apfd``, or ``~/.local/share/apfd`` (a relative XDG_DATA_HOME is ignored, as the spec says)."""
    env = os.environ if environ is None else environ
    xdg = env.get("XDG_DATA_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".local" / "share"
    return base / "apfd"


def default_home() -> Path:
    """APFD_HOME's default: the checkout when run from one, else the per-user data folder."""
    return checkout_root() or user_data_home()
