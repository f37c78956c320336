#!/usr/bin/env python
"""Note-onset F1 of the transcription (mir_eval, 50 ms, pitch exact, offsets ignored) and its CPU time.

    .venv/bin/python scripts/transcription_eval.py                  # Bach's audio.mp3 + PIG 001-012, clean and noisy
    .venv/bin/python scripts/transcription_eval.py --pieces 30 --json out.json

Sets:
- ``bach``: ``../shared/data/pianoray-bach/audio.mp3`` (rendered from its MIDI by the recording's
  author; audio time ~= MIDI time + 0.05 s, meta.json) against ``midi.mid``; the constant shift
  is fitted (median onset difference of the matched notes, within +-0.1 s) and reported.
- ``pig``: the first annotator's file of PIG pieces 001.. (the test pieces: 001-030 are the ones
  with several annotators) rendered to 44100 Hz with FluidSynth and the GM soundfont
  (``FluidR3_GM.sf2``), reverb and chorus off ("clean"), then "noisy": the clean render convolved
  with an exponentially decaying noise room response (RT60 0.8 s, 30 % wet) plus white noise
  at 20 dB SNR (seeded).

FluidSynth and the soundfont are Debian packages: ``apt-get install fluidsynth fluid-soundfont-gm``
(the script says so and skips the PIG set when they are missing). CPU time is the process's
(user + system) over the transcription only, per minute of audio, with onnxruntime on 2 threads.
The transcriber is the one in use (``APFD_TRANSCRIBER``: Transkun where installed; ``basic-pitch``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOUNDFONTS = (Path("/usr/share/sounds/sf2/FluidR3_GM.sf2"), Path("/usr/share/sounds/sf2/default-GM.sf2"))
SR = 44100  # the render; each transcriber resamples to its own rate


def shared() -> Path:
    from apfd.config import settings

    return settings().shared_data_dir


def onset_scores(ref_on, ref_pitch, est_on, est_pitch, shift: float = 0.0) -> dict:
    import mir_eval

    def intervals(on):
        return np.c_[on, on + 0.1]  # offsets are ignored (offset_ratio=None)

    p, r, f, _ = mir_eval.transcription.precision_recall_f1_overlap(
        intervals(np.asarray(ref_on, float)), mir_eval.util.midi_to_hz(np.asarray(ref_pitch, float)),
        intervals(np.asarray(est_on, float) - shift), mir_eval.util.midi_to_hz(np.asarray(est_pitch, float)),
        onset_tolerance=0.05, offset_ratio=None)
    return {"precision": round(float(p), 4), "recall": round(float(r), 4), "f1": round(float(f), 4)}


def fitted_shift(ref_on, ref_pitch, est_on, est_pitch, radius: float = 0.1) -> float:
    """The median onset difference (estimate - reference) of same-pitch pairs within ``radius``."""
    diffs = []
    order = np.argsort(est_on)
    est_on, est_pitch = np.asarray(est_on)[order], np.asarray(est_pitch)[order]
    for t, p in zip(ref_on, ref_pitch):
        lo, hi = np.searchsorted(est_on, [t - radius, t + radius])
        cand = [est_on[k] - t for k in range(lo, hi) if est_pitch[k] == p]
        if cand:
            diffs.append(min(cand, key=abs))
    return float(np.median(diffs)) if diffs else 0.0


def timed_transcribe(path: Path):
    from apfd.transcribe.run import transcribe

    c0, t0 = time.process_time(), time.perf_counter()
    result = transcribe(path)
    return result, time.process_time() - c0, time.perf_counter() - t0


#: another transcriber to compare, run as ``BIN AUDIO OUT.mid`` (``--compare``), e.g. transkun's CLI
COMPARE: list[str] = []


def timed_external(audio: Path):
    """The ``COMPARE`` command's notes of ``audio``, its children's CPU seconds and wall seconds."""
    import resource

    from apfd.midi import read_midi
    from apfd.transcribe.audio import duration_s

    out = audio.with_suffix(".compare.mid")
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([*COMPARE, str(audio), str(out)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    result = SimpleNamespace(notes=read_midi(out), duration_s=duration_s(audio) or 0.0)  # what score_file reads
    return result, cpu, time.perf_counter() - t0


def score_file(name: str, audio: Path, ref_on, ref_pitch, fit_shift: bool) -> dict:
    result, cpu, wall = timed_external(audio) if COMPARE else timed_transcribe(audio)
    n = result.notes
    shift = fitted_shift(ref_on, ref_pitch, n.onset, n.pitch) if fit_shift else 0.0
    minutes = result.duration_s / 60
    row = {"name": name, "n_ref": int(len(ref_on)), "n_est": int(len(n)), "shift_s": round(shift, 4),
           **onset_scores(ref_on, ref_pitch, n.onset, n.pitch, shift),
           "duration_s": round(result.duration_s, 2), "cpu_s": round(cpu, 2), "wall_s": round(wall, 2),
           "cpu_s_per_audio_min": round(cpu / minutes, 2) if minutes else None}
    print(json.dumps(row), flush=True)
    return row


# --------------------------------------------------------------------------- PIG renders
def pig_notes(path: Path):
    import pretty_midi

    on, off, pitch, vel = [], [], [], []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        cols = line.split("\t") if "\t" in line else line.split()
        if line.startswith("//") or len(cols) < 8:
            continue
        on.append(float(cols[1]))
        off.append(float(cols[2]))
        pitch.append(pretty_midi.note_name_to_number(cols[3]))
        vel.append(int(cols[4]) if cols[4].isdigit() and int(cols[4]) > 0 else 64)
    return np.array(on), np.array(off), np.array(pitch), np.array(vel)


def write_midi(on, off, pitch, vel, path: Path) -> None:
    import pretty_midi

    pm = pretty_midi.PrettyMIDI(initial_tempo=120.0)
    inst = pretty_midi.Instrument(program=0)
    for a, b, p, v in zip(on, off, pitch, vel):
        inst.notes.append(pretty_midi.Note(int(v), int(p), float(a), float(max(b, a + 0.05))))
    pm.instruments.append(inst)
    pm.write(str(path))


def render(midi: Path, wav: Path, soundfont: Path) -> None:
    subprocess.run(["fluidsynth", "-ni", "-q", "-R", "0", "-C", "0", "-g", "0.6", "-r", str(SR),
                    "-F", str(wav), str(soundfont), str(midi)], check=True, stdout=subprocess.DEVNULL)


def degrade(wav: Path, out: Path, seed: int, rt60: float = 0.8, wet: float = 0.3, snr_db: float = 20.0) -> None:
    """Room reverberation (decaying-noise impulse response) and white noise at ``snr_db``."""
    import soundfile as sf
    from scipy.signal import fftconvolve

    y, sr = sf.read(str(wav), dtype="float32", always_2d=True)
    y = y.mean(axis=1)
    rng = np.random.default_rng(seed)
    t = np.arange(int(rt60 * sr)) / sr
    ir = rng.standard_normal(len(t)) * np.exp(-6.908 * t / rt60)  # -60 dB at rt60
    ir /= np.sqrt(np.sum(ir ** 2))
    rev = fftconvolve(y, ir)[: len(y)]
    mix = (1 - wet) * y + wet * rev * (np.std(y) / max(np.std(rev), 1e-9))
    noise = rng.standard_normal(len(mix)) * np.std(mix) / (10 ** (snr_db / 20))
    mix = mix + noise
    mix /= max(1.0, float(np.max(np.abs(mix))) / 0.99)
    sf.write(str(out), mix.astype(np.float32), sr)


def pig_set(n_pieces: int, tmp: Path) -> list[dict]:
    soundfont = next((p for p in SOUNDFONTS if p.is_file()), None)
    if shutil.which("fluidsynth") is None or soundfont is None:
        print("PIG set skipped: needs FluidSynth and a GM soundfont: apt-get install fluidsynth fluid-soundfont-gm",
              file=sys.stderr)
        return []
    folder = shared() / "pig" / "FingeringFiles"
    rows = []
    for k in range(1, n_pieces + 1):
        path = folder / f"{k:03d}-1_fingering.txt"
        if not path.is_file():
            continue
        on, off, pitch, vel = pig_notes(path)
        midi, clean, noisy = tmp / f"{k:03d}.mid", tmp / f"{k:03d}.wav", tmp / f"{k:03d}-noisy.wav"
        write_midi(on, off, pitch, vel, midi)
        render(midi, clean, soundfont)
        degrade(clean, noisy, seed=k)
        # FluidSynth renders MIDI time 0 at sample 0: no shift is fitted
        for label, wav in (("clean", clean), ("noisy", noisy)):
            row = score_file(f"pig-{k:03d}-{label}", wav, on, pitch, fit_shift=False)
            row["set"] = f"pig-{label}"
            rows.append(row)
    return rows


def summary(rows: list[dict]) -> dict:
    out = {}
    for name in sorted({r["set"] for r in rows}):
        rs = [r for r in rows if r["set"] == name]
        minutes = sum(r["duration_s"] for r in rs) / 60
        out[name] = {"files": len(rs), "mean_f1": round(float(np.mean([r["f1"] for r in rs])), 4),
                     "min_f1": round(float(np.min([r["f1"] for r in rs])), 4),
                     "mean_precision": round(float(np.mean([r["precision"] for r in rs])), 4),
                     "mean_recall": round(float(np.mean([r["recall"] for r in rs])), 4),
                     "audio_min": round(minutes, 2),
                     "cpu_s_per_audio_min": round(sum(r["cpu_s"] for r in rs) / minutes, 2) if minutes else None}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pieces", type=int, default=12, help="PIG pieces 001..N (default 12)")
    ap.add_argument("--json", type=Path, help="write every row and the summary here")
    ap.add_argument("--no-bach", action="store_true", help="the PIG set only")
    ap.add_argument("--compare", help="score this transcriber instead, run as 'CMD AUDIO OUT.mid' (quoted, split "
                                      "on spaces), e.g. 'transkun --device cpu'")
    args = ap.parse_args(argv)
    if args.compare:
        COMPARE[:] = args.compare.split()
    from apfd.midi import read_midi

    rows = []
    bach = shared() / "pianoray-bach"
    if args.no_bach:
        pass
    elif (bach / "audio.mp3").is_file():
        ref = read_midi(bach / "midi.mid")
        row = score_file("bach-audio.mp3", bach / "audio.mp3", ref.onset, ref.pitch, fit_shift=True)
        row["set"] = "bach"
        rows.append(row)
    else:
        print(f"Bach set skipped: {bach}/audio.mp3 not found", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="apfd-transcription-eval-") as tmp:
        rows += pig_set(args.pieces, Path(tmp))
    result = {"summary": summary(rows), "rows": rows}
    print(json.dumps(result["summary"], indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
