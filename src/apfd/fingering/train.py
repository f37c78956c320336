"""Training: PIG files (and optionally the project's dataset) -> model file + manifest.

Labels: the absolute first finger of the annotator's string (``3_1`` -> 3), because
the model predicts the finger that strikes the key.  Networks need the ``train``
extra (JAX, optax); the HMM is counted with numpy.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from apfd.fingering.data import TEST_PIECES, piece_of
from apfd.fingering.features import (
    N_BUCKETS,
    HandSeq,
    hand_sequences,
    note_features,
    transition_buckets,
)
from apfd.fingering.model import MANIFEST, MODEL_FILE, save
from apfd.fingering.nets import baseline_ids
from apfd.fingering.pig import Notes, read_pig


def first_finger(s: str) -> int:
    """0-based absolute finger that strikes the note ('-3_-1' -> 2); -1 if unusable."""
    try:
        f = abs(int(s.split("_")[0]))
    except ValueError:
        return -1
    return f - 1 if 1 <= f <= 5 else -1


def labelled(notes: Notes) -> list[tuple[HandSeq, np.ndarray]]:
    """Hand sequences with labels; sequences with an unusable label are cut there."""
    out = []
    for seq in hand_sequences(notes.pitch, notes.onset, notes.offset, notes.hand):
        y = np.array([first_finger(notes.fingers[i]) for i in seq.index])
        if (y >= 0).all():
            out.append((seq, y))
    return out


def check_protocol(files: list[Path]) -> None:
    """Refuse any test piece (001-030) in a training list."""
    bad = [p.name for p in files if piece_of(p) in TEST_PIECES]
    if bad:
        raise ValueError(f"test pieces in the training list: {bad[:3]}")


def sequences(files: list[Path]) -> list[tuple[HandSeq, np.ndarray]]:
    check_protocol(files)
    return [s for p in files for s in labelled(read_pig(p))]


def crops(kind: str, seqs: list[tuple[HandSeq, np.ndarray]]):
    from apfd.fingering.jaxnet import Crops

    xs = [baseline_ids(s) if kind == "bilstm" else note_features(s) for s, _ in seqs]
    return Crops(xs, [transition_buckets(s) for s, _ in seqs], [y.astype(np.int32) for _, y in seqs])


def train_hmm(seqs: list[tuple[HandSeq, np.ndarray]], alpha: float = 0.5) -> dict[str, np.ndarray]:
    """First-order HMM: log P(f | f_prev) + log P(bucket | f_prev, f), add-alpha smoothed."""
    pair = np.full((5, 5), alpha)
    out = np.full((N_BUCKETS, 5, 5), alpha)
    init = np.full(5, alpha)
    for seq, y in seqs:
        b = transition_buckets(seq)
        init[y[0]] += 1
        np.add.at(pair, (y[:-1], y[1:]), 1)
        np.add.at(out, (b[1:], y[:-1], y[1:]), 1)
    log_pair = np.log(pair / pair.sum(1, keepdims=True))
    log_out = np.log(out / out.sum(0, keepdims=True))
    return {"trans": (log_out + log_pair[None]).astype(np.float32),
            "init": np.log(init / init.sum()).astype(np.float32)}


def train_net(kind: str, seqs, hyper: dict | None = None, warm: dict | None = None,
              steps: int | None = None, log=print) -> dict[str, np.ndarray]:
    from apfd.fingering.jaxnet import Hyper, train

    hp = Hyper(kind=kind, **(hyper or {}))
    return train(hp, crops(kind, seqs), params=warm, steps=steps, log=log)


def write(out_dir: Path, members: list[tuple[str, dict]], info: dict) -> dict:
    """Model file + manifest (sha256, training files, hyper-parameters, metrics)."""
    out_dir = Path(out_dir)
    digest = save(out_dir / MODEL_FILE, members)
    manifest = {"file": MODEL_FILE, "sha256": digest, **info}
    (out_dir / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return manifest


def train_model(files: list[Path], kind: str = "crf", hyper: dict | None = None, seeds: tuple[int, ...] = (0,),
                pretrain: list[tuple[HandSeq, np.ndarray]] | None = None, pretrain_steps: int = 0,
                mix: list[tuple[HandSeq, np.ndarray]] | None = None, mix_seeds: tuple[int, ...] = (),
                log=print) -> tuple[list[tuple[str, dict]], dict]:
    """Train ``kind`` (an ensemble over ``seeds``) on PIG, and one more member per ``mix_seeds`` on PIG
    and ``mix`` together (crops are drawn in proportion to length); returns members and manifest info."""
    t0 = time.time()
    seqs = sequences(files)
    pig_notes = sum(len(s) for s, _ in seqs)
    mixed = seqs + list(mix or [])
    members: list[tuple[str, dict]] = []
    hp = dict(hyper or {})
    for data, group in ((seqs, seeds), (mixed, mix_seeds if mix else ())):
        for seed in group:
            if kind == "hmm":
                members.append(("hmm", train_hmm(data)))
                break
            warm = None
            if pretrain:
                warm = train_net(kind, pretrain, {**hp, "seed": seed}, steps=pretrain_steps, log=log)
            members.append((kind, train_net(kind, data, {**hp, "seed": seed}, warm=warm, log=log)))
    if kind == "hmm":
        hyper_info: dict = {"alpha": 0.5}
    else:
        from apfd.fingering.jaxnet import Hyper

        hyper_info = asdict(Hyper(kind=kind, **hp))
    info = {"kind": kind, "seeds": list(seeds) if kind != "hmm" else [], "pig_files": [p.name for p in files],
            "hyper": hyper_info,
            "pretrain_sequences": len(pretrain or []), "pretrain_steps": pretrain_steps if pretrain else 0,
            "pig_notes": pig_notes, "mix_seeds": list(mix_seeds) if mix else [],
            "mix_sequences": len(mix or []), "mix_notes": sum(len(s) for s, _ in mix or []),
            "train_seconds": round(time.time() - t0, 1)}
    return members, info
