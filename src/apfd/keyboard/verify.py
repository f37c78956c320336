"""Check a fitted keyboard against the image, key by key, and say whether it can be trusted.

After the lattice is fitted and the keys named, every black key the layout puts
inside the frame is looked for in the rectified image (a dark run in the black-key
band near its predicted centre) and every boundary between white keys is looked for
in the front band. A black key where the image is white, or a dark key where the
layout has white, contradicts the fit; a key under a hand or a lit key is neither.
Residuals are in white-key widths. ``KeyboardFit`` is the record (``video.json``'s
``keyboard.fit``); ``check`` raises ``KeyboardFitError`` when it is unreliable.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from apfd.errors import ApfdError
from apfd.keyboard.geometry import KeyboardLayout, is_black, note_name
from apfd.keyboard.rectified import SX, Rectified

#: Verdict thresholds: residuals in white-key widths.
MAX_WORST_BLACK = 0.35  # black-key tops stand above the key plane: ~0.3 of parallax at the ends of a wide shot
MAX_WORST_GAP = 0.25
MAX_GAPS_OFF = 0.2  # share of the gaps found that may lie further than MAX_WORST_GAP (hands, seams)
MIN_MATCHED_SHARE = 0.6  # of the black keys expected in the frame (the rest may be under hands)
MAX_CONTRADICTIONS = 2  # (or a tenth of the black keys: lit keys in one frame) black keys where the image
# is white, dark keys where the layout has white


class KeyboardFitError(ApfdError):
    """The keyboard was found but its size, key names or lattice cannot be trusted."""


@dataclass
class KeyboardFit:
    """How well the named lattice explains the image (``video.json``'s ``keyboard.fit``)."""

    black_expected: int
    black_matched: int
    contradictions: int
    black_mean: float
    black_worst: float
    black_worst_key: str
    gaps_expected: int
    gaps_matched: int
    gap_mean: float
    gap_worst: float
    gap_worst_key: str
    layout_score: float  # image cost of the chosen layout (keys it mispredicts, 0 = all explained)
    runner_up: str | None  # e.g. "86 from B0"
    runner_up_score: float | None
    decided_by: str  # 'both ends', 'left end', 'right end', 'pitch range', 'guess'
    reasons: list[str] = field(default_factory=list)
    allowed_unreliable: bool = False

    @property
    def reliable(self) -> bool:
        return not self.reasons

    @property
    def lattice_holds(self) -> bool:
        """Whether the image bears the lattice out: enough of its black keys found, few keys
        contradicting it (whatever the naming's doubts)."""
        return not (self.black_expected and self.black_matched < MIN_MATCHED_SHARE * self.black_expected) \
            and self.contradictions <= max(MAX_CONTRADICTIONS, 0.1 * self.black_expected)

    @property
    def verdict(self) -> str:
        return "reliable" if self.reliable else ("unreliable (allowed)" if self.allowed_unreliable else "unreliable")

    def to_json(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float):
                d[k] = round(v, 4)
        d["verdict"] = self.verdict
        return d

    def summary(self) -> str:
        ru = f", runner-up {self.runner_up} ({self.runner_up_score:.1f} vs {self.layout_score:.1f})" \
            if self.runner_up else ""
        return (f"{self.verdict}: black keys {self.black_matched}/{self.black_expected} "
                f"(worst {self.black_worst:.3f} at {self.black_worst_key}, mean {self.black_mean:.3f}), "
                f"gaps {self.gaps_matched}/{self.gaps_expected} (worst {self.gap_worst:.3f} at "
                f"{self.gap_worst_key}), {self.contradictions} contradicting, decided by {self.decided_by}{ru}")


def check(fit: KeyboardFit, allow_unreliable: bool = False) -> None:
    """Raise ``KeyboardFitError`` (one line) unless the fit is reliable or ``allow_unreliable``."""
    if fit.reliable:
        return
    if allow_unreliable:
        fit.allowed_unreliable = True
        return
    raise KeyboardFitError("keyboard fit unreliable: " + "; ".join(fit.reasons)
                           + " (--allow-unreliable-keyboard goes on and marks the video)")


def _black_centre(k_pattern: float, rect: Rectified, v_a: float, v_b: float, white_ref: float
                  ) -> tuple[str, float]:
    """('dark', centre) for a dark run near ``k_pattern``; ('white', nan) where the band is white
    there (a contradiction); ('hidden', nan) for neither (a hand, a lit key) or off the frame."""
    p, v = rect.patch(k_pattern - 0.5, k_pattern + 0.5, v_a, v_b)
    if p.size == 0 or v.mean() < 0.9:
        return "hidden", float("nan")
    prof = np.median(p, axis=0)
    lo = float(prof.min())
    mid = len(prof) // 2
    if lo > 0.7 * white_ref and float(np.median(prof[mid - 4: mid + 5])) > 0.75 * white_ref:
        return "white", float("nan")
    if lo > 0.5 * white_ref:
        return "hidden", float("nan")
    level = 0.5 * (lo + min(white_ref, float(prof.max())))
    dark = prof < level
    # the dark run nearest the predicted centre
    runs, i = [], 0
    while i < len(dark):
        if dark[i]:
            j = i
            while j < len(dark) and dark[j]:
                j += 1
            runs.append((i, j))
            i = j
        else:
            i += 1
    if not runs:
        return "hidden", float("nan")
    a, b = min(runs, key=lambda r: abs(0.5 * (r[0] + r[1]) - mid))
    if not 0.25 * SX <= b - a <= 0.95 * SX:
        return "hidden", float("nan")
    c0 = rect.col(k_pattern - 0.5)
    return "dark", rect.u0 + (max(0, c0) + 0.5 * (a + b)) / SX


def verify_fit(rect: Rectified, layout: KeyboardLayout, origin: int, back: float, front: float,
               black_end: float, white_ref: float) -> dict:
    """Residuals of the named lattice: ``origin`` is the pattern position (white-key units, C at
    multiples of 7) of the layout's lowest white key."""
    from apfd.keyboard.extent import key_brightness
    from apfd.keyboard.fit import _gap_position

    bl = black_end - back
    v_a, v_b = back + 0.2 * bl, back + 0.75 * bl
    out = {"black": [], "contradictions": 0, "black_expected": 0, "gaps": [], "gaps_expected": 0}
    for p in layout.pitches:
        x = layout.centre_x(p) + origin
        if is_black(p):
            state, c = _black_centre(x, rect, v_a, v_b, white_ref)
            if state == "hidden" and rect.patch(x - 0.3, x + 0.3, v_a, v_b)[1].mean() < 0.9:
                continue  # off the frame
            out["black_expected"] += 1
            if state == "white":
                out["contradictions"] += 1
            elif state == "dark":
                out["black"].append((abs(c - x), note_name(p)))
    # dark keys where the layout has white: the middle of E|F and B|C at the back
    whites = [q for q in layout.pitches if not is_black(q)]
    for j in range(1, layout.n_white):
        u = origin + j
        ln = front - back
        wp = whites[j]  # white key j's pitch
        if not is_black(wp - 1):  # no black key between white j-1 and j
            p_, v_ = rect.patch(u - 0.12, u + 0.12, v_a, v_b)
            if v_.size and v_.all() and float(np.median(p_)) < 0.35 * white_ref:
                out["contradictions"] += 1
        g = _gap_position(rect, u, 0.35, back + 0.75 * ln, back + 0.92 * ln)
        # a gap is looked for only between two keys that look white (not under a hand, not lit)
        sides = [key_brightness(rect, u - 1, back, front)[0], key_brightness(rect, u, back, front)[0]]
        if min(sides) >= 0.8 * white_ref and \
                rect.patch(u - 0.35, u + 0.35, back + 0.75 * ln, back + 0.92 * ln)[1].all():
            out["gaps_expected"] += 1
            if g is not None:
                out["gaps"].append((abs(g - u), f"{note_name(wp - (2 if is_black(wp - 1) else 1))}|{note_name(wp)}"))
    return out


def make_fit(res: dict, choice: dict) -> KeyboardFit:
    """The record from ``verify_fit``'s residuals and the layout choice; reasons where unreliable."""
    black = res["black"] or [(float("nan"), "-")]
    gaps = res["gaps"] or [(float("nan"), "-")]
    bw = max(black, key=lambda t: t[0] if np.isfinite(t[0]) else -1)
    gw = max(gaps, key=lambda t: t[0] if np.isfinite(t[0]) else -1)
    fit = KeyboardFit(
        black_expected=res["black_expected"], black_matched=len(res["black"]),
        contradictions=res["contradictions"],
        black_mean=float(np.mean([t[0] for t in black])), black_worst=float(bw[0]), black_worst_key=bw[1],
        gaps_expected=res["gaps_expected"], gaps_matched=len(res["gaps"]),
        gap_mean=float(np.mean([t[0] for t in gaps])), gap_worst=float(gw[0]), gap_worst_key=gw[1],
        layout_score=float(choice["score"]), runner_up=choice.get("runner_up"),
        runner_up_score=choice.get("runner_up_score"), decided_by=choice["decided_by"],
        reasons=list(choice.get("reasons", [])))
    if fit.black_expected and fit.black_matched < MIN_MATCHED_SHARE * fit.black_expected:
        fit.reasons.append(f"only {fit.black_matched} of {fit.black_expected} black keys found where the "
                           f"lattice puts them")
    if fit.contradictions > max(MAX_CONTRADICTIONS, 0.1 * fit.black_expected):  # as in lattice_holds
        fit.reasons.append(f"{fit.contradictions} keys contradict the lattice (black predicted on white "
                           f"or dark where it predicts white)")
    if np.isfinite(fit.black_worst) and fit.black_worst > MAX_WORST_BLACK:
        fit.reasons.append(f"black key {fit.black_worst_key} is {fit.black_worst:.2f} white-key widths "
                           f"from its place")
    # gaps: a shadow or a seam can fake one, so the share in place decides, not the worst
    off = sum(1 for t in res["gaps"] if t[0] > MAX_WORST_GAP)
    if res["gaps"] and off > MAX_GAPS_OFF * len(res["gaps"]):
        fit.reasons.append(f"{off} of {len(res['gaps'])} white-key gaps are over {MAX_WORST_GAP} white-key "
                           f"widths from their places (worst {fit.gap_worst_key}, {fit.gap_worst:.2f})")
    return fit
