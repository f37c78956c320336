"""predict --svg / --title (issue 32): an engraved score with the title, key and bars from the notes."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from apfd.fingering.cli import app
from apfd.fingering.pedagogy import scale_passage
from apfd.fingering.pig import format_pig

runner = CliRunner()


def _d_major(tmp_path):
    p = scale_passage(62, False, 0, 2, step=0.15)  # D major: F# and C#
    src = tmp_path / "d_major_scale.txt"
    src.write_text(format_pig(p.notes(), [1] * len(p.pitch)))
    return src


def test_predict_svg_only_leaves_the_picture_and_no_score(tmp_path):
    pytest.importorskip("verovio")
    src = _d_major(tmp_path)
    res = runner.invoke(app, ["predict", str(src), "--out", str(tmp_path / "o.txt"), "--svg", str(tmp_path / "o.svg"),
                              "--title", "D major, two octaves"])
    assert res.exit_code == 0, res.output
    svg = (tmp_path / "o.svg").read_text()
    assert "<svg" in svg and "D major, two octaves" in svg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d_major_scale.txt", "o.svg", "o.txt"]


def test_the_score_has_the_key_bars_and_the_file_name_as_title(tmp_path):
    import music21

    src = _d_major(tmp_path)
    xml = tmp_path / "o.musicxml"
    res = runner.invoke(app, ["predict", str(src), "--out", str(tmp_path / "o.txt"), "--musicxml", str(xml)])
    assert res.exit_code == 0, res.output
    score = music21.converter.parse(str(xml))
    assert score.metadata.bestTitle == "d major scale"
    part = score.parts[0]
    assert part.recurse().getElementsByClass("KeySignature").first().sharps == 2
    names = {n.name for n in part.recurse().notes}
    assert {"F#", "C#"} <= names and not names & {"G-", "D-"}
    bars = part.getElementsByClass("Measure")
    assert len(bars) == 2 and all(m.duration.quarterLength == 4.0 for m in bars)  # 29 sixteenths + rest
