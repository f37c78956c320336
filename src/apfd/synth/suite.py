"""The synthetic suite the experiments share: rendered performances with known fingering.

One place for the cases (seed and render options), so the assignment, hand-sampling and
pose-model experiments in ``scripts/`` measure the same videos. Rendered on first use.
"""

from __future__ import annotations

import json
from pathlib import Path

from apfd.synth.render import RenderOptions
from apfd.synth.sample import render_sample

SUITE: dict[str, tuple[int, dict]] = {  # name: (seed, render options)
    "plain": (31, {}),
    "perspective": (32, {"perspective": 0.8}),
    "dim light": (33, {"brightness": 0.4, "gamma": 0.8}),
    "coloured light": (34, {"colour_gains": (1.3, 0.8, 0.6)}),
    "motion blur + noise": (35, {"blur_sigma": 2.0, "noise_sigma": 6.0}),
    "fast + dense (seed 36)": (36, {}),
}


def track_file(case: Path, tracker: object) -> Path:
    """Where an experiment keeps a case's tracked hands: named by the code, the models and the
    tracker's parameters, so a changed tracker or model never reads another's saved track."""
    from apfd.fingerprint import code_version, fingerprint
    from apfd.models import model_sha256s

    return case / f"hands-{fingerprint(code_version(), model_sha256s(), tracker)[:16]}.npz"


def case_dir(root: Path, name: str) -> Path:
    return Path(root) / name.replace(" ", "-").replace("+", "and")


def render_case(root: Path, name: str, seconds: float = 20.0) -> tuple[Path, float]:
    """The case's folder (``video.mp4``, ``midi.mid``, ``truth.parquet``, ``meta.json``) and its true offset."""
    seed, options = SUITE[name]
    d = case_dir(root, name)
    if not (d / "meta.json").is_file():
        render_sample(d, seed=seed, seconds=seconds, options=RenderOptions(**options))
    return d, json.loads((d / "meta.json").read_text())["midi_to_video_offset_s"]


#: The hard suite (issue 20): hand-written passages where adjacent fingers sit over adjacent keys
#: (``apfd.synth.score.HARD_SCORES``), recently used fingers resting or hovering over their keys,
#: the drawn fingertip on the nail, a seeded offset away from the contact point, which is the truth.
#: name: (seed, score, render options)
_HARD = {"hover": True, "tip_offset": 1.0, "fps": 30.0, "noise_sigma": 3.0}
HARD_SUITE: dict[str, tuple[int, str, dict]] = {
    "fuer elise": (41, "fuer-elise", _HARD),
    "trills white-black": (42, "trills white-black", _HARD),
    "trills white-white": (43, "trills white-white", _HARD),
    "repeated notes": (44, "repeated notes", _HARD),
    "thumb under": (45, "thumb under", _HARD),
    "broken chords, thumb on black": (46, "broken chords thumb black", _HARD),
    "hands close and crossing": (47, "hands close and crossing", _HARD),
    "fuer elise, perspective + blur": (48, "fuer-elise", {**_HARD, "perspective": 0.8, "blur_sigma": 1.5}),
}


def hard_seconds(seed: int, score: str) -> float:
    """The shortest video (in half seconds) that holds the whole passage after the seed's lead-in."""
    from apfd.synth.sample import plan_timing
    from apfd.synth.score import hard_score

    length = max(n.offset for n in hard_score(score))
    seconds = length + 1.0
    while True:
        offset, lead_in, end = plan_timing(seed, seconds)
        if lead_in + length <= end:
            return seconds
        seconds += 0.5


def render_hard_case(root: Path, name: str) -> tuple[Path, float]:
    """A hard case's folder (as ``render_case``) and its true offset."""
    seed, score, options = HARD_SUITE[name]
    d = case_dir(root, name.replace(",", ""))
    if not (d / "meta.json").is_file():
        render_sample(d, seed=seed, seconds=hard_seconds(seed, score), options=RenderOptions(**options),
                      score=score)
    return d, json.loads((d / "meta.json").read_text())["midi_to_video_offset_s"]


def hard_landmarks(name: str, noise: float = 0.08):
    """A hard case without the video: the drawn joints of both hands per frame (what a perfect
    landmark model would see, tips on the nail) plus seeded jitter of ``noise`` white keys.

    Returns (keyboard, landmarks [frames, 2, 21, 3], Notes in MIDI time, truth DataFrame
    (pitch, onset_s, hand, finger, confidence), fps, offset) - for tests and quick checks."""
    from dataclasses import replace

    import numpy as np
    import polars as pl

    from apfd.midi import Notes
    from apfd.synth.render import Performer, make_camera
    from apfd.synth.sample import make_notes

    seed, score, options = HARD_SUITE[name]
    opts = RenderOptions(**options)
    seconds = hard_seconds(seed, score)
    notes, offset = make_notes(seed, seconds, opts, score)
    video_notes = [replace(n, onset=n.onset + offset, offset=n.offset + offset) for n in notes]
    cam = make_camera(opts, seed)
    perf = Performer.create(video_notes, cam, opts, seed)
    n_frames = int(round(seconds * opts.fps))
    lm = np.zeros((n_frames, 2, 21, 3))
    for i in range(n_frames):
        sk = perf.skeletons(i / opts.fps, cam)
        lm[i, 0, :, :2], lm[i, 1, :, :2] = sk["L"][0].joints, sk["R"][0].joints
    rng = np.random.default_rng([seed, 0x4015E])
    px = cam.image.width_px / cam.image.layout.n_white * noise
    lm[..., :2] += rng.normal(0.0, px, lm[..., :2].shape)
    midi = Notes.from_arrays([n.onset for n in notes], [n.offset for n in notes], [n.pitch for n in notes],
                             [n.velocity for n in notes])
    truth = pl.DataFrame({"pitch": [n.pitch for n in notes], "onset_s": [n.onset for n in notes],
                          "hand": [n.hand for n in notes], "finger": [n.finger for n in notes],
                          "confidence": [1.0] * len(notes)}).cast({"pitch": pl.Int32, "finger": pl.Int32})
    return cam.image, lm, midi, truth, opts.fps, offset
