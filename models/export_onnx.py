#!/usr/bin/env python
"""Re-create models/*.onnx (and manifest.json, LICENSE) from the MediaPipe 0.10.14 wheel.

    python models/export_onnx.py                  # download the pinned wheel with pip, export, verify
    python models/export_onnx.py --wheel W.whl    # use a wheel already on disk (sha256 still checked)
    python models/export_onnx.py --check          # re-export into a temp dir, compare with manifest.json

The wheel, both .tflite files inside it and (in --check) the ONNX files are
pinned by sha256.  Each ONNX model is checked against the original run with
ai_edge_litert on fixed inputs; the export fails when any output's relative
difference ``max|onnx - tflite| / (max|tflite| + 1e-6)`` reaches 1e-4.
Needs the ``export`` extra (tflite, onnx, ai-edge-litert) and onnxruntime.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from apfd.fingerprint import file_sha256
from apfd.model_files import tflite_to_onnx, wheels
from apfd.model_files.wheels import ExportError, sha256_bytes

HERE = Path(__file__).resolve().parent

PACKAGE = "mediapipe"
VERSION = "0.10.14"
WHEEL = "mediapipe-0.10.14-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl"
WHEEL_SHA256 = "a807328339e7356fda0bb14df12fedbf1d33bdf81649c5f8666b0026b1cc30b4"
LICENCE = "Apache-2.0"
LICENSE_MEMBER = "mediapipe-0.10.14.dist-info/LICENSE"
MAX_REL_DIFF = 1e-4

MODELS = {
    "palm_detection_full.onnx": {
        "source_path": "mediapipe/modules/palm_detection/palm_detection_full.tflite",
        "source_sha256": "1b14e9422c6ad006cde6581a46c8b90dd573c07ab7f3934b5589e7cea3f89a54",
        "inputs": {"input_1": "input"},
        "outputs": {"Identity": "regressors", "Identity_1": "scores"},
        "input_description": "RGB image, NHWC float32 in [0, 1]",
        "output_descriptions": {
            "regressors": "per anchor: box (cx, cy, w, h) and 7 keypoints (x, y), in input pixels relative to the anchor",
            "scores": "per anchor palm score logit (apply a sigmoid)",
        },
    },
    "hand_landmark_full.onnx": {
        "source_path": "mediapipe/modules/hand_landmark/hand_landmark_full.tflite",
        "source_sha256": "11c272b891e1a99ab034208e23937a8008388cf11ed2a9d776ed3d01d0ba00e3",
        "inputs": {"input_1": "input"},
        "outputs": {
            "Identity": "landmarks",
            "Identity_1": "presence",
            "Identity_2": "handedness",
            "Identity_3": "world_landmarks",
        },
        "input_description": "RGB hand crop, NHWC float32 in [0, 1]",
        "output_descriptions": {
            "landmarks": "21 x (x, y, z) in crop pixels",
            "presence": "hand presence probability (sigmoid applied)",
            "handedness": "handedness score in [0, 1] (sigmoid applied); MediaPipe labels it with handedness.txt "
                          "(Left, Right) under its mirrored-image convention",
            "world_landmarks": "21 x (x, y, z) metric coordinates in metres, hand-centred",
        },
    },
}

NOTICE = """\
APFD hand models: NOTICE
========================

models/palm_detection_full.onnx and models/hand_landmark_full.onnx are
format conversions (TFLite -> ONNX, by models/tflite_to_onnx.py; weights
unchanged) of

    mediapipe/modules/palm_detection/palm_detection_full.tflite
    mediapipe/modules/hand_landmark/hand_landmark_full.tflite

taken from the MediaPipe {version} wheel published on PyPI
({wheel}, sha256 {sha}).
MediaPipe is Copyright The MediaPipe Authors and is distributed under the
Apache License, Version 2.0; the licence text below is copied verbatim from
{member} in that wheel.

----------------------------------------------------------------------------

