"""``apfd fingering``: predict, train, evaluate (mounted by ``apfd.cli``, which makes their errors one line)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer

from apfd.errors import InputError

def _examples(*lines: str) -> str:
    """An epilog of examples, as ``apfd.cli.common.examples`` writes them (not imported: the CLI
    package imports this module)."""
    return "Examples:\n\n" + "\n\n".join(f"  $ {line}" for line in lines)


app = typer.Typer(help="Fingering prediction from notes alone (PIG, MIDI, MusicXML).", no_args_is_help=True)


@app.command(epilog=_examples("apfd fingering predict score.mid --out score.pig --musicxml score.musicxml",
                              "apfd fingering predict piece_fingering.txt --out fingered.txt"))
def predict(score: Path = typer.Argument(..., help="PIG .txt, MIDI or MusicXML"),
            out: Path = typer.Option(..., "--out", help="PIG text with a finger on every line"),
            musicxml: Path | None = typer.Option(None, "--musicxml", help="also write the fingered score"),
            svg: Path | None = typer.Option(None, "--svg", help="also engrave the fingered score (verovio) into "
                                                               "this SVG; more pages: NAME-2.svg, ..."),
            title: str | None = typer.Option(None, "--title", help="the score's title (default: the file's name)"),
            model: Path | None = typer.Option(None, "--model", help="model directory (default: shipped)"),
            hands: str = typer.Option("model", "--hands", help="one-track MIDI / one-staff score: 'model' "
                                                               "(the learned hand separator) or 'split-at-C4'")) -> None:
    """Finger every note; the PIG output keeps the input's notes, order and columns."""
    from apfd import stop
    from apfd.contract import atomic_write_bytes
    from apfd.fingering.model import default_model, load_dir
    from apfd.fingering.pig import format_pig
    from apfd.fingering.scores import load_score, write_musicxml

    from apfd.fingering.hands import MODES

    if hands not in MODES:
        raise InputError(f"--hands {hands!r}: one of {', '.join(MODES)}")
    loaded = load_score(score, hands)
    if len(loaded.notes) == 0:
        raise InputError(f"{score.name}: no notes")
    fingers = (load_dir(model) if model else default_model()).predict(loaded.notes)
    text = format_pig(loaded.notes, fingers).encode()
    # both outputs or neither: the score is written under a temporary name and renamed into place,
    # then the PIG text is written whole; a failure or a signal (raised here) removes what was begun
    name = title or score.stem.replace("_", " ")
    staged = placed = None
    pages: list[Path] = []
    with stop.on_signals():
        try:
            if musicxml is not None or svg is not None:
                target = musicxml if musicxml is not None else svg.with_suffix(".musicxml")
                staged = target.with_name(f".{target.name}.{os.getpid()}.tmp.musicxml")
                write_musicxml(loaded, fingers, staged, name)
                if svg is not None:
                    from apfd.outputs.exports.musicxml import render_score

                    pages = render_score(staged, svg)
                if musicxml is not None:
                    os.replace(staged, musicxml)
                    staged, placed = None, musicxml
            atomic_write_bytes(out, text)
            placed = None
            pages = []
        finally:
            for path in (staged, placed, *pages):
                if path is not None:
                    path.unlink(missing_ok=True)
    typer.echo(f"{out}: {len(fingers)} notes fingered")


@app.command(epilog=_examples("apfd fingering train --out my-model",
                              "apfd fingering train --pig ../shared/data/pig --dataset data/apfd --out my-model"))
def train(pig: Path | None = typer.Option(None, "--pig", help="PIG root (default: ../shared/data/pig)"),
          dataset: Path | None = typer.Option(None, "--dataset", help="APFD Delta dataset to pre-train on"),
          version: str | None = typer.Option(None, "--version", help="dataset version (default: latest)"),
          out: Path = typer.Option(..., "--out", help="model directory to write (the shipped model is "
                                                      "models/fingering: `make fingering-model` rewrites it)"),
          steps: int | None = typer.Option(None, "--steps", help="override training steps (quick runs)"),
          seeds: int | None = typer.Option(None, "--seeds", help="ensemble size override"),
          mix_pedagogy: bool = typer.Option(False, "--mix-pedagogy", help="train every member on passages generated "
                                                                          "from the scale books' rules too (not the "
                                                                          "shipped recipe)")) -> None:
    """Train the shipped recipe on PIG 031-150 (optionally pre-trained on the dataset) and write the model."""
    from apfd.fingering.recipe import train_shipped

    manifest = train_shipped(pig, out, dataset, version, steps=steps, n_seeds=seeds, mix_pedagogy=mix_pedagogy,
                             log=typer.echo)
    typer.echo(f"{out / manifest['file']}: sha256 {manifest['sha256']}")


