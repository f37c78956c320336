"""The appendix-style overlay video: keyboard, hands and the finger that played each key.

A reader checks a video's fingering by eye: every pressed key is filled in the
colour of its finger (the same colour as that fingertip's dot), with its note
name and confidence beside it. Frames are decoded, drawn and encoded one at a
time, so a long video never sits in memory; a preview PNG and a short clip can
be written in the same pass.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa

from apfd.contract import FINGERS
from apfd.errors import InputError
from apfd.keyboard.geometry import KeyboardGeometry, note_name
from apfd.outputs.drawing import FINGER_COLOURS, UNKNOWN_COLOUR, draw_hand, draw_legend, finger_index, label_box
from apfd.results import Results, check_video_matches, load_results

FILL_ALPHA = 0.5


@dataclass(frozen=True)
class Presses:
    """The notes as arrays in video time, for finding the keys down in a frame."""

    pitch: np.ndarray
    start: np.ndarray
    end: np.ndarray
    finger: np.ndarray  # contract index 0..9, -1 unknown
    confidence: np.ndarray  # NaN unknown

    @classmethod
    def from_table(cls, notes: pa.Table) -> "Presses":
        d = notes.select(["pitch", "onset_s", "offset_s", "video_time_s", "hand", "finger", "confidence"]).to_pydict()
        start = np.asarray(d["video_time_s"], dtype=np.float64)
        dur = np.maximum(np.asarray(d["offset_s"], np.float64) - np.asarray(d["onset_s"], np.float64), 0.0)
        fi = [finger_index(h, f) for h, f in zip(d["hand"], d["finger"])]
        return cls(np.asarray(d["pitch"], dtype=np.int64), start, start + dur,
                   np.array([-1 if i is None else i for i in fi], dtype=np.int64),
                   np.array([np.nan if c is None else c for c in d["confidence"]], dtype=np.float64))

    def active(self, t: float) -> np.ndarray:
        """Indices of the notes sounding at video time ``t`` (at least one frame each)."""
        return np.nonzero((self.start <= t) & ((t < self.end) | (np.abs(t - self.start) < 1e-9)))[0]

    def busiest_time(self, times: np.ndarray) -> float:
        """The frame time with the most keys down (fingered ones first): the preview frame."""
        if len(self.start) == 0 or len(times) == 0:
            return float(times[len(times) // 2]) if len(times) else 0.0
        down = (self.start[None, :] <= times[:, None]) & (times[:, None] < self.end[None, :])
        score = (down & (self.finger >= 0)[None, :]).sum(1) * 1000 + down.sum(1)
        return float(times[int(np.argmax(score))])

    def busiest_window(self, seconds: float, duration: float) -> float:
        """Start of the ``seconds`` window with the most fingered onsets: the clip."""
        if duration <= seconds or len(self.start) == 0:
            return 0.0
        starts = np.arange(0.0, duration - seconds + 1e-9, 0.25)
        fingered = self.start[self.finger >= 0]
        counts = [np.count_nonzero((fingered >= s) & (fingered < s + seconds)) for s in starts]
        return float(starts[int(np.argmax(counts))])


def keyboard_layer(img: np.ndarray, keyboard: KeyboardGeometry, polygons: dict[int, np.ndarray]) -> np.ndarray:
    """What the overlay draws of the keyboard on ``img``: the quad in red, white-key outlines green,
    black-key outlines magenta and the name of every C at its front edge. (Not
    ``apfd.keyboard.draw.draw_keyboard``, the detector's debug drawing: every name, the fit's verdict
    and its worst keys in yellow, too busy under the fingers' colours.)"""
    from apfd.keyboard.geometry import is_black

    for pitch, poly in polygons.items():
        colour = (255, 0, 255) if is_black(pitch) else (0, 200, 0)
        cv2.polylines(img, [poly], True, colour, 1, cv2.LINE_AA)
    cv2.polylines(img, [np.round(keyboard.corners).astype(np.int32)], True, (0, 0, 255), 2, cv2.LINE_AA)
    lay = keyboard.layout
    scale = float(np.clip(keyboard.width_px / max(1, lay.n_white) / 40.0, 0.22, 0.6))
    for pitch in lay.pitches:
        if pitch % 12:
            continue
        x, y = keyboard.to_image(np.array([[lay.centre_x(pitch), 0.96]]))[0]
        name = note_name(pitch)
        (tw, _), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        cv2.putText(img, name, (int(x - tw / 2), int(y)), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 255), 1, cv2.LINE_AA)
    return img


