"""The keyboard stress table: every scene of apfd.synth.keyboards through the detector.

    python scripts/keyboard_stress.py [--uhd] [--size WxH] [--turns]

Prints a markdown table (docs/keyboard.md): size and lowest pitch right, worst key-centre error
in local white-key widths, the fit's verdict (or the error raised, for the broken scenes).
``--turns``: every scene also as cameras turned each way show it (the four quarter turns, each
mirrored or not, and 20° and 40° in-plane), one summary row per scene (orientation found right too).
"""

from __future__ import annotations

import argparse

from apfd.keyboard.evaluate import stress_row
from apfd.keyboard.orientation import Orientation
from apfd.synth.keyboards import render_scene, standard_cases, uhd_case

TURNS = tuple(Orientation(r, m) for m in (False, True) for r in (0, 90, 180, 270)) + (Orientation(20), Orientation(40))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--uhd", action="store_true", help="also the 4K scene (slow)")
    ap.add_argument("--size", default="960x540")
    ap.add_argument("--turns", action="store_true", help="every scene in every orientation (one row each scene)")
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    cases = standard_cases(size) + ([uhd_case()] if a.uhd else [])
    if a.turns:
        turned_table(cases)
        return
    print("| scene | frame | truth | found | size & lowest right | worst key-centre error (wk) | verdict | s |")
    print("|---|---|---|---|---|---|---|---|")
    n_ok = 0
    for case in cases:
        r = stress_row(render_scene(case))
        n_ok += r["ok"]
        if case.expect == "error":
            found, right, err, verdict = "error", "-", "-", f"`{r.get('error', '')[:90]}`"
        else:
            found = r.get("found") or "error"
            right = "yes" if r.get("layout_ok") else "NO"
            err = f"{r['worst_key_err']:.3f}" if "worst_key_err" in r else "-"
            verdict = r.get("verdict", r.get("error", ""))
        print(f"| {case.name} | {r['size']} | {r.get('truth', '-')} | {found} | {right} | {err} | {verdict} "
              f"| {r['seconds']:.1f} |", flush=True)
    print(f"\n{n_ok}/{len(cases)} scenes as expected")


def turned_table(cases: list) -> None:
    """One row per scene over every turn: as expected in how many, the worst key-centre error, the
    turns that failed and why."""
    print("| scene | turns as expected | worst key-centre error (wk) | failed | s |")
    print("|---|---|---|---|---|")
    n_ok = n_all = 0
    for case in cases:
        scene = render_scene(case)
        rows = [stress_row(scene, turn=t) for t in TURNS]
        ok = sum(r["ok"] for r in rows)
        n_ok, n_all = n_ok + ok, n_all + len(rows)
        worst = max((r["worst_key_err"] for r in rows if "worst_key_err" in r), default=None)
        failed = "; ".join(f"{r['turn']}: {r.get('found') or r.get('error', '')[:60]} {r.get('orientation', '')}"
                           for r in rows if not r["ok"]) or "-"
        err = f"{worst:.3f}" if worst is not None else "-"
        print(f"| {case.name} | {ok}/{len(rows)} | {err} | {failed} | {sum(r['seconds'] for r in rows):.1f} |",
              flush=True)
    print(f"\n{n_ok}/{n_all} scene x turn pairs as expected")


if __name__ == "__main__":
    main()
