"""The model's windows over a stream of samples, and the posteriors stitched back into one timeline.

As basic-pitch 0.4.0's ``run_inference``: windows of ``WINDOW`` samples every ``HOP`` samples,
the audio preceded by ``OVERLAP // 2`` zeros, the last window zero-padded; of each window's
172 output frames the first and last ``N_OVERLAP_FRAMES // 2`` are dropped. Frame ``j`` (window
``w = j // KEPT``, frame ``r = j % KEPT`` of its kept ones) then starts at sample
``w * HOP + r * FFT_HOP`` of the audio: :func:`frame_times` gives those times exactly, where
basic-pitch's ``model_frames_to_time`` approximates them (its per-window correction is spread
over 172 frames instead of the 142 kept: up to ~8 ms off).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from apfd.transcribe.audio import SAMPLE_RATE

FFT_HOP = 256
WINDOW = SAMPLE_RATE * 2 - FFT_HOP  # AUDIO_N_SAMPLES: 43844
N_OVERLAP_FRAMES = 30
OVERLAP = N_OVERLAP_FRAMES * FFT_HOP  # 7680
HOP = WINDOW - OVERLAP  # 36164
FRAMES_PER_WINDOW = 172
TRIM = N_OVERLAP_FRAMES // 2
KEPT = FRAMES_PER_WINDOW - 2 * TRIM  # 142
FRAME_RATE = SAMPLE_RATE / FFT_HOP  # 86.13 frames per second


def iter_windows(blocks: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
    """Windows ``[WINDOW]`` float32, in order, from blocks of samples of any length."""
    buf = np.zeros(OVERLAP // 2, np.float32)  # the zeros before the audio
    for block in blocks:
        buf = np.concatenate([buf, np.asarray(block, np.float32)])
        while len(buf) >= WINDOW:
            yield buf[:WINDOW].copy()
            buf = buf[HOP:]
    # basic-pitch starts a window every HOP samples of the padded audio, up to its end
    while len(buf) > 0:
        window = np.zeros(WINDOW, np.float32)
        window[: min(len(buf), WINDOW)] = buf[:WINDOW]
        yield window
        buf = buf[HOP:]


def n_windows(n_samples: int) -> int:
    """How many windows :func:`iter_windows` gives for ``n_samples`` of audio."""
    padded = n_samples + OVERLAP // 2
    return max(1, -(-padded // HOP))


def trim(output: np.ndarray) -> np.ndarray:
    """``[batch, 172, bins]`` -> ``[batch * 142, bins]``: the kept frames of each window, in order."""
    kept = output[:, TRIM:-TRIM, :]
    return kept.reshape(-1, output.shape[-1])


def n_frames(n_samples: int) -> int:
    """Frames that fall inside ``n_samples`` of audio (those past its end are dropped)."""
    w, rest = divmod(int(n_samples), HOP)
    return w * KEPT + min(KEPT, -(-rest // FFT_HOP))


def frame_times(index: np.ndarray | int) -> np.ndarray:
    """Start time in seconds of the stitched frame(s) ``index``."""
    w, r = np.divmod(np.asarray(index, np.int64), KEPT)
    return (w * HOP + r * FFT_HOP) / SAMPLE_RATE
