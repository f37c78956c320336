"""Decoding only the frames a pass needs: a frame no one needs is left undecoded where no other
frame depends on it (the note-planned hand passes, :mod:`apfd.hands.planned`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from apfd.errors import InputError
from apfd.video import LazyFrame, check_frame_size, display_rotation, iter_lazy_frames


def iter_needed_frames(path: Path, needed: Callable[[int], bool]) -> Iterator[tuple[int, LazyFrame]]:
    """Like :func:`iter_lazy_frames`, but a frame that ``needed(index)`` refuses is not decoded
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
        yield from iter_lazy_frames(path)
        return
    try:
        container = av.open(str(path))
    except (OSError, av.FFmpegError) as exc:
        raise InputError(f"cannot decode video {path}: {exc}".replace("\n", " ")) from None
    size = None
    with container:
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
                    if i is None:
                        continue
                    if (frame.width, frame.height) != size:
                        if size is not None:
                            raise InputError(f"video changes its frame size midway ({size[0]}x{size[1]} to "
                                             f"{frame.width}x{frame.height} at frame {i}): {path}")
                        check_frame_size(frame.width, frame.height, path)
                        size, rotation = (frame.width, frame.height), display_rotation(frame)
                    yield i, LazyFrame(frame, rotation)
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
