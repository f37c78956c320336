"""Batched landmark-model calls against single crops (the speed issue's "batch what is planned").

The pinned ``models/hand_landmark_full.onnx`` has a batch axis of 1. Its graph has no reshape
(convolutions, a global mean, Gemm), so the axis can be made dynamic by renaming it; this script
does that in memory (``onnx``, in the ``export`` extra), checks every output of a batch against the
pinned model run crop by crop (largest absolute difference; the issue asks for 1e-5), and times per
crop, on 1 and on 2 intra-op threads: the pinned model one crop a call, the dynamic model one crop a
call, and the dynamic model on batches of 4, 8, 16 and 32; and the tracker's own runner on two crops a call. The crops are random pixels: the
cost does not depend on them.

    .venv/bin/python bench/landmark_batch.py [--repeats 3] [--crops 64]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "hand_landmark_full.onnx"
BATCHES = (4, 8, 16, 32)


def dynamic_model_bytes() -> bytes:
    import onnx

    m = onnx.load(str(MODEL))
    for value in [*m.graph.input, *m.graph.output]:
        value.type.tensor_type.shape.dim[0].dim_param = "N"
    del m.graph.value_info[:]  # shapes inferred again from the dynamic input
    onnx.checker.check_model(m)
    return m.SerializeToString()


def session(model: bytes | str, threads: int):
    import onnxruntime as ort

    from apfd.models import session_options

    return ort.InferenceSession(model, session_options(threads), providers=["CPUExecutionProvider"])


def run(sess, batch: np.ndarray) -> list[np.ndarray]:
    return sess.run(None, {sess.get_inputs()[0].name: batch})


def per_crop_ms(sess, crops: np.ndarray, batch: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(0, len(crops) - batch + 1, batch):
            run(sess, crops[i:i + batch])
        best = min(best, (time.perf_counter() - t0) / (len(crops) // batch * batch))
    return 1000 * best


def main() -> None:
    try:
        import onnx  # noqa: F401
    except ImportError:
        print("landmark_batch: skipped: needs onnx (the export extra: make models installs it)")
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--crops", type=int, default=64)
    args = ap.parse_args()
    crops = np.random.default_rng(0).random((args.crops, 224, 224, 3), dtype=np.float32)
    dynamic = dynamic_model_bytes()
    pinned1 = session(str(MODEL), 1)
    dyn1 = session(dynamic, 1)
    single = [np.concatenate(parts) for parts in zip(*(run(pinned1, crops[i:i + 1]) for i in range(len(crops))))]
    batched = [np.concatenate(parts) for parts in zip(*(run(dyn1, crops[i:i + 32]) for i in range(0, len(crops), 32)))]
    diff = max(float(np.max(np.abs(a - b))) for a, b in zip(single, batched))
    print(f"dynamic batch axis, batches of 32 against the pinned model crop by crop: largest |difference| "
          f"{diff:.2e} over {len(single)} outputs of {len(crops)} crops ({'within' if diff <= 1e-5 else 'over'} 1e-5)\n")
    print("| threads | pinned, 1 a call | dynamic, 1 a call | " + " | ".join(f"batch {b}" for b in BATCHES) + " |")
    print("|---|---|---|" + "---|" * len(BATCHES))
    for threads in (1, 2):
        pinned, dyn = session(str(MODEL), threads), session(dynamic, threads)
        row = [per_crop_ms(pinned, crops, 1, args.repeats), per_crop_ms(dyn, crops, 1, args.repeats)]
        row += [per_crop_ms(dyn, crops, b, args.repeats) for b in BATCHES]
        print(f"| {threads} | " + " | ".join(f"{ms:.2f} ms" for ms in row) + " |")
    from apfd.hands.detect import default_runner

    runner = default_runner("landmark")  # what the tracker uses: crops side by side on one-thread sessions
    best = float("inf")
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        for i in range(0, len(crops) - 1, 2):
            runner(crops[i:i + 2])
        best = min(best, (time.perf_counter() - t0) / (len(crops) // 2 * 2))
    print(f"\nthe tracker's runner, two crops a call (one one-thread session each, side by side): "
          f"{1000 * best:.2f} ms a crop")
    print("\n(ms per crop, the best of the repeats; one process, nothing else running)")


if __name__ == "__main__":
    main()
