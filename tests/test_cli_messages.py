"""Issue 34's smaller things that are fixed: each mistake is told in one line that says what to do."""

from __future__ import annotations

import subprocess
import sys

import pytest
from typer.testing import CliRunner

from apfd.cli import app


def _run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "apfd.cli", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


def test_eval_with_its_arguments_swapped_says_so(tmp_path, sample_dir):
    truth = tmp_path / "truth.jsonl"
    truth.write_text('{"pitch": 60, "onset_s": 0.5, "hand": "R", "finger": 1}\n')
    r = CliRunner().invoke(app, ["eval", str(truth), str(sample_dir / "truth.parquet")])
    assert r.exit_code == 2 and "swapped" in r.output


def test_predict_on_an_image_is_not_a_score(tmp_path):
    png = tmp_path / "x.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    r = CliRunner().invoke(app, ["fingering", "predict", str(png), "--out", str(tmp_path / "x.pig")])
    assert r.exit_code == 2 and "not a score: give PIG" in r.output and "UnicodeDecodeError" not in r.output


def test_fingering_train_needs_its_out_folder():
    r = CliRunner().invoke(app, ["fingering", "train", "--steps", "1"])
    assert r.exit_code == 2 and "--out" in r.output


@pytest.mark.parametrize("command", [["keyboard"], ["fingering", "predict"], ["fingering", "train"],
                                     ["fingering", "evaluate"]])
def test_every_command_shows_an_example(command):
    r = CliRunner().invoke(app, [*command, "--help"])
    assert r.exit_code == 0 and "Examples:" in r.output and "$ apfd " in r.output


def test_a_catalog_path_outside_names_the_video_and_the_setting(tmp_path):
    from apfd.dataset.catalog import load_catalog
    from apfd.errors import InputError

    (tmp_path / "c").mkdir()
    catalog = tmp_path / "c" / "catalog.yaml"
    catalog.write_text("videos:\n  - {video_id: take-7, video: ../v.mp4, midi: ../v.mid}\n")
    with pytest.raises(InputError, match="video take-7: path outside the allowed folders.*APFD_ALLOWED_ROOTS"):
        load_catalog(catalog)


def test_refresh_says_why_an_inbox_video_waits(tmp_path, sample_dir):
    import shutil

    inbox = tmp_path / "inbox"
    inbox.mkdir()
    shutil.copy(sample_dir / "video.mp4", inbox / "s.mp4")
    env_home = tmp_path / "home"
    r = subprocess.run([sys.executable, "-m", "apfd.cli", "refresh", "--inbox", str(inbox), "--dataset",
                        str(tmp_path / "ds")], capture_output=True, text=True, timeout=300,
                       env={**__import__("os").environ, "APFD_HOME": str(env_home)})
    assert r.returncode == 0, r.stderr
    assert "inbox: s.mp4 has no s.mid beside it: it waits for its MIDI" in r.stderr


