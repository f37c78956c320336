"""Which hand plays each note, from the notes alone: a one-track MIDI or a single-staff score.

A small network (per-note features -> tanh layer -> P(left)) is trained on PIG's annotated hands
(pieces 031-150) and decoded per chord: the notes struck together are split once, the lower ones
to the left hand (hands do not cross inside a chord), at the split that the network's
probabilities favour most. The features say where a note lies among its neighbours in time
(windows of 0.5, 1.5 and 4 s: its place between the lowest and highest pitch there), its place in
its chord, its steps to the notes before and after, and its register.

Inference is numpy; training (``train_hands``) uses scipy's L-BFGS on the full batch, so the
model file is the same on every run.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from apfd.errors import ModelError
from apfd.fingering.features import chord_ids

WINDOWS = (0.5, 1.5, 4.0)
MAX_WINDOW = 256
HIDDEN = 32
N_HAND_FEATURES = 7 * len(WINDOWS) + 6 + 2 + 6 + 2
HANDS_FILE = "hands.npz"
HANDS_MANIFEST = "hands.json"
ITERS = 250
#: ``--hands``: the learned separator, or the old rule
MODES = ("model", "split-at-C4")


#: notes struck within this of a group's first are split together (a rolled chord of a performance)
STRUCK_S = 0.06


def hand_features(pitch: np.ndarray, onset: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(features [n, N_HAND_FEATURES] in the sorted order, the order (onset, pitch), chord ids)."""
    pitch = np.asarray(pitch, dtype=float)
    onset = np.asarray(onset, dtype=float)
    order = np.lexsort((pitch, onset))
    p, t = pitch[order], onset[order]
    n = len(p)
    cols = []
    idx = np.arange(n)
    for w in WINDOWS:
        # at most MAX_WINDOW notes either side: a score of many notes struck at once stays linear
        lo_i = np.maximum(np.searchsorted(t, t - w, side="left"), idx - MAX_WINDOW)
        hi_i = np.minimum(np.searchsorted(t, t + w, side="right"), idx + MAX_WINDOW + 1)
        csum = np.concatenate([[0.0], np.cumsum(p)])
        mean = (csum[hi_i] - csum[lo_i]) / np.maximum(hi_i - lo_i, 1)
        lo = np.array([p[a:b].min() for a, b in zip(lo_i, hi_i)])
        hi = np.array([p[a:b].max() for a, b in zip(lo_i, hi_i)])
        below = np.array([np.sum(p[a:b] < q) for a, b, q in zip(lo_i, hi_i, p)], dtype=float)
        above = np.array([np.sum(p[a:b] > q) for a, b, q in zip(lo_i, hi_i, p)], dtype=float)
        cols += [(p - lo) / 12, (hi - p) / 12, (p - mean) / 12, (p - lo) / (hi - lo + 1),
                 below / np.maximum(below + above, 1), np.log1p(below), np.log1p(above)]
    chord = chord_ids(t)
    size = np.bincount(chord)[chord].astype(float)
    first = np.searchsorted(chord, chord)
    rank = np.arange(n) - first
    c_lo = p[first]
    c_hi = p[first + size.astype(int) - 1]
    cols += [(size - 1) / 4, rank / np.maximum(size - 1, 1), (size - 1 - rank) / 4, (p - c_lo) / 12,
             (c_hi - p) / 12, (c_hi - c_lo) / 12]
    # the gaps to the chord's next note below and above (a hand's chord has no wide gap inside)
    gap_below = np.where(rank > 0, p - p[np.maximum(np.arange(n) - 1, 0)], 0.0)
    gap_above = np.where(rank < size - 1, p[np.minimum(np.arange(n) + 1, n - 1)] - p, 0.0)
    cols += [gap_below / 12, gap_above / 12]
    # the nearest notes of other chords before and after: step in pitch and gap in time
    prev_i = np.maximum(first - 1, 0)
    last = first + size.astype(int) - 1
    next_i = np.minimum(last + 1, n - 1)
    has_prev = (first > 0).astype(float)
    has_next = (last < n - 1).astype(float)
    cols += [np.clip((p - p[prev_i]) / 12, -3, 3) * has_prev, np.log1p(np.clip(t - t[prev_i], 0, 10) * 10) * has_prev,
             has_prev, np.clip((p[next_i] - p) / 12, -3, 3) * has_next,
             np.log1p(np.clip(t[next_i] - t, 0, 10) * 10) * has_next, has_next]
    cols += [(p - 60) / 12, ((p - 60) / 12) ** 2]
    return np.stack(cols, axis=1), order, chord


