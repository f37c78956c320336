"""Finger assignment: a probability over the 10 fingers for every note.

Paper-faithful mode (Moryossef et al.): for every frame of a press, a Gaussian on
the fingertip's x centred on the key, sigma = the key's width, normalised over
the fingers; the frames of the press are combined with exponentially declining
weights; the piece confidence is the product of the per-note maxima.

The default ``improved`` mode measures the same thing in rectified keyboard
coordinates (the keyboard's homography, so perspective does not bend distances),
with a per-key sigma (black keys are narrower) and a depth cue: a fingertip in
front of the keys' front edge, or behind a key's back end, cannot be pressing it. Issue 20 adds
(docs/assignment.md, "Hard suite"): the key's 2-D outline, a per-video fingertip calibration, a
per-hand sequence decode, hands named by their shape, and evidence that allows for landmarks that
are wrong (a broad outlier component, tips that jump for a frame, a hand whose long fingers are
out of order).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
import pyarrow as pa

from apfd.contract import MEASURED, N_FINGERS, NOTES_SCHEMA
from apfd.errors import InputError
from apfd.hands.topology import DIPS as DIP_INDEX
from apfd.hands.topology import TIPS as TIP_INDEX
from apfd.keyboard.geometry import BLACK_LENGTH, KeyboardGeometry, is_black
from apfd.midi import Notes
from apfd.assignment.calibration import TipCalibration
from apfd.assignment.calibration import estimate as estimate_calibration
from apfd.assignment.chords import chords, exclusive_marginals
from apfd.assignment.decode import decode
from apfd.assignment.doubts import unsure_notes
from apfd.assignment.features import (finger_extension, hand_disorder, narrow_parts, near_weights, relabel_hands,
                                      thumb_crossing, tip_jitter)

SPARSE_REACH = 1.5  # frames from a model frame at which a note's evidence reaches 0 (survey tracks)
LOG_FLOOR = -12.0  # log-likelihood floor for the offset search (a fingertip ~5 sigma away)


CALIBRATION_SCALE = 0.35
ROBUST_WEIGHT = 0.0003  # AssignParams.robust_weight in improved mode
PRIOR_WEIGHT = 0.5  # AssignParams.prior_weight in improved mode (with the sequence decode)
SWAP_MAX = 1.0  # AssignParams.swap_max in improved mode
DIP_BLEND = 0.5  # AssignParams.dip_blend in improved mode


@dataclass(frozen=True)
class AssignParams:
    """Assignment settings. ``mode`` picks the defaults of the three improvements, which can
    also be switched one by one (each is measured on its own by scripts/assignment_variants.py)."""

    mode: Literal["paper", "improved"] = "improved"
    rectified: bool | None = None  # x in rectified keyboard units (homography) instead of image x
    per_key_sigma: bool | None = None  # sigma = this key's width (black keys 7/12) instead of a white key's
    depth_cue: bool | None = None  # a fingertip in front of / behind the key cannot press it
    half_life_frames: float = 2.0  # weight of the k-th frame of a press: 0.5 ** (k / half_life)
    window_frames: int = 3  # frames of the press considered, from the onset frame on (docs/assignment.md)
    stop_at_note_off: bool = True
    sigma_scale: float = 1.0  # sigma = sigma_scale * key width
    depth_sigma: float = 0.15  # fall-off (key lengths) outside a key's depth range
    #: the same fall-off in the output distributions (``evidence``; the offset search keeps
    #: ``depth_sigma``): sharper, as their x is (``calibration_scale``); None: ``depth_sigma``
    output_depth_sigma: float | None = 0.10
    #: the output distributions' sigma, as a share of sigma (a temperature; the offset search
    #: keeps sigma): paper 1.0; improved 0.35, fitted on the synthetic suite (docs/assignment.md)
    calibration_scale: float | None = None
    #: the finger's point: (1 - b) * tip + b * DIP joint; improved mode 0.5 (issue 29: the landmark
    #: model's tip is the nail's end, the pad that presses lies behind it; chosen leave-one-video-out)
    dip_blend: float | None = None
    chord_exclusive: bool = False  # notes struck together use different fingers (exact marginals)
    chord_window_s: float = 0.03  # onsets this close (MIDI time) form one chord
    #: issue 20 (docs/assignment.md, "Sequence decode"): per-hand joint decode over the notes
    #: (forward-backward marginals become ``probs``); on in improved mode
    sequence: bool | None = None
    #: per-video estimate of the fingertip -> contact offset from the unambiguous notes
    #: (``apfd.assignment.calibration``), applied before the decode; on in improved mode
    self_calibrate: bool | None = None
    #: a fingertip in a white key's back part must lie in its narrow part between the black keys
    key_outline: bool | None = None
    outline_sigma: float = 0.12  # fall-off (white keys) outside the narrow part (not tempered)
    #: which hand can be pressing (docs/assignment.md, "Hand attribution"); on in improved mode:
    #: a finger tucked in (its tip much nearer its knuckle than usual in this video) is not
    #: pressing, and the fingers of a hand unseen in a frame (the other seen) get the evidence
    #: ``outlier_log`` (a fingertip ~4 sigma away) instead of none: a key no seen fingertip is near
    #: is then the unseen hand's, not a far finger's with certainty
    hand_cues: bool | None = None
    outlier_log: float = -9.0
    #: extension below this share of the finger's median: tucked. 0 (off) by default: a finger
    #: pressing straight down is foreshortened from above just like a tucked one, and the landmark
    #: model collapses it (extension 0.02-0.3 on the pressing index, docs/assignment.md); it cost
    #: 2 notes on the hard suite and fixed none
    tucked_ratio: float = 0.0
    tucked_sigma: float = 0.1
    #: a landmark is sometimes simply wrong (the model spreads or shifts a finger by a key or more):
    #: each fingertip's per-frame evidence is a mixture of the Gaussian and, with this weight, a
    #: broad Gaussian of ``robust_sigma`` white keys (not temperature-scaled), so where no tip is
    #: on the key the nearer of two far tips is not certain (0: off; on in improved mode)
    robust_weight: float | None = None
    robust_sigma: float = 1.5
    #: a fingertip's frame-to-frame jump (``FingerAssigner.jitter``) widens its Gaussian by this
    #: share (white keys per white key jumped; 0: off)
    jitter_scale: float = 1.0
    #: a hand's long fingers out of order (``hand_disorder``) widen its tips' Gaussians by this
    #: share (white keys per white key of disorder; 0: off)
    disorder_scale: float = 1.0
    #: issue 29 (docs/assignment.md, "Musical prior"): the weight of the shipped fingering model's
    #: chain in the sequence decode (a product of experts with the video evidence; 0: off); improved
    #: mode 0.5, chosen leave-one-video-out (scripts/prior_weight.py)
    prior_weight: float | None = None
    #: issue 29: a hand whose thumb tip lies more than ``swap_from`` white keys on the little
    #: finger's side of its index tip (``thumb_crossing``) may have the two drawn the wrong way
    #: round: the frame's evidence mixes in the reading with the two tips exchanged, with a weight
    #: rising to ``swap_max`` ``swap_ramp`` white keys further (0: off; improved mode 1.0)
    swap_from: float = 0.3
    swap_ramp: float = 0.5
    swap_max: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("paper", "improved"):
            raise InputError(f"unknown assignment mode {self.mode!r}: use 'improved' or 'paper'")
        improved = self.mode == "improved"
        for name in ("rectified", "per_key_sigma", "depth_cue", "sequence", "self_calibrate", "key_outline",
                     "hand_cues"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, improved)
        if self.calibration_scale is None:
            object.__setattr__(self, "calibration_scale", CALIBRATION_SCALE if improved else 1.0)
        if self.robust_weight is None:
            object.__setattr__(self, "robust_weight", ROBUST_WEIGHT if improved else 0.0)
        if self.dip_blend is None:
            object.__setattr__(self, "dip_blend", DIP_BLEND if improved else 0.0)
        if self.prior_weight is None:
            object.__setattr__(self, "prior_weight", PRIOR_WEIGHT if improved and self.sequence else 0.0)
        if self.swap_max is None:
            object.__setattr__(self, "swap_max", SWAP_MAX if improved else 0.0)


def fingertips(landmarks: np.ndarray, dip_blend: float = 0.0) -> np.ndarray:
    """[n_frames, 2, 21, >=2] hand landmarks -> [n_frames, 10, 2] finger points (L1..L5, R1..R5):
    the tips, or with ``dip_blend`` > 0 a point between each tip and the joint below it (the tip
    where that joint is missing)."""
    tips = landmarks[:, :, list(TIP_INDEX), :2].astype(np.float64)
    if dip_blend:
        dip = landmarks[:, :, list(DIP_INDEX), :2].astype(np.float64)
        tips = np.where(np.isfinite(dip), (1 - dip_blend) * tips + dip_blend * dip, tips)
    return tips.reshape(len(landmarks), N_FINGERS, 2)


@dataclass(frozen=True)
class KeyTargets:
    """Per-note key position, width and depth range in the coordinates the mode uses."""

    centre: np.ndarray  # [n] x of the key centre
    sigma: np.ndarray  # [n]
    y_lo: np.ndarray  # [n] rectified depth range where a pressing fingertip may be
    y_hi: np.ndarray
    on_keyboard: np.ndarray  # [n] bool


def key_targets(pitches: np.ndarray, keyboard: KeyboardGeometry, params: AssignParams) -> KeyTargets:
    layout = keyboard.layout
    key_pitch, key_cx, key_w = layout.key_arrays()
    idx = np.asarray(pitches, dtype=np.int64) - layout.lowest_pitch
    on = (idx >= 0) & (idx < layout.n_keys)
    safe = np.clip(idx, 0, layout.n_keys - 1)
    cx = np.where(on, key_cx[safe], np.nan)
    width = np.where(on & params.per_key_sigma, key_w[safe], 1.0)
    black = np.array([is_black(int(p)) for p in key_pitch], dtype=bool)[safe]
    y_hi = np.where(black, BLACK_LENGTH, 1.0)
    y_lo = np.zeros(len(idx))
    if params.rectified:
        return KeyTargets(cx, params.sigma_scale * width, y_lo, y_hi, on)
    # image x of the key centre; sigma = the width in pixels there (the paper's measure)
    y_mid = np.where(black, 0.5 * BLACK_LENGTH, 0.5 * (1.0 + BLACK_LENGTH))
    x0 = keyboard.to_image(np.stack([cx - 0.5 * width, y_mid], axis=1))
    x1 = keyboard.to_image(np.stack([cx + 0.5 * width, y_mid], axis=1))
    centre = 0.5 * (x0[:, 0] + x1[:, 0])
    sigma = params.sigma_scale * np.abs(x1[:, 0] - x0[:, 0])
    return KeyTargets(centre, sigma, y_lo, y_hi, on)


class FingerAssigner:
    """Scores fingertips against notes; built once per video, reused per offset."""

    def __init__(self, landmarks: np.ndarray, keyboard: KeyboardGeometry, fps: float,
                 params: AssignParams = AssignParams(), model_frames: np.ndarray | None = None,
                 key_light: np.ndarray | None = None):
        self.params = params
        self.fps = float(fps)
        self.keyboard = keyboard
        #: [n_frames, n_keys] the keys' own brightness (``apfd.keyboard.presses``; the pairing
        #: test's second clock), None where it was not measured
        self.key_light = key_light
        self._source = (landmarks, keyboard, self.fps, params, model_frames, key_light)
        #: [n_frames] with sparse model frames (a survey pass): how much a note whose onset falls on
        #: each frame says in :meth:`fit`, 1 on a model frame, down to 0 at ``SPARSE_REACH`` frames
        #: from one; None: every frame's fingertips are evidence
        self.evidence_weight = None if model_frames is None else near_weights(model_frames, SPARSE_REACH)
        if params.hand_cues and params.rectified:
            landmarks = relabel_hands(landmarks, keyboard)
        tips = fingertips(landmarks, params.dip_blend)
        self.n_frames = len(tips)
        rect = keyboard.to_rectified(tips)
        self.tip_y = rect[..., 1]
        self.tip_x = rect[..., 0] if params.rectified else tips[..., 0]
        #: the offset search's (``fit``) fingertips: the tips themselves (the point ``dip_blend`` moves
        #: reaches the key later than the tip: it pulled Bach's searched offset 40 ms late)
        self.search_x, self.search_y = self.tip_x, self.tip_y
        if params.dip_blend:
            raw = fingertips(landmarks)
            raw_rect = keyboard.to_rectified(raw)
            self.search_x, self.search_y = raw_rect[..., 0] if params.rectified else raw[..., 0], raw_rect[..., 1]
        #: the per-video tip calibration of the last ``distributions`` call (None: not estimated)
        self.calibration: TipCalibration | None = None
        #: the unsure notes of the last ``distributions`` call and why (``doubts``; None: no decode)
        self.unsure: list[dict] | None = None
        #: [n_frames, 10] each finger's extension (tip to its base joint, image px) as a share of
        #: its median over the video (NaN where unseen): a tucked finger is well below 1
        self.extension = finger_extension(landmarks)
        #: [n_frames, 10] how far each fingertip jumps at this frame (white keys, ``tip_jitter``): a
        #: landmark that jumps for a frame and back is not to be trusted
        self.jitter = tip_jitter(self.tip_x)
        #: [n_frames, 10] how far its hand's long fingers (2-5) are out of their order across the
        #: keys in this frame (white keys; 0 for a plausible hand): they never cross each other, so a
        #: bunched or reversed hand is the landmark model's failure (blur, a steep view)
        self.disorder = hand_disorder(self.tip_x) if params.rectified else np.zeros(self.tip_x.shape)
        #: [n_frames, 2] how far each hand's thumb tip lies past its index tip (``thumb_crossing``)
        self.crossing = thumb_crossing(self.tip_x) if params.rectified else np.zeros((self.n_frames, 2))

    def fingerprint_parts(self) -> tuple:
        """What the scores depend on, for content cache keys (``apfd.fingerprint``)."""
        return self._source

    @cached_property
    def key_motion(self) -> np.ndarray | None:
        """[n_frames, n_keys] the keys' z-scored motion (``apfd.keyboard.presses``), None unmeasured."""
        from apfd.keyboard.presses import key_motion

        return None if self.key_light is None else key_motion(self.key_light)

    # -- frames of each press -------------------------------------------------
    def press_frames(self, notes: Notes, offset: float) -> tuple[np.ndarray, np.ndarray]:
        """Frame indices [n, W] of each press and their validity mask."""
        p = self.params
        start = np.rint((notes.onset + offset) * self.fps).astype(np.int64)
        frames = start[:, None] + np.arange(p.window_frames)[None, :]
        valid = (frames >= 0) & (frames < self.n_frames)
        if p.stop_at_note_off:
            end = np.rint((notes.offset + offset) * self.fps).astype(np.int64)
            valid &= frames <= np.maximum(end, start)[:, None]
        return np.clip(frames, 0, max(self.n_frames - 1, 0)), valid

    def log_likelihood(self, targets: KeyTargets, frames: np.ndarray, scale: float = 1.0,
                       search: bool = False) -> np.ndarray:
        """[n, W, 10] log Gaussian (sigma x ``scale``) of each fingertip against each note's key
        (-inf if unseen); ``search``: of the offset search's fingertips."""
        x = (self.search_x if search else self.tip_x)[frames]  # [n, W, 10]
        mu = targets.centre[:, None, None]
        sd = scale * targets.sigma[:, None, None]
        ll = -0.5 * ((x - mu) / sd) ** 2
        if self.params.depth_cue:
            y = (self.search_y if search else self.tip_y)[frames]
            below = np.clip(targets.y_lo[:, None, None] - y, 0, None)
            beyond = np.clip(y - targets.y_hi[:, None, None], 0, None)
            ll = ll - 0.5 * ((below + beyond) / self.params.depth_sigma) ** 2
        return np.where(np.isfinite(ll), ll, -np.inf)

    # -- outputs ----------------------------------------------------------------
    def distributions(self, notes: Notes, offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-note probabilities [n, 10] (NaN rows where nothing was seen), n_frames, status."""
        p = self.params
        targets = key_targets(notes.pitch, self.keyboard, p)
        frames, valid = self.press_frames(notes, offset)
        scale = float(p.calibration_scale or 1.0)
        if not (p.rectified and (p.self_calibrate or p.sequence or p.key_outline or p.hand_cues)):
            return self._mixture(notes, targets, frames, valid, self.log_likelihood(targets, frames, scale))
        narrow = narrow_parts(notes.pitch, self.keyboard.layout) if p.key_outline else None
        ll = self.evidence(targets, frames, scale, None, narrow)
        probs, n_frames, status = self._mixture(notes, targets, frames, valid, ll, exclusive=False)
        ok = status == "ok"
        if p.self_calibrate:
            for _ in range(2):  # the shift, then again from the notes it made clear
                weights = np.where(ok[:, None], probs, 0.0)
                hand_of = (weights[:, 5:].sum(axis=1) > weights[:, :5].sum(axis=1)).astype(int)
                self.calibration = estimate_calibration(self.tip_x, targets.centre, frames, valid, hand_of, ok,
                                                        weights)
                ll = self.evidence(targets, frames, scale, self.calibration.dx, narrow)
                probs, n_frames, status = self._mixture(notes, targets, frames, valid, ll, exclusive=False)
        if p.sequence:
            evidence, prior = np.where(ok[:, None], probs, 0.0), np.full((len(probs), 5), np.nan)
            probs[ok] = decode(evidence, notes, targets.centre, ok, p.chord_window_s, prior_weight=p.prior_weight,
                               prior_out=prior)[ok]
            crossed = self.crossing[frames] > p.swap_from if p.swap_max > 0 else None
            self.unsure = unsure_notes(evidence, probs, ok, ll, valid, crossed, prior)
        elif p.chord_exclusive:
            probs = exclusive_marginals(probs, chords(notes.onset, ok, p.chord_window_s))
        return probs, n_frames, status

    def evidence(self, targets: KeyTargets, frames: np.ndarray, scale: float, shift: np.ndarray | None,
                 narrow: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """[n, W, 10] log-likelihoods as ``log_likelihood`` (rectified), with the fingertips moved by
        the calibration's ``shift`` [10] and, with ``narrow`` (each note's x range behind the black
        keys), a tip in a white key's back part held to the narrow part between its black keys."""
        x = self.tip_x[frames]
        if shift is not None:
            x = x - shift[None, None, :]
        sd = scale * targets.sigma[:, None, None]
        if self.params.jitter_scale > 0 or self.params.disorder_scale > 0:
            # a jumping landmark, a hand whose long fingers are out of order: a wider spread, normalised
            wide = np.sqrt(sd ** 2 + (self.params.jitter_scale * self.jitter[frames]) ** 2
                           + (self.params.disorder_scale * self.disorder[frames]) ** 2)
            ll = -0.5 * ((x - targets.centre[:, None, None]) / wide) ** 2 - np.log(wide / sd)
        else:
            ll = -0.5 * ((x - targets.centre[:, None, None]) / sd) ** 2
        y = self.tip_y[frames]
        if self.params.depth_cue:
            below = np.clip(targets.y_lo[:, None, None] - y, 0, None)
            beyond = np.clip(y - targets.y_hi[:, None, None], 0, None)
            depth_sigma = self.params.output_depth_sigma or self.params.depth_sigma
            ll = ll - 0.5 * ((below + beyond) / depth_sigma) ** 2
        if narrow is not None:
            lo, hi = narrow[0][:, None, None], narrow[1][:, None, None]
            out = np.clip(lo - x, 0, None) + np.clip(x - hi, 0, None)
            back = np.clip((BLACK_LENGTH - y) / 0.05, 0, 1)  # how far into the back part
            # the outline's edge blurred by the landmarks' own error, not sharpened by the temperature
            # (a black key's tip 0.15 white keys past its edge lost 6 nats to a neighbour)
            ll = ll - 0.5 * back * (out / self.params.outline_sigma) ** 2
        ll = np.where(np.isfinite(ll), ll, -np.inf)
        if self.params.swap_max > 0:
            ll = self._swap_mixture(ll, frames)
        if self.params.robust_weight > 0:
            broad = -0.5 * ((x - targets.centre[:, None, None]) / (self.params.robust_sigma * targets.sigma[:, None, None])) ** 2
            ll = np.logaddexp(ll, np.log(self.params.robust_weight) + np.where(np.isfinite(broad), broad, -np.inf))
        if self.params.hand_cues:
            ext = self.extension[frames]
            tucked = np.clip(self.params.tucked_ratio - ext, 0, None)
            ll = ll - 0.5 * np.where(np.isfinite(tucked), tucked / self.params.tucked_sigma, 0.0) ** 2
            # a hand unseen in this frame (the other seen) may be the one playing: its fingers get
            # the floor, so a key no seen fingertip is near goes to the unseen hand, not to a far one
            seen = np.isfinite(ll).any(axis=2, keepdims=True)
            unseen = ~np.isfinite(x)
            ll = np.where(seen & unseen, self.params.outlier_log, np.where(seen, ll, -np.inf))
        return ll

    def _swap_mixture(self, ll: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """[n, W, 10] ``ll`` where a hand's thumb tip lies past its index tip: a mixture, with the
        weight the crossing earns, of the reading as drawn and with the two tips exchanged."""
        p = self.params
        q = p.swap_max * np.clip((self.crossing[frames] - p.swap_from) / p.swap_ramp, 0.0, 1.0)  # [n, W, 2]
        if not q.any():
            return ll
        out = ll.copy()
        for h in (0, 1):
            t, i = 5 * h, 5 * h + 1
            w = q[..., h]
            keep, swap = np.log(np.maximum(1.0 - w, 1e-300)), np.log(np.maximum(w, 1e-300))
            out[..., t] = np.logaddexp(keep + ll[..., t], swap + ll[..., i])
            out[..., i] = np.logaddexp(keep + ll[..., i], swap + ll[..., t])
        return out

    def _mixture(self, notes: Notes, targets: KeyTargets, frames: np.ndarray, valid: np.ndarray,
                 ll: np.ndarray, exclusive: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The per-frame distributions of ``ll`` combined over each press's frames."""
        seen = np.isfinite(ll).any(axis=2) & valid  # [n, W]
        m = np.where(seen, ll.max(axis=2), 0.0)
        e = np.exp(ll - m[..., None])
        e = np.where(seen[..., None], e, 0.0)
        per_frame = e / np.maximum(e.sum(axis=2, keepdims=True), 1e-300)
        wk = self.frame_weights()[None, :] * seen
        total = wk.sum(axis=1)
        probs = np.einsum("nw,nwf->nf", wk, per_frame) / np.where(total > 0, total, 1.0)[:, None]
        in_video = valid.any(axis=1)
        status = np.where(~targets.on_keyboard, "outside_keyboard",
                          np.where(~in_video, "outside_video",
                                   np.where(total > 0, "ok", "no_hand")))
        probs[status != "ok"] = np.nan
        if exclusive and self.params.chord_exclusive:
            probs = exclusive_marginals(probs, chords(notes.onset, status == "ok", self.params.chord_window_s))
        return probs, seen.sum(axis=1).astype(np.int16), status

    def fit(self, notes: Notes, offset: float, targets: KeyTargets | None = None,
            n_keyboard: int | None = None) -> float:
        """Mean over notes of how well the nearest fingertip sits on the key at its onset.

        The score of the offset search: the log Gaussian of the *nearest* fingertip
        (floored), over the onset frame and its two neighbours (weights 1/4, 1/2, 1/4).
        Not the paper's normalised confidence, which stays high wherever fingers are
        bunched; not the press window, whose later frames reward offsets at which the
        finger has not yet left, i.e. early ones.

        ``n_keyboard``: ``notes`` are the ones near the video of a larger set with this many notes on
        the keyboard; the others are outside the video and score the floor (the offset search
        scores only what the video can show, so its cost follows the video, not the MIDI).
        """
        targets = targets if targets is not None else key_targets(notes.pitch, self.keyboard, self.params)
        on_kb = int(targets.on_keyboard.sum())
        away = 0 if n_keyboard is None else n_keyboard - on_kb  # on the keyboard, outside the video
        centre, _, _ = self.onset_frames(notes.onset + offset)
        per_note = self.onset_scores(targets, notes.onset + offset)
        total = on_kb + away
        dense = float((per_note[targets.on_keyboard].sum() + LOG_FLOOR * away) / total) if total else LOG_FLOOR
        if self.evidence_weight is None:
            return dense
        return 0.5 * dense + 0.5 * self._sparse_fit(targets, centre, away)

    def onset_frames(self, onset_video_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre [n], frames [n, 3], valid [n, 3]): each onset's frame and its two neighbours,
        clipped into the video, and which of them are in it."""
        centre = np.rint(onset_video_s * self.fps).astype(np.int64)
        frames = centre[:, None] + np.array([-1, 0, 1])[None, :]
        valid = (frames >= 0) & (frames < self.n_frames)
        return centre, np.clip(frames, 0, max(self.n_frames - 1, 0)), valid

    def onset_scores(self, targets: KeyTargets, onset_video_s: np.ndarray) -> np.ndarray:
        """[n] :meth:`fit`'s per-note score: the nearest fingertip's floored log Gaussian over the
        onset frame and its neighbours (weights 1/4, 1/2, 1/4); the floor outside the video."""
        _, frames, valid = self.onset_frames(onset_video_s)
        ll = self.log_likelihood(targets, frames, search=True)
        nearest = np.where(valid, np.maximum(ll.max(axis=2), LOG_FLOOR), LOG_FLOOR)  # [n, 3]
        return nearest @ np.array([0.25, 0.5, 0.25])

    def _sparse_fit(self, targets: KeyTargets, centre: np.ndarray, away: int = 0) -> float:
        """The half of :meth:`fit` where only some frames are the model's (a survey): each note's
        nearest fingertip at its onset frame, weighted by how near a model frame that is. Fingertips
        interpolated between anchors 12 frames apart smear a press over half a second: alone they
        placed a fast synthetic video's offset 2 s wrong, the model frames alone a dim one 0.33 s;
        the two halves together were within 3 frames on all six (docs/speed.md). A note outside
        the video counts the floor at half weight, so an offset covering more of the piece wins."""
        inside = (centre >= 0) & (centre < self.n_frames) & targets.on_keyboard
        frames = np.clip(centre, 0, max(self.n_frames - 1, 0))
        nearest = np.maximum(self.log_likelihood(targets, frames[:, None], search=True)[:, 0].max(axis=1), LOG_FLOOR)
        w = np.where(inside, self.evidence_weight[frames], 0.0)
        out = 0.5 * float((~inside & targets.on_keyboard).sum() + away)
        total = float(w.sum()) + out
        return float((w @ nearest + LOG_FLOOR * out) / total) if total > 0 else LOG_FLOOR

    def frame_weights(self) -> np.ndarray:
        return 0.5 ** (np.arange(self.params.window_frames) / self.params.half_life_frames)


def piece_confidence(confidence: np.ndarray) -> tuple[float, float]:
    """(product of per-note maxima, mean log maximum) over the notes that have one."""
    c = confidence[np.isfinite(confidence)]
    if len(c) == 0:
        return 0.0, float("-inf")
    logs = np.log(np.clip(c, 1e-12, 1.0))
    return float(np.exp(logs.sum())), float(logs.mean())


def notes_table(video_id: str, notes: Notes, offset: float | np.ndarray, probs: np.ndarray,
                n_frames: np.ndarray, status: np.ndarray) -> pa.Table:
    """Build the contract's notes table from the per-note distributions."""
    n = len(notes)
    ok = np.isin(status, MEASURED)
    best = np.where(ok, np.nanargmax(np.where(ok[:, None], probs, 0.0), axis=1), 0)
    conf = np.where(ok, probs[np.arange(n), best] if n else np.zeros(0), np.nan)
    hand = np.where(best < 5, "L", "R")
    finger = best % 5 + 1
    pig = np.where(hand == "R", finger, -finger)
    probs_list = [None if not ok[i] else probs[i].astype(np.float32).tolist() for i in range(n)]
    return pa.Table.from_pydict(
        {
            "video_id": [video_id] * n,
            "note_index": np.arange(n, dtype=np.int32),
            "pitch": notes.pitch.astype(np.int16),
            "onset_s": notes.onset,
            "offset_s": notes.offset,
            "video_time_s": notes.onset + offset,
            "velocity": notes.velocity.astype(np.int16),
            "hand": [h if o else None for h, o in zip(hand, ok)],
            "finger": pa.array([int(f) if o else None for f, o in zip(finger, ok)], pa.int8()),
            "pig_finger": pa.array([int(g) if o else None for g, o in zip(pig, ok)], pa.int8()),
            "confidence": pa.array([float(c) if o else None for c, o in zip(conf, ok)], pa.float32()),
            "probs": pa.array(probs_list, NOTES_SCHEMA.field("probs").type),
            "n_frames": n_frames.astype(np.int16),
            "status": status.astype(str).tolist(),
            "transcription_confidence": pa.nulls(n, pa.float32()),  # recorded MIDI (set for transcribed notes)
            "doubts": pa.nulls(n, NOTES_SCHEMA.field("doubts").type),  # set by the pipeline's last stage
        },
        schema=NOTES_SCHEMA,
    )
