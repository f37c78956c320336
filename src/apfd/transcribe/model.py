"""The pinned transcription models: which one is in use, where it is, verified, its session.

Two transcribers, each a folder of package data with its ONNX file(s), ``manifest.json`` (their
sha256, their source wheel's) and its licence:

- ``transkun`` (``apfd.model_files.transkun``, ``$APFD_TRANSKUN_MODELS_DIR``): Transkun 2.0, the
  piano transcriber (``models/export_transkun.py`` writes it from the pinned transkun wheel);
- ``basic-pitch`` (``apfd.model_files.transcription``, ``$APFD_TRANSCRIPTION_MODELS_DIR``):
  basic-pitch's NMP network, small and instrument-agnostic (``models/export_transcription.py``).

``APFD_TRANSCRIBER`` picks one; ``auto`` (the default) takes Transkun where it is installed.
The hand models' manifest is not touched: their sha256s (and so the keys of the videos that come
with MIDI) stay what they were.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from apfd import model_files
from apfd.errors import ModelError
from apfd.fingerprint import file_sha256
from apfd.models import load_manifest, session_options

if TYPE_CHECKING:  # pragma: no cover
    import onnxruntime


@dataclass(frozen=True)
class Transcriber:
    """One transcription model: its name, its folder (package data, or ``env_var``) and files."""

    name: str
    folder: str  # under apfd.model_files
    env_var: str
    onnx: str  # the file onnxruntime runs
    others: tuple[str, ...] = ()  # other pinned files beside it
    exporter: str = ""

    def directory(self) -> Path:
        env = os.environ.get(self.env_var)
        return Path(env).expanduser() if env else Path(model_files.__file__).resolve().parent / self.folder

    @property
    def files(self) -> tuple[str, ...]:
        return (self.onnx, *self.others)


TRANSKUN = Transcriber("transkun", "transkun", "APFD_TRANSKUN_MODELS_DIR", "transkun.onnx", ("transkun_heads.npz",),
                       "models/export_transkun.py")
BASIC_PITCH = Transcriber("basic-pitch", "transcription", "APFD_TRANSCRIPTION_MODELS_DIR", "basic_pitch_nmp.onnx",
                          exporter="models/export_transcription.py")
TRANSCRIBERS = {t.name: t for t in (TRANSKUN, BASIC_PITCH)}

#: basic-pitch's input and outputs, as its ``Model.predict`` names them
INPUT = "serving_default_input_2:0"
OUTPUTS = {"note": "StatefulPartitionedCall:1", "onset": "StatefulPartitionedCall:2"}

_lock = threading.Lock()
_sessions: dict[tuple, "onnxruntime.InferenceSession"] = {}


def installed(t: Transcriber) -> bool:
    """Whether ``t``'s files and manifest are there (not verified: :func:`verify` does)."""
    d = t.directory()
    return all((d / f).is_file() for f in t.files) and (d / "manifest.json").is_file()


def current() -> Transcriber:
    """The transcriber in use: ``APFD_TRANSCRIBER``, or (``auto``) Transkun where it is installed."""
    from apfd.config import settings

    name = settings().transcriber
    if name != "auto":
        return TRANSCRIBERS[name]
    return TRANSKUN if installed(TRANSKUN) else BASIC_PITCH


def transcription_on() -> bool:
    """``APFD_TRANSCRIBE``, or (unset) whether the transcriber in use is installed: whether videos
    without MIDI are extracted by builds and refreshes."""
    from apfd.config import settings

    on = settings().transcribe
    return available() if on is None else on


def model_dir() -> Path:
    return current().directory()


def available() -> bool:
    """Whether the transcriber in use is installed."""
    return installed(current())


def verify(t: Transcriber | None = None) -> str:
    """The sha256 of ``t``'s (default: the current transcriber's) ONNX file after checking every
    file against the manifest; ModelError otherwise."""
    t = t or current()
    directory = t.directory()
    manifest = load_manifest(directory)
    digests = []
    for name in t.files:
        entry = manifest["models"].get(name)
        expected = entry.get("sha256") if isinstance(entry, dict) else None
        if not isinstance(expected, str) or len(expected) != 64:
            raise ModelError(f"model {name} is not pinned in {directory / 'manifest.json'}")
        path = directory / name
        try:
            actual = file_sha256(path)
        except FileNotFoundError:
            raise ModelError(f"transcription model not found: {path} (set {t.env_var} or run {t.exporter})") from None
        if actual != expected.lower():
            raise ModelError(f"model {path} has sha256 {actual}, manifest pins {expected}")
        digests.append(actual)
    return digests[0]


def describe(t: Transcriber | None = None) -> dict:
    """What ``video.json`` records of the model: name, file, sha256, source package and licence."""
    t = t or current()
    manifest = load_manifest(t.directory())
    src = manifest.get("source", {})
    return {"transcriber": t.name, "model": t.onnx, "sha256": verify(t),
            "package": f"{src.get('package')}=={src.get('version')}", "licence": manifest.get("licence"),
            "trained_on": manifest.get("trained_on")}


def load_session(t: Transcriber | None = None, threads: int = 2) -> "onnxruntime.InferenceSession":
    """A verified, cached CPU session of ``t``'s ONNX file (``threads`` intra-op threads)."""
    t = t or current()
    path = (t.directory() / t.onnx).resolve()
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ModelError(f"transcription model not found: {path} (set {t.env_var} or run {t.exporter})") from None
    key = (str(path), st.st_size, st.st_mtime_ns, threads)
    with _lock:
        sess = _sessions.get(key)
        if sess is None:
            verify(t)
            import onnxruntime as ort

            opts = session_options(threads)
            # Transkun's activations (a 16-s segment) differ little from call to call: without the
            # arena onnxruntime frees them, with it the process kept ~130 MB more after two calls
            opts.enable_cpu_mem_arena = t is not TRANSKUN
            try:
                sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            except Exception as exc:
                msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise ModelError(f"cannot load model {path}: {msg}") from None
            _sessions[key] = sess
        return sess
