import pyarrow as pa
import pytest

from apfd.contract import NOTES_SCHEMA, read_notes, validate_notes, write_notes


def make_notes(n=3, **overrides):
    probs = [[0.0] * 5 + [1.0, 0, 0, 0, 0]] * n
    d = {"video_id": ["v"] * n, "note_index": list(range(n)), "pitch": [60] * n, "onset_s": [0.5] * n,
         "offset_s": [1.0] * n, "video_time_s": [1.5] * n, "velocity": [80] * n, "hand": ["R"] * n,
         "finger": [1] * n, "pig_finger": [1] * n, "confidence": [1.0] * n, "probs": probs,
         "n_frames": [3] * n, "status": ["ok"] * n, "transcription_confidence": [None] * n,
         "doubts": [[]] * n}
    d.update(overrides)
    return pa.Table.from_pydict(d, schema=NOTES_SCHEMA)


def test_round_trip_keeps_schema(tmp_path):
    t = make_notes()
    write_notes(t, tmp_path / "notes.parquet")
    back = read_notes(tmp_path / "notes.parquet")
    assert back.schema.equals(NOTES_SCHEMA)
    assert back.num_rows == 3
    assert not list(tmp_path.glob(".notes.parquet.*"))  # no temporary left behind


@pytest.mark.parametrize("override, message", [
    ({"pig_finger": [-1, 1, 1]}, "pig_finger"),
    ({"status": ["ok", "weird", "ok"]}, "status"),
    ({"probs": [[0.5] * 10] * 3}, "distribution"),
    ({"note_index": [0, 0, 1]}, "note_index"),
    ({"hand": ["X", "R", "R"]}, "hand/finger"),
])
def test_invariants_are_enforced(override, message):
    with pytest.raises(ValueError, match=message):
        validate_notes(make_notes(**override))


def test_null_probs_row_must_have_no_finger():
    t = make_notes(1, probs=[None], hand=[None], finger=[None], pig_finger=[None], confidence=[None],
                   status=["no_hand"])
    assert validate_notes(t).num_rows == 1
    bad = make_notes(1, probs=[None], status=["no_hand"])
    with pytest.raises(ValueError):
        validate_notes(bad)


def test_failed_write_leaves_no_file(tmp_path):
    with pytest.raises(ValueError):
        write_notes(make_notes(pig_finger=[5, 5, 5]), tmp_path / "notes.parquet")
    assert list(tmp_path.iterdir()) == []
