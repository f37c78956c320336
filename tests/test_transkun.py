"""Transkun on the CPU: the semi-CRF against brute force, the segments as Transkun cuts them, the
pinned model, and sound with known notes (synthetic tones; Bach's rendered audio when present)."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from apfd.transcribe import transkun
from apfd.transcribe.semicrf import onset_marginals, viterbi

ROOT = Path(__file__).resolve().parents[1]
SR = transkun.SAMPLE_RATE


# --------------------------------------------------------------------------- the semi-CRF
def chains(t: int):
    """Every path over frames 0..t-1: the intervals (b, e), e > b, it takes; between them it skips."""
    def from_(j):
        if j == t - 1:
            yield []
            return
        yield from from_(j + 1)  # skip
        for e in range(j + 1, t):
            for rest in from_(e):
                yield [(j, e)] + rest
    yield from from_(0)


def landed(path, t: int) -> list[int]:
    inside = {f for b, e in path for f in range(b + 1, e)}
    return [j for j in range(t) if j not in inside]


def test_viterbi_finds_the_best_chain_and_the_marginals_match_brute_force():
    rng = np.random.default_rng(3)
    t, k = 7, 3
    score = rng.normal(0, 1.5, (k, t, t)).astype(np.float32)
    paths = viterbi(score)
    for key in range(k):
        s = score[key]

        def total(path, with_singles=True):
            return sum(s[e, b] for b, e in path) + sum(max(0.0, s[j, j]) for j in landed(path, t))

        best = max(total(p) for p in chains(t))
        got = paths[key]
        intervals = [(b, e) for b, e in got if e > b]
        singles = [j for b, e in got if e == b for j in [b]]
        assert singles == [j for j in landed(intervals, t) if s[j, j] > 0]
        assert math.isclose(total(intervals), best, rel_tol=1e-5)
        # the probability that an interval starts at b, summed over every chain and singleton choice
        weight = {tuple(p): math.exp(sum(s[e, b] for b, e in p)) * math.prod(1 + math.exp(s[j, j]) for j in landed(p, t))
                  for p in chains(t)}
        z = sum(weight.values())
        want = [sum(w for p, w in weight.items() if any(b == j for b, _ in p)) / z for j in range(t)]
        np.testing.assert_allclose(onset_marginals(score)[:, key], want, rtol=1e-4, atol=1e-7)


def test_a_forced_start_skips_what_came_before():
    score = np.full((1, 6, 6), -5.0, np.float32)
    score[0, 2, 0] = 3.0  # a note over frames 0-2
    score[0, 5, 3] = 3.0  # and one over 3-5
    assert viterbi(score) == [[(0, 2), (3, 5)]]
    assert viterbi(score, np.array([3])) == [[(3, 5)]]


# --------------------------------------------------------------------------- segments
def test_segments_are_transkun_s_cut_of_the_padded_sound():
    rng = np.random.default_rng(0)
    n = int(SR * 21.3)
    sound = rng.normal(size=n).astype(np.float32)
    cuts = [0, 1000, int(SR * 7.7), int(SR * 15), n]
    got = list(transkun.segments([sound[a:b] for a, b in zip(cuts, cuts[1:])]))
    padded = np.concatenate([np.zeros(transkun.PAD, np.float32), sound, np.zeros(transkun.PAD, np.float32)])
    want = []
    for i in range(0, len(padded), transkun.STEP):  # ModelTransformer.transcribe's loop
        piece = padded[i:i + transkun.SEGMENT]
        want.append((i / SR - transkun.PAD / SR, np.pad(piece, (0, transkun.SEGMENT - len(piece)))))
    assert len(got) == len(want)
    for (t0, a), (t1, b) in zip(got, want):
        assert t0 == pytest.approx(t1) and np.array_equal(a, b)


def test_the_continuous_bernoulli_mean_is_smooth_through_its_taylor_region():
    p = np.array([0.5 - 1.01e-3, 0.5 - 0.99e-3, 0.5, 0.5 + 0.99e-3, 0.5 + 1.01e-3, 0.8, 0.999])
    mean = transkun._bernoulli_mean(np.log(p / (1 - p)))
    assert mean[2] == pytest.approx(0.5)
    assert np.all(np.diff(mean) > 0) and abs(mean[1] - mean[0]) < 1e-3 and abs(mean[4] - mean[3]) < 1e-3
    assert mean[5] == pytest.approx(0.8 / 0.6 + 1 / (2 * np.arctanh(1 - 1.6)), rel=1e-6)


# --------------------------------------------------------------------------- the model
def test_the_model_is_pinned_and_a_changed_file_is_refused(tmp_path, monkeypatch):
    from apfd.errors import ModelError
    from apfd.transcribe import model

    t = model.TRANSKUN
    manifest = json.loads((ROOT / "models" / "transkun" / "manifest.json").read_text())
    assert manifest["source"]["package"] == "transkun" and manifest["source"]["version"] == "2.0.1"
    assert manifest["licence"] == "MIT" and manifest["trained_on"] == ["MAESTRO v3"]
    assert model.verify(t) == manifest["models"][t.onnx]["sha256"]
    copy = tmp_path / "m"
    shutil.copytree(t.directory(), copy)
    monkeypatch.setenv(t.env_var, str(copy))
    with open(copy / "transkun_heads.npz", "ab") as f:
        f.write(b"\0")
    with pytest.raises(ModelError, match="sha256"):
        model.verify(t)


def test_auto_takes_transkun_where_it_is_installed(tmp_path, monkeypatch):
    from apfd.transcribe import model

    monkeypatch.setenv("APFD_TRANSCRIBER", "auto")
    assert model.current() is model.TRANSKUN
    monkeypatch.setenv(model.TRANSKUN.env_var, str(tmp_path))  # nothing there
    assert model.current() is model.BASIC_PITCH
    monkeypatch.setenv("APFD_TRANSCRIBER", "transkun")
    assert model.current() is model.TRANSKUN and not model.available()


# --------------------------------------------------------------------------- sound with known notes
KNOWN = [(0.5, 0.4, 60), (1.0, 0.4, 62), (1.5, 0.4, 64), (2.0, 1.0, 60), (2.0, 1.0, 64), (2.0, 1.0, 67),
         (3.2, 0.35, 43), (3.6, 0.35, 45), (4.0, 0.8, 47)]


SOUNDFONT = Path("/usr/share/sounds/sf2/FluidR3_GM.sf2")


def rendered(notes: list[tuple[float, float, int]], path: Path, seconds: float) -> Path:
    """``notes`` (onset, duration, pitch) played on FluidSynth's GM piano, reverb and chorus off."""
    import pretty_midi

    if shutil.which("fluidsynth") is None or not SOUNDFONT.is_file():
        pytest.skip("needs fluidsynth and fluid-soundfont-gm (Debian packages; .ci/run installs them)")
    pm = pretty_midi.PrettyMIDI()
    piano = pretty_midi.Instrument(program=0)
    piano.notes = [pretty_midi.Note(90, p, o, o + d) for o, d, p in notes]
    piano.notes.append(pretty_midi.Note(1, 21, seconds - 0.01, seconds))  # holds the file to its length
    pm.instruments.append(piano)
    mid = path.with_suffix(".mid")
    pm.write(str(mid))
    subprocess.run(["fluidsynth", "-ni", "-q", "-R", "0", "-C", "0", "-g", "0.6", "-r", str(SR), "-F", str(path),
                    str(SOUNDFONT), str(mid)], check=True, capture_output=True)
    return path


