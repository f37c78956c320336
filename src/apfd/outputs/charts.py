"""Small PNG charts drawn with OpenCV (no plotting stack): for dataset cards and Prefect artifacts.

Every chart has a title, a labelled x axis and a y axis with ticks, so it reads on its own.
"""

from __future__ import annotations

import base64
from collections.abc import Sequence

import cv2
import numpy as np

W, H = 640, 260
LEFT, RIGHT, TOP, BOTTOM = 56, 20, 34, 44  # plot margins: y tick labels left, x labels and axis title below
INK, GRID, BAR = (0, 0, 0), (225, 225, 225), (180, 120, 40)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.4, centre: bool = False,
          right: bool = False) -> None:
    (tw, _), _ = cv2.getTextSize(text, FONT, scale, 1)
    x = org[0] - tw // 2 if centre else (org[0] - tw if right else org[0])
    cv2.putText(img, text, (int(x), int(org[1])), FONT, scale, INK, 1, cv2.LINE_AA)


def _nice_ticks(top: float, n: int = 4) -> list[float]:
    """0 and round steps up to at least ``top``."""
    if top <= 0:
        return [0.0, 1.0]
    raw = top / n
    mag = 10 ** np.floor(np.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    return [float(v) for v in np.arange(0, top + step * 0.999, step)]


def _nice_span(lo: float, hi: float, n: int = 4) -> list[float]:
    """Round steps from at most ``lo`` (below 0) to at least ``hi``: the ticks of a range with negative values."""
    raw = max(hi - lo, 1e-12) / n
    mag = 10 ** np.floor(np.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = np.floor(lo / step) * step
    return [float(round(v, 12)) for v in np.arange(start, hi + step * 0.999, step)]


class _Axes:
    """A plot area with a y axis from 0 (or ``ymin``, when below 0) to ``ymax`` (ticks, grid lines, label)
    and an x axis label."""

    def __init__(self, title: str, xlabel: str, ylabel: str, ymax: float, ymin: float = 0.0) -> None:
        self.img = np.full((H, W, 3), 255, np.uint8)
        self.x0, self.x1, self.y0, self.y1 = LEFT, W - RIGHT, H - BOTTOM, TOP  # y0: the axis line (bottom)
        self.ticks = _nice_ticks(ymax) if ymin >= 0 else _nice_span(ymin, ymax)
        self.ymin, self.ymax = self.ticks[0], self.ticks[-1]
        img = self.img
        _text(img, title, (LEFT, 20), 0.5)
        for v in self.ticks:
            y = self.y(v)
            cv2.line(img, (self.x0, y), (self.x1, y), GRID, 1)
            _text(img, f"{v:g}", (self.x0 - 6, y + 4), right=True)
        cv2.line(img, (self.x0, self.y0), (self.x1, self.y0), INK, 1)
        cv2.line(img, (self.x0, self.y0), (self.x0, self.y1), INK, 1)
        _text(img, xlabel, ((self.x0 + self.x1) // 2, H - 8), centre=True)
        label = np.full((16, 200, 3), 255, np.uint8)  # the y label, written sideways
        _text(label, ylabel, (100, 12), centre=True)
        rot = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
        ymid = (self.y0 + self.y1) // 2
        top = max(0, ymid - 100)
        self.img[top:top + 200, 2:18] = rot[: min(200, H - top)]

    def y(self, v: float) -> int:
        return int(round(self.y0 - (self.y0 - self.y1) * (v - self.ymin) / max(self.ymax - self.ymin, 1e-12)))

    def x(self, frac: float) -> int:
        return int(round(self.x0 + (self.x1 - self.x0) * frac))

    def png(self) -> bytes:
        return cv2.imencode(".png", self.img)[1].tobytes()


def histogram_png(values: np.ndarray, title: str, bins: int = 20, lo: float = 0.0, hi: float = 1.0,
                  xlabel: str = "confidence (the largest finger probability)", ylabel: str = "notes") -> bytes:
    counts, _ = np.histogram(values[np.isfinite(values)], bins=bins, range=(lo, hi))
    ax = _Axes(title, xlabel, ylabel, float(max(int(counts.max()) if len(counts) else 0, 1)))
    for i, c in enumerate(counts):
        if c:
            cv2.rectangle(ax.img, (ax.x(i / bins) + 1, ax.y(float(c))), (ax.x((i + 1) / bins) - 1, ax.y0 - 1), BAR, -1)
    for v in np.linspace(lo, hi, 5):
        _text(ax.img, f"{v:g}", (ax.x((v - lo) / (hi - lo)), ax.y0 + 15), centre=True)
    return ax.png()


def bars_png(labels: Sequence[str], counts: Sequence[int], title: str, colours: Sequence[tuple[int, int, int]],
             xlabel: str, ylabel: str) -> bytes:
    """One bar per label, each in its colour (BGR), its count on top."""
    n = max(len(labels), 1)
    ax = _Axes(title, xlabel, ylabel, float(max(max(counts, default=0), 1)))
    for i, (label, c, colour) in enumerate(zip(labels, counts, colours)):
        xa, xb = ax.x(i / n) + 4, ax.x((i + 1) / n) - 4
        if c:
            cv2.rectangle(ax.img, (xa, ax.y(float(c))), (xb, ax.y0 - 1), colour, -1)
            cv2.rectangle(ax.img, (xa, ax.y(float(c))), (xb, ax.y0 - 1), INK, 1)
        _text(ax.img, str(c), ((xa + xb) // 2, ax.y(float(c)) - 4), 0.35, centre=True)
        _text(ax.img, label, ((xa + xb) // 2, ax.y0 + 15), centre=True)
    return ax.png()


def curve_png(xs: np.ndarray, ys: np.ndarray, title: str, mark: float | None = None,
              xlabel: str = "MIDI-to-video offset (s)", ylabel: str = "score") -> bytes:
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    keep = np.isfinite(xs) & np.isfinite(ys)
    xs, ys = xs[keep], ys[keep]
    # the y axis spans the scores as they are: the alignment's are log-likelihoods, below 0 (clipped at 0
    # they drew a flat line and the peak could not be seen)
    ymin = float(min(ys.min(), 0.0)) if len(ys) else 0.0
    ymax = float(ys.max()) if len(ys) and ys.max() > 0 else (0.0 if ymin < 0 else 1.0)
    ax = _Axes(title, xlabel, ylabel, ymax, ymin)
    if len(xs) >= 2:
        lo, hi = float(xs.min()), float(xs.max())
        frac = (xs - lo) / max(hi - lo, 1e-12)
        pts = np.stack([ax.x0 + frac * (ax.x1 - ax.x0), [ax.y(float(v)) for v in ys]], 1)
        cv2.polylines(ax.img, [pts.astype(np.int32)], False, BAR, 1, cv2.LINE_AA)
        if mark is not None:
            mx = ax.x((mark - lo) / max(hi - lo, 1e-12))
            cv2.line(ax.img, (mx, ax.y1), (mx, ax.y0), (40, 40, 220), 1)
        for v in np.linspace(lo, hi, 5):
            _text(ax.img, f"{round(v, 1):g}", (ax.x((v - lo) / max(hi - lo, 1e-12)), ax.y0 + 15), centre=True)
    return ax.png()


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode()
