"""The task runner a build fans its videos out on, from the ``APFD_*`` settings.

- ``threads`` (default): ``ThreadPoolTaskRunner(max_workers=APFD_MAX_WORKERS)`` in the flow's
  process; onnxruntime and OpenCV release the GIL, so videos overlap.
- ``dask``: prefect-dask's ``DaskTaskRunner``, on the scheduler at ``APFD_DASK_ADDRESS``, or
  without an address on a temporary loopback ``LocalCluster`` of ``APFD_MAX_WORKERS`` worker
  processes (one thread each, loopback only). Workers need this package installed and the same paths
  (inputs, ``APFD_WORK``, ``PREFECT_LOCAL_STORAGE_PATH``) as the flow, e.g. a shared filesystem.
"""

from __future__ import annotations

from prefect.task_runners import TaskRunner, ThreadPoolTaskRunner

from apfd.config import Settings, settings


def task_runner(s: Settings | None = None) -> TaskRunner:
    s = s or settings()
    if s.task_runner == "dask":
        from prefect_dask import DaskTaskRunner

        if s.dask_address:
            return DaskTaskRunner(address=s.dask_address)
        return DaskTaskRunner(cluster_class="distributed.LocalCluster",
                              cluster_kwargs={"n_workers": s.max_workers, "threads_per_worker": 1,
                                              "host": "127.0.0.1", "dashboard_address": "127.0.0.1:8787"})
    return ThreadPoolTaskRunner(max_workers=s.max_workers)


def describe(runner: TaskRunner) -> str:
    """One line for the log: which runner, where."""
    name = type(runner).__name__
    if name == "DaskTaskRunner":
        where = getattr(runner, "address", None) or getattr(runner, "_cluster", None) or "a temporary local cluster"
        return f"DaskTaskRunner on {where}"
    return f"{name}(max_workers={getattr(runner, '_max_workers', '?')})"


class FromSettings(ThreadPoolTaskRunner):
    """A flow's ``task_runner=`` that picks the runner from the settings when each run starts.

    Prefect enters ``flow.task_runner.duplicate()`` for every flow run; this returns the runner
    of the current ``APFD_*`` settings. ``flow.with_options(task_runner=...)`` still overrides it.
    """

    def __init__(self, max_workers: int | None = None):
        super().__init__(max_workers=max_workers or Settings.model_fields["max_workers"].default)

    def duplicate(self) -> TaskRunner:
        return task_runner()
