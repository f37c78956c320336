"""Transkun 2.0 (Yan and Duan; MIT licence, trained on MAESTRO) on the CPU: the piano transcriber.

The network's backbone runs from ``models/transkun/transkun.onnx`` (onnxruntime); everything
around it is numpy here, ported from transkun 2.0.1's ``ModelTransformer.transcribe``:

- the front end: 44.1 kHz audio cut into 16-s segments every 8 s (8 s of zeros before and after
  the sound), frames of 4096 samples every 1024, each segment's frames normalised, six windows
  (Hann and five learned Gaussians), power spectra, the model's mel filterbank, log;
- the scorer: each key's onset and offset vectors, whose inner product (times the length) scores
  every interval, decoded by :func:`apfd.transcribe.semicrf.viterbi` from the frame where the
  previous segment's notes ended;
- the heads: velocity and the onset / offset refinements within a frame, from the interval's two
  end vectors (two small MLPs), and the segments' notes merged as Transkun merges them.

Each note's confidence is the CRF's probability that a note of its key starts at its first frame
or a neighbour (:func:`~apfd.transcribe.semicrf.onset_marginals`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import erf

from apfd.transcribe.semicrf import onset_marginals, viterbi

SAMPLE_RATE = 44100
HOP = 1024
WINDOW = 4096
SEGMENT_S, STEP_S = 16.0, 8.0
PAD = math.ceil((SEGMENT_S - STEP_S) * SAMPLE_RATE)  # zeros before and after the sound
STEP = math.ceil(STEP_S * SAMPLE_RATE / HOP) * HOP  # samples between segment starts (353280)
SEGMENT = math.ceil(SEGMENT_S * SAMPLE_RATE)  # 705600
FRAMES = math.ceil(SEGMENT / HOP) + 1  # 691 frames a segment
LAST_FRAME = round(SEGMENT / HOP)  # Transkun's ``lastFrameIdx``: 689
FIRST_START = math.floor(PAD / HOP)  # the first segment's notes start after its padding: 344
STEP_FRAMES = STEP // HOP
FRAME_S = HOP / SAMPLE_RATE
#: the model's 90 tracks: the sustain and soft pedals, then A0..C8 (the pedals are not decoded here)
TRACKS = [-64, -67] + list(range(21, 109))
N_PEDALS = 2
LOG_EPS = math.log(1e-5)
KEY_CHUNKS = 4  # keys scored together (a [22, 691, 691] float32 score: 42 MB)


@dataclass(frozen=True)
class Weights:
    """What the numpy side needs of the checkpoint (``transkun_heads.npz``)."""

    windows: np.ndarray  # [6, 4096]
    mel: np.ndarray  # [2049, 229]
    score_w: np.ndarray  # [513, 256]: the onset vector, the offset vector, the one-frame score
    score_b: np.ndarray
    velocity: tuple[np.ndarray, ...]  # W1, b1, W2, b2
    refine: tuple[np.ndarray, ...]

    @classmethod
    def load(cls, path: Path) -> "Weights":
        with np.load(path) as z:
            g = {k: z[k] for k in z.files}
        pre = "framewiseFeatureExtractor_spectrogramExtractor_"
        sigma = 1.0 / (1.0 + np.exp(-g[pre + "winGen_sigma"].astype(np.float64)))
        centre = 1.0 / (1.0 + np.exp(-g[pre + "winGen_center"].astype(np.float64)))
        x = np.arange(WINDOW, dtype=np.float64)[:, None]
        gauss = np.exp(-0.5 * ((x - WINDOW * centre) / (sigma * WINDOW / 2)) ** 2)  # [4096, 5]
        windows = np.concatenate([g[pre + "win"][None].astype(np.float64), gauss.T]).astype(np.float32)
        mlp = lambda name: tuple(g[f"{name}_{i}_{p}"] for i in (0, 3) for p in ("weight", "bias"))  # noqa: E731
        return cls(windows, g["framewiseFeatureExtractor_freq2mels"], g["scorer_map_0_weight"],
                   g["scorer_map_0_bias"], mlp("velocityPredictor"), mlp("refinedOFPredictor"))


_weights: dict[tuple, Weights] = {}


def load_weights(path: Path) -> Weights:
    """:meth:`Weights.load`, once per file (verified with the ONNX file by ``model.load_session``)."""
    st = Path(path).stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _weights:
        _weights[key] = Weights.load(path)
    return _weights[key]


def features(segment: np.ndarray, weights: Weights) -> np.ndarray:
    """``[SEGMENT]`` samples -> ``[1, FRAMES, 229, 6]``, the backbone's input (``MelSpectrum``)."""
    from scipy.fft import rfft

    left = WINDOW // 2
    right = (FRAMES - 1) * HOP + WINDOW // 2 - len(segment)
    padded = np.pad(segment.astype(np.float32), (left, right))
    frames = np.lib.stride_tricks.sliding_window_view(padded, WINDOW)[::HOP]
    frames = (frames - frames.mean()) / (frames.std(ddof=1) + 1e-8)
    out = np.empty((FRAMES, weights.mel.shape[1], len(weights.windows)), np.float32)
    for i, window in enumerate(weights.windows):
        power = np.abs(rfft(frames * window, norm="ortho", workers=2)) ** 2
        out[:, :, i] = power @ weights.mel
    return (((np.log(out + 1e-5) - LOG_EPS) / -LOG_EPS)[None]).astype(np.float32)