@dataclass
class HandModel:
    params: dict[str, np.ndarray]

    def left_logit(self, x: np.ndarray) -> np.ndarray:
        """Per note (onset order) the left hand's logit."""
        p = self.params
        z = (x - p["mu"]) / p["sd"]
        return np.tanh(z @ p["w1"] + p["b1"]) @ p["w2"] + p["b2"]

    def hands(self, pitch, onset) -> np.ndarray:
        """0 (right) / 1 (left) per note, in input order."""
        pitch = np.asarray(pitch)
        n = len(pitch)
        if n == 0:
            return np.zeros(0, dtype=int)
        x, order, _ = hand_features(pitch, onset)
        s = self.left_logit(x)
        # a group struck together is sorted by pitch inside for the split
        t = np.asarray(onset, dtype=float)[order]
        group = chord_ids(t, STRUCK_S)
        inside = np.lexsort((np.asarray(pitch, dtype=float)[order], group))
        split = split_chords(s[inside], group[inside], np.asarray(pitch, dtype=float)[order][inside])
        out_sorted = np.zeros(n, dtype=int)
        out_sorted[inside] = split
        out = np.zeros(n, dtype=int)
        out[order] = out_sorted
        return out


#: the widest chord one hand takes (a tenth, C4-E5); a split that leaves a hand more is avoided
MAX_SPAN = 16


def split_chords(left_logit: np.ndarray, chord: np.ndarray, pitch: np.ndarray | None = None) -> np.ndarray:
    """Per chord (notes sorted by pitch inside it), the split that maximises the log-likelihood:
    notes below it left, the rest right; with ``pitch``, only splits that leave neither hand more
    than MAX_SPAN semitones, where there is one."""
    log_l = -np.logaddexp(0.0, -left_logit)  # log sigmoid
    log_r = -np.logaddexp(0.0, left_logit)
    out = np.zeros(len(left_logit), dtype=int)
    bounds = np.flatnonzero(np.diff(chord, prepend=-1, append=chord[-1] + 1 if len(chord) else 0))
    for a, b in zip(bounds[:-1], bounds[1:]):
        cl = np.concatenate([[0.0], np.cumsum(log_l[a:b])])
        cr = np.concatenate([[0.0], np.cumsum(log_r[a:b][::-1])])[::-1]
        total = cl + cr
        if pitch is not None and b - a > 1:
            q = pitch[a:b]
            ok = np.array([(k < 2 or q[k - 1] - q[0] <= MAX_SPAN) and (k > b - a - 2 or q[-1] - q[k] <= MAX_SPAN)
                           for k in range(b - a + 1)])
            if ok.any():
                total = np.where(ok, total, -np.inf)
        k = int(np.argmax(total))  # notes a..a+k-1 left
        out[a:a + k] = 1
    return out


def split_at_c4(pitch) -> np.ndarray:
    """The old rule, on request: below middle C is the left hand."""
    return np.where(np.asarray(pitch) >= 60, 0, 1)


# -- file ------------------------------------------------------------------------------------------------

def save_hands(path: Path, params: dict[str, np.ndarray]) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
        for name in sorted(params):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(params[name]), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buf.getvalue())
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_hands(directory: Path) -> HandModel:
    """The hand model of a model directory, checked against the sha256 of its ``hands.json``."""
    path = Path(directory) / HANDS_FILE
    try:
        manifest = json.loads((Path(directory) / HANDS_MANIFEST).read_text())
    except (OSError, ValueError):
        raise ModelError(f"no hand model in {directory} (train one: apfd fingering train-hands)") from None
    if not path.exists() or hashlib.sha256(path.read_bytes()).hexdigest() != manifest.get("sha256"):
        raise ModelError(f"hand model {path.name} missing or not matching its manifest sha256")
    with np.load(path, allow_pickle=False) as z:
        return HandModel({k: z[k] for k in z.files})


@lru_cache(maxsize=4)
def cached_hands(directory: str) -> HandModel:
    return load_hands(Path(directory))


def default_hands() -> HandModel:
    """The shipped hand model, beside the fingering model (APFD_FINGERING_MODEL overrides the folder)."""
    import os

    from apfd.fingering.model import MODEL_DIR

    return cached_hands(os.environ.get("APFD_FINGERING_MODEL", str(MODEL_DIR)))


def assign_hands(pitch, onset, mode: str = "model", model: HandModel | None = None) -> np.ndarray:
    """0 right / 1 left per note of a one-track or one-staff score, by ``mode`` (MODES)."""
    if mode == "split-at-C4":
        return split_at_c4(pitch)
    if mode != "model":
        raise ValueError(f"unknown hand mode {mode!r}: one of {', '.join(MODES)}")
    return (model or default_hands()).hands(pitch, onset)


# -- training ---------------------------------------------------------------------------------------------

