"""The pairing test's second clock: the keys' own motion (``apfd.keyboard.presses``).

Where the fingertips rest over a whole figure they cannot tell a note played 0.3 s early from one on
time, so a smooth rubato take of the same piece passes their clock test (docs/assignment.md). The
keys can: each note's key moves within a frame or two of its onset. Per window of ``WINDOW_S`` the
lag (frames, around the fingertips' clock line) where the notes' key motion peaks is found; a line
through those lags takes up a clock running at another rate, and a MIDI whose windows stray from
it by more than ``MAX_RESIDUAL_FRAMES`` in more than ``MAX_OFF_SHARE`` of them (windows that peak
clearly, ``CLEAR``: a window of few or hidden keys peaks anywhere) was played on
another clock. The test only speaks where the motion says something: the windows' profiles over the
lags must peak, in the median window, ``MIN_PEAK`` above their median (a video whose keys do not show
their presses, or notes whose keys do not move near them at all, are not judged by it: the
fingertips' test is left to refuse a wrong piece).
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

LAGS = np.arange(-10, 11)  # frames searched around the line
CAP = 8.0  # a note's z-scored motion counts at most this much (a hand's shadow crossing the key)
WINDOW_S = 4.0
MIN_WINDOW_NOTES = 6
MIN_WINDOWS = 4
#: the median window's profile must peak this far above its median (z units) to be judged: Bach 2.6
#: and Für Elise 1.7 at their recorded MIDI and clocks, their rubato takes 1.3-2.6, another tempo or a
#: wrong key 0.7-1.4
MIN_PEAK = 1.4  # a right pair near it, with lags scattered by noise, is the risk: kept well above noise
MAX_RESIDUAL_FRAMES = 2  # a recorded MIDI's windows: within 2 frames of the line (Bach, Für Elise)
#: a window counts against the clock only where its own notes' motion peaks this clearly (z units): a
#: window of few or hidden keys peaks anywhere (Für Elise's recorded MIDI had one such, 6 frames off)
CLEAR = 2.0
#: Bach's and Für Elise's recorded MIDI and clocks: 0 windows off; their rubato takes 0.25-0.63
MAX_OFF_SHARE = 0.2
MAX_SLOPE = 0.003  # the line's slope, as the fingertips' clock test allows


@dataclass
class KeyClock:
    """What the keys' motion says of the clock (``video.json``'s ``pairing.key_clock``)."""

    judged: bool
    peak: float  # the median window's profile: its peak minus its median (z units)
    #: [MIDI time, best lag (frames), residual from the line (frames), peak height (z)] per window
    windows: list[list[float]] = field(default_factory=list)
    slope_frames_per_s: float = 0.0

    def _off(self, w: list[float]) -> bool:
        """A window off the line: clearly pressed (its own peak ``CLEAR`` high) and away from it."""
        return abs(w[2]) > MAX_RESIDUAL_FRAMES and w[3] >= CLEAR

    @property
    def off_share(self) -> float:
        return float(np.mean([self._off(w) for w in self.windows])) if self.windows else 0.0

    @property
    def off_clock(self) -> bool:
        return self.judged and len(self.windows) >= MIN_WINDOWS and self.off_share > MAX_OFF_SHARE

    def reason(self) -> str:
        off = sum(self._off(w) for w in self.windows)
        return (f"the keys move off its clock: {off} of its {len(self.windows)} parts are pressed more than "
                f"{MAX_RESIDUAL_FRAMES} frames from where one clock puts them")

    def to_json(self) -> dict:
        return {"judged": self.judged, "peak": round(self.peak, 3),
                "off_share": round(self.off_share, 3), "slope_frames_per_s": round(self.slope_frames_per_s, 5),
                "windows": [[round(t, 3), int(lag), round(r, 2), round(h, 2)] for t, lag, r, h in self.windows]}


def note_motion(motion: np.ndarray, key_index: np.ndarray, onset_frames: np.ndarray) -> np.ndarray:
    """``[lags, notes]`` each note's key motion at its onset frame + lag (capped; NaN outside the
    video, off the keyboard or unmeasured)."""
    n_frames, n_keys = motion.shape
    frames = onset_frames[None, :] + LAGS[:, None]
    ok = (frames >= 0) & (frames < n_frames) & (key_index >= 0)[None, :] & (key_index < n_keys)[None, :]
    out = np.full(frames.shape, np.nan, np.float32)
    out[ok] = motion[frames[ok], np.broadcast_to(key_index, frames.shape)[ok]]
    return np.minimum(out, CAP)


def key_clock(motion: np.ndarray, key_index: np.ndarray, onset_s: np.ndarray, line_s: np.ndarray,
              fps: float) -> KeyClock:
    """The key clock test of notes (``key_index`` into ``motion``'s keys, MIDI ``onset_s``, each
    one's video time on the fingertips' line ``line_s``)."""
    per_note = note_motion(motion, key_index, np.rint(line_s * fps).astype(np.int64))
    block = np.floor((onset_s - onset_s.min()) / WINDOW_S).astype(np.int64) if len(onset_s) else onset_s
    times, lags, heights = [], [], []
    with _quiet():
        for b in np.unique(block):
            members = block == b
            profile = per_note[:, members]
            if np.isfinite(profile).any(axis=0).sum() < MIN_WINDOW_NOTES:
                continue
            mean = np.nanmean(profile, axis=1)
            times.append(float(np.median(onset_s[members])))
            lags.append(int(LAGS[np.nanargmax(mean)]))
            heights.append(float(np.nanmax(mean) - np.nanmedian(mean)))
    if len(times) < MIN_WINDOWS:
        return KeyClock(False, float(np.median(heights)) if heights else 0.0)
    peak = float(np.median(heights))
    t, y = np.array(times), np.array(lags, float)
    centred = t - t.mean()
    i, j = np.triu_indices(len(t), 1)  # Theil-Sen: one stray window does not tilt the line
    slopes = (y[j] - y[i]) / np.where(t[j] > t[i], t[j] - t[i], np.nan)
    slope = float(np.clip(np.nanmedian(slopes), -MAX_SLOPE * fps, MAX_SLOPE * fps)) if np.isfinite(slopes).any() else 0.0
    detrended = y - slope * centred  # the line: a clock at another rate, through the windows' median
    resid = detrended - np.median(detrended)
    return KeyClock(peak >= MIN_PEAK, peak, [[float(a), int(b), float(c), float(h)]
                                             for a, b, c, h in zip(t, y, resid, heights)], slope)


@contextmanager
def _quiet():
    """All-NaN lags and windows are expected (notes outside the video): no warnings for them."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        yield
