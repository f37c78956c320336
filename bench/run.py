"""`make bench`: where the time of `apfd extract` goes, measured as ratios in one run.

For each video (the real Bach video when ../shared is present — with no hint, with
`--model-frames notes` (note-planned model frames) with no hint and with the offset given, with
`--track-every 1`, the landmark model on every frame, and with `--frame-step 2` — and synthetic
renders of 1x, 2x and 4x length, each with no hint and with note-planned frames with no hint and
with the offset given) it runs
`apfd extract` in a fresh process and reports wall time per stage (from video.json), frames/s,
the real-time factor, peak RSS, landmark crops per note and the share of frames and of
(frame, hand) pairs the model saw; in the same run it measures decode-only frames/s on the same
file and, when the optional MediaPipe 0.10.14 environment exists (`make bench-mediapipe-env`),
MediaPipe Hands' frames/s on the same frames (Bach, synthetic 1x and 4x; its decoding included). Then it times a 1,000-video dataset commit and a
polars query over it. Writes bench/out/report.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "out"
MP_PYTHON = ROOT / ".venv-mediapipe" / "bin" / "python"
SHARED = Path(os.environ.get("APFD_SHARED_DATA", ROOT.parent / "shared" / "data"))


def decode_fps(video: Path) -> tuple[float, int]:
    """Decode-only frames/s with the pipeline's own decoder (PyAV, one thread, frames left as
    FFmpeg gives them: the tracker converts only the frames it looks at)."""
    from apfd.video import iter_lazy_frames

    n, t0 = 0, time.perf_counter()
    for _ in iter_lazy_frames(video):
        n += 1
    return n / (time.perf_counter() - t0), n


def decode_cpu_ms(video: Path, frames: int = 800) -> dict[str, float]:
    """CPU ms a frame, on the first ``frames`` frames: the pipeline's decoder (PyAV, one thread),
    its BGR conversion of a frame the tracker looks at, and OpenCV's reader (BGR) with one
    FFmpeg thread and with FFmpeg's thread pool (its default)."""
    import itertools

    import cv2

    from apfd.video import iter_lazy_frames, open_capture

    out = {}
    n, converting, c0 = 0, 0.0, time.process_time()
    for _, f in itertools.islice(iter_lazy_frames(video), frames):  # no frame kept: the RSS of the
        n += 1  # extract child processes forked from here must stay theirs
        if n % 4 == 0:
            t = time.process_time()
            f.bgr()
            converting += time.process_time() - t
    out["pyav_one_thread"] = round((time.process_time() - c0 - converting) / max(n, 1) * 1e3, 2)
    out["bgr_conversion"] = round(converting / max(n // 4, 1) * 1e3, 2)
    for name, cap in (("opencv_one_thread", open_capture(video)), ("opencv_ffmpeg_pool", cv2.VideoCapture(str(video)))):
        n, c0 = 0, time.process_time()
        while n < frames and cap.grab():
            cap.retrieve()
            n += 1
        cap.release()
        out[name] = round((time.process_time() - c0) / max(n, 1) * 1e3, 2)
    return out


def run_extract(video: Path, midi: Path, out: Path, extra: tuple[str, ...] = ()) -> dict:
    """`apfd extract` in a child process: wall time, peak RSS (wait4), and its video.json."""
    cmd = [str(ROOT / ".venv" / "bin" / "apfd"), "extract", str(video), "--midi", str(midi), "--out", str(out),
           *extra]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"extract failed on {video}: {proc.stderr.read().decode()[-500:]}")
    meta = json.loads((out / "video.json").read_text())
    return {"wall_s": wall, "peak_rss_mb": usage.ru_maxrss / 1024, "video_json": meta}


def mediapipe_fps(video: Path, max_frames: int) -> float | None:
    """MediaPipe Hands' frames/s over the whole loop, its decoding included (as the extraction is
    timed); None without .venv-mediapipe."""
    if not MP_PYTHON.exists():
        return None
    script = ROOT / "bench" / "mediapipe_hands.py"
    r = subprocess.run([str(MP_PYTHON), str(script), str(video), str(max_frames)], capture_output=True, text=True)
    if r.returncode != 0:
        print(f"  mediapipe failed: {r.stderr[-300:]}")
        return None
    return float(json.loads(r.stdout.strip().splitlines()[-1])["fps"])


def true_offset(video: Path) -> str:
    """The offset a synthetic render's meta.json records, or the hand-set one of Bach's."""
    meta = json.loads((video.parent / "meta.json").read_text())
    off = meta.get("midi_to_video_offset_s", meta.get("alignment", {}).get("midi_to_video_offset_s"))
    return f"{float(off):.3f}"


def synthetic(seconds: float, seed: int) -> tuple[Path, Path]:
    d = ROOT / "data" / "bench" / f"synth-{int(seconds)}s"
    if not (d / "meta.json").is_file():
        subprocess.run([str(ROOT / ".venv" / "bin" / "apfd"), "sample", "--out", str(d), "--seed", str(seed),
                        "--seconds", str(seconds)], check=True, stdout=subprocess.DEVNULL)
    return d / "video.mp4", d / "midi.mid"


def landmark_model_ms(frames: int = 200) -> dict[str, float]:
    """ms of the landmark model alone on one crop and on two crops at once (as tracking runs them:
    two crops on the two model threads, a lone one on the all-cores session): the hand stage's
    floor at frame step 1 is the two-crop figure."""
    from apfd.hands.detect import default_runner

    runner = default_runner("landmark")
    batch = np.random.default_rng(0).random((2, 224, 224, 3), dtype=np.float32)
    out = {}
    for name, b in (("one_crop_ms", batch[:1]), ("two_crops_ms", batch)):
        for _ in range(10):
            runner(b)
        t0 = time.perf_counter()
        for _ in range(frames):
            runner(b)
        out[name] = round((time.perf_counter() - t0) / frames * 1e3, 2)
    return out


def bench_video(name: str, video: Path, midi: Path, mp_frames: int, extra: tuple[str, ...] = (),
                mp: float | None = None) -> dict:
    print(f"- {name} {' '.join(extra)}".rstrip())
    dec_fps, n = decode_fps(video)
    with tempfile.TemporaryDirectory() as tmp:
        r = run_extract(video, midi, Path(tmp), extra)
    meta = r.pop("video_json")
    duration = meta["n_frames"] / meta["fps"]
    row = {"video": name, "options": " ".join(extra), "frames": meta["n_frames"], "duration_s": round(duration, 2),
           "wall_s": round(r["wall_s"], 2), "fps": round(meta["n_frames"] / r["wall_s"], 1),
           "realtime_factor": round(duration / r["wall_s"], 2), "peak_rss_mb": round(r["peak_rss_mb"]),
           "decode_fps": round(dec_fps, 1), "stages_s": meta["timings_s"],
           "offset_s": meta["midi_to_video_offset_s"], "alignment": meta["alignment_method"],
           "model_frame_share": meta["hands"].get("model_frame_share", 1.0),
           "model_hand_share": meta["hands"].get("model_hand_share"),
           "landmark_crops": meta["hands"].get("landmark_crops"),
           "crops_per_note": round(meta["hands"].get("landmark_crops", 0) / max(meta["n_notes"], 1), 2),
           "plan": meta["hands"].get("plan", "motion")}
    mp = mediapipe_fps(video, mp_frames) if mp_frames else mp
    row["mediapipe_hands_fps"] = round(mp, 1) if mp else None
    row["speedup_vs_mediapipe"] = round(row["fps"] / mp, 2) if mp else None
    row["pipeline_vs_decode"] = round(row["fps"] / dec_fps, 3)
    print("  " + json.dumps(row))
    return row


def bench_dataset(n_videos: int = 1000, notes_per_video: int = 2000) -> dict:
    import polars as pl
    import pyarrow as pa

    from apfd.dataset import tables as ds
    from apfd.contract import NOTES_SCHEMA

    rng = np.random.default_rng(0)
    tables, rows = [], []
    for v in range(n_videos):
        vid = f"v{v:04d}"
        probs = rng.dirichlet(np.ones(10), notes_per_video).astype(np.float32)
        best = probs.argmax(1)
        hand = np.where(best < 5, "L", "R")
        finger = (best % 5 + 1).astype(np.int8)
        tables.append(pa.Table.from_pydict({
            "video_id": [vid] * notes_per_video, "note_index": np.arange(notes_per_video, dtype=np.int32),
            "pitch": rng.integers(21, 109, notes_per_video).astype(np.int16),
            "onset_s": np.sort(rng.uniform(0, 300, notes_per_video)), "offset_s": rng.uniform(0, 300, notes_per_video),
            "video_time_s": rng.uniform(0, 300, notes_per_video), "velocity": np.full(notes_per_video, 64, np.int16),
            "hand": hand, "finger": finger, "pig_finger": np.where(hand == "R", finger, -finger).astype(np.int8),
            "confidence": probs.max(1), "probs": pa.FixedSizeListArray.from_arrays(probs.reshape(-1), 10),
            "n_frames": np.full(notes_per_video, 4, np.int16), "status": ["ok"] * notes_per_video,
        }, schema=NOTES_SCHEMA))
        r = ds.video_row(None, video_id=vid, extract_key=f"k{v}", video_sha256=None, midi_sha256=None)
        r.update(status="ok", reason=None)
        rows.append(r)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "apfd"
        t0 = time.perf_counter()
        ds.commit_build(root, rows, tables, {"bench": True})
        commit_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        counts = (pl.scan_delta(str(root / "notes")).filter(pl.col("status") == "ok")
                  .group_by("hand", "finger").len().collect())
        query_s = time.perf_counter() - t0
    out = {"videos": n_videos, "notes": n_videos * notes_per_video, "commit_s": round(commit_s, 2),
           "query_s": round(query_s, 3), "groups": counts.height}
    print("- dataset " + json.dumps(out))
    return out


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    report: dict = {"machine": {"cpus": os.cpu_count()}, "videos": []}
    if MP_PYTHON.exists():
        print("MediaPipe Hands comparison: on (.venv-mediapipe)")
    else:
        print("MediaPipe Hands comparison: skipped (run `make bench-mediapipe-env` to create .venv-mediapipe)")
    report["landmark_model"] = floor = landmark_model_ms()
    print(f"- landmark model alone: {floor['one_crop_ms']} ms for one crop, {floor['two_crops_ms']} ms for two "
          f"at once ({1e3 / floor['two_crops_ms']:.1f} frames/s with both hands)")
    bach = SHARED / "pianoray-bach"
    rows = report["videos"]
    if (bach / "video.mp4").is_file():
        report["decode_cpu_ms"] = cpu = decode_cpu_ms(bach / "video.mp4")
        print(f"- decoding Bach, ms of CPU a frame: the pipeline's decoder {cpu['pyav_one_thread']} "
              f"(+ {cpu['bgr_conversion']} for each frame the tracker looks at); OpenCV's reader with one "
              f"FFmpeg thread {cpu['opencv_one_thread']}, with FFmpeg's pool {cpu['opencv_ffmpeg_pool']}")
        v, m = bach / "video.mp4", bach / "midi.mid"
        rows.append(bench_video("pianoray-bach", v, m, 10**6))
        mp = rows[-1]["mediapipe_hands_fps"]
        for extra in (("--model-frames", "notes"), ("--offset", true_offset(v), "--model-frames", "notes"),
                      ("--track-every", "1"), ("--frame-step", "2")):
            rows.append(bench_video("pianoray-bach", v, m, 0, extra, mp=mp))
    else:
        print(f"Bach video not found under {SHARED}: skipped")
    for mult in (1, 2, 4):
        video, midi = synthetic(20.0 * mult, seed=11)
        rows.append(bench_video(f"synthetic-{mult}x", video, midi, 10**6 if mult in (1, 4) else 0))
        mp = rows[-1]["mediapipe_hands_fps"]
        for extra in (("--model-frames", "notes"), ("--offset", true_offset(video), "--model-frames", "notes")):
            rows.append(bench_video(f"synthetic-{mult}x", video, midi, 0, extra, mp=mp))
    report["dataset"] = bench_dataset()
    (OUT / "report.json").write_text(json.dumps(report, indent=2))
    print_table(report)
    print(f"wrote {OUT / 'report.json'}")


def print_table(report: dict) -> None:
    print("\n| video | options | model frames from | frames | wall | frames/s | real time | peak RSS | decode only "
          "| MediaPipe Hands | vs MediaPipe | crops a note | model frames / (frame, hand) pairs "
          "| hands: landmarks / palm / decode wait |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in report["videos"]:
        st = r["stages_s"]
        mp = f"{r['mediapipe_hands_fps']} fps" if r["mediapipe_hands_fps"] else "-"
        vs = f"{r['speedup_vs_mediapipe']}x" if r["speedup_vs_mediapipe"] else "-"
        parts = " / ".join(f"{st.get('hands.' + k, 0) + st.get('hands.survey.' + k, 0):.1f} s"
                           for k in ("landmarks", "palm", "decode"))
        pairs = f"{r['model_hand_share']:.2f}" if r.get("model_hand_share") is not None else "-"
        print(f"| {r['video']} | {r['options'] or '-'} | {r['plan']} | {r['frames']} | {r['wall_s']} s | {r['fps']} | "
              f"{r['realtime_factor']}x | {r['peak_rss_mb']} MB | {r['decode_fps']} fps | {mp} | {vs} | "
              f"{r['crops_per_note']} | {r['model_frame_share']:.2f} / {pairs} | {parts} |")


if __name__ == "__main__":
    sys.exit(main())
