"""The pinned transcription model (``models/transcription/``): where it is, verified, its session.

The folder is package data (``apfd.model_files.transcription``; ``$APFD_TRANSCRIPTION_MODELS_DIR``
overrides it) holding the ONNX file, ``manifest.json`` (its sha256, its source wheel's) and the
licence; ``models/export_transcription.py`` writes all three from the pinned basic-pitch wheel.
The hand models' manifest is not touched: their sha256s (and so the keys of the videos that come
with MIDI) stay what they were.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from apfd import model_files
from apfd.errors import ModelError
from apfd.fingerprint import file_sha256
from apfd.models import load_manifest, session_options

if TYPE_CHECKING:  # pragma: no cover
    import onnxruntime

MODEL = "basic_pitch_nmp.onnx"
ENV_VAR = "APFD_TRANSCRIPTION_MODELS_DIR"
DEFAULT_DIR = Path(model_files.__file__).resolve().parent / "transcription"
INPUT = "serving_default_input_2:0"
#: the model's outputs, as basic-pitch's ``Model.predict`` names them
OUTPUTS = {"note": "StatefulPartitionedCall:1", "onset": "StatefulPartitionedCall:2"}

_lock = threading.Lock()
_sessions: dict[tuple, "onnxruntime.InferenceSession"] = {}


def model_dir() -> Path:
    env = os.environ.get(ENV_VAR)
    return Path(env).expanduser() if env else DEFAULT_DIR


def available() -> bool:
    """Whether the model file and its manifest are installed (not verified: :func:`verify` does)."""
    d = model_dir()
    return (d / MODEL).is_file() and (d / "manifest.json").is_file()


def verify() -> str:
    """The model's sha256 after checking it against the manifest; ModelError otherwise."""
    directory = model_dir()
    manifest = load_manifest(directory)
    entry = manifest["models"].get(MODEL)
    expected = entry.get("sha256") if isinstance(entry, dict) else None
    if not isinstance(expected, str) or len(expected) != 64:
        raise ModelError(f"model {MODEL} is not pinned in {directory / 'manifest.json'}")
    path = directory / MODEL
    try:
        actual = file_sha256(path)
    except FileNotFoundError:
        raise ModelError(f"transcription model not found: {path} (set {ENV_VAR} or run "
                         "models/export_transcription.py)") from None
    if actual != expected.lower():
        raise ModelError(f"model {path} has sha256 {actual}, manifest pins {expected}")
    return actual


def describe() -> dict:
    """What ``video.json`` records of the model: file, sha256, source package and licence."""
    manifest = load_manifest(model_dir())
    src = manifest.get("source", {})
    return {"model": MODEL, "sha256": verify(), "package": f"{src.get('package')}=={src.get('version')}",
            "licence": manifest.get("licence"), "trained_on": manifest.get("trained_on")}


def load_session(threads: int = 2) -> "onnxruntime.InferenceSession":
    """A verified, cached CPU session (``threads`` intra-op threads)."""
    path = (model_dir() / MODEL).resolve()
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ModelError(f"transcription model not found: {path} (set {ENV_VAR} or run "
                         "models/export_transcription.py)") from None
    key = (str(path), st.st_size, st.st_mtime_ns, threads)
    with _lock:
        sess = _sessions.get(key)
        if sess is None:
            verify()
            import onnxruntime as ort

            try:
                sess = ort.InferenceSession(str(path), session_options(threads), providers=["CPUExecutionProvider"])
            except Exception as exc:
                msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise ModelError(f"cannot load model {path}: {msg}") from None
            _sessions[key] = sess
        return sess
