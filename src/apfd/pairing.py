"""Does this MIDI belong to this video? The pairing test run on every alignment (issue 31).

An offset search always finds *a* best offset, and a wrong MIDI's best offset can look as sure as a
right one's (another take of the same piece puts the hands over the right keys most of the time).
Two questions settle it, both asked of the fingertips at the found offset (the offset search's:
the tips themselves, ``FingerAssigner.search_x``):

- **Does the timing matter?** The share of notes with a fingertip on their key at their onset
  (``hit_share``) against a null model: the same MIDI with its pitches shuffled among the notes of
  each few seconds, which keeps the register the hands are in and destroys which key sounds when.
  A recorded MIDI lands far above its null; a wrong piece, a transposed MIDI or another video's
  MIDI lands on it.
- **Does one clock explain every part?** The notes are cut into windows of a few seconds. A
  straight line offset(t) = a + b t, with ``|b|`` up to ``MAX_DRIFT`` (clocks running at slightly
  different rates), is fitted to all of them; each window's ``deficit`` is how much better its
  fingertips fit at its own best lag (within +-``WINDOW_RADIUS_S``) than near the line. A recorded
  MIDI leaves every window on the line; another take (rubato, another tempo, a passage repeated
  or skipped) leaves windows off it.
- **Do the keys keep that clock?** Where the fingertips rest over a whole figure they cannot time a
  press finer than a few tenths of a second; the keys themselves can (``apfd.pairing_keys``: each
  key's brightness moves within a frame or two of its onset). Windows whose notes' keys move
  away from one clock line refuse a take that the fingertips let through (smooth rubato).

The verdict is ``paired``, ``unpaired`` (with the evidence as reasons) or ``untested`` (too few
notes inside the video with a hand seen to tell a recorded MIDI from chance). Each note also gets a ``support`` (its window's share of belief
that the line is right there), which caps its confidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from apfd.assignment.assigner import FingerAssigner, KeyTargets, key_targets
from apfd.midi import Notes
from apfd.pairing_keys import KeyClock, key_clock

HIT_TOLERANCE = 0.6  # a fingertip within this many key widths of the key's centre is on it
DEPTH_SLACK = 0.15  # key lengths outside the key's depth range still counted (landmark error)
NULL_WINDOW_S = 4.0  # pitches are shuffled among the notes of each such span
NULL_DRAWS = 16
MIN_TESTED_NOTES = 4  # fewer notes inside the video with a hand seen: the pairing is untested
MIN_EXCESS = 0.5  # hit share must close this share of the gap between the null and 1
NULL_SATURATED = 0.95  # the shuffled MIDI hits this often: the test has no power
MAX_CHANCE = 1e-3  # ... and be this unlikely by chance at the null's rate (binomial tail)
MAX_DRIFT = 0.003  # largest clock-rate difference fitted (0.3 %); a tempo change is not a clock
WINDOW_S = 4.0
WINDOW_MIN_NOTES = 6
WINDOW_RADIUS_S = 0.5  # lags searched per window
LINE_TOLERANCE_FRAMES = 1  # a window within this of the line is on it (the landmarks' own jitter)
#: the clock test, in nats per window (a window's deficit times its notes: the log-likelihood ratio of
#: its own lag against the line). Right pairs measured 0.02 (Bach, 30 windows) to 0.28 (a hard synthetic
#: case whose one repeating window aliases at the figure's period); takes 0.47 and more, except smooth
#: rubato under ~0.3 s where the hands rest over the figure's keys (docs/assignment.md)
MAX_MEAN_EVIDENCE = 0.35  # mean over windows
MAX_WINDOW_EVIDENCE = 3.0  # one window this sure of another lag: a passage on another clock
MIN_CLOCK_WINDOWS = 3  # fewer windows: one aliasing window would decide, so the clock is not judged
NOISE_EVIDENCE = 1.0  # a window's evidence below this leaves its notes' support at 1
PRIOR_ON_LINE = 0.99  # belief that a window follows the line before its evidence
NEAR_VIDEO_S = 2.0  # notes this far outside the video are still looked at (the clock's reach)


@dataclass
class Pairing:
    """The pairing test's evidence and verdict; ``to_json`` is ``video.json``'s ``pairing``."""

    verdict: str  # 'paired' | 'unpaired' | 'untested'
    reasons: list[str]
    notes_tested: int
    hit_share: float | None = None
    null_hit_share: float | None = None
    null_sd: float | None = None
    drift_s_per_s: float = 0.0  # the line's slope: video seconds gained per MIDI second
    drift_ref_s: float = 0.0  # MIDI time at which the line's offset is ``line_offset_s``
    line_offset_s: float = 0.0
    #: [MIDI time, best lag s, deficit per note, evidence (nats: deficit x the window's notes)]
    windows: list[list[float]] = field(default_factory=list)
    #: what of each the other covers: notes whose onset falls outside the video, and the span of the
    #: video (seconds, video time) from the first to the last note inside it
    notes_outside_video: int = 0
    video_span_s: list[float] | None = None
    span_s: float = 0.0  # MIDI seconds from the first note inside the video to the last
    #: [n] each note's support in [0, 1]: 1 where its window sits on the line (not saved)
    support: np.ndarray | None = field(default=None, repr=False)
    #: the pipeline went on with it: paired, or untested at a given offset (False: allowed anyway)
    accepted: bool = True
    #: the keys' own clock (``apfd.pairing_keys``), None where the keys' brightness was not measured
    key_clock: "KeyClock | None" = None

    @property
    def paired(self) -> bool:
        return self.verdict == "paired"

    @property
    def excess(self) -> float | None:
        """How far the hit share closes the gap from the null to every note hit (1: all of it)."""
        if self.hit_share is None or self.null_hit_share is None or self.null_hit_share >= 1.0:
            return None
        return (self.hit_share - self.null_hit_share) / (1.0 - self.null_hit_share)

    def offsets(self, notes: Notes) -> np.ndarray:
        """[n] each note's MIDI-to-video offset on the fitted line."""
        return self.line_offset_s + self.drift_s_per_s * (notes.onset - self.drift_ref_s)

    @property
    def mean_deficit(self) -> float | None:
        """The windows' mean deficit per note (reported; the clock test reads the evidence)."""
        return float(np.mean([w[2] for w in self.windows])) if self.windows else None

    @property
    def max_deficit(self) -> float | None:
        return max(w[2] for w in self.windows) if self.windows else None

    @property
    def mean_evidence(self) -> float | None:
        """Nats per window that the windows' own lags fit better than the line (the clock test)."""
        return float(np.mean([w[3] for w in self.windows])) if self.windows else None

    @property
    def chance(self) -> float:
        """The probability of this many hits or more if the timing said nothing (binomial tail at the
        null's rate, which is at least 1 %)."""
        from scipy.stats import binom

        if self.hit_share is None or self.null_hit_share is None:
            return 1.0
        hits = int(round(self.hit_share * self.notes_tested))
        return float(binom.sf(hits - 1, self.notes_tested, max(0.01, min(self.null_hit_share, 0.999))))

    def drift_matters(self, fps: float) -> bool:
        """The fitted clock line moves the notes at the MIDI's ends by a frame or more."""
        return self.accepted and abs(self.drift_s_per_s) * self.span_s >= 1.0 / fps

    def apply(self, probs: np.ndarray, status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distributions with each note's confidence capped by its support (mixed toward uniform:
        with probability 1 - support the note was not where the line put it) and, for an alignment
        that failed its test, every measured note's status ``unaligned``."""
        out = probs.copy()
        if self.support is not None:
            s = self.support[:, None]
            out = np.where(s < 1.0, s * probs + (1.0 - s) / probs.shape[1], probs)
        if not self.accepted:
            status = np.where(status == "ok", "unaligned", status)
        return out, status

    def describe(self) -> str:
        """The evidence in one line, for the error message."""
        return "; ".join(self.reasons) if self.reasons else self.verdict

    def fingerprint_parts(self) -> tuple:
        return (self.verdict, self.accepted, self.drift_s_per_s, self.drift_ref_s, self.line_offset_s, self.span_s,
                self.support)

    def to_json(self) -> dict:
        r = lambda v, k=4: None if v is None else round(float(v), k)  # noqa: E731
        return {
            "verdict": self.verdict,
            "accepted": self.accepted,
            "reasons": self.reasons,
            "notes_tested": self.notes_tested,
            "hit_share": r(self.hit_share),
            "null_hit_share": r(self.null_hit_share),
            "null_sd": r(self.null_sd),
            "excess": r(self.excess),
            "chance": None if self.hit_share is None else float(f"{self.chance:.3g}"),
            "drift_s_per_s": r(self.drift_s_per_s, 6),
            "drift_ref_s": r(self.drift_ref_s),
            "line_offset_s": r(self.line_offset_s),
            "drift_s": r(self.drift_s_per_s * self.span_s),
            "mean_deficit": r(self.mean_deficit),
            "max_deficit": r(self.max_deficit),
            "mean_evidence": r(self.mean_evidence),
            "windows": [[r(t, 3), r(lag), r(d), r(e)] for t, lag, d, e in self.windows],
            "notes_outside_video": self.notes_outside_video,
            "video_span_s": self.video_span_s,
            "key_clock": None if self.key_clock is None else self.key_clock.to_json(),
        }


