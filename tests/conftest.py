"""Shared fixtures: temporary Prefect home/results and APFD_HOME, and the optional real data."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Prefect state of the test run lives in a temporary folder, never in the project or ~/.prefect.
_PREFECT_TMP = Path(tempfile.mkdtemp(prefix="apfd-test-prefect-"))
os.environ["PREFECT_HOME"] = str(_PREFECT_TMP / "home")
os.environ["PREFECT_LOCAL_STORAGE_PATH"] = str(_PREFECT_TMP / "results")
os.environ["PREFECT_RESULTS_PERSIST_BY_DEFAULT"] = "true"
os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
os.environ["PREFECT_LOGGING_LEVEL"] = "WARNING"
# and the APFD state (APFD_HOME: dataset, work, caches, inbox) too: the default home is the checkout
os.environ["APFD_HOME"] = str(_PREFECT_TMP / "apfd-home")
# the real data stays where the checkout's neighbour has it (its default follows APFD_HOME's parent)
# the pipeline's tests of videos without MIDI run on basic-pitch (2 s a clip where Transkun takes 10);
# Transkun's own tests (tests/test_transkun.py, and one extract) ask for it
os.environ["APFD_TRANSCRIBER"] = "basic-pitch"
os.environ.setdefault("APFD_SHARED_DATA", str(ROOT.parent / "shared" / "data"))


def shared_data_dir() -> Path:
    return Path(os.environ.get("APFD_SHARED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real data of ../shared/data; the test is skipped when it is absent."""
    d = shared_data_dir()
    if not d.is_dir():
        pytest.skip(f"real data not found at {d} (set APFD_SHARED_DATA)")
    return d


@pytest.fixture(scope="session")
def prefect_harness():
    """An isolated Prefect API (temporary database) for flow tests."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield


@pytest.fixture(scope="session")
def sample_dir(tmp_path_factory) -> Path:
    """A short synthetic performance shared by the end-to-end tests."""
    from apfd.synth.sample import render_sample

    out = tmp_path_factory.mktemp("sample") / "sample-7"
    render_sample(out, seed=7, seconds=8.0)
    return out
