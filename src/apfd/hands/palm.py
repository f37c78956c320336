"""MediaPipe palm detector post-processing: SSD anchors, box decoding, weighted NMS.

The palm model outputs raw regressions relative to fixed anchors; these helpers
reproduce MediaPipe's ``SsdAnchorsCalculator``, ``TensorsToDetectionsCalculator``
and weighted ``NonMaxSuppressionCalculator`` in vectorised numpy, so that the
ONNX model behaves like the original graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

PALM_INPUT = 192
N_KEYPOINTS = 7
#: Keypoint indices in the palm detector's output.
KP_WRIST = 0
KP_MIDDLE_MCP = 2


@dataclass(frozen=True)
class PalmDetections:
    """Decoded palms in input-pixel units: boxes (K,4) as x0,y0,x1,y1, keypoints (K,7,2)."""

    boxes: np.ndarray
    keypoints: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return int(len(self.scores))

    @classmethod
    def empty(cls) -> "PalmDetections":
        return cls(np.zeros((0, 4), np.float32), np.zeros((0, N_KEYPOINTS, 2), np.float32),
                   np.zeros(0, np.float32))

    def take(self, idx: np.ndarray) -> "PalmDetections":
        return PalmDetections(self.boxes[idx], self.keypoints[idx], self.scores[idx])

    @staticmethod
    def concat(parts: list["PalmDetections"]) -> "PalmDetections":
        parts = [p for p in parts if len(p)]
        if not parts:
            return PalmDetections.empty()
        return PalmDetections(np.concatenate([p.boxes for p in parts]),
                              np.concatenate([p.keypoints for p in parts]),
                              np.concatenate([p.scores for p in parts]))


@lru_cache(maxsize=4)
def generate_anchors(input_size: int = PALM_INPUT, strides: tuple[int, ...] = (8, 16, 16, 16),
                     anchors_per_layer: int = 2, offset: float = 0.5) -> np.ndarray:
    """Anchor centres (N, 2) normalised to [0, 1], in MediaPipe's output order.

    With ``fixed_anchor_size`` every anchor has width = height = 1, so only the
    centres matter; consecutive layers of equal stride share one grid, and their
    anchors are interleaved per cell exactly as the calculator emits them.
    """
    out: list[np.ndarray] = []
    i = 0
    while i < len(strides):
        j = i
        while j < len(strides) and strides[j] == strides[i]:
            j += 1
        n_per_cell = anchors_per_layer * (j - i)
        grid = int(np.ceil(input_size / strides[i]))
        ys, xs = np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij")
        centres = np.stack([(xs + offset) / grid, (ys + offset) / grid], axis=-1).reshape(-1, 2)
        out.append(np.repeat(centres, n_per_cell, axis=0))
        i = j
    anchors = np.concatenate(out).astype(np.float32)
    anchors.setflags(write=False)
    return anchors


def decode(regressors: np.ndarray, logits: np.ndarray, min_score: float = 0.5,
           input_size: int = PALM_INPUT, anchors: np.ndarray | None = None) -> PalmDetections:
    """Decode one image's raw outputs ((N,18) regressors, (N,) or (N,1) logits).

    Returns the candidates whose sigmoid score reaches ``min_score``, with
    boxes and keypoints in input pixels (0..input_size).
    """
    if anchors is None:
        anchors = generate_anchors(input_size)
    reg = np.asarray(regressors, np.float32).reshape(-1, 4 + 2 * N_KEYPOINTS)
    lg = np.clip(np.asarray(logits, np.float32).reshape(-1), -100.0, 100.0)
    scores = 1.0 / (1.0 + np.exp(-lg))
    keep = np.flatnonzero(scores >= min_score)
    if keep.size == 0:
        return PalmDetections.empty()
    r = reg[keep]
    a = anchors[keep] * input_size
    cx = r[:, 0] + a[:, 0]
    cy = r[:, 1] + a[:, 1]
    w = r[:, 2]
    h = r[:, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    kps = r[:, 4:].reshape(-1, N_KEYPOINTS, 2) + a[:, None, :]
    return PalmDetections(boxes.astype(np.float32), kps.astype(np.float32), scores[keep])


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of boxes given as x0,y0,x1,y1 (A,4) x (B,4) -> (A,B)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(union > 0, inter / union, 0.0)


def weighted_nms(dets: PalmDetections, iou_threshold: float = 0.3,
                 max_out: int | None = None) -> PalmDetections:
    """MediaPipe's weighted NMS: each cluster becomes the score-weighted mean.

    The best remaining candidate and all candidates overlapping it by more
    than ``iou_threshold`` are merged; the merged score is the best one's.
    """
    n = len(dets)
    if n == 0:
        return dets
    order = np.argsort(-dets.scores, kind="stable")
    iou = iou_matrix(dets.boxes, dets.boxes)
    alive = np.ones(n, bool)
    boxes, kps, scores = [], [], []
    for i in order:
        if not alive[i]:
            continue
        members = np.flatnonzero(alive & (iou[i] > iou_threshold))
        members = np.union1d(members, [i])
        alive[members] = False
        w = dets.scores[members].astype(np.float64)
        w = w / w.sum()
        boxes.append((dets.boxes[members] * w[:, None]).sum(0))
        kps.append((dets.keypoints[members] * w[:, None, None]).sum(0))
        scores.append(dets.scores[i])
        if max_out is not None and len(scores) >= max_out:
            break
    return PalmDetections(np.asarray(boxes, np.float32), np.asarray(kps, np.float32),
                          np.asarray(scores, np.float32))
