"""VOC evaluation metrics on a tiny hand-made folder."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from apfd.hands.evaluate import Box, evaluate_folder, parse_voc

_XML = """<annotation><filename>{name}</filename><size><width>100</width><height>100</height></size>
{objects}</annotation>"""
_OBJ = "<object><name>{label}</name><bndbox><xmin>{0}</xmin><ymin>{1}</ymin><xmax>{2}</xmax><ymax>{3}</ymax></bndbox></object>"


def _write(folder: Path, name: str, objects: list[tuple[str, tuple[int, int, int, int]]] | None) -> None:
    (folder / "frames").mkdir(exist_ok=True)
    (folder / "annotations").mkdir(exist_ok=True)
    cv2.imwrite(str(folder / "frames" / f"{name}.jpg"), np.zeros((100, 100, 3), np.uint8))
    if objects is not None:
        objs = "\n".join(_OBJ.format(*b, label=lab) for lab, b in objects)
        (folder / "annotations" / f"{name}.xml").write_text(_XML.format(name=name, objects=objs))


def test_parse_voc(tmp_path: Path) -> None:
    _write(tmp_path, "a", [("left", (1, 2, 30, 40)), ("right", (50, 50, 90, 95)), ("foot", (0, 0, 1, 1))])
    boxes = parse_voc(tmp_path / "annotations" / "a.xml")
    assert boxes == [Box("L", (1, 2, 30, 40)), Box("R", (50, 50, 90, 95))]


def test_metrics(tmp_path: Path) -> None:
    _write(tmp_path, "a", [("left", (0, 0, 40, 40)), ("right", (50, 0, 90, 40))])
    _write(tmp_path, "b", [("left", (0, 0, 40, 40)), ("right", (50, 0, 90, 40)),
                           ("left", (0, 50, 40, 90)), ("right", (50, 50, 90, 90))])
    _write(tmp_path, "c", None)  # no annotation: no hands
    preds = {
        "a": [Box("L", (1, 1, 40, 40), 0.9), Box("L", (50, 0, 90, 41), 0.8)],  # 2 TP, one wrong label
        "b": [Box("L", (0, 0, 40, 40), 0.9), Box("R", (0, 0, 10, 10), 0.5)],  # 1 TP, 1 FP, 3 FN
        "c": [Box("R", (0, 0, 20, 20), 0.7)],  # 1 FP
    }
    r = evaluate_folder(tmp_path, lambda p: preds[p.stem])
    assert r["n_images"] == 3 and r["n_gt"] == 6 and r["n_pred"] == 5 and r["tp"] == 3
    assert r["precision"] == pytest.approx(3 / 5)
    assert r["recall"] == pytest.approx(3 / 6)
    assert r["n_images_le2"] == 2  # a and c
    assert r["recall_le2"] == pytest.approx(1.0)
    assert r["precision_le2"] == pytest.approx(2 / 3)
    assert r["lr_accuracy"] == pytest.approx(2 / 3)
    assert 0.9 < r["mean_iou"] <= 1.0