"""


# --------------------------------------------------------------------------- wheel
def download_wheel(dest: Path) -> Path:
    """Fetch exactly the pinned wheel with pip (platform flags make it host-independent)."""
    return wheels.download_wheel(dest, PACKAGE, VERSION, WHEEL, WHEEL_SHA256,
                                 ("--platform", "manylinux_2_17_x86_64", "--python-version", "3.11",
                                  "--implementation", "cp", "--abi", "cp311"))


def read_wheel(wheel: Path) -> dict[str, bytes]:
    """The pinned members of the wheel, sha256-checked."""
    pinned: dict[str, str | None] = {spec["source_path"]: spec["source_sha256"] for spec in MODELS.values()}
    return wheels.read_members(wheel, WHEEL_SHA256, {**pinned, LICENSE_MEMBER: None})


# --------------------------------------------------------------------------- convert + verify
def convert_one(name: str, tflite_bytes: bytes) -> bytes:
    spec = MODELS[name]
    metadata = {
        "source": f"{PACKAGE}=={VERSION}:{spec['source_path']}",
        "source_sha256": spec["source_sha256"],
        "licence": LICENCE,
    }
    kwargs = dict(input_names=spec["inputs"], output_names=spec["outputs"],
                  graph_name=name.removesuffix(".onnx"), metadata=metadata)
    first = tflite_to_onnx.convert(tflite_bytes, **kwargs)
    again = tflite_to_onnx.convert(tflite_bytes, **kwargs)
    if first != again:
        raise ExportError(f"{name}: two conversions gave different bytes")
    return first


def fixed_inputs(shape) -> list[tuple[str, np.ndarray]]:
    """Deterministic test images in [0, 1]: seeded noise, a smooth gradient, flat grey, black."""
    _, h, w, c = shape
    out = []
    for seed in (0, 1, 2):
        out.append((f"uniform(seed={seed})", np.random.default_rng(seed).random(shape, dtype=np.float32)))
    yy, xx = np.meshgrid(np.linspace(0.0, 1.0, h, dtype=np.float32),
                         np.linspace(0.0, 1.0, w, dtype=np.float32), indexing="ij")
    grad = np.stack([xx, yy, 0.5 * (xx + yy)][:c], axis=-1)[None]
    out.append(("gradient", np.ascontiguousarray(grad, dtype=np.float32)))
    out.append(("grey", np.full(shape, 0.5, np.float32)))
    out.append(("black", np.zeros(shape, np.float32)))
    return out


def rel_diff(a: np.ndarray, ref: np.ndarray) -> float:
    """max|a - ref| / (max|ref| + 1e-6): error relative to the output's scale."""
    a = np.asarray(a, np.float64)
    ref = np.asarray(ref, np.float64)
    return float(np.max(np.abs(a - ref)) / (np.max(np.abs(ref)) + 1e-6))


def verify_parity(name: str, tflite_bytes: bytes, onnx_bytes: bytes) -> tuple[float, dict]:
    """Run both models on the fixed inputs; returns (max rel diff, per-output max)."""
    import onnxruntime as ort
    from ai_edge_litert.interpreter import Interpreter

    spec = MODELS[name]
    interp = Interpreter(model_content=tflite_bytes)
    interp.allocate_tensors()
    (inp,) = interp.get_input_details()
    out_index = {d["name"]: d["index"] for d in interp.get_output_details()}

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 2
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(onnx_bytes, opts, providers=["CPUExecutionProvider"])
    onnx_input = sess.get_inputs()[0].name

    per_output = {dst: 0.0 for dst in spec["outputs"].values()}
    for label, x in fixed_inputs(tuple(int(s) for s in inp["shape"])):
        interp.set_tensor(inp["index"], x)
        interp.invoke()
        got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {onnx_input: x})))
        for src, dst in spec["outputs"].items():
            ref = interp.get_tensor(out_index[src])
            if got[dst].shape != ref.shape:
                raise ExportError(f"{name}:{dst} shape {got[dst].shape} != tflite {ref.shape}")
            d = rel_diff(got[dst], ref)
            per_output[dst] = max(per_output[dst], d)
            if not d < MAX_REL_DIFF:
                raise ExportError(f"{name}:{dst} on {label}: relative difference {d:.3g} >= {MAX_REL_DIFF}")
    return max(per_output.values()), per_output


def io_description(name: str, onnx_bytes: bytes) -> tuple[dict, dict]:
    import onnx

    spec = MODELS[name]
    model = onnx.load_from_string(onnx_bytes)
    sources = {dst: src for src, dst in spec["outputs"].items()}

    def shape(v):
        return [d.dim_value for d in v.type.tensor_type.shape.dim]

    inputs = {v.name: {"shape": shape(v), "dtype": "float32", "layout": "NHWC",
                       "description": spec["input_description"]} for v in model.graph.input}
    outputs = {v.name: {"shape": shape(v), "dtype": "float32", "tflite_name": sources[v.name],
                        "description": spec["output_descriptions"][v.name]} for v in model.graph.output}
    return inputs, outputs


