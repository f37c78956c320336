"""Video probing and decoding (PyAV for container facts and the tracker's frames, OpenCV for
the other frame readers)."""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np

from apfd.errors import InputError
from apfd.keyboard.orientation import Orientation

T = TypeVar("T")


@dataclass(frozen=True)
class VideoInfo:
    path: Path
    fps: float
    n_frames: int  # frames there are: the stream's packets, counted (never rate x duration)
    width: int  # as displayed: after the rotation of the container's display matrix
    height: int
    has_audio: bool
    rotation: int = 0  # degrees the decoded frames are turned to be upright (0, 90, 180, 270)
    sha256: str | None = None  # the content probed; a stage that reads the file checks it is still this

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


def content_sha256(path: Path) -> str:
    """sha256 of the file's bytes now (not memoised: for checking that a file did not change)."""
    import hashlib

    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


#: frames at most this much wider than tall (or taller than wide): the hand search tiles the
#: frame by its height, so a 10000x10 image would be 7500 tiles (7 GB)
MAX_ASPECT = 16.0
MIN_SIDE = 16


def check_frame_size(width: int, height: int, path: Path, what: str = "video frames") -> None:
    """The pixel limit (``APFD_MAX_PIXELS``) and a sane shape, from a header: before any decoding."""
    from apfd.config import settings

    limit = settings().max_pixels
    are = "are" if what.endswith("s") else "is"
    if width <= 0 or height <= 0:
        raise InputError(f"{what} {are} without a size ({width}x{height}): {path}")
    if width * height > limit:
        raise InputError(f"{what} {are} {width}x{height}, over the limit of {limit} pixels (APFD_MAX_PIXELS): {path}")
    if min(width, height) < MIN_SIDE or max(width, height) > MAX_ASPECT * min(width, height):
        raise InputError(f"{what} {are} {width}x{height}: not a picture of a keyboard or hands (a side under "
                         f"{MIN_SIDE} px or more than {MAX_ASPECT:g} times the other): {path}")


def display_rotation(frame: object) -> int:
    """Degrees to turn a decoded frame clockwise to display it (from its display matrix)."""
    try:
        r = int(round(float(getattr(frame, "rotation", 0) or 0)))
    except (TypeError, ValueError):
        return 0
    return (-r) % 360


def upright(image: np.ndarray, rotation: int) -> np.ndarray:
    """A decoded frame turned as its display matrix says (what OpenCV's reader does itself)."""
    if rotation == 90:
        return cv2.rotate(image, cv2.ROTATE_90_CLOCKWISE)
    if rotation == 180:
        return cv2.rotate(image, cv2.ROTATE_180)
    if rotation == 270:
        return cv2.rotate(image, cv2.ROTATE_90_COUNTERCLOCKWISE)
    return image


#: a container's claim (its frame count, or its duration) this much above what is there: truncated
TRUNCATED_SHARE = 0.9


