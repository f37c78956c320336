"""Measure keyboard detection against hand annotations (frames with polygons, videos with corners).

Run as ``python -m apfd.keyboard.evaluate FRAMES_DIR [VIDEO META_JSON]`` to print the figures.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from apfd.errors import NoKeyboardError
from apfd.keyboard.detect import detect_keyboard, detect_keyboard_in_video
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.keyboard.orientation import Orientation
from apfd.video import load_image


def polygon_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two polygons (N x 2 pixels), rasterised at 1/8 pixel.

    Rasterising avoids the unstable convex-intersection arithmetic when both
    polygons share an edge on the frame border.
    """
    pa = np.asarray(a, np.float64).reshape(-1, 2)
    pb = np.asarray(b, np.float64).reshape(-1, 2)
    if len(pa) < 3 or len(pb) < 3:
        return 0.0
    lo = np.floor(np.minimum(pa.min(0), pb.min(0))) - 1
    hi = np.ceil(np.maximum(pa.max(0), pb.max(0))) + 1
    size = (int(hi[1] - lo[1]) * 2, int(hi[0] - lo[0]) * 2)
    ma, mb = np.zeros(size, np.uint8), np.zeros(size, np.uint8)
    shift = 2  # fixed-point fraction bits; x2 raster + 2 bits = 1/8 px

    def fill(mask: np.ndarray, p: np.ndarray) -> None:
        q = np.round((p - lo) * 2 * (1 << shift)).astype(np.int32)
        cv2.fillPoly(mask, [q], 1, cv2.LINE_8, shift)

    fill(ma, pa)
    fill(mb, pb)
    inter = int(np.count_nonzero(ma & mb))
    union = int(np.count_nonzero(ma | mb))
    return inter / union if union else 0.0


def clip_to_frame(poly: np.ndarray, width: int, height: int) -> np.ndarray:
    """The part of a convex polygon inside the frame (annotations are clipped the same way)."""
    frame = np.array([[0, 0], [width, 0], [width, height], [0, height]], np.float32)
    area, inter = cv2.intersectConvexConvex(np.asarray(poly, np.float32).reshape(-1, 2), frame)
    if inter is None or area <= 0:
        return np.zeros((0, 2), np.float32)
    return inter.reshape(-1, 2)


def evaluate_frames(folder: Path) -> dict:
    """Detect the keyboard in every annotated frame of ``folder`` (keyboards.json + frames/).

    The detected quad is clipped to the frame before the IoU, as the annotated
    polygons are. Each frame is detected on its own (no median over time).
    """
    folder = Path(folder)
    ann = json.loads((folder / "keyboards.json").read_text())
    rows = []
    for name in sorted(ann):
        rows.append(_evaluate_frame(folder, name, ann[name]))
    ious = [r["iou"] for r in rows]
    return {
        "n_frames": len(rows),
        "mean_iou": float(np.mean(ious)) if ious else 0.0,
        "n_detected": sum(r["detected"] for r in rows),
        "n_iou_below_0.9": sum(r["iou"] < 0.9 for r in rows),
        "frames": rows,
        "failures": [r for r in rows if r["iou"] < 0.9],
    }


def _evaluate_frame(folder: Path, name: str, entry: dict) -> dict:
    """One frame: IoU, timing, detected keys, or the reason of a failure."""
    path = folder / "frames" / name
    if not path.exists():
        path = folder / name
    img = load_image(path)
    truth = np.array(entry["keyboard_polygon"], np.float64)
    t0 = time.perf_counter()
    try:  # the quad is measured whatever the verdict (a frame has no pitch range to name a cut run)
        geo = detect_keyboard([img], allow_unreliable=True)
    except NoKeyboardError as exc:
        return {"frame": name, "detected": False, "iou": 0.0, "why": str(exc),
                "seconds": time.perf_counter() - t0}
    h, w = img.shape[:2]
    iou = polygon_iou(clip_to_frame(geo.corners, w, h), truth)
    row = {"frame": name, "detected": True, "iou": iou, "n_keys": geo.n_keys,
           "lowest_pitch": geo.lowest_pitch, "corners": geo.to_json()["corners"],
           "verdict": geo.fit.verdict if geo.fit is not None else None, "seconds": time.perf_counter() - t0}
    if iou < 0.9:
        row["why"] = _why(geo, truth)
    return row


def _why(geo: KeyboardGeometry, truth: np.ndarray) -> str:
    """Name the edge that is furthest off (a hint for the failure list)."""
    c = geo.corners
    t = np.asarray(truth, np.float64)
    t_top, t_bot = t[:, 1].min(), t[:, 1].max()
    t_l, t_r = t[:, 0].min(), t[:, 0].max()
    errs = {
        "back edge": abs(min(c[0, 1], c[1, 1]) - t_top),
        "front edge": abs(max(c[2, 1], c[3, 1]) - t_bot),
        "left end": abs(min(c[0, 0], c[3, 0]) - t_l),
        "right end": abs(max(c[1, 0], c[2, 0]) - t_r),
    }
    k = max(errs, key=errs.get)
    return f"{k} off by {errs[k]:.0f} px"