def _gelu(x: np.ndarray) -> np.ndarray:
    return 0.5 * x * (1.0 + erf(x / math.sqrt(2.0)))


def _mlp(x: np.ndarray, layers: tuple[np.ndarray, ...]) -> np.ndarray:
    w1, b1, w2, b2 = layers
    return _gelu(x @ w1.T + b1) @ w2.T + b2


def _bernoulli_mean(logits: np.ndarray) -> np.ndarray:
    """The mean of a continuous Bernoulli (torch's ``ContinuousBernoulli(logits).mean``)."""
    p = np.clip(1.0 / (1.0 + np.exp(-logits.astype(np.float64))), 1e-6, 1 - 1e-6)
    near = np.abs(p - 0.5) < 1e-3  # torch's Taylor expansion inside its unstable region
    safe = np.where(near, 0.25, p)
    exact = safe / (2 * safe - 1) + 1 / (2 * np.arctanh(1 - 2 * safe))
    d = p - 0.5
    return np.where(near, 0.5 + d / 3 + 16 / 45 * d ** 3, exact)


@dataclass
class Event:
    """One decoded note of a segment, in seconds of the sound (Transkun's ``Note``)."""

    start: float
    end: float
    pitch: int
    velocity: int
    has_onset: bool
    has_offset: bool
    confidence: float


def interval_scores(ctx: np.ndarray, weights: Weights) -> np.ndarray:
    """``[keys, T, 256]`` context -> ``[keys, T, T]``: each interval's score (key, end, begin), the
    scaled inner product of the begin and end vectors times the length, the diagonal its own."""
    mapped = ctx @ weights.score_w.T + weights.score_b  # [keys, T, 513]
    size = ctx.shape[-1]
    q = mapped[..., :size] / np.float32(math.sqrt(size))
    k = mapped[..., size:2 * size]
    t = ctx.shape[1]
    score = np.matmul(q, k.transpose(0, 2, 1))  # [key, e, b]
    score *= _lengths(t)
    idx = np.arange(t)
    score[:, idx, idx] += mapped[..., 2 * size]
    return score


def _lengths(t: int) -> np.ndarray:
    return np.abs(np.arange(t)[:, None] - np.arange(t)[None, :]).astype(np.float32)


