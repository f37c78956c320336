"""The transcription stage: windows, decoding, the model's pin, and audio with known notes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from apfd.transcribe import windows
from apfd.transcribe.decode import DecodeParams, SegmentDecoder, decode_notes, drop_overtones

SR = 22050
ROOT = Path(__file__).resolve().parents[1]


def tones(notes: list[tuple[float, float, int]], seconds: float, sr: int = SR) -> np.ndarray:
    """Piano-like tones (a few decaying partials) for (onset, duration, pitch)."""
    y = np.zeros(int(seconds * sr), np.float32)
    for onset, dur, pitch in notes:
        i0, m = int(onset * sr), int(dur * sr)
        t = np.arange(m) / sr
        f = 440.0 * 2 ** ((pitch - 69) / 12)
        env = np.exp(-t / 0.5) * np.minimum(1.0, t / 0.003)
        tone = sum(a * np.sin(2 * np.pi * k * f * t) for k, a in ((1, 1.0), (2, 0.4), (3, 0.2)))
        y[i0:i0 + m] += (0.2 * env * tone).astype(np.float32)
    return y


def write_wav(path: Path, y: np.ndarray, sr: int = SR) -> Path:
    import soundfile as sf

    sf.write(str(path), y, sr)
    return path


# --------------------------------------------------------------------------- windows
def test_windows_follow_basic_pitch_and_times_are_the_kept_frames():
    n = SR * 5 + 123
    blocks = [np.ones(n // 3, np.float32), np.ones(n - n // 3, np.float32)]
    got = list(windows.iter_windows(blocks))
    padded = np.concatenate([np.zeros(windows.OVERLAP // 2, np.float32), np.ones(n, np.float32)])
    want = [np.pad(padded[i:i + windows.WINDOW], (0, max(0, windows.WINDOW - len(padded[i:i + windows.WINDOW]))))
            for i in range(0, len(padded), windows.HOP)]  # basic-pitch's window_audio_file
    assert len(got) == len(want) == windows.n_windows(n)
    assert all(np.array_equal(a, b) for a, b in zip(got, want))
    # frame j of window w starts at w * HOP + r * 256 of the audio
    assert windows.frame_times(0) == 0.0
    assert windows.frame_times(windows.KEPT) == pytest.approx(windows.HOP / SR)
    assert windows.frame_times(3) == pytest.approx(3 * 256 / SR)
    assert windows.n_frames(n) <= windows.KEPT * len(got)


# --------------------------------------------------------------------------- decoding
def posterior(n_frames: int, notes: list[tuple[int, int, int]], level: float = 0.9):
    frames = np.zeros((n_frames, 88), np.float32)
    onsets = np.zeros((n_frames, 88), np.float32)
    for start, end, pitch in notes:
        frames[start:end, pitch - 21] = level
        onsets[start, pitch - 21] = 0.95
    return frames, onsets


def test_decoding_finds_the_notes_of_clean_posteriors():
    truth = [(10, 40, 60), (20, 60, 64), (50, 90, 67), (100, 130, 60)]
    frames, onsets = posterior(200, truth)
    got = sorted((s, p) for s, e, p, a in decode_notes(frames, onsets))
    assert got == sorted((s, p) for s, e, p in truth)
    # basic-pitch's own defaults drop notes of 11 frames or fewer; the piano defaults keep 6 frames
    short, short_on = posterior(60, [(10, 16, 72)])
    assert [n[2] for n in decode_notes(short, short_on)] == [72]
    assert decode_notes(short, short_on, DecodeParams.basic_pitch()) == []


def test_an_overtone_below_a_surer_note_is_dropped_a_real_octave_is_kept():
    frames, onsets = posterior(80, [(10, 50, 48), (10, 50, 60)])
    raw = decode_notes(frames, onsets)
    assert len(drop_overtones(raw, onsets, 0.9)) == 2  # both sure: an octave played
    onsets[10, 60 - 21] = 0.62  # the upper one unsure: the lower one's overtone
    assert [n[2] for n in drop_overtones(decode_notes(frames, onsets), onsets, 0.9)] == [48]


def test_segments_decode_as_one_piece_does():
    rng = np.random.default_rng(0)
    truth = [(int(s), int(s) + int(rng.integers(8, 60)), int(rng.integers(40, 80))) for s in np.arange(5, 2900, 23)]
    frames, onsets = posterior(3000, truth)
    whole = sorted((s, p) for s, _, p, _ in decode_notes(frames, onsets))
    dec = SegmentDecoder(core=500, left=80, right=120)
    found = []
    for lo in range(0, 3000, 137):  # fed in odd-sized pieces
        found += dec.feed(frames[lo:lo + 137], onsets[lo:lo + 137])
    found += dec.finish()
    assert sorted((n.start, n.pitch) for n in found) == whole
    assert all(0.9 <= n.confidence <= 1.0 for n in found)


# --------------------------------------------------------------------------- the model
def test_the_model_is_pinned_and_a_changed_file_is_refused(tmp_path, monkeypatch):
    from apfd.errors import ModelError
    from apfd.transcribe import model

    manifest = json.loads((ROOT / "models" / "transcription" / "manifest.json").read_text())
    assert manifest["source"] == {"package": "basic-pitch", "version": "0.4.0",
                                  "wheel": "basic_pitch-0.4.0-py2.py3-none-any.whl",
                                  "wheel_sha256": "738adb503aae7fdfc7d1e1511aa0ce35052315f260a19531ef4c356708425db0"}
    assert manifest["licence"] == "Apache-2.0" and "MAESTRO" in manifest["trained_on"]
    t = model.BASIC_PITCH
    assert model.current() is t  # the tests' setting (APFD_TRANSCRIBER, tests/conftest.py)
    assert model.verify() == manifest["models"][t.onnx]["sha256"]
    copy = tmp_path / "m"
    shutil.copytree(t.directory(), copy)
    monkeypatch.setenv(t.env_var, str(copy))
    with open(copy / t.onnx, "ab") as f:
        f.write(b"\0")
    with pytest.raises(ModelError, match="sha256"):
        model.verify()
    (copy / t.onnx).unlink()
    assert not model.available()


# --------------------------------------------------------------------------- audio with known notes
# a scale of single notes (each ends before the next), a triad, and low notes
KNOWN = [(0.5, 0.4, 60), (1.0, 0.4, 62), (1.5, 0.4, 64), (2.0, 1.0, 60), (2.0, 1.0, 64), (2.0, 1.0, 67),
         (3.2, 0.35, 43), (3.6, 0.35, 45), (4.0, 0.8, 47)]


def test_tones_of_known_pitches_and_onsets_are_transcribed(tmp_path):
    from apfd.transcribe.run import transcribe

    wav = write_wav(tmp_path / "tones.wav", tones(KNOWN, 5.5))
    seen = []
    result = transcribe(wav, progress=lambda done, total: seen.append((done, total)))
    sure = result.confidence >= 0.5  # a low note's partial may pass as a key of its own, marked unsure
    assert sure.sum() >= len(result) - 1
    got = sorted(zip(np.round(result.notes.onset[sure], 3), result.notes.pitch[sure].tolist()))
    assert len(got) == len(KNOWN), got
    for (onset, pitch, _), (t, p) in zip(sorted((o, p, d) for o, d, p in KNOWN), got):
        assert p == pitch and abs(t - onset) <= 0.05, got
    assert np.all((result.confidence >= 0.0) & (result.confidence <= 1.0))
    assert np.all((result.notes.velocity >= 1) & (result.notes.velocity <= 127))
    assert result.info["sha256"] and result.info["package"] == "basic-pitch==0.4.0"
    assert seen and seen[-1][0] == seen[-1][1] and all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))


def test_a_stop_request_ends_the_transcription_and_silence_has_no_notes(tmp_path):
    from apfd import stop
    from apfd.transcribe.run import transcribe

    wav = write_wav(tmp_path / "tones.wav", tones(KNOWN, 5.5))
    stop.request()
    try:
        with pytest.raises(stop.Stopped):
            transcribe(wav)
    finally:
        stop.reset()
    assert len(transcribe(write_wav(tmp_path / "silence.wav", np.zeros(SR * 3, np.float32)))) == 0


def test_no_sound_track_is_a_one_line_error(tmp_path):
    from typer.testing import CliRunner

    from apfd.cli import app
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample

    render_sample(tmp_path / "mute", seed=3, seconds=2.0, options=RenderOptions(width=320, height=180))
    r = CliRunner().invoke(app, ["extract", str(tmp_path / "mute" / "video.mp4"), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2
    assert "no sound track to transcribe" in r.output and len(r.output.strip().splitlines()) == 1


# --------------------------------------------------------------------------- the contract
def test_old_files_read_as_recorded_midi(tmp_path):
    import pyarrow as pa

    from apfd.contract import NOTES_SCHEMA, VideoMeta, validate_notes

    old = pa.table({f.name: pa.array([], f.type) for f in NOTES_SCHEMA if f.name != "transcription_confidence"})
    assert validate_notes(old).column_names == NOTES_SCHEMA.names
    meta = VideoMeta.model_validate({
        "video_id": "v", "fps": 25, "n_frames": 1, "width": 2, "height": 2, "midi_to_video_offset_s": 0,
        "alignment_method": "given", "keyboard": {"corners": [[0, 0], [1, 0], [1, 1], [0, 1]], "n_keys": 88,
                                                   "lowest_pitch": 21},
        "n_notes": 0, "piece_confidence": 1, "mean_log_confidence": 0, "models": {}, "timings_s": {}})
    assert meta.midi_source == "recorded" and meta.transcription is None


def test_transcription_confidence_multiplies_the_finger_confidence():
    import pyarrow as pa

    from apfd.pipeline.stages import with_transcription_confidence

    table = pa.table({"confidence": pa.array([0.8, None], pa.float32())})
    out = with_transcription_confidence(table, np.array([0.5, 0.9]))
    assert out.column("confidence").to_pylist()[0] == pytest.approx(0.4)
    assert out.column("confidence").to_pylist()[1] is None
    assert out.column("transcription_confidence").to_pylist() == pytest.approx([0.5, 0.9])


# --------------------------------------------------------------------------- the pipeline, the dataset
@pytest.fixture(scope="module")
def sounding_sample(tmp_path_factory) -> Path:
    """A short synthetic performance with its sound track (a decaying tone per note), no MIDI used."""
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample

    out = tmp_path_factory.mktemp("sounding") / "sounding-5"
    render_sample(out, seed=5, seconds=8.0, options=RenderOptions(width=640, height=360, audio=True))
    return out


@pytest.mark.slow
def test_extract_without_midi_transcribes_the_sound(sounding_sample, tmp_path):
    from typer.testing import CliRunner

    from apfd.cli import app
    from apfd.contract import read_notes, read_video_meta
    from apfd.midi import read_midi

    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["extract", str(sounding_sample / "video.mp4"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    meta = read_video_meta(out / "video.json")
    truth = json.loads((sounding_sample / "meta.json").read_text())
    assert meta.midi_source == "transcribed" and meta.alignment_method == "audio_clock"
    assert meta.transcription["package"] == "basic-pitch==0.4.0"
    assert abs(meta.midi_to_video_offset_s) <= 2.0 / meta.fps  # the sound's own clock
    notes = read_notes(out / "notes.parquet")
    conf = np.array(notes.column("transcription_confidence").to_pylist(), float)
    assert np.all((conf >= 0) & (conf <= 1))
    # the recorded MIDI, on the video's clock, against the transcription (onsets within 50 ms)
    midi = read_midi(sounding_sample / "midi.mid")
    onset = np.array(notes.column("onset_s").to_pylist())
    pitch = np.array(notes.column("pitch").to_pylist())
    found = sum(bool(np.any((pitch == p) & (np.abs(onset - (t + truth["midi_to_video_offset_s"])) <= 0.05)))
                for t, p in zip(midi.onset, midi.pitch))
    assert found >= 0.8 * len(midi), (found, len(midi))  # 18 of 21 found when written
    r = CliRunner().invoke(app, ["eval", str(out / "notes.parquet"), str(sounding_sample / "truth.parquet"),
                                 "--truth-offset", str(truth["midi_to_video_offset_s"]), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["table"][0]["f1"] >= 0.8, r.output  # 0.845 when written (18 of 21 notes found)
    r = CliRunner().invoke(app, ["export-midi", str(out), "--out", str(tmp_path / "t.mid")])
    assert r.exit_code == 0, r.output
    assert len(read_midi(tmp_path / "t.mid")) == notes.num_rows


def test_inbox_and_catalog_entries_without_midi(sounding_sample, tmp_path, monkeypatch):
    from apfd.dataset.catalog import CatalogEntry
    from apfd.dataset.inbox import scan_inbox
    from apfd.dataset.plan import check_transcription, extract_key
    from apfd.errors import InputError
    from apfd.pipeline.params import PipelineParams

    inbox = tmp_path / "inbox"
    inbox.mkdir()
    shutil.copy(sounding_sample / "video.mp4", inbox / "recital.mp4")
    assert scan_inbox(inbox, transcribe=False) == []  # waits for its MIDI
    (entry,) = scan_inbox(inbox, transcribe=True)
    assert entry.video_id == "recital" and entry.midi is None and "midi" not in entry.locations()
    files = {"video": inbox / "recital.mp4"}
    key = extract_key(files, entry, PipelineParams(), None)
    with_midi = CatalogEntry(video_id="recital", video=str(files["video"]), midi=str(sounding_sample / "midi.mid"))
    assert key != extract_key({**files, "midi": sounding_sample / "midi.mid"}, with_midi, PipelineParams(), None)
    monkeypatch.setenv("APFD_TRANSCRIBE", "false")
    with pytest.raises(InputError, match="transcription is off"):
        check_transcription(entry)
    monkeypatch.setenv("APFD_TRANSCRIBE", "true")
    check_transcription(entry)


def test_a_dataset_written_before_the_new_columns_gains_them(tmp_path):
    import polars as pl
    import pyarrow as pa
    from deltalake import write_deltalake

    from apfd.contract import NOTES_SCHEMA, VIDEOS_SCHEMA
    from apfd.dataset import tables as ds

    def notes(vid, n, tc=None):
        return pa.table({"video_id": [vid] * n, "note_index": pa.array(range(n), pa.int32()),
                         "pitch": pa.array([60] * n, pa.int16()), "onset_s": [0.1 * i for i in range(n)],
                         "offset_s": [0.1 * i + 0.05 for i in range(n)], "video_time_s": [0.1 * i for i in range(n)],
                         "velocity": pa.array([64] * n, pa.int16()), "hand": [None] * n,
                         "finger": pa.array([None] * n, pa.int8()), "pig_finger": pa.array([None] * n, pa.int8()),
                         "confidence": pa.array([None] * n, pa.float32()), "probs": [None] * n,
                         "n_frames": pa.array([0] * n, pa.int16()), "status": ["no_hand"] * n,
                         "transcription_confidence": pa.array([tc] * n, pa.float32()),
                         "doubts": pa.nulls(n, NOTES_SCHEMA.field("doubts").type)}, schema=NOTES_SCHEMA)

    old_notes = ds.to_delta_notes(notes("old", 2)).drop_columns(["transcription_confidence", "doubts"])
    old_row = {name: None for name in VIDEOS_SCHEMA.names if name != "midi_source"}
    old_row.update(video_id="old", status="ok", extract_key="k0", n_notes=2)
    write_deltalake(str(ds.notes_path(tmp_path)), old_notes, mode="append")
    write_deltalake(str(ds.videos_path(tmp_path)),
                    pa.Table.from_pylist([old_row], schema=pa.schema([f for f in VIDEOS_SCHEMA if f.name != "midi_source"])),
                    mode="append")
    row = {name: None for name in VIDEOS_SCHEMA.names}
    row.update(video_id="new", status="ok", extract_key="k1", n_notes=3, midi_source="transcribed")
    assert ds.commit_build(tmp_path, [row], [notes("new", 3, 0.75)], {}, version_name="v1") == "v1"
    n = pl.read_delta(str(ds.notes_path(tmp_path))).sort("video_id", "note_index")
    v = pl.read_delta(str(ds.videos_path(tmp_path))).sort("video_id")
    assert n.filter(pl.col("video_id") == "old")["transcription_confidence"].null_count() == 2
    assert n.filter(pl.col("video_id") == "new")["transcription_confidence"].to_list() == [0.75] * 3
    assert n.filter(pl.col("video_id") == "old")["doubts"].null_count() == 2
    assert v["midi_source"].to_list() == ["transcribed", None]  # new, old


@pytest.mark.shared
def test_bach_audio_is_transcribed_to_its_midi(shared_data):
    """Bach's audio.mp3 (rendered from its MIDI) against the MIDI with basic-pitch: onset F1 0.794
    when written (scripts/transcription_eval.py), nearly every played note found (Transkun's test:
    tests/test_transkun.py)."""
    import mir_eval

    from apfd.midi import read_midi
    from apfd.transcribe.run import transcribe

    bach = shared_data / "pianoray-bach"
    if not (bach / "audio.mp3").is_file():
        pytest.skip("pianoray-bach/audio.mp3 not found")
    ref, result = read_midi(bach / "midi.mid"), transcribe(bach / "audio.mp3")
    est = result.notes
    p, r, f, _ = mir_eval.transcription.precision_recall_f1_overlap(
        np.c_[ref.onset, ref.onset + 0.1], mir_eval.util.midi_to_hz(ref.pitch.astype(float)),
        np.c_[est.onset, est.onset + 0.1], mir_eval.util.midi_to_hz(est.pitch.astype(float)),
        onset_tolerance=0.05, offset_ratio=None)
    assert r >= 0.97 and f >= 0.75, (p, r, f)