def test_a_review_with_nothing_below_the_threshold_says_how_to_reach_the_least_sure(tmp_path, sample_dir):
    out = tmp_path / "out"
    r = _run("extract", str(sample_dir / "video.mp4"), "--midi", str(sample_dir / "midi.mid"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    r = _run("review", str(out), "--out", str(tmp_path / "page.html"), "--threshold", "0")
    assert r.returncode == 0, r.stderr
    assert "no note is below confidence 0" in r.stdout and "the least sure note has confidence" in r.stdout
    assert "--threshold" in r.stdout


def _two_video_dataset(tmp_path):
    """A dataset of videos a (3 notes) and b (2 notes), committed once."""
    from apfd.dataset import tables as ds
    from tests.test_contract import make_notes
    from tests.test_dataset import row

    root = tmp_path / "apfd"
    ds.commit_build(root, [row("a", "k1"), row("b", "k1")],
                    [make_notes(3, video_id=["a"] * 3), make_notes(2, video_id=["b"] * 2)], {})
    return root


def test_a_video_taken_out_leaves_the_next_version_and_stays_in_the_earlier(tmp_path):
    import polars as pl

    from apfd.dataset import tables as ds

    root = _two_video_dataset(tmp_path)
    catalog = tmp_path / "catalog.yaml"
    catalog.write_text("videos:\n  - {video_id: a, video: a.mp4, midi: a.mid}\n")
    (tmp_path / "a.mp4").write_bytes(b"x")
    (tmp_path / "a.mid").write_bytes(b"x")
    r = CliRunner().invoke(app, ["remove", "a", "--reason", "licence withdrawn", "--dataset", str(root),
                                 "--catalog", str(catalog)])
    assert r.exit_code == 0, r.output
    assert "removed a (3 notes): version" in r.output and "a still in" in r.output
    assert pl.read_delta(str(root / "notes"))["video_id"].unique().to_list() == ["b"]
    assert pl.read_delta(str(root / "videos"))["video_id"].to_list() == ["b"]
    assert pl.read_delta(str(root / "notes"), version=0).height == 5  # the earlier version keeps it
    names = [name for _, name in ds.version_names(root)]
    assert len(names) == 2 and ds.info(root).n_videos == 1
    r = CliRunner().invoke(app, ["remove", "zz", "--reason", "x", "--dataset", str(root)])
    assert r.exit_code == 2 and "not in the dataset" in r.output


def test_the_video_report_shows_the_peak_and_the_pairing(sample_dir, monkeypatch):
    """The Prefect UI's artifact of a video: the alignment chart spans +-3 s around the offset (not the
    whole search), and the pairing test's verdict is said."""
    import base64
    import re

    import cv2
    import numpy as np

    from apfd.flows.extract import CHART_SPAN_S, video_report
    from apfd.pipeline.params import VideoInputs
    from apfd.pipeline.run import run_pipeline

    result = run_pipeline(VideoInputs.of(sample_dir / "video.mp4", sample_dir / "midi.mid"))
    curve = np.array(result.meta.alignment["curve"])
    assert np.ptp(curve[:, 0]) > 2 * CHART_SPAN_S  # the search spans more than the chart shows
    from apfd.flows import extract as flow_module

    drawn = []
    real = flow_module.curve_png
    monkeypatch.setattr(flow_module, "curve_png", lambda xs, *a, **k: drawn.append(xs) or real(xs, *a, **k))
    report = video_report(result)
    assert "the MIDI belongs to the video" in report and "with the pitches shuffled" in report
    png = base64.b64decode(re.search(r"data:image/png;base64,([A-Za-z0-9+/=]+)", report).group(1))
    assert cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR) is not None
    offset = result.meta.midi_to_video_offset_s
    assert np.abs(drawn[0] - offset).max() <= CHART_SPAN_S and len(drawn[0]) >= 2


def test_a_build_whose_catalog_lost_videos_says_so_and_prunes_them_when_asked(tmp_path):
    import polars as pl

    root = _two_video_dataset(tmp_path)
    catalog = tmp_path / "catalog.yaml"
    catalog.write_text("videos: []\n")
    r = CliRunner().invoke(app, ["build", "--catalog", str(catalog), "--dataset", str(root)])
    assert r.exit_code == 0, r.output
    assert "2 videos of the dataset are no longer in" in r.output and "--prune" in r.output
    assert pl.read_delta(str(root / "videos")).height == 2  # said, not done
    r = CliRunner().invoke(app, ["build", "--catalog", str(catalog), "--dataset", str(root), "--prune"])
    assert r.exit_code == 0, r.output
    assert "removed a, b (5 notes), no longer in" in r.output
    assert pl.read_delta(str(root / "videos")).height == 0
    assert pl.read_delta(str(root / "notes"), version=0).height == 5  # time travel keeps them


def test_the_alignment_chart_shows_its_peak_with_scores_below_zero():
    """The alignment's scores are log-likelihoods (below 0): the curve spans the plot, its peak at the top."""
    import cv2
    import numpy as np

    from apfd.outputs import charts

    xs = np.linspace(-1.7, 4.3, 75)
    ys = -4.0 + 3.8 * np.exp(-((xs - 1.3) ** 2) / 0.2)
    img = cv2.imdecode(np.frombuffer(charts.curve_png(xs, ys, "t", 1.3), np.uint8), cv2.IMREAD_COLOR)
    curve = np.argwhere(np.all(np.abs(img.astype(int) - charts.BAR) <= 40, axis=2))  # the curve's pixels (rows, cols)
    rows = curve[:, 0]
    assert rows.max() - rows.min() > 0.7 * (charts.H - charts.TOP - charts.BOTTOM)  # not a flat line at 0
    top = curve[rows == rows.min(), 1].mean()
    peak_col = charts.LEFT + (1.3 + 1.7) / 6.0 * (charts.W - charts.RIGHT - charts.LEFT)
    assert abs(top - peak_col) < 15
