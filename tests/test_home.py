"""One home for the state (APFD_HOME): Prefect's home, the results and caches, work and the default
dataset live there, whatever the working folder; the single-folder settings still override it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from apfd.config import Settings, prefect_locations
from apfd.home import checkout_root, default_home, user_data_home

ROOT = Path(__file__).resolve().parents[1]
APFD = [sys.executable, "-m", "apfd.cli"]
# what the test run sets for itself (tests/conftest.py): a user's shell has none of it
_OURS = ("APFD_HOME", "PREFECT_HOME", "PREFECT_LOCAL_STORAGE_PATH", "APFD_DATASET", "APFD_WORK", "APFD_CACHE",
         "APFD_PREFECT_HOME", "APFD_CATALOG", "APFD_INBOX", "PREFECT_LOGGING_LEVEL")


def test_from_a_checkout_the_home_is_the_checkout():
    assert checkout_root() == ROOT
    assert default_home() == ROOT


def test_installed_the_home_is_the_users_data_folder(tmp_path):
    site = tmp_path / "lib" / "python3.11" / "site-packages" / "apfd" / "home.py"
    assert checkout_root(site) is None
    assert user_data_home({"XDG_DATA_HOME": "/srv/data"}) == Path("/srv/data/apfd")
    assert user_data_home({"XDG_DATA_HOME": "relative"}) == Path.home() / ".local" / "share" / "apfd"
    assert user_data_home({}) == Path.home() / ".local" / "share" / "apfd"


def test_the_home_does_not_follow_the_working_folder(tmp_path, monkeypatch):
    for key in _OURS:
        monkeypatch.delenv(key, raising=False)
    monkeypatch.chdir(tmp_path)
    s = Settings()
    assert s.home == ROOT and s.dataset_dir == ROOT / "data" / "apfd" and s.work_dir == ROOT / "data" / "work"
    assert prefect_locations(s)["PREFECT_HOME"] == str(ROOT / ".prefect")
    assert prefect_locations(s)["PREFECT_LOCAL_STORAGE_PATH"] == str(ROOT / ".apfd-cache" / "results")


def test_single_folder_settings_override_the_home(tmp_path, monkeypatch):
    monkeypatch.setenv("APFD_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("APFD_DATASET", str(tmp_path / "elsewhere"))
    monkeypatch.setenv("PREFECT_HOME", str(tmp_path / "p"))
    monkeypatch.delenv("PREFECT_LOCAL_STORAGE_PATH", raising=False)
    monkeypatch.delenv("APFD_WORK", raising=False)
    s = Settings()
    assert s.dataset_dir == tmp_path / "elsewhere" and s.work_dir == tmp_path / "home" / "data" / "work"
    env = prefect_locations(s)
    assert env["PREFECT_HOME"] == str(tmp_path / "p")
    assert env["PREFECT_LOCAL_STORAGE_PATH"] == str(tmp_path / "home" / ".apfd-cache" / "results")
    assert env["APFD_HOME"] == str(tmp_path / "home")


def test_a_relative_home_is_fixed_where_it_was_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("APFD_HOME", "state")
    assert Settings().home == tmp_path / "state"


def test_apfd_home_env_is_a_shell_environment(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in _OURS}
    env["APFD_HOME"] = str(tmp_path / "h o")
    r = subprocess.run([*APFD, "home", "--env"], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr
    shown = subprocess.run(["bash", "-c", r.stdout + 'echo "$PREFECT_HOME|$PREFECT_LOCAL_STORAGE_PATH"'],
                           capture_output=True, text=True, check=True).stdout.strip()
    assert shown == f"{tmp_path}/h o/.prefect|{tmp_path}/h o/.apfd-cache/results"
    assert "export PREFECT_SERVER_UI_SHOW_PROMOTIONAL_CONTENT=false" in r.stdout


@pytest.mark.slow
def test_a_build_from_one_folder_is_seen_and_reused_from_another(tmp_path, sample_dir):
    """Build in A; in B, `apfd versions` lists that version, `apfd build` has nothing to do, and a build
    into a second dataset takes every stage from the home's cache (no recompute)."""
    import shutil

    home, a, b, videos = tmp_path / "home", tmp_path / "A", tmp_path / "B", tmp_path / "videos"
    for d in (a, b, videos):
        d.mkdir()
    shutil.copy(sample_dir / "video.mp4", videos / "take.mp4")
    shutil.copy(sample_dir / "midi.mid", videos / "take.mid")
    (videos / "catalog.yaml").write_text("videos:\n  - {video_id: take-1, video: take.mp4, midi: take.mid}\n")
    env = {k: v for k, v in os.environ.items() if k not in _OURS}
    env.update(APFD_HOME=str(home), APFD_CATALOG=str(videos / "catalog.yaml"))

    def apfd(*args: str, cwd: Path) -> subprocess.CompletedProcess:
        r = subprocess.run([*APFD, *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=400)
        assert r.returncode == 0, r.stdout + r.stderr
        return r

    built = apfd("build", cwd=a)
    assert f"dataset: {home / 'data' / 'apfd'}" in built.stdout and "new version committed" in built.stdout
    name = built.stdout.split("version: ", 1)[1].split(" ", 1)[0]
    assert name in apfd("versions", cwd=b).stdout
    again = apfd("build", cwd=b)
    assert "nothing to do, no Prefect run started" in again.stderr and "nothing changed" in again.stdout
    copy = apfd("build", "--dataset", str(home / "data" / "copy"), "-v", cwd=b)
    for stage in ("keyboard", "hands-survey", "align", "hands", "assign-fingers"):
        assert f"Task run '{stage}[take-1]' - Finished in state Cached" in copy.stdout + copy.stderr, copy.stdout
    assert list(a.iterdir()) == [] and list(b.iterdir()) == []  # nothing of the state beside the user
    assert (home / ".prefect").is_dir() and (home / ".apfd-cache" / "results").is_dir()
    assert (home / "data" / "work" / "videos" / "take-1").is_dir()
