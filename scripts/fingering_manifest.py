"""Refresh models/fingering/manifest.json's decode settings and figures for the model file it names.

The ensemble file stays as trained; this writes the recipe's decode weight (``recipe.ERGONOMICS``)
and the figures `make fingering-model` would record with it: the pedagogy suite and PIG 001-030
(overall and per hand). Usage: python scripts/fingering_manifest.py [--pig DIR] [--model DIR]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from apfd.fingering.data import heldout_files, pig_dir
from apfd.fingering.evaluate import evaluate
from apfd.fingering.model import MANIFEST, MODEL_DIR, load_dir
from apfd.fingering.pedagogy import evaluate_suite
from apfd.fingering.recipe import ERGONOMICS


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pig", type=Path, default=None)
    ap.add_argument("--model", type=Path, default=MODEL_DIR)
    args = ap.parse_args()
    root = args.pig or pig_dir()
    path = args.model / MANIFEST
    manifest = json.loads(path.read_text())
    model = load_dir(args.model)
    model.ergonomics = ERGONOMICS
    manifest["decode"] = {"ergonomics": ERGONOMICS}
    ped = evaluate_suite(model.predict)
    manifest["pedagogy"] = {"overall": ped["overall"], "families": ped["families"]}
    res = evaluate(model, heldout_files(root), root)
    manifest["metrics"] = {"test_pieces": "001-030", "notes": res["notes"], "files": res["files"],
                           "overall": res["overall"], "right": res["right"], "left": res["left"]}
    path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    print(json.dumps({"pedagogy": ped["overall"], "pig": res["overall"]}, indent=2))


if __name__ == "__main__":
    main()
