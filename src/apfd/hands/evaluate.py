"""Hand detection evaluation on images annotated with Pascal VOC XML boxes.

A folder holds images and one ``.xml`` per image (objects named ``left`` or
``right``), either side by side or as ``frames/`` + ``annotations/``. An image
without XML counts as showing no hand, so detections on it are false positives.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from apfd.errors import ApfdError, InputError
from apfd.hands.palm import iou_matrix

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp")
_LABELS = {"left": "L", "l": "L", "right": "R", "r": "R"}


@dataclass(frozen=True)
class Box:
    """A labelled box: label 'L'|'R', x0,y0,x1,y1 pixels, score (1 for ground truth)."""

    label: str
    box: tuple[float, float, float, float]
    score: float = 1.0


def parse_voc(path: Path) -> list[Box]:
    """The left/right hand boxes of one VOC annotation file."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"malformed VOC XML {path}: {exc}") from None
    out = []
    for obj in root.findall("object"):
        name = (obj.findtext("name") or "").strip().lower()
        bb = obj.find("bndbox")
        if name not in _LABELS or bb is None:
            continue
        vals = tuple(float(bb.findtext(k) or 0) for k in ("xmin", "ymin", "xmax", "ymax"))
        out.append(Box(_LABELS[name], vals))  # type: ignore[arg-type]
    return out


def list_annotated(folder: Path) -> list[tuple[Path, Path | None]]:
    """(image, xml or None) pairs of a folder in either layout."""
    folder = Path(folder)
    img_dir = folder / "frames" if (folder / "frames").is_dir() else folder
    ann_dir = folder / "annotations" if (folder / "annotations").is_dir() else img_dir
    images = sorted(p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS)
    if not images:
        raise InputError(f"no images in {img_dir}")
    pairs = []
    for p in images:
        x = ann_dir / (p.stem + ".xml")
        pairs.append((p, x if x.is_file() else None))
    return pairs


@dataclass
class _Counts:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    lr_ok: int = 0
    ious: list[float] | None = None

    def __post_init__(self) -> None:
        self.ious = []


def match(pred: list[Box], gt: list[Box], min_iou: float = 0.5) -> list[tuple[int, int, float]]:
    """One-to-one (pred, gt, iou) matches with IoU >= min_iou, maximising total IoU."""
    if not pred or not gt:
        return []
    m = iou_matrix(np.array([p.box for p in pred]), np.array([g.box for g in gt]))
    rows, cols = linear_sum_assignment(-m)
    return [(int(r), int(c), float(m[r, c])) for r, c in zip(rows, cols) if m[r, c] >= min_iou]


def score_images(items: Iterable[tuple[list[Box], list[Box]]], min_iou: float = 0.5,
                 max_gt_hands: int = 2) -> dict:
    """Precision/recall over all images, recall on images with <= max_gt_hands, L/R accuracy."""
    all_c, few_c = _Counts(), _Counts()
    n_images = n_few = 0
    for pred, gt in items:
        n_images += 1
        few = len(gt) <= max_gt_hands
        n_few += few
        ms = match(pred, gt, min_iou)
        for c in (all_c, few_c) if few else (all_c,):
            c.tp += len(ms)
            c.fp += len(pred) - len(ms)
            c.fn += len(gt) - len(ms)
            c.lr_ok += sum(pred[p].label == gt[g].label for p, g, _ in ms)
            c.ious.extend(i for _, _, i in ms)  # type: ignore[union-attr]

    def ratio(a: int, b: int) -> float:
        return a / b if b else float("nan")

    return {
        "n_images": n_images,
        "n_gt": all_c.tp + all_c.fn,
        "n_pred": all_c.tp + all_c.fp,
        "tp": all_c.tp,
        "precision": ratio(all_c.tp, all_c.tp + all_c.fp),
        "recall": ratio(all_c.tp, all_c.tp + all_c.fn),
        "n_images_le2": n_few,
        "precision_le2": ratio(few_c.tp, few_c.tp + few_c.fp),
        "recall_le2": ratio(few_c.tp, few_c.tp + few_c.fn),
        "lr_accuracy": ratio(all_c.lr_ok, all_c.tp),
        "lr_accuracy_le2": ratio(few_c.lr_ok, few_c.tp),
        "mean_iou": float(np.mean(all_c.ious)) if all_c.ious else float("nan"),
    }


Predictor = Callable[[Path], list[Box]]


def evaluate_folder(folder: Path, predict: Predictor | None = None, min_iou: float = 0.5,
                    use_keyboard: bool = True) -> dict:
    """Run a predictor over a VOC folder; returns the metrics of :func:`score_images`.

    The default predictor is a :class:`HandDetector`, given each image's
    keyboard (found by :mod:`apfd.keyboard.detect`) when ``use_keyboard`` and one is found.
    """
    if predict is None:
        predict = detector_predictor(keyboard_for=keyboard_finder() if use_keyboard else None)
    pairs = list_annotated(Path(folder))
    return score_images(((predict(img), parse_voc(x) if x else []) for img, x in pairs), min_iou)


def keyboard_finder() -> Callable[[np.ndarray], object] | None:
    """Still-image keyboard detection, or None where :mod:`apfd.keyboard.detect` is not available."""
    try:
        from apfd.keyboard.detect import detect_keyboard
    except ImportError:
        return None

    def find(image: np.ndarray) -> object:
        try:
            geo = detect_keyboard([image])
        except (ApfdError, ValueError):  # no keyboard, or an implausible one
            return None
        return geo if geo.orientation.is_identity else None  # the boxes are the image's, not a turned frame's

    return find


def detector_predictor(detector: object | None = None,
                       keyboard_for: Callable[[np.ndarray], object] | None = None) -> Predictor:
    """A predictor built on a :class:`HandDetector` (and optionally a keyboard finder)."""
    from apfd.hands.detect import HandDetector
    from apfd.video import load_image

    det = detector if detector is not None else HandDetector()

    def predict(path: Path) -> list[Box]:
        img = load_image(path)
        kb = keyboard_for(img) if keyboard_for is not None else None
        hands = det.detect(img, kb)  # type: ignore[attr-defined]
        return [Box(h.label, tuple(float(v) for v in h.box), h.score) for h in hands]  # type: ignore[misc]

    return predict