def segment_events(context: np.ndarray, weights: Weights, start_at: np.ndarray,
                   begin_s: float) -> tuple[list[Event], np.ndarray]:
    """The backbone's ``[1, 90, FRAMES, 256]`` output of one segment -> its notes (keys only) and,
    per track, the frame its last complete note ended (where the next segment's decode starts)."""
    ctx = context[0, N_PEDALS:].astype(np.float32)  # [88, T, 256]
    paths, onsets = [], []
    for keys in np.array_split(np.arange(len(ctx)), KEY_CHUNKS):  # a [T, T, keys] score at a time
        score = interval_scores(ctx[keys], weights)
        paths.extend(viterbi(score, start_at[N_PEDALS + keys]))
        onsets.append(onset_marginals(score))
    onsets = np.concatenate(onsets, axis=1)
    events: list[Event] = []
    last = np.zeros(len(TRACKS), np.int64)
    found = [(key, b, e) for key, path in enumerate(paths) for b, e in path]
    if not found:
        return events, last
    keys = np.array([f[0] for f in found])
    a, b = ctx[keys, [f[1] for f in found]], ctx[keys, [f[2] for f in found]]
    attributes = np.concatenate([a, b, a * b], axis=-1)
    velocity = _mlp(attributes, weights.velocity).argmax(axis=-1)
    refine = _mlp(attributes, weights.refine)
    shift = np.clip((_bernoulli_mean(refine[:, :2]) - 0.5) / 0.99, -0.5, 0.5)
    present = refine[:, 2:] > 0
    last_end = {}
    for n, (key, begin, end) in enumerate(found):
        start = max((begin + shift[n, 0]) * FRAME_S, last_end.get(key, 0.0))
        stop = max((end + shift[n, 1]) * FRAME_S, start + 1e-8)
        last_end[key] = stop
        has_offset = bool(end < LAST_FRAME or present[n, 1])
        if has_offset:
            last[N_PEDALS + key] = end
        conf = float(min(1.0, onsets[max(begin - 1, 0):begin + 2, key].sum()))
        events.append(Event(max(start + begin_s, 0.0), max(stop + begin_s, max(start + begin_s, 0.0)),
                            TRACKS[N_PEDALS + key], int(velocity[n]), bool(begin > 0 or present[n, 0]),
                            has_offset, conf))
    return events, last


def segments(blocks: Iterable[np.ndarray]) -> Iterator[tuple[float, np.ndarray]]:
    """(start in seconds of the sound, ``[SEGMENT]`` samples) for Transkun's segments of a stream
    of blocks, the sound padded with ``PAD`` zeros on both sides, as ``transcribe`` cuts it."""
    buf = np.zeros(PAD, np.float32)
    taken = 0  # samples of the padded stream before ``buf``

    def cut(b: np.ndarray) -> np.ndarray:
        seg = np.zeros(SEGMENT, np.float32)
        seg[:min(len(b), SEGMENT)] = b[:SEGMENT]
        return seg

    for block in blocks:
        buf = np.concatenate([buf, np.asarray(block, np.float32)])
        while len(buf) >= SEGMENT:
            yield taken / SAMPLE_RATE - PAD / SAMPLE_RATE, cut(buf)
            buf, taken = buf[STEP:], taken + STEP
    buf = np.concatenate([buf, np.zeros(PAD, np.float32)])
    while len(buf) > 0:
        yield taken / SAMPLE_RATE - PAD / SAMPLE_RATE, cut(buf)
        buf, taken = buf[STEP:], taken + STEP


def transcribe_stream(blocks: Iterable[np.ndarray], backbone: Callable[[np.ndarray], np.ndarray],
                      weights: Weights, on_segment: Callable[[float], None] | None = None) -> list[Event]:
    """Every note of the sound (``blocks`` of 44.1 kHz mono samples), merged across segments and
    cleared of overlaps as Transkun's ``transcribe`` does."""
    start_at = np.full(len(TRACKS), FIRST_START, np.int64)
    by_pitch: dict[int, list[Event]] = {}
    for begin_s, segment in segments(blocks):
        events, last = segment_events(backbone(features(segment, weights)), weights, start_at, begin_s)
        start_at = np.maximum(last - STEP_FRAMES, 0)
        for e in sorted(events, key=lambda e: (e.start, e.end, e.pitch)):
            track = by_pitch.setdefault(e.pitch, [])
            if track and e.start < track[-1].end:  # the same note seen again by the next segment
                if e.has_onset:
                    track[-1] = e
                else:
                    track[-1].has_offset = e.has_offset
                    track[-1].end = max(e.end, track[-1].end)
                continue
            if e.has_onset:
                track.append(e)
        if on_segment:
            on_segment(begin_s + STEP_S)
    for track in by_pitch.values():
        if track:
            track[-1].has_offset = True
    return resolve_overlaps([e for track in by_pitch.values() for e in track if e.has_offset])


def resolve_overlaps(events: list[Event]) -> list[Event]:
    """Transkun's ``resolveOverlapping``: a note ends where the next note of its key starts; notes
    left with no length are dropped."""
    events = sorted(events, key=lambda e: (e.start, e.end, e.pitch))
    previous: dict[int, Event] = {}
    for e in events:
        p = previous.get(e.pitch)
        if p is not None and p.end > e.start:
            p.end = e.start
        previous[e.pitch] = e
    return sorted((e for e in events if e.start < e.end), key=lambda e: (e.start, e.end, e.pitch))
