
import pytest

from apfd.dataset.catalog import load_catalog
from apfd.errors import InputError


def test_relative_paths_resolve_against_the_catalog(tmp_path):
    (tmp_path / "c.yaml").write_text("videos:\n  - {video_id: bach-1, video: v.mp4, midi: m.mid, offset: -6.0}\n")
    [entry] = load_catalog(tmp_path / "c.yaml")
    assert entry.video == str((tmp_path / "v.mp4").resolve()) and entry.offset == -6.0


def test_an_entry_without_midi_is_one_to_transcribe(tmp_path):
    (tmp_path / "c.yaml").write_text("videos:\n  - {video_id: a, video: v.mp4}\n")
    [entry] = load_catalog(tmp_path / "c.yaml")
    assert entry.midi is None and set(entry.locations()) == {"video"}


@pytest.mark.parametrize("text, message", [
    ("videos:\n  - {video_id: ../etc, video: v.mp4, midi: m.mid}\n", "video_id"),
    ("videos: [\n", "not valid YAML"),
    ("videos:\n  - {video_id: a, video: v, midi: m, shell: rm}\n", "shell"),
    ("videos:\n  - {video_id: a, video: v, midi: m}\n  - {video_id: a, video: v, midi: m}\n", "duplicate"),
])
def test_invalid_catalogs_are_one_line_errors(tmp_path, text, message):
    (tmp_path / "c.yaml").write_text(text)
    with pytest.raises(InputError, match=message) as exc:
        load_catalog(tmp_path / "c.yaml")
    assert "\n" not in str(exc.value)
