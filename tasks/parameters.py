"""A flow's folder parameters checked by where the run came from (``apfd.service_paths``): a run
started from a deployment takes them only inside the service's folders."""

from __future__ import annotations

from pathlib import Path

from apfd.service_paths import check_parameter


def from_deployment() -> bool:
    """This flow run was started from a deployment (a worker runs it), not called in this process."""
    from prefect.runtime import deployment

    return deployment.id is not None


def checked(**folders: Path | str | None) -> tuple[Path | None, ...]:
    """The folder parameters, in the order given, each checked (``check_parameter``)."""
    remote = from_deployment()
    return tuple(check_parameter(value, name, remote) for name, value in folders.items())
