"""Plain-Parquet snapshots of a dataset version, with a dataset card for sharing."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from apfd import dataset as ds
from apfd.contract import FINGERS, NOTES_SCHEMA, VIDEOS_SCHEMA
from apfd.errors import InputError


def confidence_histogram(confidence: np.ndarray, path: Path, bins: int = 20) -> None:
    """A small PNG bar chart of per-note confidence (drawn with OpenCV: no plotting stack)."""
    w, h, pad = 640, 320, 40
    img = np.full((h, w, 3), 255, np.uint8)
    counts, edges = np.histogram(confidence[np.isfinite(confidence)], bins=bins, range=(0.0, 1.0))
    top = max(int(counts.max()), 1) if len(counts) else 1
    bw = (w - 2 * pad) / bins
    for i, c in enumerate(counts):
        x0, x1 = int(pad + i * bw + 1), int(pad + (i + 1) * bw - 1)
        y0 = int(h - pad - (h - 2 * pad) * c / top)
        cv2.rectangle(img, (x0, y0), (x1, h - pad), (180, 120, 40), -1)
    cv2.line(img, (pad, h - pad), (w - pad, h - pad), (0, 0, 0), 1)
    for v in (0.0, 0.5, 1.0):
        x = int(pad + v * (w - 2 * pad))
        cv2.putText(img, f"{v:g}", (x - 8, h - pad + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"notes per confidence (max {top})", (pad, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1,
                cv2.LINE_AA)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")


def card_markdown(build: dict, notes: pl.DataFrame, videos: pl.DataFrame) -> str:
    ok = videos.filter(pl.col("status") == "ok")
    composers = ok["composer"].drop_nulls().unique().sort().to_list()
    lines = [
        f"# APFD dataset, version {build['name']}",
        "",
        "Piano fingering extracted from performance videos (after Moryossef, Elazar and Goldberg,",
        "*At Your Fingertips*). One row per MIDI note with a probability over the ten fingers.",
        "",
        f"- videos: {len(ok)} ({len(videos) - len(ok)} failed and excluded)",
        f"- notes: {notes.height} ({notes.filter(pl.col('status') == 'ok').height} with a distribution)",
        f"- composers: {', '.join(composers) if composers else 'none recorded'}",
        f"- committed: {build['committed_at']} (Delta versions: notes {build['notes_version']}, "
        f"videos {build['videos_version']})",
        "",
        "![confidence histogram](confidence_histogram.png)",
        "",
        "## Videos and licences",
        "",
        "| video_id | title | composer | notes | licence |",
        "|---|---|---|---|---|",
    ]
    for r in ok.sort("video_id").iter_rows(named=True):
        lines.append(f"| {r['video_id']} | {r['title'] or ''} | {r['composer'] or ''} | {r['n_notes']} | "
                     f"{r['licence'] or 'unknown'} |")
    lines += ["", "## Schema of notes.parquet", "", "| column | type |", "|---|---|"]
    lines += [f"| {f.name} | {f.type} |" for f in NOTES_SCHEMA]
    lines += ["", f"`probs` order: {', '.join(FINGERS)}.", ""]
    return "\n".join(lines)


def export_version(root: Path, version: str | None, out: Path) -> dict:
    """Write ``notes.parquet``, ``videos.parquet``, ``README.md`` and the histogram into ``out``.

    Written into a temporary folder beside ``out`` and renamed at the end: ``out`` is
    either complete or absent.
    """
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise InputError(f"export folder is not empty: {out}")
    build = ds.resolve_version(root, version)
    notes, videos = ds.read_version(root, build)
    ok_ids = videos.filter(pl.col("status") == "ok")["video_id"]
    notes = notes.filter(pl.col("video_id").is_in(ok_ids.implode())).sort("video_id", "note_index")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        pq.write_table(notes.to_arrow().cast(NOTES_SCHEMA), tmp / "notes.parquet", compression="zstd")
        videos_arrow = videos.to_arrow()
        pq.write_table(videos_arrow.select(VIDEOS_SCHEMA.names), tmp / "videos.parquet", compression="zstd")
        confidence_histogram(notes["confidence"].cast(pl.Float64).fill_null(np.nan).to_numpy(),
                             tmp / "confidence_histogram.png")
        (tmp / "README.md").write_text(card_markdown(build, notes, videos), encoding="utf-8")
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"name": build["name"], "out": str(out), "n_notes": notes.height, "n_videos": len(ok_ids)}
