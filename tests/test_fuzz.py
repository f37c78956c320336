"""Property tests (hypothesis) for the three parsers of outside data: the MIDI reader, the
catalog and the notes contract. Only the documented error type may escape each one:
``InputError`` from ``read_midi`` and ``load_catalog``, ``ValueError`` from ``validate_notes``.

The default run is short (``APFD_FUZZ_EXAMPLES``, default 60 examples per property);
``make fuzz`` sets ``APFD_FUZZ_EXAMPLES=5000`` for a long run.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from pathlib import Path

import mido
import numpy as np
import pyarrow as pa
import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from apfd.dataset.catalog import CatalogEntry, load_catalog
from apfd.contract import DOUBTS, FINGERS, NOTES_SCHEMA, STATUSES, read_notes, validate_notes, write_notes
from apfd.errors import InputError
from apfd.midi import read_midi

EXAMPLES = int(os.environ.get("APFD_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_TMP = Path(tempfile.mkdtemp(prefix="apfd-fuzz-"))


def _write(name: str, data: bytes) -> Path:
    path = _TMP / name
    path.write_bytes(data)
    return path


# ------------------------------------------------------------------ MIDI


def check_notes(notes) -> None:
    assert len(notes) > 0
    assert np.all(np.isfinite(notes.onset)) and np.all(np.isfinite(notes.offset))
    assert np.all(notes.offset >= notes.onset)
    order = np.lexsort((notes.pitch, notes.onset))
    assert np.array_equal(order, np.arange(len(notes))), "not in onset, pitch order"
    assert notes.pitch.min() >= 0 and notes.pitch.max() <= 127
    assert notes.velocity.min() >= 0 and notes.velocity.max() <= 127


def read_or_input_error(path: Path):
    try:
        notes = read_midi(path)
    except InputError as exc:
        assert str(exc) and len(str(exc).splitlines()) == 1
        return None
    check_notes(notes)
    return notes


@FUZZ
@given(st.binary(max_size=2000))
def test_midi_random_bytes(data):
    read_or_input_error(_write("random.mid", data))


HEADER = bytes.fromhex("4d546864000000060001000101e0")  # MThd, type 1, 1 track, 480 ticks per beat


@FUZZ
@given(st.binary(max_size=600), st.integers(0, 2**32 - 1))
def test_midi_header_then_garbage(body, length):
    """A real header and a track chunk of any claimed length with random events in it."""
    read_or_input_error(_write("garbage.mid", HEADER + b"MTrk" + length.to_bytes(4, "big") + body))


_channel = st.integers(0, 15)
_message = st.one_of(
    st.builds(lambda c, n, v, t: mido.Message("note_on", channel=c, note=n, velocity=v, time=t),
              _channel, st.integers(0, 127), st.integers(0, 127), st.integers(0, 2000)),
    st.builds(lambda c, n, v, t: mido.Message("note_off", channel=c, note=n, velocity=v, time=t),
              _channel, st.integers(0, 127), st.integers(0, 127), st.integers(0, 2000)),
    st.builds(lambda c, k, v, t: mido.Message("control_change", channel=c, control=k, value=v, time=t),
              _channel, st.sampled_from([1, 7, 10, 64, 66, 67, 121, 123]), st.integers(0, 127), st.integers(0, 500)),
    st.builds(lambda c, p, t: mido.Message("program_change", channel=c, program=p, time=t),
              _channel, st.integers(0, 127), st.integers(0, 500)),
    st.builds(lambda c, p, t: mido.Message("pitchwheel", channel=c, pitch=p, time=t),
              _channel, st.integers(-8192, 8191), st.integers(0, 500)),
    st.builds(lambda tempo, t: mido.MetaMessage("set_tempo", tempo=tempo, time=t),
              st.integers(1, 16_777_215), st.integers(0, 2000)),
    st.builds(lambda n, d, t: mido.MetaMessage("time_signature", numerator=n, denominator=d, time=t),
              st.integers(1, 16), st.sampled_from([1, 2, 4, 8, 16]), st.integers(0, 500)),
    st.builds(lambda k, t: mido.MetaMessage("key_signature", key=k, time=t),
              st.sampled_from(["C", "G", "F#m", "Bb", "Ebm"]), st.integers(0, 500)),
)
_track = st.lists(_message, max_size=60)


@FUZZ
@given(st.sampled_from([0, 1]), st.lists(_track, min_size=1, max_size=4), st.integers(1, 32767))
def test_midi_structurally_valid(midi_type, tracks, ticks_per_beat):
    """Any mix of notes, controllers, programs, tempi and meta events, type 0 or 1."""
    if midi_type == 0:
        tracks = tracks[:1]
    mf = mido.MidiFile(type=midi_type, ticks_per_beat=ticks_per_beat)
    for msgs in tracks:
        mf.tracks.append(mido.MidiTrack([*msgs, mido.MetaMessage("end_of_track", time=0)]))
    buf = io.BytesIO()
    mf.save(file=buf)
    notes = read_or_input_error(_write("valid.mid", buf.getvalue()))
    played = {(m.note, m.velocity) for t in tracks for m in t
              if m.type == "note_on" and m.velocity > 0 and m.channel != 9}
    if notes is not None:
        assert set(notes.pitch.tolist()) <= {p for p, _ in played}
        assert set(notes.velocity.tolist()) <= {v for _, v in played}
        assert len(notes) <= sum(1 for t in tracks for m in t
                                 if m.type == "note_on" and m.velocity > 0 and m.channel != 9)


_note = st.tuples(st.integers(0, 127), st.floats(0, 600, allow_nan=False), st.floats(0.01, 30),
                  st.integers(1, 127))


@FUZZ
@given(st.lists(_note, min_size=1, max_size=80), st.floats(20, 300), st.sampled_from([96, 220, 480, 960]))
def test_midi_pretty_midi_round_trip(notes, bpm, resolution):
    """Notes written by pretty_midi come back, one each, in onset order (to a tick)."""
    import pretty_midi

    tick = 60.0 / (bpm * resolution)
    pm = pretty_midi.PrettyMIDI(resolution=resolution, initial_tempo=bpm)
    piano = pretty_midi.Instrument(0)
    piano.notes = [pretty_midi.Note(velocity=v, pitch=p, start=s, end=s + max(d, 3 * tick)) for p, s, d, v in notes]
    pm.instruments.append(piano)
    buf = io.BytesIO()
    pm.write(buf)
    back = read_or_input_error(_write("pm.mid", buf.getvalue()))
    # same-pitch notes that overlap are merged or cut by MIDI itself; none is invented
    assert back is not None
    assert len(back) <= len(notes)
    starts = sorted(s for _, s, _, _ in notes)
    # to a tick, plus the tempo rounded to whole microseconds per beat
    assert back.onset[0] == pytest.approx(starts[0], abs=2 * tick + 1e-5 * starts[0])


# ------------------------------------------------------------------ catalog


def load_or_input_error(text: bytes | str, roots=None):
    path = _TMP / "catalog.yaml"
    path.write_bytes(text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text)
    try:
        entries = load_catalog(path, roots=roots)
    except InputError as exc:
        assert str(exc) and "\n" not in str(exc)
        return None
    assert all(isinstance(e, CatalogEntry) for e in entries)
    assert len({e.video_id for e in entries}) == len(entries)
    return entries


@FUZZ
@given(st.text(max_size=400))
def test_catalog_random_text(text):
    load_or_input_error(text)


@FUZZ
@given(st.binary(max_size=400))
def test_catalog_random_bytes(data):
    load_or_input_error(data)


_yamlish = st.text(alphabet=st.sampled_from(list("videos:-{}[]'\",#&*!|>%@` \n\t\\/._0123456789abcXYZ\x00é")),
                   max_size=300)


@FUZZ
@given(_yamlish)
def test_catalog_yaml_punctuation(text):
    load_or_input_error(text)


_scalar = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True),
                    st.text(max_size=30))
_value = st.recursive(_scalar, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                      st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                      max_leaves=8)
_location = st.one_of(
    st.text(max_size=40),
    st.sampled_from(["a.mp4", "sub/b.mid", "../outside.mp4", "/etc/passwd", "file:///etc/hosts", "file:a.mp4",
                     "https://example.org/v.mp4", "ftp://x/y", "http://", "file://remote/x", "a\x00b", " ",
                     "https://www.youtube.com/watch?v=abc"]),
)
_entry = st.fixed_dictionaries(
    {"video_id": st.one_of(st.from_regex(r"[A-Za-z0-9._-]{1,20}", fullmatch=True), st.text(max_size=12)),
     "video": _location, "midi": _location},
    optional={"audio": _location, "offset": st.one_of(st.floats(allow_nan=True), st.integers(), st.text(max_size=5)),
              "title": _value, "licence": _scalar, "extra_field": _scalar},
)


@FUZZ
@given(st.one_of(
    st.fixed_dictionaries({"videos": st.lists(_entry, max_size=5)}),
    st.dictionaries(st.text(max_size=10), _value, max_size=3),
    _value,
))
def test_catalog_random_entries(doc):
    entries = load_or_input_error(yaml.safe_dump(doc, allow_unicode=True))
    for e in entries or []:
        for v in e.locations().values():
            assert "://" in v or Path(v).is_absolute()


# ------------------------------------------------------------------ the notes contract


def contract_rows(draw, n: int) -> dict:
    """n valid rows: a hand-seen note (ok/human) or one with no distribution."""
    cols = {name: [] for name in NOTES_SCHEMA.names}
    for i in range(n):
        status = draw(st.sampled_from(STATUSES))
        seen = status in ("ok", "human") or draw(st.booleans()) and status != "ok"
        weights = draw(st.lists(st.floats(0, 1), min_size=10, max_size=10))
        if seen and sum(weights) > 1e-3:
            probs = [float(np.float32(w / sum(weights))) for w in weights]
            best = int(np.argmax(probs))
            hand, finger = FINGERS[best][0], int(FINGERS[best][1])
            pig, conf = finger if hand == "R" else -finger, max(probs)
        else:
            probs = hand = finger = pig = conf = None
            if status in ("ok", "human"):
                status = "no_hand"
        onset = draw(st.floats(-1e6, 1e6, allow_nan=False))
        for k, v in (("video_id", draw(st.text(min_size=1, max_size=10))), ("note_index", i),
                     ("pitch", draw(st.integers(0, 127))), ("onset_s", onset),
                     ("offset_s", onset + draw(st.floats(0, 100))), ("video_time_s", draw(st.floats(allow_nan=False))),
                     ("velocity", draw(st.integers(0, 127))), ("hand", hand), ("finger", finger),
                     ("pig_finger", pig), ("confidence", conf), ("probs", probs),
                     ("n_frames", draw(st.integers(0, 32767))), ("status", status),
                     ("transcription_confidence", draw(st.one_of(st.none(), st.floats(0, 1)))),
                     ("doubts", draw(st.one_of(st.none(), st.lists(st.sampled_from(DOUBTS), unique=True))))):
            cols[k].append(v)
    order = draw(st.permutations(range(n)))
    return {k: [v[j] for j in order] for k, v in cols.items()}


@st.composite
def valid_tables(draw):
    return pa.Table.from_pydict(contract_rows(draw, draw(st.integers(0, 12))), schema=NOTES_SCHEMA)


@FUZZ
@given(valid_tables())
def test_contract_round_trip(table):
    checked = validate_notes(table)
    assert checked.schema.equals(NOTES_SCHEMA)
    path = _TMP / "notes.parquet"
    write_notes(checked, path)
    back = read_notes(path)
    assert back.schema.equals(NOTES_SCHEMA) and back.equals(checked)


_any_column = st.one_of(
    st.lists(st.none(), max_size=6),
    st.lists(st.integers(-2**40, 2**40), max_size=6),
    st.lists(st.floats(), max_size=6),
    st.lists(st.text(max_size=4), max_size=6),
    st.lists(st.booleans(), max_size=6),
    st.lists(st.one_of(st.none(), st.lists(st.floats(), max_size=12)), max_size=6),
    st.lists(st.one_of(st.none(), st.sampled_from(["L", "R", "x", "ok", "human", ""])), max_size=6),
)


@st.composite
def random_tables(draw):
    """A valid table with some columns dropped, replaced by random ones, or extra columns added."""
    good = contract_rows(draw, draw(st.integers(0, 6)))
    n = len(good["video_id"])
    cols = {}
    for name in NOTES_SCHEMA.names:
        action = draw(st.sampled_from(["keep", "keep", "keep", "drop", "random", "nulls"]))
        if action == "keep":
            cols[name] = pa.array(good[name], NOTES_SCHEMA.field(name).type)
        elif action == "nulls":
            cols[name] = pa.array([None] * n, NOTES_SCHEMA.field(name).type)
        elif action == "random":
            values = draw(_any_column)
            values = (values * (n // max(len(values), 1) + 1))[:n] if values else [None] * n
            try:
                cols[name] = pa.array(values)
            except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
                cols[name] = pa.array([str(v) for v in values])
    if draw(st.booleans()):
        cols["extra"] = pa.array(range(n))
    return pa.table(cols) if cols else pa.table({"x": pa.array([], pa.int8())})


def _wrong_type(name: str, column: pa.Array) -> pa.Table:
    t = NOTES_SCHEMA.empty_table()
    return t.set_column(t.schema.get_field_index(name), name, pa.chunked_array([column]))


@FUZZ
@given(random_tables())
# found by the long run: a column of a type the contract cannot cast to raised
# ArrowNotImplementedError / ArrowTypeError instead of ValueError
@example(_wrong_type("video_id", pa.array([], pa.list_(pa.null()))))
@example(_wrong_type("probs", pa.array([], pa.bool_())))
@example(_wrong_type("note_index", pa.array([], pa.struct([("a", pa.int8())]))))
def test_contract_only_value_error_escapes(table):
    try:
        checked = validate_notes(table)
    except ValueError as exc:
        assert str(exc)
        return
    # what passes is a contract table: schema, nullability, statuses, distributions
    assert checked.schema.equals(NOTES_SCHEMA)
    for f in NOTES_SCHEMA:
        if not f.nullable:
            assert checked.column(f.name).null_count == 0, f.name
    d = checked.to_pydict()
    assert set(d["status"]) <= set(STATUSES)
    for probs in d["probs"]:
        assert probs is None or (len(probs) == 10 and math.isclose(sum(probs), 1, abs_tol=1e-3))
    assert sorted(d["note_index"]) == list(range(checked.num_rows))