def corner_error(geo: KeyboardGeometry, corners: np.ndarray) -> dict:
    """Per-corner distance to the truth, in pixels and % of the keyboard's width."""
    d = np.linalg.norm(geo.corners - np.asarray(corners, np.float64), axis=1)
    width = float(0.5 * (np.linalg.norm(corners[1] - corners[0]) + np.linalg.norm(corners[2] - corners[3])))
    return {"corner_px": [round(float(x), 2) for x in d], "max_px": float(d.max()),
            "max_pct_width": float(100 * d.max() / width), "mean_pct_width": float(100 * d.mean() / width)}


def evaluate_video(path: Path, meta: dict, n_frames: int = 24, seed: int = 0) -> dict:
    """Detect the keyboard of a video and compare with ``meta['keyboard']`` (corners_px, n_keys, lowest_pitch)."""
    t0 = time.perf_counter()
    geo = detect_keyboard_in_video(Path(path), n_frames=n_frames, seed=seed)
    out = {"seconds": time.perf_counter() - t0, "n_keys": geo.n_keys, "lowest_pitch": geo.lowest_pitch,
           "corners": geo.to_json()["corners"], "fit": geo.fit.summary() if geo.fit is not None else None}
    kb = meta.get("keyboard", {})
    cp = kb.get("corners_px")
    if cp:
        truth = np.array([cp["top_left"], cp["top_right"], cp["bottom_right"], cp["bottom_left"]], np.float64)
        out.update(corner_error(geo, truth))
    if "n_keys" in kb:
        out["n_keys_ok"] = geo.n_keys == kb["n_keys"]
    if "lowest_pitch" in kb:
        out["lowest_pitch_ok"] = geo.lowest_pitch == kb["lowest_pitch"]
    return out


def stress_row(scene, detect=None, turn: Orientation | None = None) -> dict:
    """Score a detector on one ``apfd.synth.keyboards`` scene: size and lowest pitch, worst key-centre
    error (local white-key widths) over the keys both name, and the verdict (or the error raised).
    ``turn``: the scene as a camera turned that way shows it (black beyond an angled frame); the
    orientation found must undo it (``orientation_ok``) and the truth is carried into the upright frame."""
    from apfd.errors import ApfdError

    case = scene.case
    detect = detect or (lambda frames, pr: detect_keyboard(frames, pr))
    turn = turn or Orientation()
    frames = [turn.apply(f) for f in scene.frames]
    t0 = time.perf_counter()
    row = {"case": case.name, "size": f"{case.size[0]}x{case.size[1]}", "expect": case.expect,
           "turn": turn.describe()}
    try:
        geo = detect(frames, case.pitch_range)
    except ApfdError as exc:
        row.update(found=None, error=str(exc), seconds=time.perf_counter() - t0)
        row["ok"] = case.expect == "error"
        return row
    row["seconds"] = time.perf_counter() - t0
    row["found"] = f"{geo.n_keys} from {geo.lowest_pitch}"
    fit = getattr(geo, "fit", None)
    row["verdict"] = fit.verdict if fit is not None else "-"
    row["orientation"] = geo.orientation.describe()
    if case.expect == "error":
        row.update(ok=False, error="no error raised")
        return row
    want = scene.visible_layout
    row["truth"] = f"{want.n_keys} from {want.lowest_pitch}"
    # scene pixel -> turned frame -> upright frame found: not mirrored, and the keyboard level
    # there (within the upright detector's reach) with its far end up
    h, w = scene.frames[0].shape[:2]
    to_upright = _affine(geo.orientation, *turn.size(w, h)) @ _affine(turn, w, h)
    c = geo.corners
    level = float(np.degrees(np.arctan2(c[1, 1] - c[0, 1], c[1, 0] - c[0, 0])))
    row["orientation_ok"] = bool(np.linalg.det(to_upright[:2, :2]) > 0 and abs(level) < 20.0 and c[3, 1] > c[0, 1])
    errs = []
    for p in geo.layout.pitches:
        if p not in scene.centres:
            errs.append(np.inf)
            continue
        pt = np.array([[geo.layout.centre_x(p), 0.35 if (p % 12) in (1, 3, 6, 8, 10) else 0.8]])
        true = (to_upright @ np.r_[scene.centres[p], 1.0])[:2]
        errs.append(float(np.linalg.norm(geo.to_image(pt)[0] - true) / scene.unit[p]))
    row["worst_key_err"] = float(max(errs)) if errs else np.inf
    row["layout_ok"] = (geo.n_keys, geo.lowest_pitch) == (want.n_keys, want.lowest_pitch)
    row["ok"] = bool(row["layout_ok"] and row["orientation_ok"] and row["worst_key_err"] <= 0.15)
    return row


def _affine(o: Orientation, width: int, height: int) -> np.ndarray:
    return np.vstack([o.matrix(width, height), [0.0, 0.0, 1.0]])


def main(argv: list[str]) -> None:
    """Print the frame figures (and a video's, if given) as JSON."""
    res = evaluate_frames(Path(argv[0]))
    for r in res["frames"]:
        flag = "" if r["iou"] >= 0.9 else "  <-- " + r.get("why", "")
        print(f"{r['frame']:28s} iou={r['iou']:.3f} keys={r.get('n_keys')} low={r.get('lowest_pitch')}{flag}")
    print(json.dumps({k: v for k, v in res.items() if k not in ("frames", "failures")}))
    if len(argv) >= 3:
        meta = json.loads(Path(argv[2]).read_text())
        print(json.dumps(evaluate_video(Path(argv[1]), meta)))


if __name__ == "__main__":
    main(sys.argv[1:])
