"""Where a flow run from a deployment may read and write (issue 33): a parameter sent with
``prefect deployment run -p out_dir=...`` comes from whoever can reach the server, not from the
person at the command line, so its folders must lie inside the service's own: ``APFD_HOME`` (the
defaults of the dataset, work, inbox and corrections live there), the configured dataset, work,
inbox and corrections folders, and ``APFD_ALLOWED_ROOTS``. A flow started in this process by the
command line (``apfd build``, ``apfd extract``'s flows in tests) takes the user's paths as given.
"""

from __future__ import annotations

from pathlib import Path

from apfd.errors import InputError
from apfd.paths import expand, inside


def service_roots() -> list[Path]:
    from apfd.config import settings

    s = settings()
    return [p.resolve() for p in (s.home, s.dataset_dir, s.work_dir, s.inbox_dir, s.corrections_dir,
                                  *s.allowed_roots)]


def check_parameter(value: Path | str | None, name: str, remote: bool) -> Path | None:
    """``value`` resolved, when a deployment's run (``remote``) may use it; InputError naming the
    parameter and the setting that would allow it otherwise. None stays None (the setting's default
    is used). Whether a run is remote is Prefect's to say (``apfd.tasks.parameters``)."""
    if value is None:
        return None
    try:
        given = expand(value)
    except ValueError as exc:
        raise InputError(f"parameter {name} {exc}") from None
    path = given.resolve()
    if path == Path(path.anchor):
        raise InputError(f"parameter {name}={value} is the file system's root")
    if not remote:
        return given
    if not inside(path, service_roots()):
        raise InputError(f"parameter {name}={value} is outside the service's folders (APFD_HOME, the dataset, "
                         f"work, inbox and corrections folders, APFD_ALLOWED_ROOTS)")
    return path