# --------------------------------------------------------------------------- export / check
def export(wheel: Path, out_dir: Path, *, verify: bool = True) -> dict:
    members = read_wheel(wheel)
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = {
        "source": {"package": PACKAGE, "version": VERSION, "wheel": WHEEL, "wheel_sha256": WHEEL_SHA256},
        "licence": LICENCE,
        "licence_file": "LICENSE",
        "converter": f"models/tflite_to_onnx.py ({tflite_to_onnx.PRODUCER_NAME} {tflite_to_onnx.PRODUCER_VERSION}, "
                     f"opset {tflite_to_onnx.OPSET})",
        "max_rel_diff_definition": "max|onnx - tflite| / (max|tflite| + 1e-6) per output, "
                                   "max over the fixed inputs of export_onnx.fixed_inputs",
        "models": {},
    }
    for name, spec in MODELS.items():
        src = members[spec["source_path"]]
        data = convert_one(name, src)
        entry = {"sha256": sha256_bytes(data), "bytes": len(data),
                 "source_path": spec["source_path"], "source_sha256": spec["source_sha256"]}
        entry["inputs"], entry["outputs"] = io_description(name, data)
        if verify:
            worst, per_output = verify_parity(name, src, data)
            entry["max_rel_diff"] = float(f"{worst:.3g}")
            entry["max_rel_diff_per_output"] = {k: float(f"{v:.3g}") for k, v in per_output.items()}
            print(f"{name}: max rel diff {worst:.3g} {per_output}", file=sys.stderr)
        entry["operators"] = tflite_to_onnx.operator_counts(src)
        (out_dir / name).write_bytes(data)
        manifest["models"][name] = entry
        print(f"{name}: {len(data)} bytes sha256 {entry['sha256']}", file=sys.stderr)
    licence_text = members[LICENSE_MEMBER].decode("utf-8")
    notice = NOTICE.format(version=VERSION, wheel=WHEEL, sha=WHEEL_SHA256, member=LICENSE_MEMBER)
    (out_dir / "LICENSE").write_text(notice + licence_text, encoding="utf-8")
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest


def check(wheel: Path, models_dir: Path) -> int:
    """Re-export into a temp dir; compare sha256 with the manifest and the files on disk."""
    manifest = json.loads((models_dir / "manifest.json").read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory(prefix="apfd-export-check-") as tmp:
        fresh = export(wheel, Path(tmp), verify=True)
    problems = []
    for name in MODELS:
        want = manifest["models"].get(name, {}).get("sha256")
        got = fresh["models"][name]["sha256"]
        on_disk = file_sha256(models_dir / name) if (models_dir / name).is_file() else None
        status = "ok" if want == got == on_disk else "MISMATCH"
        print(f"{name}: manifest {want} re-export {got} file {on_disk} {status}")
        if status != "ok":
            problems.append(name)
    if problems:
        print(f"check failed for {', '.join(problems)}", file=sys.stderr)
        return 1
    print("check ok: re-export is byte-identical to the manifest")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--wheel", type=Path, help="use this wheel instead of downloading it")
    ap.add_argument("--cache-dir", type=Path,
                    help="keep/reuse the downloaded wheel here (default: a temp dir, removed afterwards)")
    ap.add_argument("--out-dir", type=Path, default=HERE, help="where to write the models (default: models/)")
    ap.add_argument("--check", action="store_true", help="re-export into a temp dir and compare with manifest.json")
    args = ap.parse_args(argv)

    tmp = None
    try:
        if args.wheel is not None:
            wheel = args.wheel
        elif args.cache_dir is not None:
            args.cache_dir.mkdir(parents=True, exist_ok=True)
            wheel = download_wheel(args.cache_dir)
        else:
            tmp = tempfile.mkdtemp(prefix="apfd-wheel-")
            wheel = download_wheel(Path(tmp))
        if args.check:
            return check(wheel, args.out_dir)
        manifest = export(wheel, args.out_dir)
        for name, entry in manifest["models"].items():
            print(f"{entry['sha256']}  {name}  (max rel diff {entry.get('max_rel_diff')})")
        return 0
    except (ExportError, tflite_to_onnx.ConversionError, subprocess.CalledProcessError) as exc:
        print(f"export_onnx: {exc}", file=sys.stderr)
        return 1
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
