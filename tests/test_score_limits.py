"""Issue 33's held-back and probe cases that are fixed: bounded score formats, no music21 pickle cache,
one id policy, every MIDI track kept, an asked-for debug image written."""

from __future__ import annotations

import subprocess
import sys
import time
import zipfile

import pytest

from apfd.errors import InputError
from apfd.fingering.limits import MAX_XML_BYTES, check_musicxml
from apfd.fingering.scores import load_score
from apfd.pipeline.params import is_safe_id, safe_video_id

HEAD = b'<?xml version="1.0"?><score-partwise version="3.1"><part-list><score-part id="P1"><part-name>x</part-name></score-part></part-list><part id="P1">'


def _score(pitches: list[str], extra: bytes = b"") -> bytes:
    notes = b"".join(f"<note><pitch><step>{p[0]}</step><octave>{p[1]}</octave></pitch><duration>1</duration>"
                     f"<type>quarter</type></note>".encode() for p in pitches)
    return (HEAD + b'<measure number="1"><attributes><divisions>1</divisions></attributes>' + extra + notes
            + b"</measure></part></score-partwise>")


def test_a_forward_of_millions_of_divisions_is_refused_before_music21_sees_it(tmp_path):
    bomb = tmp_path / "bomb.musicxml"
    bomb.write_bytes(_score(["C4", "D4"], b"<forward><duration>4000000</duration></forward>"))
    assert bomb.stat().st_size < 1000
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="over the limit of 100000"):
        load_score(bomb)
    assert time.perf_counter() - t0 < 5  # refused, not computed (a generous bound against a hang)


