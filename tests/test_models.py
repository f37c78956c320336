"""The pinned ONNX hand models: manifest verification, sessions, parity with TFLite."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from apfd import models
from apfd.errors import ModelError

ROOT = Path(__file__).resolve().parents[1]
MODELS_SRC = ROOT / "models"
MODEL_FILES = (models.PALM_MODEL, models.LANDMARK_MODEL)


@pytest.fixture(autouse=True)
def _default_models_dir(monkeypatch):
    monkeypatch.delenv(models.ENV_VAR, raising=False)
    yield
    models.clear_session_cache()


@pytest.fixture
def manifest() -> dict:
    return json.loads((MODELS_SRC / "manifest.json").read_text(encoding="utf-8"))


@pytest.fixture
def models_copy(tmp_path, monkeypatch) -> Path:
    """A copy of models/ (manifest + both ONNX files) selected via APFD_MODELS_DIR."""
    d = tmp_path / "models"
    d.mkdir()
    for name in (*MODEL_FILES, "manifest.json"):
        shutil.copy2(MODELS_SRC / name, d / name)
    monkeypatch.setenv(models.ENV_VAR, str(d))
    return d


def _fixed_image(shape, seed=0) -> np.ndarray:
    return np.random.default_rng(seed).random(shape, dtype=np.float32)


def _cached_wheel(manifest: dict) -> Path | None:
    """The MediaPipe wheel if it is already on disk (never downloaded by the tests)."""
    name = manifest["source"]["wheel"]
    candidates = []
    if os.environ.get("APFD_MEDIAPIPE_WHEEL"):
        candidates.append(Path(os.environ["APFD_MEDIAPIPE_WHEEL"]))
    candidates += [ROOT / ".apfd-cache" / "wheels" / name, ROOT / ".apfd-cache" / name]
    for c in candidates:
        if c.is_file():
            return c
    return None


def _wheel_or_skip(manifest: dict) -> Path:
    wheel = _cached_wheel(manifest)
    if wheel is None:
        pytest.skip("MediaPipe wheel not cached (set APFD_MEDIAPIPE_WHEEL or run "
                    "models/export_onnx.py --cache-dir .apfd-cache/wheels)")
    digest = hashlib.sha256(wheel.read_bytes()).hexdigest()
    assert digest == manifest["source"]["wheel_sha256"], f"{wheel} is not the pinned wheel"
    return wheel


# --------------------------------------------------------------------------- verification
def test_both_models_verify_against_manifest(manifest):
    for name in MODEL_FILES:
        assert models.verify(name) == manifest["models"][name]["sha256"]
        assert models.model_path(name) == MODELS_SRC / name
    assert models.model_sha256s() == {n: manifest["models"][n]["sha256"] for n in sorted(MODEL_FILES)}
    assert manifest["source"]["package"] == "mediapipe" and manifest["source"]["version"] == "0.10.14"
    assert manifest["licence"] == "Apache-2.0" and (MODELS_SRC / "LICENSE").is_file()
    for name in MODEL_FILES:
        assert manifest["models"][name]["bytes"] == (MODELS_SRC / name).stat().st_size
        assert manifest["models"][name]["max_rel_diff"] < 1e-4


def test_models_dir_follows_env(models_copy, monkeypatch):
    assert models.models_dir() == models_copy
    assert models.models_dir() == models_copy
    assert models.model_path(models.PALM_MODEL) == models_copy / models.PALM_MODEL
    monkeypatch.delenv(models.ENV_VAR)
    assert models.models_dir() == MODELS_SRC


def test_tampered_copy_raises(models_copy):
    target = models_copy / models.LANDMARK_MODEL
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0x01
    target.write_bytes(bytes(data))
    with pytest.raises(ModelError) as exc:
        models.verify(models.LANDMARK_MODEL)
    msg = str(exc.value)
    assert "\n" not in msg and "sha256" in msg and models.LANDMARK_MODEL in msg
    with pytest.raises(ModelError):
        models.load_session(models.LANDMARK_MODEL)
    with pytest.raises(ModelError):
        models.model_sha256s()
    assert models.verify(models.PALM_MODEL)  # the untouched one still verifies


def test_missing_model_manifest_and_bad_names(models_copy):
    (models_copy / models.PALM_MODEL).unlink()
    with pytest.raises(ModelError, match="not found"):
        models.verify(models.PALM_MODEL)
    with pytest.raises(ModelError, match="not found"):
        models.load_session(models.PALM_MODEL)
    with pytest.raises(ModelError, match="not pinned"):
        models.verify("other.onnx")
    for bad in ("", "../models/x.onnx", "manifest.json"):
        with pytest.raises(ModelError):
            models.verify(bad)
    (models_copy / "manifest.json").unlink()
    with pytest.raises(ModelError, match="manifest not found"):
        models.verify(models.LANDMARK_MODEL)


# --------------------------------------------------------------------------- sessions
def test_palm_session_io():
    sess = models.load_session(models.PALM_MODEL)
    assert models.load_session(models.PALM_MODEL) is sess  # cached per process
    (inp,) = sess.get_inputs()
    assert (inp.name, inp.shape, inp.type) == ("input", [1, 192, 192, 3], "tensor(float)")
    assert [(o.name, o.shape) for o in sess.get_outputs()] == [
        ("regressors", [1, 2016, 18]), ("scores", [1, 2016, 1])]
    regressors, scores = sess.run(None, {"input": _fixed_image((1, 192, 192, 3))})
    assert regressors.shape == (1, 2016, 18) and scores.shape == (1, 2016, 1)
    assert regressors.dtype == np.float32 and np.isfinite(regressors).all() and np.isfinite(scores).all()
    assert sess.get_providers() == ["CPUExecutionProvider"]


def test_landmark_session_io():
    sess = models.load_session(models.LANDMARK_MODEL)
    (inp,) = sess.get_inputs()
    assert (inp.name, inp.shape) == ("input", [1, 224, 224, 3])
    names = [o.name for o in sess.get_outputs()]
    assert names == ["landmarks", "presence", "handedness", "world_landmarks"]
    out = dict(zip(names, sess.run(None, {"input": _fixed_image((1, 224, 224, 3))})))
    assert out["landmarks"].shape == (1, 63) and out["world_landmarks"].shape == (1, 63)
    assert out["presence"].shape == (1, 1) and out["handedness"].shape == (1, 1)
    for key in ("presence", "handedness"):  # sigmoids are inside the model
        assert 0.0 <= float(out[key][0, 0]) <= 1.0


# --------------------------------------------------------------------------- against the source
def _tflite_bytes(wheel: Path, manifest: dict, name: str) -> bytes:
    entry = manifest["models"][name]
    with zipfile.ZipFile(wheel) as zf:
        data = zf.read(entry["source_path"])
    assert hashlib.sha256(data).hexdigest() == entry["source_sha256"]
    return data


@pytest.mark.parametrize("name", MODEL_FILES)
def test_parity_with_tflite(manifest, name):
    litert = pytest.importorskip("ai_edge_litert.interpreter", reason="ai_edge_litert not installed")
    wheel = _wheel_or_skip(manifest)
    interp = litert.Interpreter(model_content=_tflite_bytes(wheel, manifest, name))
    interp.allocate_tensors()
    (inp,) = interp.get_input_details()
    out_index = {d["name"]: d["index"] for d in interp.get_output_details()}
    x = _fixed_image(tuple(inp["shape"]), seed=7)
    interp.set_tensor(inp["index"], x)
    interp.invoke()
    sess = models.load_session(name)
    got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {"input": x})))
    for out_name, spec in manifest["models"][name]["outputs"].items():
        ref = interp.get_tensor(out_index[spec["tflite_name"]]).astype(np.float64)
        diff = np.max(np.abs(got[out_name] - ref)) / (np.max(np.abs(ref)) + 1e-6)
        assert diff < 1e-4, f"{name}:{out_name} relative difference {diff:.3g}"


def test_reexport_is_byte_identical(manifest):
    pytest.importorskip("tflite", reason="tflite (export extra) not installed")
    pytest.importorskip("onnx", reason="onnx (export extra) not installed")
    wheel = _wheel_or_skip(manifest)
    spec = importlib.util.spec_from_file_location("apfd_export_onnx", MODELS_SRC / "export_onnx.py")
    export_onnx = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(export_onnx)
    for name in MODEL_FILES:
        data = export_onnx.convert_one(name, _tflite_bytes(wheel, manifest, name))
        assert hashlib.sha256(data).hexdigest() == manifest["models"][name]["sha256"]


def test_same_padding_matches_tensorflow():
    sys.path.insert(0, str(MODELS_SRC))
    try:
        t2o = pytest.importorskip("tflite_to_onnx", reason="tflite (export extra) not installed")
    finally:
        sys.path.remove(str(MODELS_SRC))
    same, valid = t2o._PADDING_SAME, t2o._PADDING_VALID
    # 192 -> 96 with a 5x5 stride-2 kernel: TF pads 1 before, 2 after.
    assert t2o._same_or_valid_pads((192, 192), (5, 5), (2, 2), (1, 1), same) == [1, 1, 2, 2]
    assert t2o._same_or_valid_pads((224, 224), (3, 3), (2, 2), (1, 1), same) == [0, 0, 1, 1]
    assert t2o._same_or_valid_pads((96, 96), (2, 2), (2, 2), (1, 1), same) == [0, 0, 0, 0]
    assert t2o._same_or_valid_pads((7, 9), (3, 3), (1, 1), (1, 1), valid) == [0, 0, 0, 0]


class _Session:
    """A stand-in onnxruntime session with a batch of 1 that records the calls it gets."""

    def __init__(self, name: str, calls: list[str]) -> None:
        self.name, self.calls = name, calls

    def get_inputs(self):
        return [type("I", (), {"name": "x", "shape": [1, 224, 224, 3]})()]

    def get_outputs(self):
        return [type("O", (), {"name": n})() for n in ("landmarks", "presence", "handedness", "world_landmarks")]

    def run(self, names, feed):
        self.calls.append(self.name)
        x = feed["x"]
        return [np.full((len(x), 63), x.mean()), np.ones((len(x), 1)), np.zeros((len(x), 1)), np.zeros((len(x), 63))]


def test_a_crop_left_over_by_the_pool_runs_on_the_all_cores_session(monkeypatch) -> None:
    from apfd.hands import landmarks
    from apfd.hands.landmarks import LANDMARK_OUTPUTS, Runner

    monkeypatch.setattr(landmarks, "model_threads", lambda: 2)
    calls: list[str] = []
    runner = Runner(_Session("pool", calls), LANDMARK_OUTPUTS, solo=_Session("solo", calls))
    batch = np.arange(3, dtype=np.float32)[:, None, None, None] * np.ones((3, 224, 224, 3), np.float32)
    out = runner(batch)
    assert sorted(calls) == ["pool", "pool", "solo"] and calls[-1] == "solo"
    np.testing.assert_allclose(out["landmarks"][:, 0], [0.0, 1.0, 2.0])  # in the batch's order
    calls.clear()
    runner(batch[:2])
    assert calls == ["pool", "pool"]
    calls.clear()
    runner(batch[:1])
    assert calls == ["solo"]
    calls.clear()
    Runner(_Session("pool", calls), LANDMARK_OUTPUTS)(batch)  # without one, all go to the pool
    assert calls == ["pool"] * 3
