"""Video probing and decoding (PyAV for container facts and the tracker's frames, OpenCV for
the other frame readers)."""

from __future__ import annotations

import bisect
import queue
import threading
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np

from apfd.errors import InputError

T = TypeVar("T")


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


def open_capture(path: Path) -> cv2.VideoCapture:
    """OpenCV's FFmpeg reader with one decoding thread: FFmpeg's default thread pool spends
    3.0-3.5 ms of CPU a Bach frame against 1.9-2.1 ms single-threaded, and decoding already runs
    beside the models (``prefetch``)."""
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, 1])
    return cap if cap.isOpened() else cv2.VideoCapture(str(path))


def iter_frames(path: Path, start: int = 0, stop: int | None = None,
                step: int = 1) -> Iterator[tuple[int, np.ndarray]]:
    """Yield (frame index, BGR frame) for every ``step``-th frame from ``start`` to ``stop``.

    Frames in between are only grabbed (decoded, not converted to BGR), which
    costs ~60 % of a full read.
    """
    step = max(1, int(step))
    cap = open_capture(path)
    try:
        if start:
            cap.set(cv2.CAP_PROP_POS_FRAMES, start)
        i = start
        while stop is None or i < stop:
            if (i - start) % step:
                if not cap.grab():
                    return
                i += 1
                continue
            ok, frame = cap.read()
            if not ok:
                return
            yield i, frame
            i += 1
    finally:
        cap.release()


class LazyFrame:
    """A decoded frame kept as FFmpeg gave it, converted to BGR only when first asked for.

    The hand tracker looks at fewer than half of the frames (its anchors and the looks between,
    docs/speed.md), so the colour conversion of the others is never paid: PyAV decodes a Bach
    frame in ~1.4 ms of CPU against ~2.1 ms decoded and converted by OpenCV. The conversion is
    FFmpeg's swscale with OpenCV's settings (bicubic), so the pixels are the same as OpenCV's.
    """

    __slots__ = ("_frame", "_bgr")

    def __init__(self, frame: object) -> None:
        self._frame: object | None = frame
        self._bgr: np.ndarray | None = None

    def bgr(self) -> np.ndarray:
        if self._bgr is None:
            self._bgr = _reformatter().reformat(self._frame, format="bgr24", interpolation="BICUBIC").to_ndarray()
            self._frame = None
        return self._bgr


_local = threading.local()


def _reformatter() -> object:
    """This thread's swscale context cache (a fresh one per conversion costs ~1 ms more)."""
    if not hasattr(_local, "reformatter"):
        from av.video.reformatter import VideoReformatter

        _local.reformatter = VideoReformatter()
    return _local.reformatter


def as_bgr(frame: "np.ndarray | LazyFrame") -> np.ndarray:
    """The BGR image of a frame from :func:`iter_frames` or :func:`iter_lazy_frames`."""
    return frame.bgr() if isinstance(frame, LazyFrame) else frame


def iter_lazy_frames(path: Path, step: int = 1) -> Iterator[tuple[int, LazyFrame]]:
    """Yield (frame index, :class:`LazyFrame`) for every ``step``-th frame, decoded by PyAV with
    one thread (FFmpeg's pool competes with the models, see :func:`open_capture`)."""
    import av

    step = max(1, int(step))
    try:
        container = av.open(str(path))
    except (OSError, av.FFmpegError) as exc:
        raise InputError(f"cannot decode video {path}: {exc}".replace("\n", " ")) from None
    with container:
        vs = container.streams.video[0]
        vs.thread_count = 1
        try:
            for i, frame in enumerate(container.decode(vs)):
                if i % step == 0:
                    yield i, LazyFrame(frame)
        except av.FFmpegError:  # a damaged stream ends where it breaks, as OpenCV's reader does
            return


def prefetch(items: Iterable[T], depth: int = 4) -> Iterator[T]:
    """Iterate ``items`` from a background thread, ``depth`` ahead: decoding (which releases
    the GIL) overlaps the caller's work. Errors in the producer are re-raised here; leaving
    the loop early stops the producer."""
    q: queue.Queue = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()
    done = object()

    def put(item: object) -> bool:
        """Hand ``item`` over unless the consumer has left (then never block on a full queue)."""
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put(item):
                    return
            put(done)
        except BaseException as exc:  # handed to the consumer
            put(exc)

    worker = threading.Thread(target=produce, name="apfd-decode", daemon=True)
    worker.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        worker.join(timeout=5)


