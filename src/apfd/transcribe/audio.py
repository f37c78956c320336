"""A sound track (a video's or an audio file's) as mono float32 at the model's rate, block by block.

Decoding streams through PyAV's resampler: the whole signal is never held, so an hour of sound
costs the same memory as a minute.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from apfd.errors import InputError

SAMPLE_RATE = 22050  # basic-pitch's AUDIO_SAMPLE_RATE
BLOCK = SAMPLE_RATE * 10  # samples per yielded block (10 s)


def has_sound(path: Path) -> bool:
    """Whether the file has an audio stream (False for a file PyAV cannot open)."""
    import av

    try:
        with av.open(str(path)) as container:
            return any(s.type == "audio" for s in container.streams)
    except Exception:
        return False


def duration_s(path: Path) -> float | None:
    """The audio stream's duration from the container, None when it does not say."""
    import av

    try:
        with av.open(str(path)) as container:
            stream = next((s for s in container.streams if s.type == "audio"), None)
            if stream is None:
                return None
            if stream.duration is not None and stream.time_base is not None:
                return float(stream.duration * stream.time_base)
            return float(container.duration) / 1e6 if container.duration else None
    except Exception:
        return None


def iter_blocks(path: Path, block: int = BLOCK, sr: int = SAMPLE_RATE) -> Iterator[np.ndarray]:
    """Mono float32 blocks of ``block`` samples at ``sr`` (the last one shorter); InputError when the
    file has no sound or cannot be decoded."""
    import av

    try:
        container = av.open(str(path))
    except Exception as exc:
        raise InputError(f"unreadable audio in {path}: {type(exc).__name__}") from None
    with container:
        stream = next((s for s in container.streams if s.type == "audio"), None)
        if stream is None:
            raise InputError(f"no sound track in {path}")
        resampler = av.AudioResampler(format="flt", layout="mono", rate=sr)
        pending: list[np.ndarray] = []
        held = 0
        try:
            for frame in container.decode(stream):
                for out in resampler.resample(frame):
                    chunk = out.to_ndarray().reshape(-1).astype(np.float32, copy=False)
                    pending.append(chunk)
                    held += len(chunk)
                    while held >= block:
                        data = np.concatenate(pending)
                        yield data[:block]
                        pending, held = [data[block:]], held - block
            for out in resampler.resample(None):  # the resampler's tail
                pending.append(out.to_ndarray().reshape(-1).astype(np.float32, copy=False))
        except InputError:
            raise
        except (av.error.FFmpegError, ValueError) as exc:
            raise InputError(f"unreadable audio in {path}: {type(exc).__name__}") from None
        rest = np.concatenate(pending) if pending else np.zeros(0, np.float32)
        for start in range(0, len(rest), block):
            yield rest[start:start + block]


def load(path: Path, sr: int = SAMPLE_RATE) -> np.ndarray:
    """The whole signal (short files, tests)."""
    blocks = list(iter_blocks(path, sr=sr))
    return np.concatenate(blocks) if blocks else np.zeros(0, np.float32)
