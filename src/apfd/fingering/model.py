"""The fingering model file: a deterministic .npz with a sha256 manifest, and prediction.

A file holds one or more members (an ensemble); their log-scores are averaged
before exact decoding, which keeps the ensemble a first-order chain.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from apfd.errors import InputError, ModelError
from apfd.fingering.decode import marginals, viterbi
from apfd.fingering.features import HandSeq, hand_sequences
from apfd.fingering.nets import scores
from apfd.fingering.pig import Notes


def _model_dir() -> Path:
    """models/fingering/, installed as package data (``apfd.model_files.fingering``)."""
    from apfd import model_files

    return Path(model_files.__file__).resolve().parent / "fingering"


MODEL_DIR = _model_dir()
MODEL_FILE = "fingering.npz"
MANIFEST = "manifest.json"


@dataclass
class FingeringModel:
    members: list[tuple[str, dict[str, np.ndarray]]]  # (kind, params)
    #: weight of the hand's rules (ergonomics.py) against the learned scores; 0 = the network alone
    ergonomics: float = 0.0

    def hand_scores(self, seq: HandSeq, rules: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Members' log-scores averaged (weighted by member count when kinds are mixed), less the
        weighted violations of the hand's rules (``rules=False``: the learned scores alone)."""
        kinds = sorted({k for k, _ in self.members})
        parts = [(scores(k, [p for kk, p in self.members if kk == k], seq),
                  sum(kk == k for kk, _ in self.members)) for k in kinds]
        total = len(self.members)
        emit, trans, init = (sum(part[i] * w for part, w in parts) / total for i in range(3))
        if rules and self.ergonomics > 0:
            from apfd.fingering.ergonomics import penalties

            pen_emit, pen_trans = penalties(seq)
            emit = emit - self.ergonomics * pen_emit
            trans = trans - self.ergonomics * pen_trans
        return emit, trans, init  # type: ignore[return-value]

    def _run(self, notes_pitch, onset, offset, hand, decode):
        n = len(notes_pitch)
        if n == 0:
            raise InputError("no notes to finger")
        out: list = [None] * n
        for seq in hand_sequences(notes_pitch, onset, offset, hand):
            for lo, hi, keep_lo, keep_hi in chunks(len(seq), CHUNK, CONTEXT):
                res = decode(*self.hand_scores(_part(seq, lo, hi)))
                for j in range(keep_lo, keep_hi):
                    out[seq.index[j]] = res[j - lo]
        return out

    def predict(self, notes: Notes) -> list[int]:
        """Signed finger per note in input order (right 1..5, left -1..-5)."""
        path = self._run(notes.pitch, notes.onset, notes.offset, notes.hand, viterbi)
        return [int(f) + 1 if h == 0 else -(int(f) + 1) for f, h in zip(path, notes.hand)]

    def distribution(self, pitch, onset, offset, hand) -> np.ndarray:
        """[n,5] posterior over fingers 1..5 (thumb first) in input order."""
        rows = self._run(np.asarray(pitch), np.asarray(onset, float), np.asarray(offset, float),
                         np.asarray(hand), marginals)
        return np.stack(rows)


#: a hand's notes are decoded in parts of at most CHUNK notes, each with CONTEXT notes of its
#: neighbours on either side that are decoded but not kept: memory stays bounded for a score of any
#: length (a 200,000-note MIDI), and a part's kept notes see as much context as the nets use
CHUNK = 4096
CONTEXT = 128


def chunks(n: int, chunk: int, context: int) -> list[tuple[int, int, int, int]]:
    """(decoded from, to, kept from, to) covering 0..n, the kept ranges tiling it exactly."""
    if n <= chunk:
        return [(0, n, 0, n)]
    step = chunk - 2 * context
    out = []
    for keep_lo in range(0, n, step):
        keep_hi = min(n, keep_lo + step)
        out.append((max(0, keep_lo - context), min(n, keep_hi + context), keep_lo, keep_hi))
    return out


def _part(seq: HandSeq, lo: int, hi: int) -> HandSeq:
    chord = seq.chord[lo:hi]
    return HandSeq(seq.index[lo:hi], seq.pitch[lo:hi], seq.onset[lo:hi], seq.offset[lo:hi], seq.left,
                   chord - chord[0] if len(chord) else chord)


def save(path: Path, members: list[tuple[str, dict[str, np.ndarray]]]) -> str:
    """Write the model reproducibly (fixed zip timestamps, sorted keys); returns its sha256."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {"kinds": np.frombuffer(json.dumps([k for k, _ in members]).encode(), np.uint8)}
    for m, (_, params) in enumerate(members):
        arrays.update({f"m{m}.{k}": np.ascontiguousarray(v) for k, v in params.items()})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, arrays[name], allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buf.getvalue())
    return sha256(path)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load(path: Path, expected_sha256: str | None = None) -> FingeringModel:
    if not path.exists():
        raise ModelError(f"fingering model missing: {path}")
    if expected_sha256 is not None and sha256(path) != expected_sha256:
        raise ModelError(f"fingering model {path.name} does not match its manifest sha256")
    with np.load(path, allow_pickle=False) as z:
        kinds = json.loads(bytes(z["kinds"]).decode())
        members = [(kind, {k.split(".", 1)[1]: z[k] for k in z.files if k.startswith(f"m{m}.")})
                   for m, kind in enumerate(kinds)]
    return FingeringModel(members)


def load_dir(directory: Path) -> FingeringModel:
    """Load MODEL_FILE after checking it against the directory's manifest."""
    try:
        manifest = json.loads((directory / MANIFEST).read_text())
    except (OSError, ValueError):
        raise ModelError(f"fingering manifest missing or unreadable in {directory}") from None
    model = load(directory / manifest["file"], manifest["sha256"])
    model.ergonomics = float(manifest.get("decode", {}).get("ergonomics", 0.0))
    return model


@lru_cache(maxsize=4)
def _cached(directory: str) -> FingeringModel:
    return load_dir(Path(directory))


def default_model() -> FingeringModel:
    """The shipped model (APFD_FINGERING_MODEL overrides its directory)."""
    return _cached(os.environ.get("APFD_FINGERING_MODEL", str(MODEL_DIR)))