def probe(path: Path) -> VideoInfo:
    """Open a video and read its facts; raise InputError if it cannot be decoded.

    What it costs is bounded by what is there: the frame count is the stream's packets, counted
    (demuxed, not decoded), never the container's rate x duration; frame size, frame count and
    duration are checked against ``APFD_MAX_*`` from the headers and packets before any frame is
    decoded. A container that claims (far) more frames or time than its packets hold is
    truncated or damaged: an error, never a partial result.
    """
    import av  # PyAV: container, stream and audio facts that OpenCV does not expose

    from apfd.config import settings

    s = settings()
    path = check_file(path, "video")
    digest = content_sha256(path)
    try:
        with av.open(str(path)) as container:
            fmt = container.format.name or ""
            if fmt == "image2" or fmt.endswith("_pipe"):
                raise InputError(f"not a video but a still image ({fmt}): {path}")
            vstreams = [st for st in container.streams if st.type == "video"]
            has_audio = any(st.type == "audio" for st in container.streams)
            if not vstreams:
                raise InputError(f"no video stream in {path}")
            vs = vstreams[0]
            rate = vs.average_rate or vs.base_rate or vs.guessed_rate
            fps = float(rate) if rate else 0.0
            cc = vs.codec_context
            if cc.width and cc.height:
                check_frame_size(cc.width, cc.height, path)
            claimed = int(vs.frames or 0)
            tb = float(vs.time_base) if vs.time_base else 0.0
            claimed_s = float(vs.duration * vs.time_base) if vs.duration and vs.time_base else None
            if claimed_s is None and container.duration and len(container.streams) == 1:
                claimed_s = container.duration / 1e6  # e.g. Matroska: the segment's duration (AV_TIME_BASE)
            n, damaged, first_pts, last_pts = _count_packets(container, vs, s.max_frames, path)
        frame = None
        if n:
            with av.open(str(path)) as container:  # from the start again (a seek may not be possible)
                frame = next((f for f in _decode_some(container, container.streams.video[0])), None)
    except InputError:
        raise
    except Exception as exc:  # PyAV raises many types for corrupt data
        raise InputError(f"unreadable video {path}: {type(exc).__name__}") from None
    if claimed and n < TRUNCATED_SHARE * claimed and claimed - n >= 2:
        raise InputError(f"video is truncated: {n} of the {claimed} frames its container lists are there: {path}")
    if frame is None or n == 0:
        raise InputError(f"video has no decodable frames: {path}")
    check_frame_size(frame.width, frame.height, path)
    if not fps or fps <= 0 or not np.isfinite(fps):
        raise InputError(f"video has no frame rate: {path}")
    span = (last_pts - first_pts) * tb + 1.0 / fps if tb and first_pts is not None else None
    if claimed_s and span is not None and span < TRUNCATED_SHARE * claimed_s - 1.0:
        raise InputError(f"video is truncated: its frames end at {span:.1f} s of the {claimed_s:.1f} s "
                         f"its container claims: {path}")
    if span is not None and span > 1.0 and not 0.5 <= (n / fps) / span <= 2.0 and abs(n / fps - span) > 1.0:
        raise InputError(f"video frame times do not match its frame rate: {n} frames over {span:.1f} s, "
                         f"but {fps:g} fps claimed (a damaged or crafted file): {path}")
    duration = n / fps
    if duration > s.max_duration_s:
        raise InputError(f"video is {duration:.0f} s long, over the limit of {s.max_duration_s:.0f} s "
                         f"(APFD_MAX_DURATION_S): {path}")
    rotation = display_rotation(frame)
    w, h = (frame.height, frame.width) if rotation in (90, 270) else (frame.width, frame.height)
    return VideoInfo(path=path, fps=fps, n_frames=n, width=w, height=h, has_audio=has_audio, rotation=rotation,
                     sha256=digest)


def _count_packets(container, vs, limit: int, path: Path) -> tuple[int, bool, int | None, int | None]:
    """(video packets with data, whether demuxing broke off, first and last pts); InputError past ``limit``.
    A damaged end only ends the count: what is there is what the claims are checked against."""
    import av

    n, first, last, damaged = 0, None, None, False
    try:
        for packet in container.demux(vs):
            if packet.size == 0:
                continue
            n += 1
            if n > limit:
                raise InputError(f"video has over {limit} frames, over the limit (APFD_MAX_FRAMES): {path}")
            if packet.pts is not None:
                first = packet.pts if first is None else min(first, packet.pts)
                last = packet.pts if last is None else max(last, packet.pts)
    except av.FFmpegError:
        damaged = True
    return n, damaged, first, last


def _decode_some(container, vs, packets: int = 64):
    """Frames decoded from the first ``packets`` packets (a stream's first frame may need a few)."""
    import av

    try:
        for k, packet in enumerate(container.demux(vs)):
            if k >= packets:
                return
            for frame in packet.decode():
                yield frame
                return
    except av.FFmpegError:
        return


def open_capture(path: Path) -> cv2.VideoCapture:
    """OpenCV's FFmpeg reader with one decoding thread: FFmpeg's default thread pool spends
    3.0-3.5 ms of CPU a Bach frame against 1.9-2.1 ms single-threaded, and decoding already runs
    beside the models (``prefetch``)."""
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, 1])
    return cap if cap.isOpened() else cv2.VideoCapture(str(path))