@app.command(epilog=_examples("apfd fingering evaluate --pig ../shared/data/pig",
                              "apfd fingering evaluate --pig ../shared/data/pig --model my-model --json"))
def evaluate(pig: Path = typer.Option(..., "--pig", help="PIG root or FingeringFiles directory"),
             model: Path | None = typer.Option(None, "--model", help="model directory (default: shipped)"),
             as_json: bool = typer.Option(False, "--json", help="print the full result as JSON")) -> None:
    """The four match rates on the protocol's test pieces (001-030) found under --pig."""
    from apfd.fingering.data import fingering_files, heldout_files
    from apfd.fingering.evaluate import evaluate as run
    from apfd.fingering.model import default_model, load_dir

    if not pig.is_dir():
        raise InputError(f"no such PIG directory: {pig}")
    files = heldout_files(pig) or fingering_files(pig)
    if not files:
        raise InputError(f"{pig}: no NNN-K_fingering.txt files")
    res = run(load_dir(model) if model else default_model(), files, pig)
    if as_json:
        typer.echo(json.dumps({k: v for k, v in res.items() if k != "per_piece"}, indent=2))
        return
    typer.echo(f"{res['pieces']} pieces, {res['files']} files, {res['notes']} notes")
    for m, v in res["overall"].items():
        typer.echo(f"{m}: {v:.2f}")


@app.command(epilog=_examples("apfd fingering pedagogy", "apfd fingering pedagogy --failures 20",
                              "apfd fingering pedagogy --model my-model --json"))
def pedagogy(model: Path | None = typer.Option(None, "--model", help="model directory (default: shipped)"),
             failures: int = typer.Option(0, "--failures", help="also list this many failed passages"),
             as_json: bool = typer.Option(False, "--json", help="print the full result as JSON")) -> None:
    """Notes and passages fingered as the scale books print them (scales, arpeggios, triads, ...)."""
    from apfd.fingering.model import default_model, load_dir
    from apfd.fingering.pedagogy import evaluate_suite

    res = evaluate_suite((load_dir(model) if model else default_model()).predict)
    if as_json:
        typer.echo(json.dumps(res, indent=2))
        return
    o = res["overall"]
    typer.echo(f"{o['n_passages']} passages, {o['n_notes']} notes: {o['notes']:.1f} % of notes, "
               f"{o['passages']:.1f} % of passages right")
    for name, r in res["families"].items():
        typer.echo(f"  {name:16s} {r['notes']:5.1f} % notes  {r['passages']:5.1f} % passages  ({r['n_passages']})")
    for f in res["failures"][:failures]:
        typer.echo(f"{f['name']}: predicted {' '.join(map(str, f['predicted']))}")


@app.command("train-hands", epilog=_examples("apfd fingering train-hands --out models/fingering"))
def train_hands(pig: Path | None = typer.Option(None, "--pig", help="PIG root (default: ../shared/data/pig)"),
                out: Path = typer.Option(..., "--out", help="model directory to write hands.npz + hands.json "
                                                            "into (`make hands-model` rewrites models/fingering)")) -> None:
    """Train the hand separator (one-track MIDI, one-staff scores) on PIG 031-150's annotated hands."""
    from apfd.fingering.data import pig_dir, train_files
    from apfd.fingering.hands import train_pig_hands

    root = Path(pig) if pig else pig_dir()
    if not train_files(root):
        raise InputError(f"{root}: no PIG training files (pieces 031-150, NNN-K_fingering.txt)")
    out.mkdir(parents=True, exist_ok=True)
    info = train_pig_hands(root, out, log=typer.echo)
    if "metrics" in info:
        m = info["metrics"]
        typer.echo(f"PIG 001-030 ({m['files']} files, {m['notes']} notes): {m['model']:.2f} % of notes in the "
                   f"annotated hand (split at C4: {m['split-at-C4']:.2f} %)")
    typer.echo(f"{out / info['file']}: sha256 {info['sha256']}")
