"""Settings (pydantic-settings, ``APFD_*`` environment variables) and the Prefect environment.

Embedded by default: Prefect runs on its ephemeral API with its home, results and caches inside
``APFD_HOME`` (``apfd.home``: the checkout when run from one, else ``~/.local/share/apfd``), whatever
the working folder, telemetry off.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from apfd.home import default_home
from apfd.paths import expand


class Settings(BaseSettings):
    # numbers must be finite (nan / inf are refused, never a limit switched off)
    model_config = SettingsConfigDict(env_prefix="APFD_", allow_inf_nan=False)

    # the one folder of the state below, whatever the working folder (apfd.home.default_home)
    home: Path = Field(default_factory=default_home)
    dataset: Path | None = None  # default: HOME/data/apfd
    work: Path | None = None  # per-video outputs of a build; default: HOME/data/work
    cache: Path | None = None  # Prefect results and cache records; default: HOME/.apfd-cache
    prefect_home: Path | None = None  # default: HOME/.prefect
    catalog: Path | None = None  # default: ./catalog.yaml when there is one, else HOME/catalog.yaml
    inbox: Path | None = None  # drop NAME.mp4 + NAME.mid here; default: HOME/data/inbox
    # an inbox file without its partner waits this long (listed with its age), then is a failed row
    inbox_max_wait_s: float = Field(default=6 * 3600.0, ge=0, le=365 * 24 * 3600)
    corrections: Path | None = None  # reviewers' VIDEO_ID.json files; default: HOME/data/corrections
    shared_data: Path | None = None  # the real data for experiments and PIG training; default: HOME/../shared/data
    allowed_roots: list[Path] = []  # folders catalog paths may point into, besides the catalog's own (JSON list)
    # longer videos are refused with a clear error (duration = the frames there are / fps)
    max_duration_s: float = Field(default=4 * 3600.0, gt=0, le=7 * 24 * 3600)
    max_pixels: int = Field(default=3840 * 2160, ge=1, le=10**9)  # larger frames (beyond 4K UHD) are refused
    # more frames (the stream's packets, counted) are refused: what a build holds in memory grows with them
    max_frames: int = Field(default=1_000_000, ge=1, le=10**8)
    min_free_mb: int = Field(default=200, ge=0, le=10**15)  # free disk space required before writing outputs
    # how a build runs its videos: "threads" (one process; onnxruntime and OpenCV release the GIL)
    # or "dask" (prefect-dask: the scheduler at dask_address, or a temporary local cluster)
    task_runner: Literal["threads", "dask"] = "threads"
    dask_address: str | None = None  # e.g. tcp://host:8786; given alone, it implies task_runner=dask
    max_workers: int = Field(default=2, ge=1, le=256)  # videos at once (threads, or a temporary Dask cluster's workers)
    # videos without MIDI (catalog entries without ``midi``, inbox videos with sound and no NAME.mid) get
    # their notes from a transcription of their sound; unset: on where the transcription model is installed
    transcribe: bool | None = None
    # which transcriber: Transkun (piano, MAESTRO) or basic-pitch (small, any instrument); auto: Transkun
    # where its model is installed (``apfd.transcribe.model``)
    transcriber: Literal["auto", "transkun", "basic-pitch"] = "auto"

    @field_validator("home", "dataset", "work", "cache", "prefect_home", "catalog", "inbox", "corrections",
                     "shared_data", mode="before")
    @classmethod
    def _one_path_policy(cls, v):
        """Every folder setting read by the one path policy (``apfd.paths.expand``)."""
        return v if v is None else expand(v)

    @field_validator("home", mode="after")
    @classmethod
    def _absolute_home(cls, v: Path) -> Path:
        """A relative APFD_HOME is taken from the folder it was given in, once (it must not follow later folders)."""
        return v if v.is_absolute() else Path.cwd() / v

    @field_validator("allowed_roots", mode="before")
    @classmethod
    def _expand_roots(cls, roots):
        if isinstance(roots, (list, tuple)):
            return [expand(r) if str(r).strip() else r for r in roots]  # an empty one: refused below
        return roots

    @field_validator("allowed_roots", mode="after")
    @classmethod
    def _absolute_roots(cls, roots: list[Path]) -> list[Path]:
        bad = [str(r) for r in roots if not str(r).strip() or not Path(r).is_absolute() or Path(r) == Path("/")]
        if bad:
            raise ValueError(f"allowed roots must be absolute folders other than '/': {bad[0]!r}")
        return roots

    @model_validator(mode="after")
    def _runner_consistent(self) -> "Settings":
        if self.dask_address is not None:
            self.dask_address = self.dask_address.strip() or None
        if self.dask_address and self.task_runner == "threads":
            if "task_runner" in self.model_fields_set:
                raise ValueError(f"APFD_DASK_ADDRESS={self.dask_address} needs APFD_TASK_RUNNER=dask, "
                                 "not threads (unset one of them)")
            self.task_runner = "dask"
        return self

    @property
    def dataset_dir(self) -> Path:
        return self.dataset or self.home / "data" / "apfd"

    @property
    def work_dir(self) -> Path:
        return self.work or self.home / "data" / "work"

    @property
    def cache_dir(self) -> Path:
        return self.cache or self.home / ".apfd-cache"

    @property
    def catalog_file(self) -> Path:
        """APFD_CATALOG; else the working folder's catalog.yaml (the one beside you), else the home's."""
        if self.catalog:
            return self.catalog
        here = Path("catalog.yaml")
        return here if here.is_file() else self.home / "catalog.yaml"

    @property
    def inbox_dir(self) -> Path:
        return self.inbox or self.home / "data" / "inbox"

    @property
    def shared_data_dir(self) -> Path:
        return self.shared_data or self.home.parent / "shared" / "data"

    @property
    def corrections_dir(self) -> Path:
        return self.corrections or self.home / "data" / "corrections"

    @property
    def prefect_dir(self) -> Path:
        return self.prefect_home or self.home / ".prefect"


def settings() -> Settings:
    """The current ``APFD_*`` settings; a bad value raises ``ConfigError`` with a one-line message."""
    from pydantic import ValidationError

    from apfd.errors import ConfigError

    from pydantic_settings import SettingsError

    try:
        return Settings()
    except ValidationError as exc:
        raise ConfigError(_one_line(exc)) from None
    except SettingsError as exc:  # a value its source cannot even parse (APFD_ALLOWED_ROOTS not JSON)
        field = str(exc).split('field "', 1)[-1].split('"', 1)[0]
        raise ConfigError(f"bad setting APFD_{field.upper()}={os.environ.get(f'APFD_{field.upper()}', '')!r}: "
                          "not a JSON list of folders") from None


def _one_line(exc) -> str:
    """``APFD_TASK_RUNNER='procs': input should be 'threads' or 'dask'`` (first error only)."""
    e = exc.errors()[0]
    field = ".".join(str(p) for p in e.get("loc", ())).upper()
    msg = e.get("msg", "invalid value").removeprefix("Value error, ")
    if not field:  # a check across settings: the message names them
        return f"bad settings: {msg}"
    return f"bad setting APFD_{field}={e.get('input')!r}: {msg[:1].lower()}{msg[1:]}"


def prefect_locations(s: Settings | None = None) -> dict[str, str]:
    """The environment that puts Prefect's state in APFD_HOME (its home, results and cache records),
    telemetry and the UI's promotional content off; values already in the environment win.
    ``apfd home --env`` prints it for the server and the worker (``make server``, ``make worker``)."""
    s = s or settings()
    defaults = {
        "APFD_HOME": str(s.home),
        "PREFECT_HOME": str(s.prefect_dir),
        "PREFECT_LOCAL_STORAGE_PATH": str(s.cache_dir / "results"),
        "PREFECT_RESULTS_PERSIST_BY_DEFAULT": "true",
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "DO_NOT_TRACK": "1",
        "PREFECT_SERVER_UI_SHOW_PROMOTIONAL_CONTENT": "false",
    }
    return {key: os.environ.get(key, value) for key, value in defaults.items()}


def configure_prefect(s: Settings | None = None, verbosity: int = 0) -> None:
    """Point Prefect at APFD_HOME's folders (:func:`prefect_locations`); call before ``import prefect``.

    Values already in the environment win, so tests and deployments can override. ``verbosity``
    (-1 ``--quiet``, 0 default, 1 ``-v``) sets what Prefect's console handler prints: errors only,
    warnings, or every flow and task run line. The temporary server's own log is silenced (it
    prints tracebacks of its event flush while it stops, harmless; set
    ``PREFECT_SERVER_LOGGING_LEVEL`` to see it). Telemetry is
    off on both sides: the server's analytics and the client's (``DO_NOT_TRACK``: no usage notice,
    no ``PREFECT_HOME/.sdk_telemetry/``).
    """
    defaults = {
        **prefect_locations(s),
        "PREFECT_LOGGING_LEVEL": "INFO",
        "PREFECT_SERVER_LOGGING_LEVEL": "CRITICAL",
        "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "90",
        "PREFECT_LOGGING_EXTRA_LOGGERS": "apfd",  # the domain's warnings (the inbox's notes) in the run's log
    }
    for key, value in defaults.items():
        os.environ.setdefault(key, value)
    console = {-1: "ERROR", 0: "WARNING"}.get(verbosity, "INFO")
    if verbosity or "PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL" not in os.environ:  # -v / -q: what was asked
        os.environ["PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL"] = console