def iter_frames(path: Path, start: int = 0, stop: int | None = None, step: int = 1,
                orientation: Orientation | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Yield (frame index, BGR frame) for every ``step``-th frame from ``start`` to ``stop``,
    turned by ``orientation`` (the keyboard's: upright) where it is given.

    Frames in between are only grabbed (decoded, not converted to BGR), which
    costs ~60 % of a full read.
    """
    turn = turning(orientation)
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
            yield i, (frame if turn is None else turn.apply(frame))
            i += 1
    finally:
        cap.release()


#: 8-bit pixel formats whose first plane is the luma, one byte a pixel
LUMA_FIRST = frozenset({"yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv444p", "yuvj444p", "nv12", "nv21"})


class LazyFrame:
    """A decoded frame kept as FFmpeg gave it, converted to BGR only when first asked for.

    The hand tracker looks at fewer than half of the frames (its anchors and the looks between,
    docs/speed.md), so the colour conversion of the others is never paid: PyAV decodes a Bach
    frame in ~1.4 ms of CPU against ~2.1 ms decoded and converted by OpenCV. The conversion is
    FFmpeg's swscale with OpenCV's settings (bicubic), so the pixels are the same as OpenCV's.
    ``turn``: the keyboard's orientation, applied after the display matrix's rotation (None: none).
    """

    __slots__ = ("_frame", "_bgr", "_rotation", "_turn")

    def __init__(self, frame: object, rotation: int = 0, turn: Orientation | None = None) -> None:
        self._frame: object | None = frame
        self._bgr: np.ndarray | None = None
        self._rotation = rotation
        self._turn = turn

    def grey(self) -> np.ndarray:
        """The frame's brightness, upright and turned as :meth:`bgr`: an upright 8-bit planar YUV
        frame's luma plane itself (no copy, no conversion: its range is the codec's, which a
        relative measure does not mind; ~0.01 ms against ~0.5 for a grey conversion), else grey."""
        if self._bgr is not None:
            return cv2.cvtColor(self._bgr, cv2.COLOR_BGR2GRAY)
        frame = self._frame
        if frame.format.name in LUMA_FIRST and self._rotation == 0 and self._turn is None:
            plane = frame.planes[0]
            return np.frombuffer(plane, np.uint8).reshape(frame.height, plane.line_size)[:, :frame.width]
        grey = upright(frame.to_ndarray(format="gray"), self._rotation)
        return grey if self._turn is None else self._turn.apply(grey)

    def bgr(self) -> np.ndarray:
        if self._bgr is None:
            bgr = upright(_reformatter().reformat(self._frame, format="bgr24", interpolation="BICUBIC").to_ndarray(),
                          self._rotation)
            self._bgr = bgr if self._turn is None else self._turn.apply(bgr)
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


def iter_lazy_frames(path: Path, step: int = 1,
                     orientation: Orientation | None = None) -> Iterator[tuple[int, LazyFrame]]:
    """Yield (frame index, :class:`LazyFrame`) for every ``step``-th frame, decoded by PyAV with
    one thread (FFmpeg's pool competes with the models, see :func:`open_capture`).

    Frames come upright (the display matrix's rotation applied, then ``orientation``, the
    keyboard's, where it is given and not the identity). Every decoded frame is held to
    the first one's size and to ``APFD_MAX_PIXELS`` (a stream may change size midway), and a
    stop request (:mod:`apfd.stop`) ends the loop at the next frame.
    """
    import av

    from apfd import stop

    step = max(1, int(step))
    guard = FrameGuard(path)
    turn = turning(orientation)
    with open_video(path) as container:
        vs = container.streams.video[0]
        vs.thread_count = 1
        try:
            for i, frame in enumerate(container.decode(vs)):
                stop.check()
                rotation = guard.check(frame, i)
                if i % step == 0:
                    yield i, LazyFrame(frame, rotation, turn)
        except av.FFmpegError:  # a damaged stream ends where it breaks, as OpenCV's reader does
            return


def turning(orientation: Orientation | None) -> Orientation | None:
    """The orientation to apply to decoded frames, None where there is nothing to do (upright)."""
    return orientation if orientation is not None and not orientation.is_identity else None


def open_video(path: Path):
    """The PyAV container of ``path``; InputError (one line) if it cannot be opened."""
    import av

    try:
        return av.open(str(path))
    except (OSError, av.FFmpegError) as exc:
        raise InputError(f"cannot decode video {path}: {exc}".replace("\n", " ")) from None


class FrameGuard:
    """Holds every decoded frame of a stream to the first one's size and to ``APFD_MAX_PIXELS`` (a
    stream may change size midway); :meth:`check` gives the rotation that makes it upright."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size: tuple[int, int] | None = None
        self.rotation = 0

    def check(self, frame: object, index: int) -> int:
        size = (frame.width, frame.height)  # type: ignore[attr-defined]
        if size != self.size:
            if self.size is not None:
                raise InputError(f"video changes its frame size midway ({self.size[0]}x{self.size[1]} to "
                                 f"{size[0]}x{size[1]} at frame {index}): {self.path}")
            check_frame_size(size[0], size[1], self.path)
            self.size, self.rotation = size, display_rotation(frame)
        return self.rotation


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


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from an image's header (PyAV's image demuxers: nothing decoded), or None."""
    import av

    try:
        with av.open(str(path)) as container:
            cc = container.streams.video[0].codec_context
            return (cc.width, cc.height) if cc.width and cc.height else None
    except Exception:
        return None


def load_image(path: Path) -> np.ndarray:
    """An image as BGR; its size is checked against ``APFD_MAX_PIXELS`` from its header first."""
    path = check_file(path, "image")
    size = image_size(path)
    if size is not None:
        check_frame_size(*size, path, what="image")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"unreadable image: {path}")
    check_frame_size(img.shape[1], img.shape[0], path, what="image")
    return img
