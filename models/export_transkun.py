#!/usr/bin/env python
"""Re-create models/transkun/ (the piano transcription model) from the pinned transkun wheel.

    python models/export_transkun.py                # download the pinned wheel with pip, export, verify
    python models/export_transkun.py --wheel W.whl  # use a wheel already on disk (sha256 still checked)
    python models/export_transkun.py --check        # export into a temp dir, compare with models/transkun/

Transkun 2.0 (Yujia Yan; MIT) ships its checkpoint inside its PyPI wheel
(``transkun/pretrained/2.0.pt``). The network's backbone (mel features -> each key's context
vectors) is exported to ONNX with PyTorch's TorchScript exporter; the small layers around it (the
learned analysis windows, the mel filterbank, the interval scorer, the velocity and refinement
heads) go to ``transkun_heads.npz`` for the numpy side (``apfd.transcribe.transkun``). The wheel,
the checkpoint, its config and the written files are pinned by sha256, and the export fails unless
onnxruntime and numpy reproduce the PyTorch model (relative difference under ``MAX_REL_DIFF`` on the
backbone, and the same notes from the same sound). Needs the ``transkun-export`` extra (torch, onnx);
the wheel's own code is imported from a temporary folder (it is never installed: its dependencies
include torchaudio, of which only ``melscale_fbanks`` is called, for a buffer the checkpoint holds).
"""

from __future__ import annotations

import io
import json
import sys
import tempfile
import types
import zipfile
from pathlib import Path

import numpy as np

from apfd.model_files import wheels
from apfd.model_files.wheels import ExportError, sha256_bytes

HERE = Path(__file__).resolve().parent
OUT_DIR = HERE / "transkun"

PACKAGE = "transkun"
VERSION = "2.0.1"
WHEEL = "transkun-2.0.1-py3-none-any.whl"
WHEEL_SHA256 = "7d7f5bf88b0d21f7da0415b089cff3bcbcbdda04e1a3c9719964947942c859fe"
CHECKPOINT = "transkun/pretrained/2.0.pt"
CHECKPOINT_SHA256 = "50a80010effc2a59ffcd068a95cd2b29bd7f23a27a3515bc3ccd209c89a3d44c"
CONF = "transkun/pretrained/2.0.conf"
CONF_SHA256 = "d3d989214eb148230ee5df476d994dcde6af595904d3f968f1221d2e3bea5ac6"
LICENSE_MEMBER = "transkun-2.0.1.dist-info/LICENSE"
LICENCE = "MIT"
BACKBONE = "transkun.onnx"
HEADS = "transkun_heads.npz"
FILES = (BACKBONE, HEADS, "manifest.json", "LICENSE")
OPSET = 17
MAX_REL_DIFF = 1e-4

NOTICE = """\
APFD piano transcription model: NOTICE
======================================

models/transkun/{backbone} and {heads} are converted from the checkpoint

    {checkpoint}  (sha256 {ck_sha})

inside the transkun {version} wheel published on PyPI ({wheel}, sha256 {sha}),
by models/export_transkun.py (PyPI torch {torch}, torch.onnx.export, opset {opset}).
Transkun is Yujia Yan's piano transcriber: Y. Yan and Z. Duan, "Scoring Intervals using
Non-hierarchical Transformer for Automatic Piano Transcription", ISMIR 2024 (model 2.0), after
Y. Yan, F. Cwitkowitz, Z. Duan, "Skipping the Frame-Level: Event-Based Piano Transcription with
Neural Semi-CRFs", NeurIPS 2021. The weights were trained on MAESTRO v3 (piano performances
recorded on Yamaha Disklaviers; the dataset itself is CC BY-NC-SA 4.0). The code and the
checkpoint are distributed under the MIT licence below, copied verbatim from {member}.

----------------------------------------------------------------------------

"""


def download_wheel(dest: Path) -> Path:
    """Fetch exactly the pinned wheel with pip (a pure-Python wheel: any host)."""
    return wheels.download_wheel(dest, PACKAGE, VERSION, WHEEL, WHEEL_SHA256)


