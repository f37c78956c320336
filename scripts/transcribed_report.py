#!/usr/bin/env python
"""What the video says of a results folder's notes: the share with a fingertip over the key at the
onset (the pairing test's hit: ``apfd.pairing.note_hits``), overall and by transcription confidence.

    .venv/bin/python scripts/transcribed_report.py OUT_DIR [--json]

A note with a hand seen at its onset but no fingertip over its key is one the video contradicts
(for transcribed notes, most often an overtone taken for a key, or a re-sounding held note).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def report(out_dir: Path) -> dict:
    from apfd.assignment.assigner import AssignParams, FingerAssigner, key_targets
    from apfd.pairing import hand_seen, note_hits
    from apfd.results import load_results

    res = load_results(out_dir)
    if res.landmarks is None:
        raise SystemExit(f"{out_dir} has no hands.npz")
    params = AssignParams(**{k: v for k, v in (res.meta.assignment or {}).items()
                             if k in AssignParams.__dataclass_fields__})
    assigner = FingerAssigner(res.landmarks, res.keyboard, res.fps, params)
    d = res.notes.to_pydict()
    pitch = np.asarray(d["pitch"], np.int64)
    t = np.asarray(d["video_time_s"], np.float64)
    hits, inside = note_hits(assigner, key_targets(pitch, assigner.keyboard, assigner.params), t)
    seen = inside & hand_seen(assigner, t)
    conf = np.array([np.nan if c is None else c for c in d["transcription_confidence"]], np.float64)
    out = {"video_id": res.video_id, "midi_source": res.meta.midi_source, "notes": int(len(pitch)),
           "notes_with_hand_seen": int(seen.sum()),
           "hand_over_key": int((hits & seen).sum()),
           "hand_over_key_share": round(float((hits & seen).sum() / max(1, seen.sum())), 4),
           "contradicted": int((seen & ~hits).sum())}
    if np.isfinite(conf).any():
        for lo, hi in ((0.0, 0.5), (0.5, 0.8), (0.8, 1.01)):
            m = seen & (conf >= lo) & (conf < hi)
            out[f"conf_{lo:g}-{min(hi, 1):g}"] = {"notes": int(m.sum()),
                                                  "hand_over_key_share": round(float(hits[m].mean()), 4) if m.any() else None}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = report(args.out_dir)
    print(json.dumps(r, indent=None if args.json else 2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
