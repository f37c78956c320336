"""The pinned ONNX hand models: location, sha256 verification, cached sessions.

The models are package data (``apfd.model_files``: the repository's ``models/`` folder;
override with the ``APFD_MODELS_DIR`` environment variable); ``manifest.json`` pins each
file's sha256 and is written by ``models/export_onnx.py``.  Every model is
verified against the manifest before a session is created; a missing or
altered file raises :class:`apfd.errors.ModelError`.

    >>> sess = load_session(PALM_MODEL)
    >>> regressors, scores = sess.run(None, {"input": image_1x192x192x3})
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from apfd import model_files
from apfd.errors import ModelError
from apfd.fingerprint import file_sha256

if TYPE_CHECKING:  # pragma: no cover
    import onnxruntime

PALM_MODEL = "palm_detection_full.onnx"
LANDMARK_MODEL = "hand_landmark_full.onnx"
MANIFEST_NAME = "manifest.json"
ENV_VAR = "APFD_MODELS_DIR"
DEFAULT_MODELS_DIR = Path(model_files.__file__).resolve().parent

#: one thread per call: batches run as parallel calls (apfd.hands.landmarks.Runner)
INTRA_OP_THREADS = 1
INTER_OP_THREADS = 1

_lock = threading.Lock()
_sessions: dict[tuple, "onnxruntime.InferenceSession"] = {}


def models_dir() -> Path:
    """``$APFD_MODELS_DIR`` if set, else the installed model files (read on each call)."""
    env = os.environ.get(ENV_VAR)
    return Path(env).expanduser() if env else DEFAULT_MODELS_DIR


def _check_name(name: str) -> str:
    if not name or Path(name).name != name or name == MANIFEST_NAME:
        raise ModelError(f"invalid model name {name!r}")
    return name


def model_path(name: str) -> Path:
    """Path of model file ``name`` (e.g. :data:`PALM_MODEL`) in :func:`models_dir`; not verified."""
    return models_dir() / _check_name(name)


def load_manifest(directory: Path | None = None) -> dict:
    """The parsed ``manifest.json``; raises ModelError when missing or malformed."""
    path = (directory or models_dir()) / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelError(f"model manifest not found: {path} (set {ENV_VAR})") from None
    except (OSError, ValueError) as exc:
        raise ModelError(f"model manifest unreadable: {path}: {exc}".replace("\n", " ")) from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("models"), dict):
        raise ModelError(f"model manifest malformed: {path} has no 'models' table")
    return manifest


def _pinned_sha256(manifest: dict, name: str, directory: Path) -> str:
    entry = manifest["models"].get(name)
    sha = entry.get("sha256") if isinstance(entry, dict) else None
    if not isinstance(sha, str) or len(sha) != 64:
        raise ModelError(f"model {name} is not pinned in {directory / MANIFEST_NAME}")
    return sha.lower()


def _verify_in(directory: Path, manifest: dict, name: str) -> str:
    expected = _pinned_sha256(manifest, name, directory)
    path = directory / name
    try:
        actual = file_sha256(path)  # memoised on (path, size, mtime): cache keys ask on every task
    except FileNotFoundError:
        raise ModelError(f"model file not found: {path} (set {ENV_VAR} or run models/export_onnx.py)") from None
    except OSError as exc:
        raise ModelError(f"model file unreadable: {path}: {exc}".replace("\n", " ")) from None
    if actual != expected:
        raise ModelError(f"model {path} has sha256 {actual}, manifest pins {expected}")
    return actual


def verify(name: str) -> str:
    """Check model ``name`` against the manifest sha256; returns the sha256 or raises ModelError."""
    _check_name(name)
    directory = models_dir()
    return _verify_in(directory, load_manifest(directory), name)


def model_sha256s() -> dict[str, str]:
    """``{file name: sha256}`` for every model in the manifest, each verified on disk."""
    directory = models_dir()
    manifest = load_manifest(directory)
    return {name: _verify_in(directory, manifest, name) for name in sorted(manifest["models"])}


def session_options(threads: int = INTRA_OP_THREADS) -> "onnxruntime.SessionOptions":
    """The CPU session settings used for every model (``threads`` intra-op threads, 1 unless a
    lone crop runs on all cores; no spinning)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = INTER_OP_THREADS
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
    opts.log_severity_level = 3
    return opts


def load_session(name: str, threads: int = INTRA_OP_THREADS) -> "onnxruntime.InferenceSession":
    """A verified, per-process cached CPU ``InferenceSession`` for model ``name`` with ``threads``
    intra-op threads.

    The cache key is the resolved path plus the file's size and mtime, so a
    replaced file (or another ``APFD_MODELS_DIR``) is verified and loaded anew.
    """
    path = model_path(name).resolve()
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ModelError(f"model file not found: {path} (set {ENV_VAR} or run models/export_onnx.py)") from None
    key = (str(path), st.st_size, st.st_mtime_ns, threads)
    with _lock:
        sess = _sessions.get(key)
        if sess is not None:
            return sess
        directory = path.parent
        _verify_in(directory, load_manifest(directory), name)
        import onnxruntime as ort

        try:
            sess = ort.InferenceSession(str(path), session_options(threads), providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ModelError(f"cannot load model {path}: {msg}") from None
        _sessions[key] = sess
        return sess


def clear_session_cache() -> None:
    """Drop the cached sessions (tests; or after replacing model files)."""
    with _lock:
        _sessions.clear()
