"""A video as another camera would show it: every frame turned (``Orientation``), re-encoded.

For the orientation tests and measurements: a rendered performance (or a real take, into /tmp)
filmed from the far side (turned 180°), mirrored, sideways or at an angle, with the same frames,
frame rate and frame times as the source, so its notes, offset and fingering are the source's.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

from apfd.keyboard.orientation import Orientation


def turned_video(src: Path, dst: Path, turn: Orientation, crf: int = 8) -> int:
    """Write ``src`` with every frame turned by ``turn`` to ``dst`` (H.264, no audio); returns the
    frames written. An angled turn's canvas beyond the frame is black, as a rotated recording's.
    Near-lossless by default: a copy at crf 16 of the noisiest synthetic case (blur + noise) moved
    2 of its 143 notes to a neighbouring finger when mirrored (the encoder's, not the turn's: at crf
    8 none), so that the copies measure the orientation, not the encoder."""
    import av

    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with av.open(str(src)) as inp, av.open(str(dst), mode="w", format="mp4") as out:
        vin = inp.streams.video[0]
        rate = vin.average_rate or vin.guessed_rate or Fraction(25)
        vs = None
        for frame in inp.decode(vin):
            img = turn.apply(frame.to_ndarray(format="bgr24"))
            if vs is None:
                h, w = img.shape[:2]
                vs = out.add_stream("libx264", rate=Fraction(rate).limit_denominator(100000))
                vs.width, vs.height, vs.pix_fmt = w - w % 2, h - h % 2, "yuv420p"
                vs.options = {"crf": str(crf), "preset": "veryfast"}
            vf = av.VideoFrame.from_ndarray(img[: vs.height, : vs.width], format="bgr24")
            vf.pts = n
            for pkt in vs.encode(vf):
                out.mux(pkt)
            n += 1
        if vs is not None:
            for pkt in vs.encode():
                out.mux(pkt)
    return n
