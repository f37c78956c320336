"""Rotated hand regions: rotation conventions, affine round trip, crop sampling."""

from __future__ import annotations

import math

import cv2
import numpy as np

from apfd.hands.roi import (Roi, box_from_landmarks, crop, crop_matrix, roi_from_landmarks,
                            roi_from_palm, to_crop, to_image)


def test_palm_rotation_points_fingers_up() -> None:
    box = np.array([90, 90, 110, 110.0])
    kp = np.zeros((7, 2))
    kp[0], kp[2] = [100, 110], [100, 90]  # wrist below the middle finger: upright
    r = roi_from_palm(box, kp)
    assert abs(r.angle) < 1e-9
    assert math.isclose(r.size, 20 * 2.6) and math.isclose(r.cx, 100) and math.isclose(r.cy, 90)
    kp[0], kp[2] = [90, 100], [110, 100]  # fingers to the right
    r = roi_from_palm(box, kp)
    assert math.isclose(r.angle, math.pi / 2)
    assert math.isclose(r.cx, 110) and math.isclose(r.cy, 100)  # shifted towards the fingers


def test_crop_matrix_round_trip_and_directions() -> None:
    roi = Roi(300.0, 200.0, 120.0, 0.7)
    m = crop_matrix(roi, 224)
    np.testing.assert_allclose(to_image(np.array([112.0, 112.0]), m), [300, 200])
    pts = np.random.default_rng(0).uniform(0, 224, (50, 2))
    np.testing.assert_allclose(to_crop(to_image(pts, m), m), pts, atol=1e-9)
    up = to_image(np.array([112.0, 0.0]), m) - [300, 200]
    np.testing.assert_allclose(up / 60, [math.sin(0.7), -math.cos(0.7)], atol=1e-9)
    mm = crop_matrix(roi, 224, mirror=True)
    np.testing.assert_allclose(to_image(np.array([0.0, 112.0]), mm), to_image(np.array([224.0, 112.0]), m))
    z = to_image(np.array([[112.0, 112.0, 22.4]]), m)[0, 2]
    assert math.isclose(z, 22.4 * 120 / 224)


def test_crop_samples_the_region() -> None:
    img = np.zeros((400, 600, 3), np.uint8)
    p = np.array([330.0, 170.0])
    cv2.circle(img, (330, 170), 3, (255, 255, 255), -1)
    roi = Roi(300.0, 200.0, 150.0, -0.4)
    m = crop_matrix(roi, 224)
    patch = crop(img, m, 224)
    ys, xs = np.nonzero(patch[..., 0] > 128)
    np.testing.assert_allclose([xs.mean(), ys.mean()], to_crop(p, m), atol=1.0)


def _hand(angle: float, centre=(200.0, 200.0), size=100.0) -> np.ndarray:
    xs = np.array([0, -0.3, -0.5, -0.65, -0.8, -0.35, -0.35, -0.35, -0.35, 0, 0, 0, 0,
                   0.2, 0.2, 0.2, 0.2, 0.38, 0.38, 0.38, 0.38])
    ys = np.array([0, -0.25, -0.5, -0.7, -0.85, -1, -1.4, -1.7, -1.95, -1, -1.45, -1.8, -2.05,
                   -0.95, -1.35, -1.65, -1.9, -0.85, -1.15, -1.4, -1.6])
    pts = np.stack([xs, ys], 1) * size
    c, s = math.cos(angle), math.sin(angle)
    pts = pts @ np.array([[c, -s], [s, c]]).T + centre
    return np.concatenate([pts, np.zeros((21, 1))], 1)


def test_roi_from_landmarks_follows_rotation() -> None:
    for angle in (0.0, 0.5, -1.2, 2.5):
        lm = _hand(angle)
        r = roi_from_landmarks(lm)
        d = (r.angle - angle + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 0.1
        # every landmark lies inside the region
        local = to_crop(lm[:, :2], crop_matrix(r, 1))
        assert (local > 0).all() and (local < 1).all()


def test_box_from_landmarks_margin() -> None:
    lm = np.array([[0, 0, 0], [100, 50, 0]], float)
    np.testing.assert_allclose(box_from_landmarks(lm, 0.05), [-5, -2.5, 105, 52.5])
