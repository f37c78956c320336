"""Decoding only the frames a pass needs: a stream whose unneeded frames are left undecoded where
no other frame depends on them (the note-planned hand passes, :mod:`apfd.hands.planned`), and a
sample of frames read by seeking to the keyframe before each (the keyboard's, a still's)."""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from apfd.keyboard.orientation import Orientation
from apfd.video import (FrameGuard, LazyFrame, check_frame_size, display_rotation, iter_lazy_frames, open_video, turning,
                        upright)


def iter_needed_frames(path: Path, needed: Callable[[int], bool],
                       orientation: Orientation | None = None) -> Iterator[tuple[int, LazyFrame]]:
    """Like :func:`iter_lazy_frames` (frames turned by ``orientation`` where given), but a frame
    that ``needed(index)`` refuses is not decoded
    where no other frame depends on it (FFmpeg's ``skip_frame`` = non-reference, set packet by
    packet); every frame that is decoded is yielded, the needed ones always.

    A Bach pass that needs a fifth of the frames costs 0.65x of a full decode (its non-reference
    B frames are half of them); a stream without such frames costs what a full decode does. The
    frames' indices come from their presentation times, ranked; a stream whose packets lack them
    (or repeat one) is decoded whole, counted as :func:`iter_lazy_frames` counts.
    """
    import av

    from apfd import stop

    order = _presentation_order(path)
    if order is None:
        yield from iter_lazy_frames(path, orientation=orientation)
        return
    guard = FrameGuard(path)
    turn = turning(orientation)
    with open_video(path) as container:
        vs = container.streams.video[0]
        vs.thread_count = 1
        cc = vs.codec_context
        try:
            for packet in container.demux(vs):
                stop.check()
                if packet.pts is not None and packet.pts in order:
                    cc.skip_frame = "DEFAULT" if needed(order[packet.pts]) else "NONREF"
                for frame in cc.decode(packet):
                    i = order.get(frame.pts) if frame.pts is not None else None
                    if i is not None:
                        yield i, LazyFrame(frame, guard.check(frame, i), turn)
        except av.FFmpegError:  # a damaged stream ends where it breaks, as in iter_lazy_frames
            return


def _presentation_order(path: Path) -> dict[int, int] | None:
    """pts -> frame index (the rank of its presentation time) of the first video stream's packets;
    None where a packet has no pts or two share one (the caller decodes every frame then)."""
    import av

    try:
        with av.open(str(path)) as container:
            vs = container.streams.video[0]
            pts = [p.pts for p in container.demux(vs) if p.size]
    except (OSError, av.FFmpegError):
        return None
    if not pts or any(p is None for p in pts) or len(set(pts)) != len(pts):
        return None
    return {p: i for i, p in enumerate(sorted(pts))}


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

    from apfd import stop

    wanted = sorted(set(int(i) for i in indices))
    out: dict[int, np.ndarray] = {}
    if not wanted:
        return out
    with av.open(str(path)) as container:
        vs = container.streams.video[0]
        vs.thread_type = "AUTO"
        rate = vs.average_rate or vs.base_rate or vs.guessed_rate
        fps, tb, start = float(rate), vs.time_base, vs.start_time or 0
        rotation = None
        if keyframes is None:
            keyframes = keyframe_indices(path, fps)
        frames: Iterator | None = None
        pos = -1
        checked: tuple[int, int] | None = None
        for idx in wanted:
            if frames is None or idx - pos > idx - _keyframe_before(keyframes, idx) + 1:
                container.seek(start + int(round(idx / fps / tb)), stream=vs, backward=True, any_frame=False)
                frames = container.decode(vs)
            for frame in frames:
                stop.check()
                pos = round(float((frame.pts - start) * tb) * fps) if frame.pts is not None else pos + 1
                if pos >= idx:
                    if (frame.width, frame.height) != checked:  # the settings are read once a size
                        check_frame_size(frame.width, frame.height, path)
                        checked = (frame.width, frame.height)
                    rotation = display_rotation(frame) if rotation is None else rotation
                    out[idx] = upright(frame.to_ndarray(format="bgr24"), rotation)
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
