"""Model calls: an ONNX runner with canonical output names, and the landmark step.

Both MediaPipe models are wrapped by :class:`Runner`, which feeds an NHWC
float32 batch and returns the outputs under canonical names. The exported
models have a batch of 1, so a batch (both hands' crops, the palm tiles) is
run as single-item calls spread over a small thread pool: onnxruntime releases
the GIL, and on 2 cores two 1-thread calls at once beat one 2-thread call
after another (8.8 vs 10.8 ms for two hands, ``bench/run.py``). Any callable
with the same signature (a fake in tests, a TFLite interpreter in
experiments) can stand in for it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from apfd.hands.roi import Roi, crop, crop_matrix, to_image
from apfd.hands.topology import N_LANDMARKS

LANDMARK_INPUT = 224
#: Canonical outputs of each model, in MediaPipe's (and the tflite file's) order.
PALM_OUTPUTS = ("regressors", "scores")
LANDMARK_OUTPUTS = ("landmarks", "presence", "handedness", "world_landmarks")

ModelFn = Callable[[np.ndarray], dict[str, np.ndarray]]


def model_threads() -> int:
    """Threads for model calls: one per core, at most 4."""
    return max(1, min(4, os.cpu_count() or 1))


@lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    """The process's model-call threads (:func:`model_threads`)."""
    return ThreadPoolExecutor(max_workers=model_threads(), thread_name_prefix="apfd-model")


class Runner:
    """Runs an onnxruntime session on a batch and names its outputs canonically.

    Outputs whose names are not canonical are matched to ``canonical`` by
    position, the order the converter keeps from the tflite graph.
    """

    def __init__(self, session: object, canonical: Sequence[str], solo: object | None = None) -> None:
        self.session = session
        #: a session of the same model on all cores, for the crop left over when a batch does not
        #: split evenly over the pool (8.0 against 10.9 ms for one crop on 2 cores)
        self.solo = solo
        inp = session.get_inputs()[0]  # type: ignore[attr-defined]
        self.input_name: str = inp.name
        dim0 = inp.shape[0] if inp.shape else 1
        self.batched = not isinstance(dim0, int) or dim0 != 1
        names = [o.name for o in session.get_outputs()]  # type: ignore[attr-defined]
        if set(canonical) <= set(names):
            self.names = list(canonical)
            self.keys = list(canonical)
        else:
            self.names = names[: len(canonical)]
            self.keys = list(canonical[: len(names)])

    def __call__(self, batch: np.ndarray) -> dict[str, np.ndarray]:
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if self.batched:
            outs = self._run(batch)
        else:
            # the crops that fill every pool thread run side by side, the rest on ``solo``
            n = len(batch)
            even = n - n % model_threads() if self.solo is not None else n
            items = [batch[i : i + 1] for i in range(even)]
            parts = list(_pool().map(self._run, items)) if even > 1 else [self._run(b) for b in items]
            parts += [self._run(batch[i : i + 1], self.solo) for i in range(even, n)]
            outs = [np.concatenate([p[k] for p in parts]) for k in range(len(self.names))]
        return dict(zip(self.keys, outs))

    def _run(self, batch: np.ndarray, session: object | None = None) -> list[np.ndarray]:
        return (session or self.session).run(self.names, {self.input_name: batch})  # type: ignore[attr-defined]


@dataclass
class LandmarkResult:
    """Per-crop results in image pixels: landmarks (N,21,3), presence (N,), handedness (N,)."""

    landmarks: np.ndarray
    presence: np.ndarray
    handedness: np.ndarray


class LandmarkModel:
    """Runs the hand landmark model on rotated regions of one image.

    ``mirror`` feeds the mirrored crop: the model's handedness assumes a
    selfie (mirrored) view, and a top-down camera is not one.
    """

    def __init__(self, model: ModelFn, mirror: bool = True, size: int = LANDMARK_INPUT) -> None:
        self.model = model
        self.mirror = mirror
        self.size = size
        self.crops_run = 0  # crops the model has seen (``make bench`` reports them per note)

    def __call__(self, image_bgr: np.ndarray, rois: Sequence[Roi]) -> LandmarkResult:
        return self.crops([(image_bgr, r) for r in rois])

    def crops(self, crops: Sequence[tuple[np.ndarray, Roi]]) -> LandmarkResult:
        """Regions of possibly different images, as one batch."""
        n = len(crops)
        if n == 0:
            return LandmarkResult(np.zeros((0, N_LANDMARKS, 3)), np.zeros(0), np.zeros(0))
        self.crops_run += n
        batch = np.empty((n, self.size, self.size, 3), np.float32)
        mats = []
        for i, (image_bgr, roi) in enumerate(crops):
            m = crop_matrix(roi, self.size, mirror=self.mirror)
            mats.append(m)
            patch = crop(image_bgr, m, self.size, border=cv2.BORDER_REPLICATE)
            cv2.cvtColor(patch, cv2.COLOR_BGR2RGB, dst=patch)
            np.multiply(patch, 1.0 / 255.0, out=batch[i], casting="unsafe")
        out = self.model(batch)
        raw = np.asarray(out["landmarks"], np.float64).reshape(n, N_LANDMARKS, 3)
        lms = np.stack([to_image(raw[i], mats[i]) for i in range(n)])
        presence = np.asarray(out["presence"], np.float64).reshape(n)
        hand = np.asarray(out["handedness"], np.float64).reshape(n)
        return LandmarkResult(lms, presence, hand)
