"""The tracker's settings read from text (the experiment scripts' ``--set NAME=VALUE``)."""

import pytest

from apfd.contract import read_notes
from apfd.hands.params import TrackerParams, with_settings


def test_settings_are_read_as_their_fields_types():
    p = with_settings(TrackerParams(), ["survey_motion=99", "survey_every= 24", "sweep=on", "model_frames=notes",
                                        "glimpse=0.5", "survey_glimpse=none"])
    assert (p.survey_motion, p.survey_every, p.sweep, p.model_frames, p.glimpse, p.survey_glimpse) == \
        (99.0, 24, True, "notes", 0.5, None)
    assert isinstance(p.survey_every, int) and isinstance(p.survey_motion, float)
    assert with_settings(p, []) == p and p.tiles == TrackerParams().tiles  # the rest stays


@pytest.mark.parametrize("setting, message", [
    ("survey_motio=1", "not a tracker setting: 'survey_motio=1'"),
    ("survey_motion", "not a tracker setting"),
    ("survey_every=2.5", "survey_every wants int, not '2.5'"),
    ("fps=none", "fps wants float, not 'none'"),
    ("sweep=maybe", "sweep wants bool"),
    ("tiles=1", "tiles cannot be set"),
    ("model_frames=every", "model_frames must be one of motion, notes"),
])
def test_a_bad_setting_is_refused_in_one_line(setting, message):
    with pytest.raises(ValueError, match=message) as e:
        with_settings(TrackerParams(), [setting])
    assert "\n" not in str(e.value)


def _variant(sample_dir, *args):
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "tracker_variant.py"
    proc = subprocess.run([sys.executable, str(script), str(sample_dir / "video.mp4"), str(sample_dir / "midi.mid"),
                           "--model-frames", "notes", "--truth", str(sample_dir / "truth.parquet"), *args],
                          capture_output=True, text=True, timeout=300)
    return proc, (json.loads(proc.stdout) if proc.returncode == 0 else None)


def test_the_variant_script_runs_the_setting_it_is_given(sample_dir, tmp_path):
    """scripts/tracker_variant.py: the survey without looks between its anchors runs fewer survey
    crops than the default survey on the same video, and lists the notes unlike the default's
    (written through the notes contract); a bad setting or a missing input ends in one line."""
    _, default = _variant(sample_dir, "--out", str(tmp_path / "default"))
    _, variant = _variant(sample_dir, "--set", "survey_motion=99", "--against", str(tmp_path / "default" / "notes.parquet"))
    assert variant["settings"] == ["survey_motion=99"] and default["settings"] == []
    assert variant["survey_crops"] < default["survey_crops"]
    for report in (default, variant):
        assert report["landmark_crops"] == report["survey_crops"] + report["press_crops"]
        assert 0.0 <= report["accuracy"] <= 1.0 and report["crop_cpu_ms_one_thread"] > 0
        assert [row["stage"] for row in report["stages"]][:4] == ["transcribe", "read-inputs", "keyboard", "hands-survey"]
    proc, _ = _variant(sample_dir, "--set", "survey_every=often")
    assert proc.returncode != 0 and proc.stderr.strip() == "tracker_variant: survey_every wants int, not 'often'"
    n_notes = read_notes(tmp_path / "default" / "notes.parquet").num_rows
    assert all(0 <= i < n_notes for i in variant["differ_from_against"])
    proc, _ = _variant(sample_dir, "--against", str(tmp_path / "nowhere.parquet"))
    assert proc.returncode != 0 and proc.stderr.strip() == f"tracker_variant: not found: {tmp_path / 'nowhere.parquet'}"
    (tmp_path / "truth.parquet").write_bytes((sample_dir / "truth.parquet").read_bytes())
    proc, _ = _variant(tmp_path, "--out", str(tmp_path / "none"))  # no video.mp4 there
    assert proc.returncode != 0 and proc.stderr.strip() == f"tracker_variant: video not found: {tmp_path / 'video.mp4'}"
    assert not (tmp_path / "none").exists()
