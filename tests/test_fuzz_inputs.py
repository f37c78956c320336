"""Property tests (hypothesis) for the reviewer's corrections and for the CLI's options (issue 33):
a right result or one error line, never a traceback, and nothing written outside the folder the
command was given. ``APFD_FUZZ_EXAMPLES`` sets the examples per property (``make fuzz``: 5000)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pyarrow as pa
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from apfd.cli import app
from apfd.contract import N_FINGERS, NOTES_SCHEMA, validate_notes
from apfd.corrections import CorrectionsError, apply_corrections, read_corrections

EXAMPLES = int(os.environ.get("APFD_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

_TMP = Path(tempfile.mkdtemp(prefix="apfd-fuzz-inputs-"))


# ------------------------------------------------------------------ corrections

_value = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=False),
                   st.text(max_size=6), st.sampled_from([0, 1, 5, 60, 127, 128, -1, 2.5, 3.0, "L", "R", "3", [], {}]))


@st.composite
def _entry(draw) -> object:
    if draw(st.integers(0, 9)) == 0:
        return draw(_value)
    entry = {"note_index": draw(st.one_of(st.integers(0, 3), _value)),
             "pitch": draw(st.one_of(st.sampled_from([60, 62, 64]), _value)),
             "onset_s": draw(st.one_of(st.sampled_from([0.5, 1.0, 1.5]), _value)),
             "hand": draw(st.one_of(st.sampled_from(["L", "R"]), _value)),
             "finger": draw(st.one_of(st.integers(1, 5), _value))}
    for key in draw(st.lists(st.sampled_from(list(entry)), max_size=2)):
        entry.pop(key, None)
    return entry


@st.composite
def _corrections_file(draw) -> bytes:
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(st.binary(max_size=300))
    if kind == 1:
        return json.dumps(draw(_value)).encode()
    doc: dict = {"corrections": draw(st.lists(_entry(), max_size=6))}
    if draw(st.booleans()):
        doc["video_id"] = draw(_value)
    text = json.dumps(doc)
    if draw(st.integers(0, 9)) == 0:  # NaN and Infinity as Python's json writes them
        text = text.replace("0.5", draw(st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999"])), 1)
    return text.encode()


def _notes() -> pa.Table:
    rows = [{"video_id": "v", "note_index": i, "pitch": p, "onset_s": t, "offset_s": t + 0.4, "video_time_s": t,
             "velocity": 80, "hand": "R", "finger": 1, "pig_finger": 1, "confidence": 0.9,
             "probs": [0.0] * 5 + [0.9, 0.1, 0.0, 0.0, 0.0], "n_frames": 5, "status": "ok"}
            for i, (p, t) in enumerate([(60, 0.5), (62, 1.0), (64, 1.5)])]
    assert len(rows[0]["probs"]) == N_FINGERS
    return validate_notes(pa.Table.from_pylist(rows, schema=NOTES_SCHEMA))


@FUZZ
@given(_corrections_file())
def test_corrections_files(data):
    path = _TMP / "corrections.json"
    path.write_bytes(data)
    try:
        _, corrections = read_corrections(path)
        merged = apply_corrections(_notes(), corrections)
    except CorrectionsError as exc:
        assert str(exc) and len(str(exc).splitlines()) == 1
        return
    human = [r for r in merged.to_pylist() if r["status"] == "human"]
    assert len(human) == len(corrections)
    for c in corrections:
        row = merged.to_pylist()[c.note_index]
        assert (row["hand"], row["finger"], row["confidence"]) == (c.hand, c.finger, 1.0)
        assert sum(row["probs"]) == pytest.approx(1.0)


# ------------------------------------------------------------------ CLI options

#: names a user could type for a file or folder: ordinary, with spaces, dots, a home, control
#: characters, empty, very long, absolute ones pointing elsewhere
_name = st.one_of(st.sampled_from(["out", "a b", "x.mp4", "x.mid", "..", "../up", "~", "~/ds", "~nosuchuser/x",
                                   "", " ", "-", "--", "a\nb", "a\x00b", "a\tb", "é", "/", "/proc/self", "x" * 300,
                                   "notes.parquet", ".hidden"]),
                  st.text(alphabet=st.characters(codec="utf-8"), min_size=1, max_size=12))
_number = st.one_of(st.sampled_from(["0", "-1", "1e308", "nan", "inf", "-inf", "0.5", "", "x", "99999999999"]),
                    st.floats().map(repr), st.integers(-10**12, 10**12).map(str))


@st.composite
def _command(draw) -> list[str]:
    """One command line: a command, its arguments and some of its options, hostile or not."""
    kind = draw(st.sampled_from(["extract", "keyboard", "eval", "remove", "predict", "versions"]))
    name = lambda: draw(_name)  # noqa: E731
    if kind == "extract":
        argv = ["extract", draw(st.sampled_from(["garbage.mp4", "missing.mp4"])) if draw(st.booleans()) else name(),
                "--midi", draw(st.sampled_from(["ok.mid"])) if draw(st.booleans()) else name(), "--out", name()]
        for opt, gen in (("--video-id", _name), ("--offset", _number), ("--frame-step", _number),
                         ("--track-every", _number)):
            if draw(st.booleans()):
                argv += [opt, draw(gen)]
    elif kind == "keyboard":
        argv = ["keyboard", draw(st.sampled_from(["still.png", "garbage.mp4"])) if draw(st.booleans()) else name()]
        if draw(st.booleans()):
            argv += ["--debug-image", name()]
    elif kind == "eval":
        argv = ["eval", name(), name()]
    elif kind == "remove":
        argv = ["remove", name(), "--dataset", name(), "--reason", draw(_name)]
    elif kind == "predict":
        argv = ["fingering", "predict", draw(st.sampled_from(["ok.mid"])) if draw(st.booleans()) else name(),
                "--out", name()]
    else:
        argv = ["versions", "--dataset", name()]
    return argv


def _inputs(root: Path) -> None:
    """The few real files a generated command may name (relative to ``root``)."""
    import cv2
    import numpy as np

    from tests.test_midi import write_midi

    write_midi(root / "ok.mid", [(60, 0.5, 1.0, 80), (64, 1.0, 1.5, 80)])
    (root / "garbage.mp4").write_bytes(np.random.default_rng(0).bytes(4000))
    cv2.imwrite(str(root / "still.png"), np.zeros((60, 80, 3), np.uint8))


#: the options that name where a command writes: what they name may lie anywhere the user says
OUTPUTS = ("--out", "--debug-image", "--dataset")


def _writes_outside(argv: list[str], root: Path) -> bool:
    """Whether an output option of ``argv`` names a place outside ``root`` (the user asked for it)."""
    named = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in OUTPUTS]
    return any(not os.path.abspath(os.path.join(root, os.path.expanduser(n))).startswith(str(root) + os.sep)
               for n in named if "\x00" not in n)


@FUZZ
@given(argv=_command())
@example(argv=["fingering", "predict", "ok.mid", "--out", ".."])  # found by this test: an internal error
@example(argv=["eval", "x" * 300, "out"])  # found by this test: "File name too long" as an internal error
def test_cli_options(argv, monkeypatch):
    """Every command line ends in success or one error line, and writes nothing outside its folder
    (unless an output option names a place outside it)."""
    outer = Path(tempfile.mkdtemp(prefix="apfd-fuzz-cli-", dir=_TMP))
    root = outer / "work"
    root.mkdir()
    _inputs(root)
    monkeypatch.chdir(root)
    monkeypatch.setenv("HOME", str(root / "home"))
    monkeypatch.setenv("APFD_ALLOWED_ROOTS", str(root))
    before_outer = set(os.listdir(outer))
    try:
        r = CliRunner().invoke(app, argv, catch_exceptions=True)
        assert r.exception is None or isinstance(r.exception, SystemExit), (argv, repr(r.exception))
        assert "Traceback" not in r.output, (argv, r.output)
        if r.exit_code != 0:
            errors = [ln for ln in r.output.splitlines() if ln.startswith("apfd: error:")]
            usage = "Usage:" in r.output  # the option parser's own message (a wrong type, a missing argument)
            assert usage or len(errors) == 1, (argv, r.output)
        if not _writes_outside(argv, root):
            assert set(os.listdir(outer)) == before_outer, (argv, set(os.listdir(outer)) - before_outer)
    finally:
        shutil.rmtree(outer, ignore_errors=True)
