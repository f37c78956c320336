"""Video probing and decoding (PyAV for container facts, OpenCV for frames)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from apfd.errors import InputError


@dataclass(frozen=True)
class VideoInfo:
    path: Path
    fps: float
    n_frames: int
    width: int
    height: int
    has_audio: bool

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps if self.fps > 0 else 0.0


def check_file(path: Path, what: str) -> Path:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{what} not found: {path}")
    if not path.is_file():
        raise InputError(f"{what} is not a file: {path}")
    if path.stat().st_size == 0:
        raise InputError(f"{what} is empty: {path}")
    return path


def probe(path: Path) -> VideoInfo:
    """Open a video and read its facts; raise InputError if it cannot be decoded."""
    import av  # PyAV: container, stream and audio facts that OpenCV does not expose

    path = check_file(path, "video")
    try:
        with av.open(str(path)) as container:
            fmt = container.format.name or ""
            if fmt == "image2" or fmt.endswith("_pipe"):
                raise InputError(f"not a video but a still image ({fmt}): {path}")
            vstreams = [s for s in container.streams if s.type == "video"]
            has_audio = any(s.type == "audio" for s in container.streams)
            if not vstreams:
                raise InputError(f"no video stream in {path}")
            vs = vstreams[0]
            rate = vs.average_rate or vs.base_rate or vs.guessed_rate
            fps = float(rate) if rate else 0.0
    except InputError:
        raise
    except Exception as exc:  # PyAV raises many types for corrupt data
        raise InputError(f"unreadable video {path}: {type(exc).__name__}") from None

    cap = cv2.VideoCapture(str(path))
    try:
        ok, frame = cap.read()
        if not ok or frame is None:
            raise InputError(f"video has no decodable frames: {path}")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cv_fps = float(cap.get(cv2.CAP_PROP_FPS))
    finally:
        cap.release()
    fps = fps if fps > 0 else cv_fps
    if not fps or fps <= 0 or not np.isfinite(fps):
        raise InputError(f"video has no frame rate: {path}")
    h, w = frame.shape[:2]
    return VideoInfo(path=path, fps=fps, n_frames=max(n, 1), width=w, height=h, has_audio=has_audio)


def iter_frames(path: Path, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Yield (frame index, BGR frame) sequentially from ``start`` to ``stop`` (exclusive)."""
    cap = cv2.VideoCapture(str(path))
    try:
        if start:
            cap.set(cv2.CAP_PROP_POS_FRAMES, start)
        i = start
        while stop is None or i < stop:
            ok, frame = cap.read()
            if not ok:
                return
            yield i, frame
            i += 1
    finally:
        cap.release()


def read_frames(path: Path, indices: Iterable[int]) -> dict[int, np.ndarray]:
    """Read the given frames; sequential grabs are used between close indices."""
    wanted = sorted(set(int(i) for i in indices))
    out: dict[int, np.ndarray] = {}
    if not wanted:
        return out
    cap = cv2.VideoCapture(str(path))
    try:
        pos = -1
        for idx in wanted:
            if idx <= pos or idx - pos > 30:
                cap.set(cv2.CAP_PROP_POS_FRAMES, idx)
                pos = idx - 1
            while pos < idx - 1:
                if not cap.grab():
                    return out
                pos += 1
            ok, frame = cap.read()
            pos += 1
            if not ok:
                break
            out[idx] = frame
    finally:
        cap.release()
    return out


def sample_frame_indices(n_frames: int, n: int, seed: int = 0) -> list[int]:
    """``n`` seeded random frame indices spread over the video (stratified)."""
    n = max(1, min(n, n_frames))
    rng = np.random.default_rng(seed)
    edges = np.linspace(0, n_frames, n + 1)
    return sorted({int(min(n_frames - 1, rng.uniform(a, b))) for a, b in zip(edges[:-1], edges[1:])})


def load_image(path: Path) -> np.ndarray:
    path = check_file(path, "image")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"unreadable image: {path}")
    return img