class OverlayPainter:
    """Draws one frame's overlay; the keyboard layer is drawn once and pasted."""

    def __init__(self, keyboard: KeyboardGeometry, shape: tuple[int, int]) -> None:
        self.keyboard = keyboard
        self.shape = shape
        self.polygons = {p: np.round(poly).astype(np.int32) for p, poly in keyboard.key_polygons().items()}
        layer = keyboard_layer(np.zeros((*shape, 3), np.uint8), keyboard, self.polygons)
        self.layer_mask = layer.any(axis=2)
        self.layer = layer
        self.scale = float(np.clip(keyboard.width_px / 2000.0, 0.3, 0.8))
        self.label_y = int(max(12, keyboard.corners[:2, 1].min() - 6))
        self.legend_scale = float(np.clip(shape[1] / 1800.0, 0.3, 0.6))
        c = keyboard.corners  # the key labels sit above the keyboard: keep the legend off both
        self.keyboard_box = (int(c[:, 0].min()), int(c[:, 1].min()) - 40, int(c[:, 0].max()), int(c[:, 1].max()))

    def draw(self, frame: np.ndarray, presses: Presses, active: np.ndarray,
             hands: np.ndarray | None) -> np.ndarray:
        """Overlay on a copy of ``frame``: key fills, outlines, hands, labels."""
        out = frame.copy()
        self.fill_keys(out, presses, active)
        out[self.layer_mask] = self.layer[self.layer_mask]
        if hands is not None:
            for side in (0, 1):
                draw_hand(out, hands[side], side)
        self.labels(out, presses, active)
        draw_legend(out, self.legend_scale, self.keyboard_box)
        return out

    def fill_keys(self, img: np.ndarray, presses: Presses, active: np.ndarray) -> None:
        if len(active) == 0:
            return
        tint = img.copy()
        mask = np.zeros(img.shape[:2], np.uint8)
        for i in active:
            poly = self.polygons.get(int(presses.pitch[i]))
            if poly is None:
                continue
            f = int(presses.finger[i])
            cv2.fillPoly(tint, [poly], FINGER_COLOURS[f] if f >= 0 else UNKNOWN_COLOUR)
            cv2.fillPoly(mask, [poly], 255)
        sel = mask > 0
        img[sel] = (FILL_ALPHA * tint[sel] + (1.0 - FILL_ALPHA) * img[sel] + 0.5).astype(np.uint8)

    def labels(self, img: np.ndarray, presses: Presses, active: np.ndarray) -> None:
        order = sorted(active, key=lambda i: int(presses.pitch[i]))
        for k, i in enumerate(order):
            poly = self.polygons.get(int(presses.pitch[i]))
            if poly is None:
                continue
            f = int(presses.finger[i])
            conf = presses.confidence[i]
            text = f"{note_name(int(presses.pitch[i]))} {FINGERS[f] if f >= 0 else '?'}"
            if np.isfinite(conf):
                text += f" {conf:.2f}"
            (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, self.scale, 1)
            x = int(np.clip(poly[:, 0].mean() - tw / 2, 0, max(0, img.shape[1] - tw)))
            y = max(th + 2, self.label_y - (k % 3) * (th + 6))
            colour = FINGER_COLOURS[f] if f >= 0 else UNKNOWN_COLOUR
            label_box(img, text, (x - 3, y - th - 3), colour, self.scale)  # black or white text on the colour


# -- encoding -------------------------------------------------------------------

def even_size(width: int, height: int, max_width: int | None = None) -> tuple[int, int]:
    """Output size: scaled down to ``max_width`` if given, both even (yuv420p needs it)."""
    if max_width is not None and width > max_width:
        height, width = int(round(height * max_width / width)), max_width
    return max(2, width - width % 2), max(2, height - height % 2)


