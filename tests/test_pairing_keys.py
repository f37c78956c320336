"""The keys' own clock (issue 31): each key's brightness, its motion, and the clock test on notes
whose keys move at known frames; on Bach's real video, the recorded MIDI against a rubato take."""

from __future__ import annotations

import json

import numpy as np
import pytest

from apfd.keyboard.geometry import KeyboardGeometry
from apfd.keyboard.presses import KeyLightMeter, key_motion
from apfd.pairing_keys import MAX_RESIDUAL_FRAMES, key_clock

FPS = 25.0


def flat_keyboard(width: int = 1040, height: int = 160) -> KeyboardGeometry:
    return KeyboardGeometry(np.array([[0, 0], [width, 0], [width, height], [0, height]], float))


def test_the_meter_reads_each_key_s_far_end():
    kb = flat_keyboard()
    meter = KeyLightMeter(kb)
    grey = np.full((160, 1040), 200, np.uint8)
    c4 = 60 - 21
    x = kb.layout.centre_x(60) * 1040 / kb.layout.n_white
    grey[:100, int(x) - 7:int(x) + 8] = 100  # C4 darker over its back 60 %
    grey[120:, :] = 0  # the front of every key (where the hands are) is not read
    light = meter(grey)
    assert light.shape == (88,)
    # the black key beside it (C#4) lies over its back corner; every other key reads bright
    assert light[c4] < 150 and np.all(np.delete(light, [c4, c4 + 1]) > 190)


def test_motion_is_each_key_s_own_change_in_units_of_its_noise():
    rng = np.random.default_rng(0)
    light = 100 + rng.normal(0, 1, (400, 3))
    light[200:, 1] -= 20  # key 1 pressed at frame 200
    light[50:60, 2] = np.nan  # not decoded
    z = key_motion(light)
    assert np.nanargmax(z[:, 1]) in range(198, 203) and np.nanmax(z[:, 1]) > 8
    assert np.nanmax(z[:, 0]) < 8 and np.isnan(z[50:60, 2]).all()


def synthetic_motion(n_frames: int, keys: np.ndarray, frames: np.ndarray, seed: int = 0) -> np.ndarray:
    """Noise, and a press (a few z units over three frames) at each note's frame."""
    rng = np.random.default_rng(seed)
    motion = np.abs(rng.normal(0, 1, (n_frames, 88))).astype(np.float32)
    for k, f in zip(keys, frames):
        motion[f - 1:f + 2, k] += np.array([2.0, 4.0, 2.0], np.float32)
    return motion


def performance(seconds: float = 80.0, seed: int = 1):
    rng = np.random.default_rng(seed)
    onset = np.sort(rng.uniform(1.0, seconds - 1.0, int(4 * seconds)))
    keys = rng.integers(20, 68, len(onset))
    return onset, keys


def test_the_recorded_clock_passes_and_a_rubato_take_does_not():
    onset, keys = performance()
    offset = 2.0
    frames = np.rint((onset + offset) * FPS).astype(int)
    motion = synthetic_motion(int((onset.max() + offset + 2) * FPS), keys, frames)
    right = key_clock(motion, keys, onset, onset + offset, FPS)
    assert right.judged and not right.off_clock and right.off_share == 0.0
    assert all(abs(w[2]) <= MAX_RESIDUAL_FRAMES for w in right.windows)
    # the same notes as a take with rubato (0.15 s either way every 8 s): the keys move at the
    # recorded times, the MIDI says otherwise
    take = onset + 0.15 * np.sin(2 * np.pi * (onset - onset[0]) / 8.0)
    wrong = key_clock(motion, keys, take, take + offset, FPS)
    assert wrong.judged and wrong.off_clock, wrong.to_json()
    # a clock 0.2 % fast is one line, not another take
    fast = onset[0] + (onset - onset[0]) * 1.002
    assert not key_clock(motion, keys, fast, onset + offset, FPS).off_clock


def test_keys_that_show_nothing_are_not_judged():
    onset, keys = performance()
    motion = np.abs(np.random.default_rng(3).normal(0, 1, (int((onset.max() + 4) * FPS), 88))).astype(np.float32)
    clock = key_clock(motion, keys, onset, onset + 2.0, FPS)
    assert not clock.judged and not clock.off_clock


@pytest.mark.shared
def test_bach_s_keys_keep_the_recorded_clock_and_not_a_rubato_take(shared_data):
    """Bach's real video at its hand-set offset (the keyboard's hand-set corners): the recorded MIDI
    is on the keys' clock, the 0.15 s / 8 s rubato take is not (its fingertips accept it)."""
    from apfd.midi import read_midi
    from apfd.synth.retime import rubato
    from apfd.video import iter_lazy_frames

    bach = shared_data / "pianoray-bach"
    meta = json.loads((bach / "meta.json").read_text())
    c = meta["keyboard"]["corners_px"]
    kb = KeyboardGeometry(np.array([c["top_left"], c["top_right"], c["bottom_right"], c["bottom_left"]], float))
    meter = KeyLightMeter(kb)
    light = np.stack([meter(frame.grey()) for _, frame in iter_lazy_frames(bach / "video.mp4")])
    motion = key_motion(light)
    notes, offset = read_midi(bach / "midi.mid"), meta["alignment"]["midi_to_video_offset_s"]
    keys = notes.pitch.astype(np.int64) - 21
    recorded = key_clock(motion, keys, notes.onset, notes.onset + offset, meta["fps"])
    assert recorded.judged and recorded.off_share <= 0.05, recorded.to_json()
    take = rubato(0.15, 8.0)(notes)
    wrong = key_clock(motion, keys, take.onset, take.onset + offset, meta["fps"])
    assert wrong.off_clock, wrong.to_json()
