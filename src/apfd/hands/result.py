"""What the tracker produces: the models' landmarks per frame (:class:`RawTrack`, inside the
loop) and the smoothed track of both hands (:class:`HandTrack`, saved as ``hands.npz``)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from apfd.errors import InputError
from apfd.hands.topology import N_LANDMARKS

if TYPE_CHECKING:
    from apfd.hands.detect import Hand
    from apfd.hands.glimpse import Glimpses
    from apfd.hands.slots import Track

#: Hand slots: axis 1 of the landmarks and scores.
LEFT, RIGHT = 0, 1


@dataclass
class HandTrack:
    """Per-frame landmarks of the Left (axis 1 = 0) and Right (= 1) hand; NaN where unseen."""

    landmarks: np.ndarray  # float32 [n_frames, 2, 21, 3]
    scores: np.ndarray  # float32 [n_frames, 2], 0 where unseen
    frame_seen: np.ndarray  # bool [n_frames], frames actually processed
    #: wall seconds of the tracking loop by part (decode wait, landmarks, palm search); not saved
    timings: dict[str, float] = field(default_factory=dict)
    #: how the tracker chose the frames the model saw (``track_every``, ``fill_motion``); not saved
    sampling: dict[str, float] = field(default_factory=dict)
    #: the models' landmarks before smoothing (:class:`RawTrack`; what a later pass adds to); not saved
    raw: "RawTrack | None" = None
    #: landmark-model crops run to make this track; not saved
    crops: int = 0
    #: the hands' patches where the model saw them (:class:`~apfd.hands.glimpse.Glimpses`; the
    #: survey's, for the press looks); not saved
    glimpses: "Glimpses | None" = None
    #: float16 [n_frames, n_keys] each key's brightness at its far end (``apfd.keyboard.presses``),
    #: NaN where the frame was not decoded; None where it was not measured
    key_light: np.ndarray | None = None

    def fingerprint_parts(self) -> tuple:
        """The track's content for cache keys (``apfd.fingerprint``): not its timings."""
        return (self.landmarks, self.scores, self.frame_seen, self.sampling, self.raw, self.crops, self.key_light)

    @classmethod
    def empty(cls, n_frames: int) -> "HandTrack":
        return cls(np.full((n_frames, 2, N_LANDMARKS, 3), np.nan, np.float32),
                   np.zeros((n_frames, 2), np.float32), np.zeros(n_frames, bool))

    @property
    def n_frames(self) -> int:
        return int(len(self.scores))

    def seen(self) -> np.ndarray:
        """bool [n_frames, 2]: hand present in the frame."""
        return np.isfinite(self.landmarks[:, :, 0, 0])

    def both_share(self) -> float:
        """Share of processed frames in which both hands are present."""
        n = int(self.frame_seen.sum())
        return float(self.seen()[self.frame_seen].all(axis=1).sum() / n) if n else 0.0

    def to_bytes(self) -> bytes:
        """The ``.npz`` content (``hands.npz`` of an extraction), for atomic writers."""
        buf = io.BytesIO()
        extra = {} if self.key_light is None else {"key_light": self.key_light}
        np.savez_compressed(buf, landmarks=self.landmarks, scores=self.scores, frame_seen=self.frame_seen, **extra)
        return buf.getvalue()

    def interpolated(self, max_gap: int) -> "HandTrack":
        """Frames the models skipped, filled linearly between the processed frames either side.

        A hand is filled in only where it is present in both neighbours and they
        are at most ``max_gap`` frames apart; ``frame_seen`` still marks the
        frames the models saw.
        """
        out = HandTrack(self.landmarks.copy(), self.scores.copy(), self.frame_seen.copy(), dict(self.timings),
                        dict(self.sampling), crops=self.crops, key_light=self.key_light)
        done = np.flatnonzero(self.frame_seen)
        present = self.seen()
        for a, b in zip(done[:-1], done[1:]):
            if 1 < b - a <= max_gap:
                for s in (LEFT, RIGHT):
                    if present[a, s] and present[b, s]:
                        out.fill_line(s, a, b)
        return out

    def fill_line(self, slot: int, a: int, b: int) -> None:
        """Put ``slot``'s hand in frames a+1 .. b-1 on the line between frames a and b
        (score: the lower of the two ends)."""
        w = ((np.arange(a + 1, b) - a) / (b - a)).astype(np.float32)[:, None, None]
        self.landmarks[a + 1 : b, slot] = (1 - w) * self.landmarks[a, slot] + w * self.landmarks[b, slot]
        self.scores[a + 1 : b, slot] = min(self.scores[a, slot], self.scores[b, slot])

    def save(self, path: Path) -> None:
        Path(path).write_bytes(self.to_bytes())

    @classmethod
    def load(cls, path: Path) -> "HandTrack":
        try:
            with np.load(Path(path)) as z:
                t = cls(z["landmarks"].astype(np.float32), z["scores"].astype(np.float32),
                        z["frame_seen"].astype(bool),
                        key_light=z["key_light"].astype(np.float16) if "key_light" in z.files else None)
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"unreadable hand track {path}: {exc}".replace("\n", " ")) from None
        if t.landmarks.shape[1:] != (2, N_LANDMARKS, 3) or len(t.scores) != len(t.landmarks):
            raise InputError(f"malformed hand track {path}: landmarks {t.landmarks.shape}")
        return t


class RawTrack:
    """The models' landmarks per frame and slot before smoothing, and which track they belong to."""

    def __init__(self, n_frames: int) -> None:
        self.landmarks = np.full((n_frames, 2, N_LANDMARKS, 3), np.nan, np.float64)
        self.scores = np.zeros((n_frames, 2), np.float32)
        self.owner = np.full((n_frames, 2), -1, np.int64)  # uid of the track, -1 = no hand
        self.ran = np.zeros((n_frames, 2), bool)  # the model looked for this slot's hand

    def fingerprint_parts(self) -> tuple:
        """The content for cache keys, with the tracks renumbered in order of first appearance (their
        ids come from a process-wide counter, so the same video tracked twice has other ids)."""
        flat = self.owner.ravel()
        ids = flat[flat >= 0]
        _, first = np.unique(ids, return_index=True)
        order = ids[np.sort(first)]
        canonical = np.full(flat.shape, -1, np.int64)
        for k, uid in enumerate(order):
            canonical[flat == uid] = k
        return (self.landmarks, self.scores, canonical.reshape(self.owner.shape), self.ran)

    def copy(self) -> "RawTrack":
        out = RawTrack(len(self.owner))
        out.landmarks[:], out.scores[:], out.owner[:], out.ran[:] = self.landmarks, self.scores, self.owner, self.ran
        return out

    def record(self, frame: int, tracks: list[Track]) -> None:
        self.ran[frame] = True
        for t in tracks:
            self.set(frame, t.slot, t.hand, t.uid)

    def set(self, frame: int, slot: int, hand: Hand, owner: int) -> None:
        self.landmarks[frame, slot] = hand.landmarks
        self.scores[frame, slot] = hand.score
        self.owner[frame, slot] = owner