def load_model(wheel: Path, tmp: Path):
    """The PyTorch model from the wheel's own code and checkpoint (both sha256-checked)."""
    import torch

    wheels.read_members(wheel, WHEEL_SHA256, {CHECKPOINT: CHECKPOINT_SHA256, CONF: CONF_SHA256})
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(tmp)
    stub = types.ModuleType("torchaudio")  # the filterbank buffer comes from the checkpoint
    stub.functional = types.SimpleNamespace(melscale_fbanks=lambda n_freqs, n_mels, **_: torch.zeros(n_freqs, n_mels))
    sys.modules.setdefault("torchaudio", stub)
    sys.path.insert(0, str(tmp))
    from transkun.ModelTransformer import TransKun

    conf = TransKun.Config()
    conf.__dict__.update(json.loads((tmp / CONF).read_text())["Model"]["config"])
    model = TransKun(conf=conf)
    state = torch.load(tmp / CHECKPOINT, map_location="cpu", weights_only=False)["state_dict"]
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise ExportError(f"checkpoint does not fit the model: missing {missing}, unexpected {unexpected}")
    model.eval()
    model.backbone.useGradientCheckpoint = False
    return model, state


def heads_npz(state: dict) -> bytes:
    """The checkpoint's tensors outside the backbone, as an .npz with fixed member dates
    (byte-identical across exports)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for key in sorted(k for k in state if not k.startswith("backbone.")):
            arr = io.BytesIO()
            np.lib.format.write_array(arr, state[key].numpy(), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(key.replace(".", "_") + ".npy", date_time=(1980, 1, 1, 0, 0, 0)),
                        arr.getvalue())
    return buf.getvalue()


def test_sound(seconds: float = 20.0) -> np.ndarray:
    """A fixed piano-like sound at 44.1 kHz: decaying harmonic tones, a few at once."""
    sr = 44100
    t = np.arange(int(seconds * sr)) / sr
    rng = np.random.default_rng(0)
    out = np.zeros_like(t)
    for start in np.arange(0.3, seconds - 1.0, 0.25):
        pitch = int(rng.integers(36, 90))
        f0 = 440.0 * 2 ** ((pitch - 69) / 12)
        on = t >= start
        tail = np.exp(-(t - start) * 3.0) * on
        out += sum(np.sin(2 * np.pi * f0 * h * (t - start)) / h ** 1.5 for h in range(1, 6) if f0 * h < 8000) * tail
    return (0.2 * out / np.abs(out).max()).astype(np.float32)


def export(wheel: Path, out_dir: Path) -> dict:
    import onnxruntime as ort
    import torch

    from apfd.transcribe import transkun as tk

    with tempfile.TemporaryDirectory(prefix="apfd-transkun-") as tmp_name:
        tmp = Path(tmp_name)
        model, state = load_model(wheel, tmp)
        members = wheels.read_members(wheel, WHEEL_SHA256, {LICENSE_MEMBER: None})

        class Backbone(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.backbone = model.backbone
                self.register_buffer("tracks", torch.tensor(model.targetMIDIPitch))

            def forward(self, features):
                return self.backbone(features, outputIndices=self.tracks)

        net = Backbone().eval()
        sound = test_sound()
        weights_bytes = heads_npz(state)
        (tmp / HEADS).write_bytes(weights_bytes)
        weights = tk.Weights.load(tmp / HEADS)
        segment = next(tk.segments([sound]))[1]
        feats = tk.features(segment, weights)
        frames = torch.from_numpy(np.lib.stride_tricks.sliding_window_view(
            np.pad(segment, (tk.WINDOW // 2, (tk.FRAMES - 1) * tk.HOP + tk.WINDOW // 2 - len(segment))),
            tk.WINDOW)[::tk.HOP].copy())[None, None]
        with torch.no_grad():
            normed = (frames - frames.mean()) / (frames.std() + 1e-8)
            ref_feats = model.framewiseFeatureExtractor(normed)[0].numpy()
            path = tmp / BACKBONE
            torch.onnx.export(net, (torch.from_numpy(feats),), str(path), input_names=["features"],
                              output_names=["context"], dynamic_axes={"features": {1: "frames"}, "context": {2: "frames"}},
                              opset_version=OPSET, dynamo=False)
            ref_ctx = net(torch.from_numpy(feats)).numpy()
        data = path.read_bytes()
        session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
        diffs = {"features": _rel(feats, ref_feats), "context": _rel(session.run(None, {"features": feats})[0], ref_ctx)}
        if max(diffs.values()) >= MAX_REL_DIFF:
            raise ExportError(f"onnxruntime / numpy differ from PyTorch: {diffs}")
        ours = [(round(e.start, 4), round(e.end, 4), e.pitch, e.velocity) for e in tk.transcribe_stream(
            [sound], lambda f: session.run(None, {"features": f})[0], weights)]
        with torch.no_grad():
            theirs = [(round(e.start, 4), round(e.end, 4), e.pitch, e.velocity)
                      for e in model.transcribe(torch.from_numpy(sound)[:, None]) if e.pitch > 0]
        if ours != theirs:
            raise ExportError(f"the notes differ from PyTorch's: {len(ours)} against {len(theirs)}")
    inputs = {"features": {"shape": [1, None, 229, 6], "dtype": "float32",
                           "description": "log-mel features of one segment: [1, frames, 229 mel bands, 6 windows]"}}
    outputs = {"context": {"shape": [1, 90, None, 256], "dtype": "float32",
                           "description": "each track's context vector per frame (the sustain and soft pedals, then A0..C8)"}}
    manifest = {
        "source": {"package": PACKAGE, "version": VERSION, "wheel": WHEEL, "wheel_sha256": WHEEL_SHA256,
                   "checkpoint": CHECKPOINT, "checkpoint_sha256": CHECKPOINT_SHA256, "conf": CONF,
                   "conf_sha256": CONF_SHA256},
        "licence": LICENCE,
        "licence_file": "LICENSE",
        "trained_on": ["MAESTRO v3"],
        "paper": "Yan and Duan, Scoring Intervals using Non-hierarchical Transformer for Automatic Piano "
                 "Transcription, ISMIR 2024",
        "converter": f"torch {torch.__version__.split('+')[0]} torch.onnx.export (TorchScript), opset {OPSET}",
        "parity": {"max_rel_diff": {k: float(f"{v:.3g}") for k, v in diffs.items()}, "test_notes": len(ours)},
        "models": {
            BACKBONE: {"sha256": sha256_bytes(data), "bytes": len(data), "inputs": inputs, "outputs": outputs},
            HEADS: {"sha256": sha256_bytes(weights_bytes), "bytes": len(weights_bytes)},
        },
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / BACKBONE).write_bytes(data)
    (out_dir / HEADS).write_bytes(weights_bytes)
    notice = NOTICE.format(backbone=BACKBONE, heads=HEADS, checkpoint=CHECKPOINT, ck_sha=CHECKPOINT_SHA256,
                           version=VERSION, wheel=WHEEL, sha=WHEEL_SHA256, torch=torch.__version__.split("+")[0],
                           opset=OPSET, member=LICENSE_MEMBER)
    (out_dir / "LICENSE").write_text(notice + members[LICENSE_MEMBER].decode("utf-8"), encoding="utf-8")
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    print(f"{BACKBONE}: {len(data)} bytes sha256 {sha256_bytes(data)}; parity {diffs}, {len(ours)} notes "
          "the same as PyTorch's", file=sys.stderr)
    return manifest


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / (np.abs(b).max() + 1e-6))


def check(wheel: Path, models_dir: Path) -> int:
    """Export into a temp dir; compare every written file with the one in ``models_dir``."""
    return wheels.check_reexport(export, wheel, models_dir, FILES, "apfd-transkun-check-")


def main(argv: list[str] | None = None) -> int:
    return wheels.exporter_main(argv, name="export_transkun", doc=__doc__, out_dir=OUT_DIR, model=BACKBONE,
                                download=download_wheel, export=export, check=check)


if __name__ == "__main__":
    sys.exit(main())
