"""Plain-Parquet snapshots of a dataset version, with a dataset card for sharing."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq

from apfd.dataset import tables as ds
from apfd.outputs.charts import bars_png, histogram_png
from apfd.contract import FINGERS, NOTES_SCHEMA, VIDEOS_SCHEMA, with_added_columns
from apfd.errors import InputError


def confidence_histogram(confidence: np.ndarray, path: Path) -> None:
    Path(path).write_bytes(histogram_png(confidence, "notes per confidence (all videos)"))


def finger_chart(notes: pl.DataFrame, path: Path) -> None:
    """Notes per hand and finger (L1..R5), each bar in its finger's colour as in the overlay."""
    from apfd.outputs.drawing import FINGER_COLOURS

    counts = finger_counts(notes)
    Path(path).write_bytes(bars_png(FINGERS, [counts[f] for f in FINGERS], "notes per hand and finger",
                                    FINGER_COLOURS, "finger (L = left hand, R = right hand; 1 = thumb .. 5 = little)",
                                    "notes"))


def finger_counts(notes: pl.DataFrame) -> dict[str, int]:
    known = notes.filter(pl.col("hand").is_not_null() & pl.col("finger").is_not_null())
    got = {f"{h}{int(f)}": n for h, f, n in known.group_by("hand", "finger").len().iter_rows()}
    return {f: int(got.get(f, 0)) for f in FINGERS}


def md_text(value: object) -> str:
    """Catalog text as inert Markdown: one line, HTML and Markdown syntax escaped, table cells safe
    (a composer like ``<img onerror=...>``, ``# heading``, ``[x](javascript:...)`` or a newline
    reaches the card as the characters it is, not as markup)."""
    import html

    text = " ".join(str(value).split())  # newlines and tabs: one line
    text = html.escape(text, quote=True)
    return "".join("\\" + c if c in "\\`*_[]()#|!~" else c for c in text)  # inline syntax (not at a line start)


def card_markdown(build: dict, notes: pl.DataFrame, videos: pl.DataFrame, scores_dir: Path | None = None) -> str:
    ok = videos.filter(pl.col("status") == "ok")
    composers = ok["composer"].drop_nulls().unique().sort().to_list()
    lines = [
        f"# APFD dataset, version {build['name']}",
        "",
        "Piano fingering extracted from performance videos (after Moryossef, Elazar and Goldberg,",
        "*At Your Fingertips*). One row per MIDI note with a probability over the ten fingers.",
        "",
        f"- videos: {len(ok)} ({len(videos) - len(ok)} failed and excluded)",
        f"- notes: {notes.height} ({_status_counts(notes)})",
        f"- composers: {', '.join(md_text(c) for c in composers) if composers else 'none recorded'}",
        f"- committed: {build['committed_at']} (Delta versions: notes {build['notes_version']}, "
        f"videos {build['videos_version']})",
        "",
        "![notes per confidence: the largest of each note's ten finger probabilities]"
        "(confidence_histogram.png)",
        "",
        "![notes per hand and finger](fingers.png)",
        "",
        "## Videos and licences",
        "",
        "| video_id | title | composer | notes | licence |",
        "|---|---|---|---|---|",
    ]
    for r in ok.sort("video_id").iter_rows(named=True):
        lines.append(f"| {r['video_id']} | {md_text(r['title'] or '')} | {md_text(r['composer'] or '')} | "
                     f"{r['n_notes']} | {md_text(r['licence'] or 'unknown')} |")
    scored = [r["video_id"] for r in ok.sort("video_id").iter_rows(named=True)
              if (scores_dir / f"{r['video_id']}.svg").is_file()] if scores_dir is not None else []
    if scored:
        lines += ["", "## The fingered scores (first page of each, engraved from the notes)", ""]
        lines += [f"![{v}](scores/{v}.svg)" for v in scored]
    lines += ["", "## Schema of notes.parquet", "", "| column | type |", "|---|---|"]
    lines += [f"| {f.name} | {f.type} |" for f in NOTES_SCHEMA]
    lines += ["", f"`probs` order: {', '.join(FINGERS)}.", ""]
    return "\n".join(lines)


def write_scores(notes: pl.DataFrame, videos: pl.DataFrame, folder: Path) -> int:
    """``folder/VIDEO_ID.svg``: the first page of each video's fingered score (verovio; none without it)."""
    from apfd.outputs.exports.musicxml import score_svg

    n = 0
    for r in videos.filter(pl.col("status") == "ok").iter_rows(named=True):
        table = notes.filter(pl.col("video_id") == r["video_id"]).sort("note_index")
        if table.height == 0:
            continue
        svg = score_svg(with_added_columns(table.to_arrow()).select(NOTES_SCHEMA.names).cast(NOTES_SCHEMA), r.get("title") or r["video_id"], r.get("composer"))
        if svg is None:
            return n
        folder.mkdir(exist_ok=True)
        (folder / f"{r['video_id']}.svg").write_text(svg, encoding="utf-8")
        n += 1
    return n


def _status_counts(notes: pl.DataFrame) -> str:
    """``58 with a finger distribution (2 corrected by a reviewer), 1 with no hand seen``: every note counted once."""
    with_probs = notes.filter(pl.col("probs").is_not_null()).height
    human = notes.filter(pl.col("status") == "human").height
    unaligned = notes.filter(pl.col("status") == "unaligned").height
    marks = [f"{human} of them corrected by a reviewer"] * bool(human) + \
        [f"{unaligned} of them unaligned: their MIDI failed the pairing test"] * bool(unaligned)
    parts = [f"{with_probs} with a finger distribution" + (f" ({'; '.join(marks)})" if marks else "")]
    labels = {"no_hand": "with no hand seen", "outside_keyboard": "outside the keyboard",
              "outside_video": "outside the video"}
    for status, label in labels.items():
        n = notes.filter((pl.col("status") == status) & pl.col("probs").is_null()).height
        if n:
            parts.append(f"{n} {label} (no distribution)")
    return ", ".join(parts)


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
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # a folder as mkdir makes it, not mkdtemp's 0700
    try:
        pq.write_table(with_added_columns(notes.to_arrow()).select(NOTES_SCHEMA.names).cast(NOTES_SCHEMA),
                       tmp / "notes.parquet", compression="zstd")
        videos_arrow = with_added_columns(videos.to_arrow(), VIDEOS_SCHEMA)
        pq.write_table(videos_arrow.select(VIDEOS_SCHEMA.names), tmp / "videos.parquet", compression="zstd")
        confidence_histogram(notes["confidence"].cast(pl.Float64).fill_null(np.nan).to_numpy(),
                             tmp / "confidence_histogram.png")
        finger_chart(notes, tmp / "fingers.png")
        write_scores(notes, videos, tmp / "scores")
        (tmp / "README.md").write_text(card_markdown(build, notes, videos, tmp / "scores"), encoding="utf-8")
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"name": build["name"], "out": str(out), "n_notes": notes.height, "n_videos": len(ok_ids)}
