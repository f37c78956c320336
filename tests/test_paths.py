"""The one path policy (``apfd.paths``) read the same way by every entry point: a setting, a
deployment's parameter, a catalog's check and a command-line option."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from apfd.cli import app
from apfd.errors import InputError
from apfd.paths import check_inside, expand, inside


def test_expand_reads_a_path_one_way(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    assert expand("~/ds") == tmp_path / "ds"
    assert expand(Path("a/b")) == Path("a/b")
    for bad, reason in (("", "empty"), ("  ", "empty"), ("a\x00b", "NUL"), ("~nosuchuser/x", "no user's home")):
        with pytest.raises(ValueError, match=reason):
            expand(bad)


def test_inside_follows_symlinks_out(tmp_path):
    root, elsewhere = tmp_path / "root", tmp_path / "elsewhere"
    root.mkdir(), elsewhere.mkdir()
    (root / "link").symlink_to(elsewhere)
    assert inside(root / "x.mp4", [root]) and not inside(root / "link" / "x.mp4", [root])
    with pytest.raises(InputError, match="outside the allowed folders.*APFD_ALLOWED_ROOTS"):
        check_inside(root / "link" / "x.mp4", [root])


def test_every_entry_point_reads_the_same_policy(monkeypatch, tmp_path):
    from apfd.config import Settings
    from apfd.errors import ConfigError
    from apfd.service_paths import check_parameter

    monkeypatch.setenv("HOME", str(tmp_path))
    # a setting
    assert Settings(dataset="~/ds").dataset == tmp_path / "ds"
    with pytest.raises((ValueError, ConfigError)):
        Settings(dataset="~nosuchuser/ds")
    # a deployment's parameter (run from this process: taken as given, expanded)
    assert check_parameter("~/out", "out_dir", remote=False) == tmp_path / "out"
    with pytest.raises(InputError, match="parameter out_dir must not be empty"):
        check_parameter(" ", "out_dir", remote=False)
    # a command-line option: the same expansion, the same refusal, in one line
    r = CliRunner().invoke(app, ["versions", "--dataset", "~/ds"])
    assert r.exit_code == 2 and str(tmp_path / "ds") in r.output
    r = CliRunner().invoke(app, ["sample", "--out", "~nosuchuser/x"])
    assert r.exit_code == 2 and r.output.strip() == "apfd: error: --out '~nosuchuser' is no user's home folder here"
    assert not (Path.cwd() / "~nosuchuser").exists()
