"""`make bench-refresh`: what a refresh with one new video costs next to a full build.

Renders N synthetic performances (default 20 of 5 s, 640x360), builds the dataset from a
catalog of them (timed), adds one new performance to the catalog and runs the `refresh` flow
(timed), then runs `refresh` again with nothing new (timed; it must not create a version).
Checks that the first refresh recomputed only the new video (the flow's `recomputed` list,
and the old videos' rows are unchanged in the Delta table) and prints the figures with the
ratio refresh / full build (target <= 0.15). Everything lives in a temporary folder (Prefect
home, results, dataset, work) unless --keep DIR is given. Writes bench/out/refresh.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "out"
TARGET = 0.15


def render(args: tuple[Path, int, float]) -> str:
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample

    out, seed, seconds = args
    render_sample(out, seed=seed, seconds=seconds, options=RenderOptions(width=640, height=360))
    return out.name


def write_catalog(path: Path, ids: list[str]) -> None:
    lines = ["videos:"] + [f"  - {{video_id: {v}, video: videos/{v}/video.mp4, midi: videos/{v}/midi.mid, "
                           f"title: 'synthetic {v}', composer: apfd.synth, licence: CC0}}" for v in ids]
    path.write_text("\n".join(lines) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--videos", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--keep", type=Path, help="work in this (new or empty) folder and keep it")
    a = ap.parse_args()

    if not a.keep:  # run in a child on a temporary folder, removed once the child (and its Prefect API) ended
        import subprocess

        with tempfile.TemporaryDirectory(prefix="apfd-bench-refresh-") as tmp:
            cmd = [sys.executable, str(Path(__file__).resolve()), "--videos", str(a.videos), "--seconds", str(a.seconds),
                   "--keep", tmp]
            return subprocess.run(cmd).returncode
    base = a.keep.resolve()
    base.mkdir(parents=True, exist_ok=True)
    # the Prefect and APFD state of this run lives under `base`, never in the project (before importing prefect)
    os.environ.update(PREFECT_HOME=str(base / "prefect"), PREFECT_LOCAL_STORAGE_PATH=str(base / "results"),
                      PREFECT_RESULTS_PERSIST_BY_DEFAULT="true", PREFECT_SERVER_ANALYTICS_ENABLED="false",
                      PREFECT_LOGGING_LEVEL=os.environ.get("PREFECT_LOGGING_LEVEL", "WARNING"),
                      # the temporary server stops with this process, and its task-run recorder then
                      # logs tracebacks for events it can no longer flush (history deleted with `base`)
                      PREFECT_SERVER_LOGGING_LEVEL="CRITICAL",
                      APFD_HOME=str(base), APFD_DATASET=str(base / "apfd"), APFD_WORK=str(base / "work"),
                      APFD_INBOX=str(base / "inbox"), APFD_CORRECTIONS=str(base / "corrections"))
    for var in ("PREFECT_API_URL", "APFD_CATALOG"):
        os.environ.pop(var, None)
    return run(base, a.videos, a.seconds)


def run(base: Path, n: int, seconds: float) -> int:
    import polars as pl

    from apfd import dataset as ds
    from apfd.config import settings

    ids = [f"synth-{i:02d}" for i in range(n + 1)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(render, [(base / "videos" / v, 100 + i, seconds) for i, v in enumerate(ids)]))
    render_s = time.perf_counter() - t0
    print(f"rendered {len(ids)} performances of {seconds:g} s in {render_s:.1f} s", flush=True)

    from flows.build_dataset import build_dataset
    from flows.refresh import refresh
    from tasks.runners import describe, task_runner

    catalog, root = base / "catalog.yaml", base / "apfd"
    (base / "inbox").mkdir(exist_ok=True)
    write_catalog(catalog, ids[:n])

    def timed(fn, **kw) -> tuple[dict, float]:
        t = time.perf_counter()
        out = fn(**kw)
        return out, time.perf_counter() - t

    full, full_s = timed(build_dataset, catalog=catalog)
    print(f"full build: {n} videos, {full['n_notes']} notes in {full_s:.1f} s (version {full['name']})", flush=True)
    before = pl.read_delta(str(root / "videos")).sort("video_id")

    write_catalog(catalog, ids)  # one new video
    new, new_s = timed(refresh, catalog=catalog)
    print(f"refresh with 1 new video: {new_s:.1f} s (version {new['name']}, recomputed {new['recomputed']})",
          flush=True)
    after = pl.read_delta(str(root / "videos")).sort("video_id")

    same, same_s = timed(refresh, catalog=catalog)
    print(f"refresh with nothing new: {same_s:.1f} s (committed: {same['committed']})", flush=True)

    old_rows_kept = after.filter(pl.col("video_id").is_in(ids[:n])).equals(before)
    checks = {
        "full build committed all videos": full["committed"] and full["n_videos"] == n and full["n_failed"] == 0
        and sorted(full["recomputed"]) == ids[:n],
        "refresh recomputed only the new video": new["recomputed"] == [ids[n]],
        "refresh committed one new version": new["committed"] and new["version"] == full["version"] + 1,
        "old videos' rows unchanged": old_rows_kept,
        "dataset holds every video once": after["video_id"].to_list() == ids and new["n_videos"] == n + 1,
        "no-change refresh recomputed nothing": same["recomputed"] == [],
        "no-change refresh made no version": not same["committed"] and same["version"] == new["version"]
        and [v for v, _ in ds.version_names(root)] == [full["version"], new["version"]],
    }
    ratio = new_s / full_s
    report = {
        "videos": n, "seconds_per_video": seconds, "resolution": "640x360", "cpus": os.cpu_count(),
        "task_runner": describe(task_runner(settings())), "render_s": round(render_s, 1),
        "full_build_s": round(full_s, 2), "full_build_notes": full["n_notes"],
        "refresh_one_new_s": round(new_s, 2), "refresh_no_change_s": round(same_s, 2),
        "ratio_refresh_to_full": round(ratio, 3), "target_ratio": TARGET, "ratio_ok": ratio <= TARGET,
        "unchanged_video_overhead_s": round(same_s / (n + 1), 3),
        "versions": [name for _, name in ds.version_names(root)], "checks": checks,
    }
    print(f"ratio refresh / full build: {ratio:.3f} (target <= {TARGET}); "
          f"no-change refresh: {same_s:.2f} s for {n + 1} videos ({report['unchanged_video_overhead_s']:.3f} s each)")
    for name, ok in checks.items():
        print(f"  [{'ok' if ok else 'FAIL'}] {name}")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "refresh.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {OUT / 'refresh.json'}")
    return 0 if all(checks.values()) and report["ratio_ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
