"""Does a cheap lighting normalisation help the hand detector on dark or coloured frames?

Evaluates `apfd.hands` on a VOC folder (default ../shared/data/piano-hands) with the image
normalised first — none, CLAHE on the lightness channel, a gamma lift of dark frames, grey-world
colour balance — on all frames and on the dark (mean luma < 70) and colour-cast (channel means
differ by > 1.4x) subsets. Prints a Markdown table.

    .venv/bin/python scripts/hands_lighting.py [FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from apfd.hands.detect import HandDetector
from apfd.hands.evaluate import Box, keyboard_finder, list_annotated, parse_voc, score_images
from apfd.video import load_image


def clahe(img: np.ndarray) -> np.ndarray:
    lab = cv2.cvtColor(img, cv2.COLOR_BGR2LAB)
    lab[..., 0] = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(lab[..., 0])
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)


def gamma_dark(img: np.ndarray) -> np.ndarray:
    luma = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).mean()
    if luma >= 70:
        return img
    g = np.log(0.45) / np.log(max(luma, 1.0) / 255.0)  # bring the mean to ~45 % grey
    return cv2.LUT(img, (255 * (np.arange(256) / 255.0) ** g).clip(0, 255).astype(np.uint8))


def grey_world(img: np.ndarray) -> np.ndarray:
    means = img.reshape(-1, 3).mean(0) + 1e-6
    return (img * (means.mean() / means)).clip(0, 255).astype(np.uint8)


NORMALISE = {"none": lambda x: x, "CLAHE": clahe, "gamma (dark frames)": gamma_dark, "grey-world": grey_world}


def subset(img: np.ndarray) -> set[str]:
    tags = {"all"}
    if cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).mean() < 70:
        tags.add("dark")
    m = img.reshape(-1, 3).mean(0) + 1e-6
    if m.max() / m.min() > 1.4:
        tags.add("colour cast")
    return tags


def main(folder: Path) -> None:
    det, find_kb = HandDetector(), keyboard_finder()
    pairs = [(load_image(p), parse_voc(x) if x else []) for p, x in list_annotated(folder)]
    tags = [subset(img) for img, _ in pairs]
    print("| normalisation | subset | frames | precision | recall (<=2 hands) | left/right |")
    print("|---|---|---|---|---|---|")
    for name, fn in NORMALISE.items():
        preds = []
        for img, _ in pairs:
            x = fn(img)
            kb = find_kb(x) if find_kb else None
            preds.append([Box(h.label, tuple(float(v) for v in h.box), h.score) for h in det.detect(x, kb)])
        for tag in ("all", "dark", "colour cast"):
            items = [(p, gt) for p, (_, gt), t in zip(preds, pairs, tags) if tag in t]
            r = score_images(items)
            print(f"| {name} | {tag} | {len(items)} | {r['precision']:.3f} | {r['recall_le2']:.3f} | "
                  f"{r['lr_accuracy']:.3f} |", flush=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared" / "data" / "piano-hands")
