import numpy as np
import polars as pl
import pytest

from apfd.assignment.evaluate import evaluate


def frame(rows):
    return pl.DataFrame(rows, schema={"pitch": pl.Int32, "onset_s": pl.Float64, "hand": pl.Utf8,
                                      "finger": pl.Int32, "confidence": pl.Float64}, orient="row")


def test_table_one_precision_recall_f1():
    truth = frame([(60, 1.0, "R", 1, 1.0), (62, 1.5, "R", 2, 1.0), (64, 2.0, "R", 3, 1.0), (48, 2.0, "L", 5, 1.0)])
    pred = frame([(60, 1.01, "R", 1, 0.95), (62, 1.49, "R", 2, 0.6), (64, 2.0, "R", 4, 0.3),
                  (48, 2.2, "L", 5, 0.99)])  # the last is 200 ms off: not matched
    r = evaluate(pred, truth)
    assert r["truth_notes"] == 4 and r["matched"] == 3
    assert r["accuracy"] == pytest.approx(0.5)
    t0, t5, t9 = r["table"]
    assert (t0["precision"], t0["recall"]) == (pytest.approx(2 / 3), 0.75)
    assert (t5["precision"], t5["recall"]) == (1.0, 0.5)
    assert (t9["precision"], t9["recall"]) == (1.0, 0.25)
    assert t9["f1"] == pytest.approx(2 * 0.25 / 1.25)


def test_reliability_bins_are_the_ece_s_own():
    from apfd.assignment.evaluate import calibration_error

    truth = frame([(60, 1.0, "R", 1, 1.0), (62, 1.5, "R", 2, 1.0), (64, 2.0, "R", 3, 1.0), (65, 2.5, "R", 4, 1.0)])
    pred = frame([(60, 1.0, "R", 1, 0.95), (62, 1.5, "R", 2, 0.91), (64, 2.0, "R", 4, 0.55), (65, 2.5, "R", 4, 0.52)])
    r = evaluate(pred, truth)
    assert [(b["lo"], b["notes"]) for b in r["reliability"]] == [(0.5, 2), (0.9, 2)]
    low, high = r["reliability"]
    assert (low["accuracy"], high["accuracy"]) == (0.5, 1.0)
    assert low["mean_confidence"] == pytest.approx(0.535) and high["mean_confidence"] == pytest.approx(0.93)
    gap = (2 * abs(0.5 - 0.535) + 2 * abs(1.0 - 0.93)) / 4
    assert r["calibration_error"] == pytest.approx(gap)
    assert calibration_error(pred["confidence"].to_numpy(), np.array([True, True, False, True])) == pytest.approx(gap)