def note_hits(assigner: FingerAssigner, targets: KeyTargets, onset_video_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """([n] a fingertip on the key at the onset frame or a neighbour, [n] the onset is inside the
    video and the key on the keyboard)."""
    _, fr, valid = assigner.onset_frames(onset_video_s)
    with np.errstate(invalid="ignore"):
        dx = np.abs(assigner.search_x[fr] - targets.centre[:, None, None]) / targets.sigma[:, None, None]
        y = assigner.search_y[fr]
        in_depth = (y >= targets.y_lo[:, None, None] - DEPTH_SLACK) & (y <= targets.y_hi[:, None, None] + DEPTH_SLACK)
    near = np.where(np.isfinite(dx) & in_depth, dx, np.inf).min(axis=2) <= HIT_TOLERANCE
    inside = valid[:, 1] & targets.on_keyboard
    return (near & valid).any(axis=1) & inside, inside


def hand_seen(assigner: FingerAssigner, onset_video_s: np.ndarray) -> np.ndarray:
    """[n] some fingertip is seen at the onset frame (without one a note says nothing either way)."""
    _, frames, valid = assigner.onset_frames(onset_video_s)
    return valid[:, 1] & np.isfinite(assigner.search_x[frames[:, 1]]).any(axis=1)


def shuffled_within(notes: Notes, rng: np.random.Generator, window_s: float = NULL_WINDOW_S) -> Notes:
    """The null model: each span's pitches permuted among its notes (timing kept, which key when lost)."""
    pitch = notes.pitch.copy()
    block = np.floor((notes.onset - notes.onset[0]) / window_s).astype(np.int64)
    order = np.argsort(block, kind="stable")
    bounds = np.flatnonzero(np.diff(block[order])) + 1
    for idx in np.split(order, bounds):
        pitch[idx] = pitch[rng.permutation(idx)]
    return Notes(notes.onset, notes.offset, pitch, notes.velocity)


#: transcribed notes the test looks at: those the transcription is this sure of (its false notes, an
#: overtone taken for a key, have no finger on their key and would read as another clock's)
MIN_TRANSCRIPTION_CONFIDENCE = 0.8


def check_pairing(assigner: FingerAssigner, notes: Notes, offset: float, seed: int = 0,
                  tested: np.ndarray | None = None) -> Pairing:
    """The pairing test of ``notes`` at ``offset`` against ``assigner``'s fingertips (module doc).

    Only the notes near the video are looked at (a MIDI hours long on a clip of seconds costs what
    the clip's notes cost), and of those only the ``tested`` ones where given (transcribed notes:
    the sure ones, :data:`MIN_TRANSCRIPTION_CONFIDENCE`); the others keep support 1."""
    t = notes.onset + offset
    duration = assigner.n_frames / assigner.fps
    near = (t >= -NEAR_VIDEO_S) & (t < duration + NEAR_VIDEO_S)
    if tested is not None:
        near &= np.asarray(tested, bool)
    sub = Notes(notes.onset[near], notes.offset[near], notes.pitch[near], notes.velocity[near])
    result = _check(assigner, sub, offset, seed, _coverage(assigner, notes, offset))
    support = np.ones(len(notes))
    support[near] = result.support
    result.support = support
    return result


def _check(assigner: FingerAssigner, notes: Notes, offset: float, seed: int, coverage: dict) -> Pairing:
    from apfd import stop

    targets = key_targets(notes.pitch, assigner.keyboard, assigner.params)
    hits, inside = note_hits(assigner, targets, notes.onset + offset)
    inside &= hand_seen(assigner, notes.onset + offset)
    n_inside = int(inside.sum())
    if n_inside < MIN_TESTED_NOTES:
        return Pairing("untested", [f"only {n_inside} notes inside the video with a hand seen "
                                    f"(the test needs {MIN_TESTED_NOTES})"], n_inside, support=np.ones(len(notes)),
                       **coverage)
    hit_share = float(hits[inside].mean())
    rng = np.random.default_rng(seed)
    null = []
    for _ in range(NULL_DRAWS):
        stop.check()
        shuffled = shuffled_within(notes, rng)
        h, _ = note_hits(assigner, key_targets(shuffled.pitch, assigner.keyboard, assigner.params),
                           notes.onset + offset)
        null.append(float(h[inside].mean()))
    null_share, null_sd = float(np.mean(null)), float(np.std(null))
    slope, ref, line_offset, windows, support = _clock(assigner, notes, targets, offset, inside)
    pairing = Pairing("paired", [], n_inside, hit_share, null_share, null_sd, slope, ref, line_offset, windows,
                      support=support, **coverage)
    if assigner.key_light is not None:
        pairing.key_clock = key_clock(assigner.key_motion, notes.pitch.astype(np.int64) - assigner.keyboard.lowest_pitch,
                                      notes.onset, pairing.offsets(notes) + notes.onset, assigner.fps)
    if null_share >= NULL_SATURATED:  # a trill, a held figure: every key is covered whatever the timing
        pairing.verdict = "untested"
        pairing.reasons = [f"the hands cover the MIDI's keys whatever its timing ({100 * hit_share:.0f} % on their "
                           f"key, {100 * null_share:.0f} % with the pitches shuffled): the test cannot tell"]
        return pairing
    pairing.reasons = _reasons(pairing)
    if pairing.reasons:
        pairing.verdict = "unpaired"
        pairing.support = np.minimum(support, max(0.0, pairing.excess or 0.0))
    elif pairing.chance > MAX_CHANCE:  # nothing against it, too few notes for it
        pairing.verdict = "untested"
        pairing.reasons = [f"too few notes to tell: {pairing.notes_tested} notes, "
                           f"{100 * hit_share:.0f} % with a fingertip on their key, which chance gives "
                           f"{100 * pairing.chance:.1f} % of the time (give the offset if it is known)"]
    return pairing


def _coverage(assigner: FingerAssigner, notes: Notes, offset: float) -> dict:
    """``notes_outside_video`` and ``video_span_s`` at ``offset``."""
    inside = assigner.onset_frames(notes.onset + offset)[2][:, 1]
    t = notes.onset[inside] + offset
    span = [round(float(t.min()), 3), round(float(t.max()), 3)] if inside.any() else None
    return {"notes_outside_video": int((~inside).sum()), "video_span_s": span,
            "span_s": float(np.ptp(notes.onset[inside])) if inside.any() else 0.0}


def _reasons(p: Pairing) -> list[str]:
    """What speaks against the pairing, one phrase each (empty: paired)."""
    reasons = []
    excess = p.excess
    if excess is None or excess < MIN_EXCESS:
        reasons.append(f"{100 * p.hit_share:.0f} % of the notes have a fingertip on their key, "
                       f"{100 * p.null_hit_share:.0f} % with the pitches shuffled (the timing says little)")
    judged = len(p.windows) >= MIN_CLOCK_WINDOWS
    if judged and p.mean_evidence > MAX_MEAN_EVIDENCE:
        reasons.append(f"no single clock fits its timing (its {len(p.windows)} parts fit better off the line, "
                       f"{p.mean_evidence:.2f} nats each, limit {MAX_MEAN_EVIDENCE})")
    elif p.windows and max(w[3] for w in p.windows) > MAX_WINDOW_EVIDENCE:
        t, lag, _, e = max(p.windows, key=lambda w: w[3])
        reasons.append(f"the passage near {t:.0f} s fits {lag:+.2f} s off the others' clock ({e:.1f} nats)")
    if p.key_clock is not None and p.key_clock.off_clock:
        reasons.append(p.key_clock.reason())
    return reasons



def _clock(assigner: FingerAssigner, notes: Notes, targets: KeyTargets, offset: float,
           inside: np.ndarray) -> tuple[float, float, float, list[list[float]], np.ndarray]:
    """The line through the notes (slope within +-``MAX_DRIFT``, the smallest of the best; its
    offset at the notes' median time within what such a slope moves from ``offset``, which may be
    set at one end), each window's best lag and deficit against it, and each note's support."""
    step = 1.0 / assigner.fps
    ref = float(np.median(notes.onset[inside]))
    rel = notes.onset - ref
    slopes = np.linspace(-MAX_DRIFT, MAX_DRIFT, 25)
    reach = int(np.ceil(MAX_DRIFT * float(np.ptp(notes.onset[inside])) / step)) + LINE_TOLERANCE_FRAMES
    shifts = np.arange(-reach, reach + 1) * step
    totals = np.array([[float(assigner.onset_scores(targets, notes.onset + offset + lag + b * rel)[inside].mean())
                        for lag in shifts] for b in slopes])  # [slope, shift]
    # the smallest slope and shift among the best: flat evidence does not invent a drift
    cost = np.abs(slopes)[:, None] / MAX_DRIFT + np.abs(shifts)[None, :] / (reach * step + 1e-9) * 1e-3
    i, j = np.unravel_index(np.argmin(np.where(totals >= totals.max() - 1e-4, cost, np.inf)), totals.shape)
    slope, line_offset = float(slopes[i]), float(offset + shifts[j])
    line = line_offset + slope * rel
    lags = np.arange(-WINDOW_RADIUS_S, WINDOW_RADIUS_S + 1e-9, step)
    scores = np.stack([assigner.onset_scores(targets, notes.onset + line + lag) for lag in lags])  # [L, n]
    on_line = np.abs(lags) <= LINE_TOLERANCE_FRAMES * step + 1e-9
    block = np.floor((notes.onset - notes.onset[0]) / WINDOW_S).astype(np.int64)
    windows, support = [], np.ones(len(notes))
    for b in np.unique(block[inside]):
        members = (block == b) & inside
        if members.sum() < WINDOW_MIN_NOTES:
            continue
        per_lag = scores[:, members].mean(axis=1)
        k = int(np.argmax(per_lag))
        deficit = float(per_lag[k] - per_lag[on_line].max())
        evidence = deficit * float(members.sum())  # the log-likelihood ratio of the window's own lag
        windows.append([float(np.median(notes.onset[members])), float(lags[k]), deficit, evidence])
        if evidence > NOISE_EVIDENCE:  # below it: the landmarks' own noise, no doubt from the clock
            support[block == b] = PRIOR_ON_LINE / (PRIOR_ON_LINE + (1 - PRIOR_ON_LINE) * np.exp(min(50.0, evidence)))
    return slope, ref, line_offset, windows, support
