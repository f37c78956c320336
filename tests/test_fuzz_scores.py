"""Property tests (hypothesis) for the score formats ``apfd fingering predict`` reads (PIG, MusicXML)
and for the folder settings (issue 33): a right result or one ``InputError`` / ``ConfigError`` line,
never another exception, within bounded time. ``APFD_FUZZ_EXAMPLES`` sets the examples per property
(``make fuzz``: 5000)."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from apfd.errors import ConfigError, InputError
from apfd.fingering.scores import load_score

EXAMPLES = int(os.environ.get("APFD_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
MAX_SECONDS = 20.0  # any one score, read or refused (a guard against a hang, not a speed target)

_TMP = Path(tempfile.mkdtemp(prefix="apfd-fuzz-scores-"))


def _read(name: str, data: bytes):
    path = _TMP / name
    path.write_bytes(data)
    t0 = time.perf_counter()
    try:
        score = load_score(path)
    except InputError as exc:
        assert str(exc) and len(str(exc).splitlines()) == 1
        score = None
    assert time.perf_counter() - t0 < MAX_SECONDS
    if score is not None:
        n = score.notes
        assert len(n) > 0
        assert np.all(np.isfinite(n.onset)) and np.all(n.offset >= n.onset) and np.all(n.onset >= 0)
        assert set(np.unique(n.hand).tolist()) <= {0, 1}
        assert n.pitch.min() >= 0 and n.pitch.max() <= 127
    return score


# ------------------------------------------------------------------ PIG

_time = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
                  st.sampled_from(["0", "0.5", "-1", "nan", "inf", "1e308", "", "x"]))
_pitch = st.one_of(st.sampled_from(["C4", "A#3", "Bb2", "G9", "C-1", "H2", "c4", "", "60"]), st.text(max_size=4))
_pig_line = st.tuples(st.integers(-5, 10**6).map(str), _time, _time, _pitch,
                      st.sampled_from(["64", "x", ""]), st.sampled_from(["80", ""]),
                      st.sampled_from(["0", "1", "2", "-1", "x"]),
                      st.sampled_from(["1", "-3", "2_1", "", "6", "x"]))


@FUZZ
@given(st.lists(st.tuples(_pig_line, st.integers(5, 8)), min_size=0, max_size=40), st.booleans())
def test_pig_lines(lines, header):
    text = ("//Version: PianoFingering_v170101\n" if header else "") + "".join(
        "\t".join(cols[:k]) + "\n" for cols, k in lines)
    _read("fuzz.txt", text.encode())


@FUZZ
@given(st.binary(max_size=1500))
def test_pig_random_bytes(data):
    _read("fuzz-bytes.txt", data)


# ------------------------------------------------------------------ MusicXML

_STEPS = "CDEFGAB"


@st.composite
def musicxml(draw) -> bytes:
    """A score-partwise document with random divisions, notes, chords, rests, forwards and backups,
    ties, extra nesting and numbers of every size."""
    number = st.one_of(st.integers(-10, 10**9).map(str), st.sampled_from(["0", "1.5", "nan", "1e30", "", "x"]))
    parts = []
    for p in range(draw(st.integers(1, 3))):
        measures = []
        for m in range(draw(st.integers(1, 4))):
            body = [f"<attributes><divisions>{draw(number)}</divisions></attributes>"] if draw(st.booleans()) else []
            for _ in range(draw(st.integers(0, 6))):
                kind = draw(st.sampled_from(["note", "note", "chord", "rest", "forward", "backup", "nest"]))
                dur = f"<duration>{draw(number)}</duration>"
                if kind in ("note", "chord"):
                    pitch = (f"<pitch><step>{draw(st.sampled_from(_STEPS + 'X'))}</step>"
                             f"<alter>{draw(st.sampled_from(['0', '1', '-1', '7']))}</alter>"
                             f"<octave>{draw(st.integers(-2, 12))}</octave></pitch>")
                    tie = draw(st.sampled_from(["", '<tie type="start"/>', '<tie type="stop"/>']))
                    chord = "<chord/>" if kind == "chord" else ""
                    body.append(f"<note>{chord}{pitch}{dur}{tie}<type>quarter</type></note>")
                elif kind == "rest":
                    body.append(f"<note><rest/>{dur}</note>")
                elif kind in ("forward", "backup"):
                    body.append(f"<{kind}>{dur}</{kind}>")
                else:
                    depth = draw(st.integers(1, 80))
                    body.append("<x>" * depth + "</x>" * depth)
            measures.append(f'<measure number="{m + 1}">{"".join(body)}</measure>')
        parts.append((f'<score-part id="P{p}"><part-name>p</part-name></score-part>',
                      f'<part id="P{p}">{"".join(measures)}</part>'))
    doc = ('<?xml version="1.0" encoding="UTF-8"?><score-partwise version="3.1"><part-list>'
           + "".join(a for a, _ in parts) + "</part-list>" + "".join(b for _, b in parts) + "</score-partwise>")
    return doc.encode()


@FUZZ
@given(musicxml())
def test_musicxml_documents(data):
    _read("fuzz.musicxml", data)


@FUZZ
@given(st.binary(max_size=1500))
def test_musicxml_random_bytes(data):
    _read("fuzz-bytes.musicxml", data)


# ------------------------------------------------------------------ settings

_path_text = st.one_of(st.text(max_size=40), st.sampled_from(["", " ", "~", "~/x", "~nobody/x", "~0", "/", ".", "..",
                                                               "a\nb", "\x00", "x" * 5000]))


@FUZZ
@given(st.sampled_from(["DATASET", "WORK", "INBOX", "CATALOG", "CORRECTIONS", "CACHE", "HOME", "ALLOWED_ROOTS"]),
       _path_text)
def test_folder_settings(name, value):
    from apfd.config import settings as read_settings

    if "\x00" in value:
        return  # an environment variable cannot hold NUL
    old = os.environ.get(f"APFD_{name}")
    os.environ[f"APFD_{name}"] = value
    try:
        s = read_settings()
    except ConfigError as exc:
        assert str(exc) and len(str(exc).splitlines()) == 1
    else:
        for p in (s.dataset_dir, s.work_dir, s.inbox_dir, s.catalog_file, s.corrections_dir, s.cache_dir):
            assert str(p).strip() and not str(p).startswith("~")
    finally:
        if old is None:
            os.environ.pop(f"APFD_{name}", None)
        else:
            os.environ[f"APFD_{name}"] = old


def test_the_generators_reach_both_outcomes():
    """The properties above are not vacuous: a plain score is read, a broken one refused."""
    assert _read("plain.txt", b"0\t0.0\t0.5\tC4\t64\t80\t0\n1\t0.5\t1.0\tE4\t64\t80\t1\n") is not None
    assert _read("broken.txt", b"0\tnan\t0.5\tC4\t64\t80\t0\n") is None
    xml = (b'<?xml version="1.0"?><score-partwise version="3.1"><part-list><score-part id="P1"><part-name>p'
           b'</part-name></score-part></part-list><part id="P1"><measure number="1"><attributes><divisions>1'
           b'</divisions></attributes><note><pitch><step>C</step><octave>4</octave></pitch><duration>1</duration>'
           b'<type>quarter</type></note></measure></part></score-partwise>')
    assert _read("plain.musicxml", xml) is not None
    assert _read("broken.musicxml", xml.replace(b"<duration>1", b"<duration>99999999")) is None
    with pytest.raises(InputError):
        load_score(_TMP / "missing.txt")
