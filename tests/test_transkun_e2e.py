"""Transkun end to end: Bach's rendered audio against its MIDI, and a synthetic performance's piano
sound through `apfd extract --audio` (a file of their own, so the test workers share the load)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_transkun import SR, rendered

@pytest.mark.shared
def test_bach_audio_is_transcribed_to_its_midi(shared_data, tmp_path):
    """The first 16 s of Bach's audio.mp3 (rendered from its MIDI) against the MIDI: onset F1 0.992
    on the whole file when written (scripts/transcription_eval.py)."""
    import mir_eval

    from test_transcribe import write_wav

    from apfd.midi import read_midi
    from apfd.transcribe.audio import load
    from apfd.transcribe.model import TRANSKUN
    from apfd.transcribe.run import transcribe

    bach = shared_data / "pianoray-bach"
    if not (bach / "audio.mp3").is_file():
        pytest.skip("pianoray-bach/audio.mp3 not found")
    span = 16.0
    wav = write_wav(tmp_path / "bach16.wav", load(bach / "audio.mp3", sr=SR)[:int(span * SR)], SR)
    ref, est = read_midi(bach / "midi.mid"), transcribe(wav, transcriber=TRANSKUN).notes
    keep = ref.onset < span - 0.5
    p, r, f, _ = mir_eval.transcription.precision_recall_f1_overlap(
        np.c_[ref.onset[keep], ref.onset[keep] + 0.1], mir_eval.util.midi_to_hz(ref.pitch[keep].astype(float)),
        np.c_[est.onset, est.onset + 0.1], mir_eval.util.midi_to_hz(est.pitch.astype(float)),
        onset_tolerance=0.05, offset_ratio=None)
    assert f >= 0.95 and r >= 0.97, (p, r, f)



@pytest.mark.slow
def test_extract_without_midi_transcribes_piano_sound(tmp_path, monkeypatch):
    """A synthetic performance's MIDI played on FluidSynth's piano, on the video's clock, given as
    ``--audio``: the default transcriber finds the notes and the fingering follows."""
    from typer.testing import CliRunner

    from apfd.cli import app
    from apfd.contract import read_notes, read_video_meta
    from apfd.midi import read_midi
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample

    monkeypatch.setenv("APFD_TRANSCRIBER", "auto")
    sample = tmp_path / "sample"
    render_sample(sample, seed=5, seconds=6.0, options=RenderOptions(width=640, height=360))
    truth = json.loads((sample / "meta.json").read_text())
    offset = truth["midi_to_video_offset_s"]
    midi = read_midi(sample / "midi.mid")
    played = [(float(on + offset), float(off - on), int(p)) for on, off, p in zip(midi.onset, midi.offset, midi.pitch)]
    wav = rendered(played, tmp_path / "piano.wav", 6.0)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["extract", str(sample / "video.mp4"), "--audio", str(wav), "--out", str(out)])
    assert r.exit_code == 0, r.output
    meta = read_video_meta(out / "video.json")
    assert meta.midi_source == "transcribed" and meta.transcription["transcriber"] == "transkun"
    assert abs(meta.midi_to_video_offset_s) <= 2.0 / meta.fps
    notes = read_notes(out / "notes.parquet")
    onset = np.array(notes.column("onset_s").to_pylist())
    pitch = np.array(notes.column("pitch").to_pylist())
    found = sum(bool(np.any((pitch == p) & (np.abs(onset - t) <= 0.05))) for t, _, p in played)
    assert found >= len(played) - 1 and notes.num_rows <= len(played) + 1, (found, notes.num_rows, len(played))
    r = CliRunner().invoke(app, ["eval", str(out / "notes.parquet"), str(sample / "truth.parquet"),
                                 "--truth-offset", str(offset), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["table"][0]["f1"] >= 0.9, r.output