def test_an_mxl_holding_too_much_xml_is_refused_from_its_header(tmp_path):
    mxl = tmp_path / "big.mxl"
    padding = b"<!--" + b" " * (MAX_XML_BYTES + 1024) + b"-->"
    with zipfile.ZipFile(mxl, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("score.xml", _score(["C4"]) + padding)
    assert mxl.stat().st_size < 2**20  # a small file on disk
    with pytest.raises(InputError, match="MB of MusicXML"):
        load_score(mxl)


@pytest.mark.parametrize("depth", [70, 20_000])
def test_deep_nesting_is_refused_in_one_line(depth):
    data = HEAD + b"<a>" * depth + b"</a>" * depth + b"</part></score-partwise>"
    with pytest.raises(InputError, match="nested over"):
        check_musicxml(data, "deep.xml")


def test_a_replaced_score_is_read_again_and_no_pickle_is_left(tmp_path, monkeypatch):
    """music21's cache lives in a shared temp folder: a score must come from its own bytes each time."""
    import music21.converter

    def no_cache(*args, **kwargs):
        raise AssertionError("music21's pickle cache was consulted")

    monkeypatch.setattr(music21.converter, "PickleFilter", no_cache)  # what reads and writes the pickles
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    score = tmp_path / "s.musicxml"
    score.write_bytes(_score(["C4", "E4", "G4"]))
    assert sorted(load_score(score).notes.pitch.tolist()) == [60, 64, 67]
    score.write_bytes(_score(["D4", "F4"]))
    assert sorted(load_score(score).notes.pitch.tolist()) == [62, 65]
    assert not list((tmp_path / "tmp").rglob("*.p*gz")) and not list((tmp_path / "tmp").rglob("*.p"))


def test_a_pig_of_a_million_lines_is_refused_before_parsing(tmp_path):
    pig = tmp_path / "big.txt"
    pig.write_text("//Version: PianoFingering_v170101\n" + "0\t0.0\t0.5\tC4\t64\t80\t0\t1\n" * 1_000_000)
    with pytest.raises(InputError, match="over the limit"):
        load_score(pig)


def test_every_track_of_a_sixteen_track_midi_is_kept(tmp_path):
    import pretty_midi

    pm = pretty_midi.PrettyMIDI()
    for t in range(16):
        inst = pretty_midi.Instrument(0)
        inst.notes += [pretty_midi.Note(80, 50 + t, 0.5 * k, 0.5 * k + 0.4) for k in range(4)]
        pm.instruments.append(inst)
    pm.write(str(tmp_path / "t16.mid"))
    notes = load_score(tmp_path / "t16.mid").notes
    assert len(notes) == 64
    right = notes.pitch[notes.hand == 0]
    left = notes.pitch[notes.hand == 1]
    assert len(right) and len(left) and right.min() > left.max()  # the higher tracks are the right hand


@pytest.mark.parametrize("name", ["ab\n", "a\nb", "..", ".", "", "a" * 129, "a/b", "é"])
def test_one_id_policy_refuses_what_the_catalog_refuses(name, tmp_path):
    from apfd.dataset.catalog import CatalogEntry

    assert not is_safe_id(name)
    with pytest.raises(InputError, match="invalid video id"):
        safe_video_id(name, tmp_path / "v.mp4")
    with pytest.raises(ValueError):
        CatalogEntry(video_id=name, video="v.mp4", midi="v.mid")


def test_keyboard_debug_image_into_a_missing_folder_is_written(tmp_path):
    import cv2
    import numpy as np

    from apfd.keyboard.geometry import KeyboardLayout
    from tests.keyboard_render import random_geometry, render

    rng = np.random.default_rng(3)
    image = tmp_path / "k.png"
    cv2.imwrite(str(image), render(random_geometry(rng, (1280, 360), KeyboardLayout(21, 88)), (1280, 360), rng))
    debug = tmp_path / "missing" / "folder" / "debug.png"
    r = subprocess.run([sys.executable, "-m", "apfd.cli", "keyboard", str(image), "--debug-image", str(debug)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert debug.is_file() and cv2.imread(str(debug)) is not None


@pytest.mark.parametrize("name", ["DATASET", "WORK", "INBOX", "CATALOG", "CORRECTIONS", "CACHE"])
def test_a_folder_setting_is_read_one_way(name, monkeypatch, tmp_path):
    """``~`` is expanded where the setting is read (every user of it sees the same folder); an empty
    value is a one-line error instead of the working folder."""
    from apfd.config import settings
    from apfd.errors import ConfigError

    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv(f"APFD_{name}", "~/ds")
    s = settings()
    assert {"DATASET": s.dataset_dir, "WORK": s.work_dir, "INBOX": s.inbox_dir, "CATALOG": s.catalog_file,
            "CORRECTIONS": s.corrections_dir, "CACHE": s.cache_dir}[name] == tmp_path / "ds"
    monkeypatch.setenv(f"APFD_{name}", "  ")
    with pytest.raises(ConfigError, match=f"APFD_{name}.*must not be empty"):
        settings()


@pytest.mark.parametrize("text", ['<img src=x onerror="alert(1)">', "<script>alert(1)</script>", "# Heading",
                                  "[click](javascript:alert(1))", "two\nlines | and a pipe", "**bold** `code`"])
def test_catalog_text_reaches_the_card_inert(text):
    import html

    import polars as pl

    from apfd.dataset.card import card_markdown, md_text

    cell = md_text(text)
    assert "\n" not in cell and "<" not in cell and ">" not in cell
    assert "|" not in cell.replace("\\|", "") and "](" not in cell and not cell.startswith("#")
    # what a Markdown reader shows is the text itself (backslash escapes and entities undone)
    import re
    assert html.unescape(re.sub(r"\\(.)", r"\1", cell)) == " ".join(text.split())
    videos = pl.DataFrame({"video_id": ["v"], "status": ["ok"], "title": [text], "composer": [text],
                           "licence": [text], "n_notes": [1]})
    notes = pl.DataFrame({"probs": [[0.1] * 10], "status": ["ok"]})
    card = card_markdown({"name": "1", "committed_at": "now", "notes_version": 0, "videos_version": 0}, notes, videos)
    row = next(line for line in card.splitlines() if line.startswith("| v |"))
    assert len(re.findall(r"(?<!\\)\|", row)) == 6  # five cells, none broken by the text


def test_an_inbox_name_with_two_videos_is_taken_once_at_most(tmp_path, caplog):
    from apfd.dataset.inbox import scan_inbox

    for name in ("dup.mp4", "dup.mov", "dup.mid", "solo.mp4", "solo.mid"):
        (tmp_path / name).write_bytes(b"x")
    with caplog.at_level("WARNING", logger="apfd"):
        ids = [e.video_id for e in scan_inbox(tmp_path)]
    assert ids == ["solo"]
    assert "dup has 2 videos (dup.mov, dup.mp4)" in caplog.text


@pytest.mark.parametrize("times", [("-1.0", "0.5"), ("nan", "0.5"), ("0.5", "inf"), ("0.9", "0.1")])
def test_pig_times_that_are_not_a_performances_are_one_line(times, tmp_path):
    pig = tmp_path / "bad.txt"
    pig.write_text(f"0\t{times[0]}\t{times[1]}\tC4\t64\t80\t0\n1\t1.0\t1.5\tD4\t64\t80\t0\n")
    with pytest.raises(InputError, match="times must be finite"):
        load_score(pig)


def test_predict_leaves_nothing_when_its_score_cannot_be_written(tmp_path):
    pig = tmp_path / "in.txt"
    pig.write_text("0\t0.0\t0.5\tC4\t64\t80\t0\n1\t0.5\t1.0\tD4\t64\t80\t0\n")
    out, blocked = tmp_path / "out.pig", tmp_path / "taken.musicxml"
    blocked.mkdir()  # the score's name is a folder: writing it fails
    r = subprocess.run([sys.executable, "-m", "apfd.cli", "fingering", "predict", str(pig), "--out", str(out),
                        "--musicxml", str(blocked)], capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.txt", "taken.musicxml"]  # no temporary left


@pytest.mark.parametrize("n", [0, 1, 5, 63, 64, 65, 200, 1000])
def test_a_hands_notes_are_decoded_in_parts_that_tile_it(n):
    from apfd.fingering.model import chunks

    parts = chunks(n, chunk=64, context=8)
    kept = [i for _, _, a, b in parts for i in range(a, b)]
    assert kept == list(range(n))
    for lo, hi, a, b in parts:
        assert 0 <= lo <= a <= b <= hi <= n and hi - lo <= 64


def test_predicting_in_parts_keeps_the_fingering(monkeypatch):
    """A long score decoded in parts (memory bounded) is fingered as it is whole."""
    import numpy as np

    from apfd.fingering import model as fm
    from apfd.fingering.pig import Notes

    rng = np.random.default_rng(0)
    n = 900
    onset = np.cumsum(rng.uniform(0.1, 0.3, n))
    pitch = 60 + np.cumsum(rng.choice([-2, -1, 1, 2], n)).clip(-20, 20)
    notes = Notes(onset, onset + 0.2, pitch, np.zeros(n, int), [""] * n, None)
    m = fm.default_model()
    whole = m.predict(notes)
    monkeypatch.setattr(fm, "CHUNK", 256)
    monkeypatch.setattr(fm, "CONTEXT", 64)
    parts = m.predict(notes)
    assert len(fm.chunks(n, fm.CHUNK, fm.CONTEXT)) == 8  # it was decoded in parts
    assert np.mean(np.array(whole) == np.array(parts)) >= 0.99


def test_a_deployments_paths_stay_inside_the_service_folders(tmp_path, monkeypatch):
    """``prefect deployment run -p out_dir=/any/dir`` is refused; the same path from this process (the
    command line's own flows) is the user's to choose; the file system's root never is."""
    from apfd import service_paths

    home = tmp_path / "home"
    (home / "data").mkdir(parents=True)
    monkeypatch.setenv("APFD_HOME", str(home))
    monkeypatch.setenv("APFD_ALLOWED_ROOTS", f'["{tmp_path / "media"}"]')
    outside = tmp_path / "elsewhere" / "out"
    assert service_paths.check_parameter(outside, "out_dir", remote=False) == outside  # the user's own run
    with pytest.raises(InputError, match="root"):
        service_paths.check_parameter("/", "inbox", remote=False)
    for ok in (home / "data" / "work" / "x", tmp_path / "media" / "take.mp4", home):
        assert service_paths.check_parameter(ok, "out_dir", remote=True) == ok.resolve()
    for name, bad in (("out_dir", outside), ("dataset", "/etc"), ("inbox", home / ".." / "elsewhere")):
        with pytest.raises(InputError, match=f"parameter {name}=.* outside the service's folders"):
            service_paths.check_parameter(bad, name, remote=True)
    with pytest.raises(InputError, match="empty"):
        service_paths.check_parameter("", "work", remote=True)


def test_the_extract_flow_from_a_deployment_refuses_an_out_dir_elsewhere(tmp_path, monkeypatch, prefect_harness):
    from apfd.flows.extract import extract
    from apfd.tasks import parameters

    monkeypatch.setenv("APFD_HOME", str(tmp_path / "home"))
    monkeypatch.setattr(parameters, "from_deployment", lambda: True)
    state = extract(video=tmp_path / "home" / "v.mp4", midi=tmp_path / "home" / "v.mid", out_dir=tmp_path / "any",
                    return_state=True)
    assert state.is_failed()
    with pytest.raises(InputError, match="parameter out_dir=.* outside"):
        state.result()
    assert not (tmp_path / "any").exists()


@pytest.mark.parametrize("text", ["videos:\n  - " + "[" * 20000 + "]" * 20000 + "\n",
                                  "videos: " + "{a: " * 20000 + "1" + "}" * 20000 + "\n"])
def test_a_catalog_nested_deep_is_one_line(text, tmp_path):
    from apfd.dataset.catalog import load_catalog

    path = tmp_path / "deep.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match="nests over 32 levels deep"):
        load_catalog(path)


def test_a_results_folder_whose_video_json_nests_deep_is_one_line(tmp_path, sample_dir):
    import shutil

    from apfd.results import load_results

    d = tmp_path / "r"
    d.mkdir()
    (d / "video.json").write_text("[" * 100000 + "]" * 100000)
    shutil.copy(sample_dir / "truth.parquet", d / "notes.parquet")
    with pytest.raises(InputError, match="unreadable results"):
        load_results(d)


def test_a_review_page_holds_the_least_sure_notes_up_to_its_limit():
    import pyarrow as pa

    from apfd.outputs.review import notes_to_review

    conf = [0.45, 0.1, None, 0.3, 0.2, 0.9, 0.05]
    status = ["ok", "ok", "no_hand", "ok", "ok", "ok", "ok"]
    table = pa.table({"note_index": list(range(7)), "confidence": conf, "status": status})
    assert [r["note_index"] for r in notes_to_review(table)] == [0, 1, 2, 3, 4, 6]
    assert [r["note_index"] for r in notes_to_review(table, limit=3)] == [1, 2, 6]  # least sure, in note order


def test_a_damaged_table_is_named_before_a_commit_and_left_as_it_is(tmp_path):
    from apfd.dataset import tables as ds
    from tests.test_contract import make_notes
    from tests.test_dataset import row

    root = tmp_path / "apfd"
    ds.commit_build(root, [row("a", "k1")], [make_notes(3, video_id=["a"] * 3)], {})
    data = sorted((root / "notes").glob("*.parquet"))
    assert data
    data[0].unlink()  # a data file of the current version lost
    history = (root / "notes" / "_delta_log").iterdir()
    before = sorted(p.name for p in history)
    with pytest.raises(InputError, match="notes is damaged: 1 of its data files are missing"):
        ds.commit_build(root, [row("b", "k1")], [make_notes(2, video_id=["b"] * 2)], {})
    assert sorted(p.name for p in (root / "notes" / "_delta_log").iterdir()) == before  # nothing committed


def test_forty_notes_at_one_instant_have_no_drift_to_fit():
    import numpy as np

    from apfd import align
    from apfd.assignment.assigner import AssignParams, FingerAssigner
    from apfd.midi import Notes
    from tests.helpers import scenario

    kb, lm, _, _, fps, _ = scenario(seconds=10)
    chord = Notes(np.full(40, 2.0), np.full(40, 2.5), np.arange(40, 80, dtype=np.int16), np.full(40, 80, np.int16))
    assert align.estimate_drift(FingerAssigner(lm, kb, fps, AssignParams()), chord, 0.0) is None


def test_a_signal_during_export_leaves_no_hidden_folder(tmp_path, monkeypatch):
    import os
    import signal

    from apfd import stop
    from apfd.dataset import card, tables as ds
    from tests.test_contract import make_notes
    from tests.test_dataset import row

    root = tmp_path / "apfd"
    ds.commit_build(root, [row("a", "k1")], [make_notes(3, video_id=["a"] * 3)], {})

    def killed(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # the signal arrives while the snapshot is half written

    from typer.testing import CliRunner

    from apfd.cli import app

    monkeypatch.setattr(card, "finger_chart", killed)
    stop.reset()
    try:
        r = CliRunner().invoke(app, ["export", "--out", str(tmp_path / "snapshot"), "--dataset", str(root)])
    finally:
        stop.reset()
    assert r.exit_code == 143, r.output  # stopped, in one line, not killed mid-write
    assert sorted(p.name for p in tmp_path.iterdir()) == ["apfd"]


@pytest.mark.parametrize("error", [PermissionError(13, "Permission denied"), OSError(28, "No space left on device")])
def test_a_dataset_that_cannot_be_written_is_one_line(tmp_path, monkeypatch, error):
    from apfd.dataset import tables as ds
    from tests.test_contract import make_notes
    from tests.test_dataset import row

    def refuse(*args, **kwargs):
        raise error

    monkeypatch.setattr(ds, "write_deltalake", refuse)
    with pytest.raises(InputError, match=r"cannot commit to the dataset at .*: (PermissionError|OSError)") as exc:
        ds.commit_build(tmp_path / "apfd", [row("a", "k1")], [make_notes(3, video_id=["a"] * 3)], {})
    assert "\n" not in str(exc.value)
