"""The pictures of docs/fingering.md: the shipped model's fingering of a scale page and of real pieces.

Writes docs/img/fingering-scales.svg (C, G, D and E major and A harmonic minor, two octaves, each
hand alone, as the pedagogy suite plays them, in sixteenths at 100 bpm: one key signature spells
them all), docs/img/fingering-pig-017.svg (PIG piece 017, Mozart
K. 545, from the PIG file) and docs/img/fingering-bach-prelude.svg (the one-track MIDI of
pianoray-bach, hands from the separator). The PIG and MIDI pictures are skipped when the real data
is absent. Usage: python scripts/fingering_pictures.py [--out docs/img]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from apfd.fingering.model import default_model
from apfd.fingering.pedagogy import scale_passage
from apfd.fingering.pig import Notes
from apfd.fingering.scores import Score, load_score, write_musicxml
from apfd.outputs.exports.musicxml import render_score


def scale_page() -> Notes:
    """Scales one after another, a bar's rest between them, right hand alone then left hand alone."""
    parts, t = [], 0.0
    for tonic, minor in ((60, False), (55, False), (62, False), (64, False), (57, True)):
        for hand in (0, 1):
            p = scale_passage(tonic - (12 if hand == 1 else 0), minor, hand, 2, step=0.15)
            n = p.notes()
            parts.append(Notes(n.onset + t, n.offset + t, n.pitch, n.hand))
            t += 32 * 0.15  # two bars of 4/4 a scale (29 sixteenths and a rest)
    return Notes(*(np.concatenate([getattr(n, k) for n in parts]) for k in ("onset", "offset", "pitch", "hand")))


def picture(score: Score, title: str, out: Path) -> None:
    fingers = default_model().predict(score.notes)
    xml = out.with_suffix(".musicxml")
    write_musicxml(score, fingers, xml, title)
    for page in render_score(xml, out)[1:]:
        page.unlink()  # the first page is the picture
    xml.unlink()
    print(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    picture(Score(scale_page()), "Scales, each hand alone (the shipped model's fingering)", args.out / "fingering-scales.svg")
    from apfd.config import settings

    data = settings().shared_data_dir
    pig = data / "pig" / "FingeringFiles" / "017-1_fingering.txt"
    if pig.exists():
        picture(load_score(pig), "Mozart, Sonata K. 545, I (PIG 017, shipped model)", args.out / "fingering-pig-017.svg")
    midi = data / "pianoray-bach" / "midi.mid"
    if midi.exists():
        picture(load_score(midi), "Bach, Prelude in C, BWV 846 (one-track MIDI, hands from the separator)",
                args.out / "fingering-bach-prelude.svg")


if __name__ == "__main__":
    main()