def _keyframe_before(keyframes: Sequence[int], idx: int) -> int:
    i = bisect.bisect_right(keyframes, idx) - 1
    return keyframes[i] if i >= 0 else 0


def decode_cost(indices: Iterable[int], keyframes: Sequence[int]) -> int:
    """Frames :func:`read_frames` decodes to read ``indices``: for each target, on from the
    last one read or from the keyframe before it, whichever is nearer."""
    pos, cost = -1, 0
    for idx in sorted(set(int(i) for i in indices)):
        seek = idx - _keyframe_before(keyframes, idx) + 1
        cost += min(idx - pos, seek) if pos >= 0 else seek
        pos = idx
    return cost


def read_frames(path: Path, indices: Iterable[int],
                keyframes: Sequence[int] | None = None) -> dict[int, np.ndarray]:
    """Read the given frames (BGR). PyAV decodes on from the last frame read, or seeks to the
    keyframe before the target when that is nearer (a target on a keyframe costs one frame)."""
    import av

    wanted = sorted(set(int(i) for i in indices))
    out: dict[int, np.ndarray] = {}
    if not wanted:
        return out
    with av.open(str(path)) as container:
        vs = container.streams.video[0]
        vs.thread_type = "AUTO"
        rate = vs.average_rate or vs.base_rate or vs.guessed_rate
        fps, tb, start = float(rate), vs.time_base, vs.start_time or 0
        if keyframes is None:
            keyframes = keyframe_indices(path, fps)
        frames: Iterator | None = None
        pos = -1
        for idx in wanted:
            if frames is None or idx - pos > idx - _keyframe_before(keyframes, idx) + 1:
                container.seek(start + int(round(idx / fps / tb)), stream=vs, backward=True, any_frame=False)
                frames = container.decode(vs)
            for frame in frames:
                pos = round(float((frame.pts - start) * tb) * fps) if frame.pts is not None else pos + 1
                if pos >= idx:
                    out[idx] = frame.to_ndarray(format="bgr24")
                    break
            else:
                break
    return out


def sample_frame_indices(n_frames: int, n: int, seed: int = 0) -> list[int]:
    """``n`` seeded random frame indices spread over the video (stratified)."""
    n = max(1, min(n, n_frames))
    rng = np.random.default_rng(seed)
    edges = np.linspace(0, n_frames, n + 1)
    return sorted({int(min(n_frames - 1, rng.uniform(a, b))) for a, b in zip(edges[:-1], edges[1:])})


def keyframe_indices(path: Path, fps: float) -> list[int]:
    """Indices of the video's keyframes, from the container's packets (demuxed, not decoded)."""
    import av

    out: set[int] = set()
    try:
        with av.open(str(path)) as container:
            vs = container.streams.video[0]
            start = vs.start_time or 0
            for packet in container.demux(vs):
                if packet.is_keyframe and packet.pts is not None:
                    out.add(max(0, round(float((packet.pts - start) * vs.time_base) * fps)))
    except Exception:  # an unreadable index only loses the shortcut: callers fall back to seeking
        return []
    return sorted(out)


def cheap_sample_indices(n_frames: int, n: int, keyframes: Sequence[int], seed: int = 0,
                         budget: int = 1000, reach: int = 50, at_least: int = 8) -> list[int]:
    """:func:`sample_frame_indices`, or, when reading those would decode more than ``budget``
    frames (long GOPs: ~90 frames a target on Bach's 10-s GOP), targets moved to the keyframe
    before them when they lie more than ``reach`` frames after it. When that leaves fewer
    than ``at_least`` distinct frames, the unmoved targets fill up the rest."""
    targets = sample_frame_indices(n_frames, n, seed)
    if not keyframes or decode_cost(targets, keyframes) <= budget:
        return targets
    keys = sorted(keyframes)
    before = [_keyframe_before(keys, t) for t in targets]
    chosen = {t if t - k <= reach else k for t, k in zip(targets, before)}
    for t in targets:
        if len(chosen) >= min(at_least, len(targets)):
            break
        chosen.add(t)
    return sorted(chosen)


def load_image(path: Path) -> np.ndarray:
    path = check_file(path, "image")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"unreadable image: {path}")
    return img
