"""Onset and frame posteriors -> notes: basic-pitch 0.4.0's ``output_to_notes_polyphonic`` in numpy.

The port keeps basic-pitch's rules and defaults (``note_creation.py``): onsets are the local
maxima in time of the onset posterior (raised where the frame posterior jumps: ``infer_onsets``)
at or above ``onset_thresh``; going backwards in time, each onset runs forward while the frame
posterior stays above ``frame_thresh`` (gaps shorter than ``energy_tol`` frames bridged), notes
of ``min_note_len`` frames or fewer dropped, and the note's energy (and its neighbour semitones')
used up; then the "melodia trick" turns the remaining energy above ``frame_thresh`` into notes
from its maxima outwards. The amplitude is the mean frame posterior over the note
(velocity = round(127 x amplitude)). Pitch bends are not decoded (piano keys do not bend).

What this adds: piano defaults and :func:`drop_overtones` (:class:`DecodeParams`), :func:`note_confidence` (the onset posterior's peak at the note's start), and
:class:`SegmentDecoder`, which decodes long posteriors segment by segment with context on both
sides (bounded memory; on audio shorter than a segment it is exactly the one-shot decode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import argrelmax

MIDI_OFFSET = 21  # pitch of the posteriors' first key (A0)
N_KEYS = 88
MAX_FREQ_IDX = 87

FRAME_THRESH = 0.3  # basic-pitch's predict() defaults
ENERGY_TOL = 11
OVERTONES = (12, 19, 24)  # semitones above a struck key where its partials sound as a key of their own


@dataclass(frozen=True)
class DecodeParams:
    """The decoding's knobs. The defaults are tuned for piano on rendered PIG pieces 031-041 (odd
    numbers; the test pieces 001-030 were not used): a higher onset threshold than basic-pitch's
    0.5, notes down to 5 frames (58 ms; basic-pitch's 11, 128 ms, drops fast passages), and
    overtone notes dropped (:func:`drop_overtones`). :meth:`basic_pitch` gives basic-pitch's own."""

    onset_thresh: float = 0.6
    frame_thresh: float = FRAME_THRESH
    min_note_len: int = 5
    energy_tol: int = ENERGY_TOL
    infer_onsets: bool = True
    melodia_trick: bool = True
    #: a note whose onset posterior is below this, struck within 2 frames of a surer note 12, 19 or
    #: 24 semitones below, is taken for that note's overtone and dropped (0: kept)
    overtone_conf: float = 0.9

    @classmethod
    def basic_pitch(cls) -> "DecodeParams":
        """basic-pitch 0.4.0's ``predict`` defaults (onset 0.5, frame 0.3, 127.70 ms, no overtone rule)."""
        return cls(onset_thresh=0.5, min_note_len=11, overtone_conf=0.0)


#: (start frame, end frame, midi pitch, amplitude in [0, 1]), frames of the decoded array
RawNote = tuple[int, int, int, float]


def inferred_onsets(onsets: np.ndarray, frames: np.ndarray, n_diff: int = 2) -> np.ndarray:
    """basic-pitch's ``get_infered_onsets``: the onset posterior, or the frame posterior's rise over
    1..n_diff frames rescaled to the onsets' maximum, whichever is larger."""
    diffs = []
    for n in range(1, n_diff + 1):
        padded = np.concatenate([np.zeros((n, frames.shape[1]), frames.dtype), frames])
        diffs.append(padded[n:, :] - padded[:-n, :])
    frame_diff = np.min(diffs, axis=0)
    frame_diff[frame_diff < 0] = 0
    frame_diff[:n_diff, :] = 0
    top = np.max(frame_diff) if frame_diff.size else 0.0
    if top > 0:
        frame_diff = np.max(onsets) * frame_diff / top
    return np.maximum(onsets, frame_diff)


def _clear(energy: np.ndarray, rows: slice | int, freq_idx: int) -> None:
    energy[rows, freq_idx] = 0
    if freq_idx < MAX_FREQ_IDX:
        energy[rows, freq_idx + 1] = 0
    if freq_idx > 0:
        energy[rows, freq_idx - 1] = 0


def decode_notes(frames: np.ndarray, onsets: np.ndarray, params: DecodeParams = DecodeParams()) -> list[RawNote]:
    """The notes of one posterior array pair ``[n_frames, 88]`` (basic-pitch's decoding)."""
    frames = np.asarray(frames, np.float64)
    onsets = np.asarray(onsets, np.float64)
    n_frames = frames.shape[0]
    if n_frames < 3:
        return []
    if params.infer_onsets:
        onsets = inferred_onsets(onsets, frames)
    peak = np.zeros(onsets.shape)
    peaks = argrelmax(onsets, axis=0)
    peak[peaks] = onsets[peaks]
    onset_idx = np.where(peak >= params.onset_thresh)
    energy = frames.copy()
    thresh, tol, min_len = params.frame_thresh, params.energy_tol, params.min_note_len
    notes: list[RawNote] = []
    for start, freq_idx in zip(onset_idx[0][::-1], onset_idx[1][::-1]):  # backwards in time
        start, freq_idx = int(start), int(freq_idx)
        if start >= n_frames - 1:
            continue
        i, k = start + 1, 0
        while i < n_frames - 1 and k < tol:
            k = k + 1 if energy[i, freq_idx] < thresh else 0
            i += 1
        i -= k  # back to the last frame above the threshold
        if i - start <= min_len:
            continue
        _clear(energy, slice(start, i), freq_idx)
        notes.append((start, i, freq_idx + MIDI_OFFSET, float(np.mean(frames[start:i, freq_idx]))))
    if params.melodia_trick:
        notes.extend(_melodia(frames, energy, params))
    return notes


def _melodia(frames: np.ndarray, energy: np.ndarray, params: DecodeParams) -> list[RawNote]:
    """Notes grown from the remaining energy's maxima, forwards then backwards."""
    n_frames = frames.shape[0]
    thresh, tol, min_len = params.frame_thresh, params.energy_tol, params.min_note_len
    out: list[RawNote] = []
    while True:
        flat = int(np.argmax(energy))
        i_mid, freq_idx = divmod(flat, energy.shape[1])
        if energy[i_mid, freq_idx] <= thresh:
            break
        energy[i_mid, freq_idx] = 0
        i, k = i_mid + 1, 0
        while i < n_frames - 1 and k < tol:
            k = k + 1 if energy[i, freq_idx] < thresh else 0
            _clear(energy, i, freq_idx)
            i += 1
        i_end = i - 1 - k
        i, k = i_mid - 1, 0
        while i > 0 and k < tol:
            k = k + 1 if energy[i, freq_idx] < thresh else 0
            _clear(energy, i, freq_idx)
            i -= 1
        i_start = i + 1 + k
        if i_end - i_start <= min_len:
            continue
        out.append((i_start, i_end, freq_idx + MIDI_OFFSET, float(np.mean(frames[i_start:i_end, freq_idx]))))
    return out


def note_confidence(onsets: np.ndarray, start: int, pitch: int, radius: int = 2) -> float:
    """The model's onset posterior at the note's key, its peak within ``radius`` frames of the start:
    how sure the model is that a key was struck there (the frame-rise onsets and the melodia
    notes, which the onset head did not see, score low)."""
    col = pitch - MIDI_OFFSET
    lo, hi = max(0, start - radius), min(len(onsets), start + radius + 1)
    return float(np.clip(np.max(onsets[lo:hi, col]), 0.0, 1.0)) if hi > lo else 0.0


def drop_overtones(raw: list[RawNote], onsets: np.ndarray, conf_below: float, radius: int = 2) -> list[RawNote]:
    """``raw`` less the notes taken for another's overtone: onset posterior below ``conf_below``,
    started within ``radius`` frames of a note with a higher one 12, 19 or 24 semitones below."""
    if conf_below <= 0 or not raw:
        return raw
    conf = [note_confidence(onsets, s, p) for s, _, p, _ in raw]
    by_pitch: dict[int, list[tuple[int, float]]] = {}
    for (s, _, p, _), c in zip(raw, conf):
        by_pitch.setdefault(p, []).append((s, c))
    kept = []
    for note, c in zip(raw, conf):
        s, _, p, _ = note
        overtone = c < conf_below and any(abs(s2 - s) <= radius and c2 > c
                                          for d in OVERTONES for s2, c2 in by_pitch.get(p - d, ()))
        if not overtone:
            kept.append(note)
    return kept


@dataclass
class DecodedNote:
    start: int  # global frame index
    end: int
    pitch: int
    amplitude: float
    confidence: float


class SegmentDecoder:
    """Posteriors fed in order (``feed``), notes out per segment: each segment of ``core`` frames is
    decoded with ``left`` frames before it and ``right`` after it, and keeps the notes that start
    inside it. Memory holds ``left + core + right`` frames whatever the length."""

    def __init__(self, params: DecodeParams = DecodeParams(), core: int = 5168, left: int = 259,
                 right: int = 861) -> None:  # 60 s, 3 s, 10 s at 86.13 frames/s
        self.params, self.core, self.left, self.right = params, core, left, right
        self.frames = np.zeros((0, N_KEYS), np.float32)
        self.onsets = np.zeros((0, N_KEYS), np.float32)
        self.base = 0  # global index of self.frames[0]
        self.core_start = 0  # global index of the next segment's first frame

    def feed(self, frames: np.ndarray, onsets: np.ndarray) -> list[DecodedNote]:
        self.frames = np.concatenate([self.frames, frames.astype(np.float32)])
        self.onsets = np.concatenate([self.onsets, onsets.astype(np.float32)])
        out: list[DecodedNote] = []
        while self.base + len(self.frames) >= self.core_start + self.core + self.right:
            out.extend(self._segment(self.core_start + self.core))
        return out

    def finish(self) -> list[DecodedNote]:
        end = self.base + len(self.frames)
        return self._segment(end) if end > self.core_start else []

    def _segment(self, core_end: int) -> list[DecodedNote]:
        lo = self.base
        frames, onsets = self.frames, self.onsets
        raw = drop_overtones(decode_notes(frames, onsets, self.params), onsets, self.params.overtone_conf)
        kept = [DecodedNote(s + lo, e + lo, p, a, note_confidence(onsets, s, p))
                for s, e, p, a in raw if self.core_start <= s + lo < core_end]
        self.core_start = core_end
        drop = max(0, core_end - self.left - self.base)
        self.frames, self.onsets, self.base = frames[drop:], onsets[drop:], self.base + drop
        return kept