class Mp4Writer:
    """H.264/yuv420p mp4 that browsers play, written to a temporary file and renamed on close."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int], crf: int = 23) -> None:
        import av

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".mp4", dir=self.path.parent)
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # as open() would create it, not mkstemp's 0600
        os.close(fd)
        self.tmp = Path(tmp)
        self.size = size
        self.container = av.open(str(self.tmp), mode="w", format="mp4", options={"movflags": "+faststart"})
        self.stream = self.container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        self.stream.width, self.stream.height = size
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = {"crf": str(crf), "preset": "veryfast", "profile": "high"}
        self.n = 0

    def write(self, bgr: np.ndarray) -> None:
        import av

        if (bgr.shape[1], bgr.shape[0]) != self.size:
            bgr = cv2.resize(bgr, self.size, interpolation=cv2.INTER_AREA)
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(bgr), format="bgr24")
        frame.pts = self.n
        self.n += 1
        for pkt in self.stream.encode(frame):
            self.container.mux(pkt)

    def close(self) -> None:
        for pkt in self.stream.encode():
            self.container.mux(pkt)
        self.container.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self.container.close()
        except Exception:  # the file is discarded anyway
            pass
        self.tmp.unlink(missing_ok=True)


@contextmanager
def _writers(specs: list[tuple[Path, float, tuple[int, int], int]]) -> Iterator[list[Mp4Writer]]:
    writers: list[Mp4Writer] = []
    try:
        for spec in specs:
            writers.append(Mp4Writer(*spec))
        yield writers
        for w in writers:
            w.close()
    except BaseException:
        for w in writers:
            w.abort()
        raise


def write_png(path: Path, image: np.ndarray) -> None:
    from apfd.contract import atomic_write_bytes

    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise InputError(f"could not encode preview image {path}")
    atomic_write_bytes(Path(path), buf.tobytes())


@dataclass
class OverlayResult:
    video: Path | None
    n_frames: int  # frames drawn
    preview: Path | None = None
    preview_time_s: float | None = None
    clip: Path | None = None
    clip_start_s: float | None = None


def render_overlay_arrays(video: Path, keyboard: KeyboardGeometry, landmarks: np.ndarray | None,
                          notes: pa.Table, out_path: Path | None, *, preview: Path | None = None,
                          clip: Path | None = None, clip_seconds: float = 5.0, small_width: int | None = None,
                          crf: int = 23, progress: Callable[[int, int], None] | None = None) -> OverlayResult:
    """Overlay from in-memory results (what ``apfd extract`` holds before writing).

    ``landmarks`` is [n_frames, 2, 21, >=2] in image pixels (NaN unseen) or None; the video is drawn
    as the pipeline saw it, turned by the keyboard's orientation (upright).
    ``out_path`` None writes only the preview and/or clip; ``small_width`` scales those two.
    """
    from apfd.video import iter_frames, probe

    info = probe(video)
    if out_path is None and preview is None and clip is None:
        raise InputError("nothing to write: give an output video, a preview or a clip")
    presses = Presses.from_table(notes)
    times = np.arange(info.n_frames) / info.fps
    preview_t = presses.busiest_time(times) if preview is not None else None
    preview_i = int(round(preview_t * info.fps)) if preview_t is not None else -1
    clip_t = presses.busiest_window(clip_seconds, info.duration_s) if clip is not None else None
    clip_range = (range(int(round(clip_t * info.fps)), int(round((clip_t + clip_seconds) * info.fps)))
                  if clip_t is not None else range(0))
    width, height = keyboard.orientation.size(info.width, info.height)  # drawn on the upright frames
    painter = OverlayPainter(keyboard, (height, width))
    full = even_size(width, height)
    small = even_size(width, height, small_width)
    specs: list[tuple[Path, float, tuple[int, int], int]] = []
    if out_path is not None:
        specs.append((Path(out_path), info.fps, full, crf))
    if clip is not None:
        specs.append((Path(clip), info.fps, small, crf))
    # without the full video, decode only up to the last frame the preview or clip needs
    stop = None if out_path is not None else max(clip_range.stop, preview_i + 1)
    n = 0
    preview_img = None
    with _writers(specs) as writers:
        main = writers[0] if out_path is not None else None
        clip_w = writers[-1] if clip is not None else None
        for i, frame in iter_frames(info.path, 0, stop, orientation=keyboard.orientation):
            if main is None and i != preview_i and i not in clip_range:
                continue
            hands = landmarks[i] if landmarks is not None and i < len(landmarks) else None
            img = painter.draw(frame, presses, presses.active(i / info.fps), hands)
            img = img[: full[1], : full[0]]
            if main is not None:
                main.write(img)
            if clip_w is not None and i in clip_range:
                clip_w.write(img)
            if i == preview_i:
                preview_img = img
            n += 1
            if progress is not None:
                progress(i + 1, info.n_frames if stop is None else stop)
        if n == 0:
            raise InputError(f"video has no decodable frames: {video}")
    if preview is not None:
        if preview_img is None:
            raise InputError(f"preview frame {preview_i} could not be decoded from {video}")
        if small != full:
            preview_img = cv2.resize(preview_img, small, interpolation=cv2.INTER_AREA)
        write_png(Path(preview), preview_img)
    return OverlayResult(Path(out_path) if out_path is not None else None, n, Path(preview) if preview else None,
                         preview_t, Path(clip) if clip else None, clip_t)


def render_overlay(video: Path, results: Path | Results, out_path: Path | None, **kwargs) -> OverlayResult:
    """Overlay from a results folder (or loaded ``Results``); options as ``render_overlay_arrays``."""
    res = results if isinstance(results, Results) else load_results(Path(results))
    check_video_matches(video, res)
    return render_overlay_arrays(video, res.keyboard, res.landmarks, res.notes, out_path, **kwargs)