def train_hands(xs: list[np.ndarray], ys: list[np.ndarray], hidden: int = HIDDEN, l2: float = 1e-3,
                iters: int = 400, seed: int = 0) -> dict[str, np.ndarray]:
    """Full-batch L-BFGS on the logistic loss (+ l2); deterministic for a fixed seed."""
    from scipy.optimize import minimize

    x = np.concatenate(xs)
    y = np.concatenate(ys).astype(float)
    mu, sd = x.mean(0), x.std(0) + 1e-6
    z = (x - mu) / sd
    d = z.shape[1]
    rng = np.random.default_rng(seed)
    shapes = [(d, hidden), (hidden,), (hidden,), ()]
    w0 = np.concatenate([rng.normal(0, 1 / np.sqrt(d), d * hidden), np.zeros(hidden),
                         rng.normal(0, 1 / np.sqrt(hidden), hidden), np.zeros(1)])

    def unpack(w):
        out, k = [], 0
        for s in shapes:
            size = int(np.prod(s)) if s else 1
            out.append(w[k:k + size].reshape(s) if s else w[k])
            k += size
        return out

    def loss(w):
        w1, b1, w2, b2 = unpack(w)
        h = np.tanh(z @ w1 + b1)
        s = h @ w2 + b2
        pr = 1 / (1 + np.exp(-s))
        nll = np.mean(np.logaddexp(0, s) - y * s)
        g_s = (pr - y) / len(y)
        g_w2 = h.T @ g_s
        g_h = np.outer(g_s, w2) * (1 - h * h)
        g_w1 = z.T @ g_h
        reg = l2 * (np.sum(w1 * w1) + np.sum(w2 * w2))
        grad = np.concatenate([(g_w1 + 2 * l2 * w1).ravel(), g_h.sum(0), g_w2 + 2 * l2 * w2, [g_s.sum()]])
        return nll + reg, grad

    res = minimize(loss, w0, jac=True, method="L-BFGS-B", options={"maxiter": iters})
    w1, b1, w2, b2 = unpack(res.x)
    return {"mu": mu.astype(np.float64), "sd": sd.astype(np.float64), "w1": w1, "b1": b1, "w2": w2,
            "b2": np.asarray(b2, dtype=np.float64)}


def train_pig_hands(root: Path, out: Path, log=print) -> dict:
    """Train on PIG 031-150 (every annotation file: annotators differ on a few notes' hands), write
    hands.npz + hands.json with the accuracy on 001-030. Chosen on 126-150 (fit on 031-125): every
    file 93.29 %, one file per piece 92.94 %, 64 units and 400 iterations 93.01 %."""
    import time

    from apfd.fingering.data import heldout_files, train_files
    from apfd.fingering.pig import read_pig
    from apfd.fingering.train import check_protocol

    t0 = time.time()
    files = train_files(root)
    check_protocol(files)
    xs, ys = [], []
    for f in files:
        notes = read_pig(f)
        x, order, _ = hand_features(notes.pitch, notes.onset)
        xs.append(x)
        ys.append(notes.hand[order])
    log(f"hands: {len(files)} files, {sum(len(y) for y in ys)} notes")
    params = train_hands(xs, ys, iters=ITERS)
    digest = save_hands(Path(out) / HANDS_FILE, params)
    info = {"file": HANDS_FILE, "sha256": digest, "pig_files": [f.name for f in files],
            "hyper": {"hidden": HIDDEN, "windows": list(WINDOWS), "l2": 1e-3, "iters": ITERS, "seed": 0},
            "train_seconds": round(time.time() - t0, 1)}
    tests = heldout_files(root)
    if tests:
        info["metrics"] = evaluate_hands(HandModel(params), tests)
    (Path(out) / HANDS_MANIFEST).write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    return info


def evaluate_hands(model: HandModel, files: list[Path]) -> dict:
    """% of notes given the annotated hand, over every file (each annotator's hands), both the
    model and the split at C4; and the mean over pieces."""
    from apfd.fingering.data import piece_of
    from apfd.fingering.pig import read_pig

    hits = {"model": 0, "split-at-C4": 0}
    total = 0
    per_piece: dict[int, list[float]] = {}
    for f in files:
        notes = read_pig(f)
        pred = model.hands(notes.pitch, notes.onset)
        hits["model"] += int((pred == notes.hand).sum())
        hits["split-at-C4"] += int((split_at_c4(notes.pitch) == notes.hand).sum())
        total += len(notes)
        per_piece.setdefault(piece_of(f), []).append(float((pred == notes.hand).mean()))
    means = [float(np.mean(v)) for v in per_piece.values()]
    return {"files": len(files), "notes": total, "pieces": len(per_piece),
            "model": 100.0 * hits["model"] / total, "split-at-C4": 100.0 * hits["split-at-C4"] / total,
            "model_piece_mean": 100.0 * float(np.mean(means)), "model_worst_piece": 100.0 * float(min(means))}
