import pretty_midi
import pytest

from apfd.errors import InputError
from apfd.midi import read_midi


def write_midi(path, notes, drums=()):
    pm = pretty_midi.PrettyMIDI()
    piano = pretty_midi.Instrument(0)
    piano.notes = [pretty_midi.Note(velocity=v, pitch=p, start=s, end=e) for p, s, e, v in notes]
    pm.instruments.append(piano)
    if drums:
        kit = pretty_midi.Instrument(0, is_drum=True)
        kit.notes = [pretty_midi.Note(velocity=90, pitch=p, start=s, end=s + 0.1) for p, s in drums]
        pm.instruments.append(kit)
    pm.write(str(path))
    return path


def test_notes_in_onset_then_pitch_order_without_drums(tmp_path):
    path = write_midi(tmp_path / "a.mid", [(64, 1.0, 1.5, 70), (60, 1.0, 2.0, 80), (62, 0.5, 0.9, 90)],
                      drums=[(36, 0.1)])
    notes = read_midi(path)
    assert notes.pitch.tolist() == [62, 60, 64]
    assert notes.onset.tolist() == pytest.approx([0.5, 1.0, 1.0])
    assert notes.velocity.tolist() == [90, 80, 70]
    assert notes.pitch_range == (60, 64)


@pytest.mark.parametrize("content, message", [
    (b"not a midi file at all", "not a readable MIDI"),
    (b"", "empty"),
])
def test_bad_files_give_one_line_errors(tmp_path, content, message):
    path = tmp_path / "bad.mid"
    path.write_bytes(content)
    with pytest.raises(InputError, match=message):
        read_midi(path)


def test_midi_without_notes_and_drums_only(tmp_path):
    with pytest.raises(InputError, match="no \\(non-drum\\) notes"):
        read_midi(write_midi(tmp_path / "drums.mid", [], drums=[(36, 0.0), (38, 0.5)]))
    with pytest.raises(InputError, match="not found"):
        read_midi(tmp_path / "missing.mid")
