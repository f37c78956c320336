"""Bad inputs end in one line on stderr, a non-zero exit, no traceback and no output files."""

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.test_midi import write_midi

APFD = [sys.executable, "-m", "apfd.cli"]


def run(*args, cwd=None):
    return subprocess.run([*APFD, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def write_video(path: Path, frames: int = 30, colour=(0, 0, 0)) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (320, 240))
    for _ in range(frames):
        writer.write(np.full((240, 320, 3), colour, np.uint8))
    writer.release()
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad inputs é")  # a path with a space and non-ASCII
    good_midi = write_midi(d / "ok.mid", [(60, 0.5, 1.0, 80)])
    black = write_video(d / "black.mp4")
    truncated = d / "truncated.mp4"
    truncated.write_bytes(black.read_bytes()[: black.stat().st_size // 2])
    (d / "random.mp4").write_bytes(np.random.default_rng(0).bytes(20000))
    (d / "empty.mp4").write_bytes(b"")
    (d / "not-midi.mid").write_bytes(b"MThd garbage")
    cv2.imwrite(str(d / "still.png"), np.zeros((50, 50, 3), np.uint8))
    (d / "still.mp4").write_bytes((d / "still.png").read_bytes())
    empty_midi = write_midi(d / "no-notes.mid", [])
    return d, good_midi, black, empty_midi


@pytest.mark.parametrize("video, midi, reason", [
    ("missing.mp4", "ok.mid", "video not found"),
    ("empty.mp4", "ok.mid", "video is empty"),
    ("random.mp4", "ok.mid", "video"),
    ("truncated.mp4", "ok.mid", "video"),
    ("still.mp4", "ok.mid", "still image"),
    ("black.mp4", "not-midi.mid", "not a readable MIDI file"),
    ("black.mp4", "no-notes.mid", "no (non-drum) notes"),
    ("black.mp4", "missing.mid", "MIDI file not found"),
    ("black.mp4", "ok.mid", "no keyboard found"),
])
def test_extract_bad_input(files, video, midi, reason):
    d = files[0]
    out = d / f"out-{video}-{midi}"
    r = run("extract", d / video, "--midi", d / midi, "--out", out)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("apfd: error:") and reason in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists() or not any(out.iterdir())


def test_keyboard_and_hands_bad_input(files):
    d = files[0]
    for args in (("keyboard", d / "missing.mp4"), ("hands", d / "missing.png"), ("keyboard", d / "random.mp4")):
        r = run(*args)
        assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert r.stderr.startswith("apfd: error:")


def test_eval_bad_input(files):
    d = files[0]
    r = run("eval", d / "not-midi.mid", d / "missing.parquet")
    assert r.returncode != 0 and r.stderr.startswith("apfd: error:") and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("env, reason", [
    ({"APFD_MAX_DURATION_S": "0.5"}, "over the limit of 0 s"),
    ({"APFD_MAX_PIXELS": "1000"}, "over the limit of 1000 pixels"),
])
def test_limits_are_clear_errors(files, monkeypatch, env, reason):
    d, good_midi, black, _ = files
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    r = run("extract", black, "--midi", good_midi, "--out", d / "limits")
    assert r.returncode != 0 and reason in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_full_disk_is_a_clear_error_and_writes_nothing(tmp_path, monkeypatch):
    from apfd.errors import InputError
    from apfd.results import check_free_space

    monkeypatch.setenv("APFD_MIN_FREE_MB", str(10**12))
    with pytest.raises(InputError, match="MB free"):
        check_free_space(tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_unknown_assignment_mode_is_one_line_for_extract_and_build(tmp_path) -> None:
    from typer.testing import CliRunner

    from apfd.cli import app

    for args in (["extract", str(tmp_path / "v.mp4"), "--midi", str(tmp_path / "m.mid"), "--out",
                  str(tmp_path / "out"), "--mode", "bogus"],
                 ["build", "--dataset", str(tmp_path / "apfd"), "--mode", "bogus"]):
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 2, r.output
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert lines == ["apfd: error: unknown assignment mode 'bogus': use 'improved' or 'paper'"], r.output
        assert not (tmp_path / "out").exists() and not (tmp_path / "apfd").exists()


@pytest.mark.parametrize("args, reason", [
    (["sample", "--out", "{d}/s", "--seconds", "nan"], "--seconds must be a finite number, not nan"),
    (["sample", "--out", "{d}/s", "--seconds", "0"], "--seconds must be between 2 and 3600, not 0"),
    (["sample", "--out", "{d}/s", "--seconds", "1e9"], "--seconds must be between 2 and 3600"),
    (["sample", "--out", "{d}/s", "--seed", "-1"], "--seed must be between 0 and"),
    (["extract", "{d}/black.mp4", "--midi", "{d}/ok.mid", "--out", "{d}/o", "--offset", "nan"],
     "--offset must be a finite number, not nan"),
    (["extract", "{d}/black.mp4", "--midi", "{d}/ok.mid", "--out", "{d}/o", "--offset", "-1e300"],
     "--offset must be between -3600 and 3600"),
    (["export-musicxml", "{d}", "--out", "{d}/x.musicxml", "--bpm", "nan"], "Invalid value for '--bpm'"),
    (["export-musicxml", "{d}", "--out", "{d}/x.musicxml", "--bpm", "1e-300"], "Invalid value for '--bpm'"),
    (["review", "{d}", "--out", "{d}/r.html", "--threshold", "nan"], "Invalid value for '--threshold'"),
    (["extract", "{d}/black.mp4", "--midi", "{d}/ok.mid", "--out", "{d}/o", "--frame-step", "0"],
     "Invalid value for '--frame-step'"),
    (["build", "--dataset", "{d}/o", "--model-frames", "every"], "model_frames must be one of motion, notes"),
    (["refresh", "--dataset", "{d}/o", "--model-frames", "notes", "--track-every", "2"],
     "track_every sets the motion tracker"),
])
def test_numeric_options_are_finite_and_sane_in_one_line(files, args, reason):
    """nan, inf, 0 and absurd magnitudes: one line (ours, or click's range check made one line), before any work."""
    d = files[0]
    r = run(*[a.format(d=d) for a in args])
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("apfd: error: ") and reason in lines[0], \
        r.stderr
    assert not (d / "s").exists() and not (d / "o").exists()


@pytest.mark.parametrize("env, reason", [
    ({"APFD_MAX_DURATION_S": "nan"}, "APFD_MAX_DURATION_S='nan': input should be a finite number"),
    ({"APFD_MAX_DURATION_S": "inf"}, "input should be a finite number"),
    ({"APFD_MAX_DURATION_S": "-1"}, "greater than 0"),
    ({"APFD_MAX_PIXELS": "0"}, "APFD_MAX_PIXELS"),
    ({"APFD_MAX_FRAMES": "1e30"}, "APFD_MAX_FRAMES"),
    ({"APFD_MIN_FREE_MB": "-5"}, "APFD_MIN_FREE_MB"),
    ({"APFD_MAX_WORKERS": "0"}, "APFD_MAX_WORKERS"),
    ({"APFD_ALLOWED_ROOTS": '["/"]'}, "allowed roots must be absolute folders"),
])
def test_settings_that_are_not_sane_numbers_are_one_line(files, monkeypatch, env, reason):
    d, good_midi, black, _ = files
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    r = run("extract", black, "--midi", good_midi, "--out", d / "settings")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("apfd: error: bad setting"), r.stderr
    assert reason in lines[0], lines[0]
    assert not (d / "settings").exists()


def test_an_error_inside_the_build_flow_is_one_line_without_traceback(prefect_harness, tmp_path, capfd):
    """A catalog error raised inside the flow (here: the flow called directly, as a deployment would):
    the flow run fails with that one line and no traceback is logged after it."""
    from apfd.errors import InputError
    from apfd.flows.build_dataset import build_dataset

    (tmp_path / "c.yaml").write_text("videos:\n  - {video_id: a, video: v.mp4, midi: m.mid}\n"
                                     "  - {video_id: a, video: v.mp4, midi: m.mid}\n")
    with pytest.raises(InputError, match="duplicate video_id 'a'"):
        build_dataset(catalog=tmp_path / "c.yaml", dataset=tmp_path / "apfd", work=tmp_path / "work")
    captured = capfd.readouterr()
    assert "Traceback" not in captured.err + captured.out
    assert not (tmp_path / "apfd").exists()
