"""Fingering evaluation in the layout of the paper's Table 1.

At a confidence threshold: precision = share correct (hand and finger) among the
notes predicted above it, recall = share of all truth notes predicted above it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl

from apfd.contract import read_notes
from apfd.errors import InputError
from apfd.video import check_file

THRESHOLDS = (0.0, 0.5, 0.9)
ONSET_TOLERANCE_S = 0.05


def load_fingering(path: Path) -> pl.DataFrame:
    """Notes with pitch, onset_s, hand, finger, confidence from a contract Parquet or a JSONL file."""
    path = check_file(path, "notes file")
    if path.suffix == ".jsonl":
        try:
            rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        except json.JSONDecodeError:
            raise InputError(f"not a JSON-lines file: {path}") from None
        df = pl.DataFrame(rows)
        if "confidence" not in df.columns:
            df = df.with_columns(pl.lit(1.0).alias("confidence"))
    else:
        try:
            df = pl.from_arrow(read_notes(path))
        except (OSError, ValueError) as exc:
            raise InputError(f"not a notes Parquet file: {path} ({type(exc).__name__})") from None
    need = {"pitch", "onset_s", "hand", "finger"}
    if not need <= set(df.columns):
        raise InputError(f"{path} lacks columns {sorted(need - set(df.columns))}")
    return df.select(pl.col("pitch").cast(pl.Int32), pl.col("onset_s").cast(pl.Float64),
                     pl.col("hand").cast(pl.Utf8), pl.col("finger").cast(pl.Int32),
                     pl.col("confidence").cast(pl.Float64))


def match(pred: pl.DataFrame, truth: pl.DataFrame, tolerance: float = ONSET_TOLERANCE_S) -> pl.DataFrame:
    """Each truth note with the prediction of the same pitch nearest in onset (within tolerance)."""
    p = pred.with_row_index("pred_row").with_columns(pl.col("pitch").cast(pl.Int32)).sort("onset_s")
    t = truth.with_row_index("truth_row").with_columns(pl.col("pitch").cast(pl.Int32)).sort("onset_s")
    joined = t.join_asof(p, on="onset_s", by="pitch", strategy="nearest", tolerance=tolerance, suffix="_pred",
                         coalesce=True, check_sortedness=False)
    return joined.sort("truth_row")


def calibration_error(confidence: np.ndarray, correct: np.ndarray, bins: int = 10) -> float:
    """Expected calibration error: over equal-width confidence bins, the note-weighted mean
    gap between the bin's accuracy and its mean confidence (0 = calibrated)."""
    if len(confidence) == 0:
        return float("nan")
    which = np.minimum((np.clip(confidence, 0, 1) * bins).astype(int), bins - 1)
    gap = 0.0
    for b in range(bins):
        sel = which == b
        if sel.any():
            gap += sel.sum() * abs(float(correct[sel].mean()) - float(confidence[sel].mean()))
    return gap / len(confidence)


def reliability(confidence: np.ndarray, correct: np.ndarray, bins: int = 10) -> list[dict]:
    """The reliability diagram behind :func:`calibration_error`: per equal-width confidence bin
    with notes, its range, note count, mean confidence and accuracy (a calibrated bin has the two
    equal)."""
    which = np.minimum((np.clip(confidence, 0, 1) * bins).astype(int), bins - 1)
    rows = []
    for b in range(bins):
        sel = which == b
        if sel.any():
            rows.append({"lo": b / bins, "hi": (b + 1) / bins, "notes": int(sel.sum()),
                         "mean_confidence": float(confidence[sel].mean()), "accuracy": float(correct[sel].mean())})
    return rows


def evaluate(pred: pl.DataFrame, truth: pl.DataFrame) -> dict:
    m = match(pred, truth)
    n = len(m)
    if n == 0:
        raise InputError("truth has no notes")
    correct = ((m["hand_pred"] == m["hand"]) & (m["finger_pred"] == m["finger"])).fill_null(False).to_numpy()
    conf = m["confidence_pred"].fill_null(-1.0).to_numpy()
    has_pred = m["finger_pred"].is_not_null().to_numpy()
    rows = []
    for th in THRESHOLDS:
        above = has_pred & (conf > th)
        k = int(above.sum())
        precision = float(correct[above].mean()) if k else 0.0
        recall = k / n
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        rows.append({"threshold": th, "precision": precision, "recall": recall, "f1": f1, "notes": k})
    return {
        "truth_notes": n,
        "calibration_error": calibration_error(conf[has_pred], correct[has_pred]),
        "reliability": reliability(conf[has_pred], correct[has_pred]),
        "matched": int(m["pred_row"].is_not_null().sum()),
        "accuracy": float(np.mean(correct)),
        "hand_accuracy": float((m["hand_pred"] == m["hand"]).fill_null(False).mean()),
        "table": rows,
    }
