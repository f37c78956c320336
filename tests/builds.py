"""Small catalogs of synthetic performances, and the exactly-once check of a built dataset,
for the tests that run whole builds (crash safety, task runners)."""

from __future__ import annotations

from pathlib import Path

import polars as pl


def small_catalog(root: Path, samples, entry_extra: str = "") -> Path:
    """Render ``samples`` (id, seed, seconds) at 640x360 under ``root`` and write a catalog of
    them with their offsets (``entry_extra``, e.g. ``", licence: CC0"``, is added to every entry)."""
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample

    lines = ["videos:"]
    for vid, seed, seconds in samples:
        meta = render_sample(root / vid, seed=seed, seconds=seconds, options=RenderOptions(width=640, height=360))
        # a few seconds hold too few notes to tell a recorded MIDI from chance: the offset is given
        offset = meta["midi_to_video_offset_s"]
        lines.append(f"  - {{video_id: {vid}, video: {vid}/video.mp4, midi: {vid}/midi.mid, offset: {offset}"
                     f"{entry_extra}}}")
    catalog = root / "catalog.yaml"
    catalog.write_text("\n".join(lines) + "\n")
    return catalog


def rows_exactly_once(root: Path, ids) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Every video of ``ids`` is ``ok`` with its notes exactly once; returns (videos, notes), sorted."""
    videos = pl.read_delta(str(root / "videos")).sort("video_id")
    notes = pl.read_delta(str(root / "notes")).sort("video_id", "note_index")
    assert videos["video_id"].to_list() == sorted(ids)
    for row in videos.iter_rows(named=True):
        mine = notes.filter(pl.col("video_id") == row["video_id"])
        assert row["status"] == "ok", row
        assert mine.height == row["n_notes"] > 0
        assert mine["note_index"].to_list() == list(range(mine.height))
    assert notes.select("video_id", "note_index").is_duplicated().sum() == 0
    assert notes.height == videos["n_notes"].sum()
    return videos, notes
