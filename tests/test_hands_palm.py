"""Palm post-processing: anchors, decoding on a constructed tensor, weighted NMS."""

from __future__ import annotations

import numpy as np

from apfd.hands.palm import PalmDetections, decode, generate_anchors, iou_matrix, weighted_nms


def test_anchor_count_and_positions() -> None:
    a = generate_anchors()
    assert a.shape == (2016, 2)
    # stride 8: 24x24 cells, 2 anchors each, row-major, centred in the cell
    np.testing.assert_allclose(a[0], [0.5 / 24, 0.5 / 24])
    np.testing.assert_allclose(a[1], a[0])
    np.testing.assert_allclose(a[2], [1.5 / 24, 0.5 / 24])
    np.testing.assert_allclose(a[2 * 24], [0.5 / 24, 1.5 / 24])
    # three stride-16 layers share one 12x12 grid: 6 anchors per cell
    np.testing.assert_allclose(a[1152:1158], np.tile([0.5 / 12, 0.5 / 12], (6, 1)))
    np.testing.assert_allclose(a[1158], [1.5 / 12, 0.5 / 12])
    np.testing.assert_allclose(a[-1], [11.5 / 12, 11.5 / 12])


def test_decode_known_box() -> None:
    anchors = generate_anchors()
    k = 1152 + 6 * (12 * 5 + 7)  # stride-16 cell (x=7, y=5)
    reg = np.zeros((2016, 18), np.float32)
    reg[k, :4] = [3.0, -2.0, 40.0, 30.0]
    reg[k, 4:] = np.arange(14, dtype=np.float32)
    logits = np.full(2016, -10.0, np.float32)
    logits[k] = 3.0
    d = decode(reg[None], logits[None, :, None], min_score=0.5)
    assert len(d) == 1
    cx, cy = anchors[k] * 192 + [3.0, -2.0]
    assert np.allclose(anchors[k] * 192, [(7 + 0.5) * 16, (5 + 0.5) * 16])
    np.testing.assert_allclose(d.boxes[0], [cx - 20, cy - 15, cx + 20, cy + 15], atol=1e-4)
    np.testing.assert_allclose(d.keypoints[0], np.arange(14).reshape(7, 2) + anchors[k] * 192, atol=1e-4)
    np.testing.assert_allclose(d.scores[0], 1 / (1 + np.exp(-3.0)), rtol=1e-6)


def test_decode_nothing_above_threshold() -> None:
    d = decode(np.zeros((2016, 18)), np.full(2016, -5.0), min_score=0.5)
    assert len(d) == 0 and d.boxes.shape == (0, 4)


def test_weighted_nms_merges_overlaps_and_keeps_distant() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [50, 50, 60, 60]], np.float32)
    kps = np.zeros((3, 7, 2), np.float32)
    kps[1] += 1.0
    scores = np.array([0.9, 0.6, 0.7], np.float32)
    out = weighted_nms(PalmDetections(boxes, kps, scores), 0.3)
    assert len(out) == 2
    np.testing.assert_allclose(out.scores, [0.9, 0.7])
    np.testing.assert_allclose(out.boxes[0], [0.4, 0, 10.4, 10], atol=1e-5)  # 0.6 * 0 + 0.4 * 1
    np.testing.assert_allclose(out.keypoints[0], 0.4, atol=1e-5)
    np.testing.assert_allclose(out.boxes[1], boxes[2])


def test_iou_matrix() -> None:
    m = iou_matrix(np.array([[0, 0, 2, 2]]), np.array([[1, 0, 3, 2], [5, 5, 6, 6]]))
    np.testing.assert_allclose(m, [[1 / 3, 0.0]])