def test_piano_notes_of_known_pitches_and_onsets_are_transcribed(tmp_path):
    from apfd.transcribe.model import TRANSKUN
    from apfd.transcribe.run import transcribe

    wav = rendered(KNOWN, tmp_path / "known.wav", 5.5)
    seen = []
    result = transcribe(wav, transcriber=TRANSKUN, progress=lambda done, total: seen.append((done, total)))
    got = sorted(zip(np.round(result.notes.onset, 3), result.notes.pitch.tolist()))
    assert len(got) == len(KNOWN), got
    for onset, _, pitch in KNOWN:  # each played note found once, within 50 ms
        assert sum(p == pitch and abs(t - onset) <= 0.05 for t, p in got) == 1, (onset, pitch, got)
    assert np.all(result.confidence >= 0.5) and np.all(result.confidence <= 1.0)
    assert np.all((result.notes.velocity >= 1) & (result.notes.velocity <= 127))
    assert result.info["transcriber"] == "transkun" and result.info["package"] == "transkun==2.0.1"
    assert result.info["licence"] == "MIT"
    assert seen and seen[-1][0] == seen[-1][1] and all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))


def test_a_stop_request_ends_the_transcription(tmp_path):
    from test_transcribe import tones, write_wav

    from apfd import stop
    from apfd.transcribe.model import TRANSKUN
    from apfd.transcribe.run import transcribe

    wav = write_wav(tmp_path / "tones.wav", tones(KNOWN, 5.5, SR), SR)
    stop.request()
    try:
        with pytest.raises(stop.Stopped):
            transcribe(wav, transcriber=TRANSKUN)
    finally:
        stop.reset()


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs the transkun-export extra (torch)")
def test_the_export_reproduces_the_committed_files_and_pytorch_s_notes():
    out = subprocess.run([sys.executable, str(ROOT / "models" / "export_transkun.py"), "--check"],
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "check ok" in out.stdout and "the same as PyTorch's" in out.stderr
