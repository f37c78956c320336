"""Review page (rows, crops, headless Chromium), corrections, and the view commands of the CLI."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from apfd.contract import validate_notes
from apfd.errors import InputError
from apfd.corrections import (Correction, apply_corrections, corrections_to_json, load_corrections,
                              read_corrections)
from apfd.outputs.review import review_items, write_review
from apfd.results import load_results
from tests.test_overlay import NOTES, make_results

#: notes of the tiny sample below 0.5 or without a hand: C#4 (0.3), E4 (no_hand), G4 (0.45)
REVIEW_INDICES = [i for i, n in enumerate(NOTES) if n[6] == "no_hand" or n[5] < 0.5]


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    return make_results(tmp_path_factory.mktemp("review"))


def test_items_are_the_doubtful_notes_with_crops(results: Path) -> None:
    res = load_results(results)
    items = review_items(results / "video.mp4", res.keyboard, res.landmarks, res.notes)
    assert [it["note_index"] for it in items] == REVIEW_INDICES
    first = items[0]
    assert first["name"] == "C#4" and [t["finger"] for t in first["top"]][0] == "L3"
    assert len(first["top"]) == 3 and first["top"][0]["p"] == pytest.approx(0.3, abs=1e-3)
    assert items[1]["top"] == [] and items[1]["status"] == "no_hand"
    for it in items:
        img = cv2.imdecode(np.frombuffer(base64.b64decode(it["image"]), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[0] > 20 and img.shape[1] > 20


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if shutil.which(name):
            return shutil.which(name)
    return None


def test_page_shows_one_row_per_note_in_headless_chromium(results: Path, tmp_path: Path) -> None:
    page = tmp_path / "review.html"
    assert write_review(results / "video.mp4", results, page) == len(REVIEW_INDICES)
    text = page.read_text()
    assert "Save corrections" in text and "data:image/jpeg;base64," not in text.split("<script")[0]
    browser = _chromium()
    if browser is None:
        pytest.skip("headless Chromium not installed (apt-get install chromium) - page not rendered")
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                              "--no-first-run", "--disable-background-networking", "--disable-component-update",
                              "--disable-sync", f"--user-data-dir={profile}", "--dump-dom", page.as_uri()],
                             capture_output=True, text=True, timeout=90).stdout
    assert f'data-rows="{len(REVIEW_INDICES)}"' in dom  # written by the page's script after drawing
    assert dom.count('class="note-row"') == len(REVIEW_INDICES)
    assert dom.count("<img") == 3 * len(REVIEW_INDICES)  # before, at and after each onset


def test_corrections_apply_as_human_rows(results: Path, tmp_path: Path) -> None:
    notes = load_results(results).notes
    rows = notes.to_pylist()
    picks = [Correction(1, rows[1]["pitch"], rows[1]["onset_s"], "R", 1),
             Correction(2, rows[2]["pitch"], rows[2]["onset_s"], "L", 5)]
    path = tmp_path / "corr.json"
    path.write_text(corrections_to_json("tiny", picks))
    video_id, loaded = read_corrections(path)
    assert video_id == "tiny" and loaded == picks == load_corrections(path)
    out = validate_notes(apply_corrections(notes, loaded)).to_pylist()
    assert (out[1]["hand"], out[1]["finger"], out[1]["pig_finger"], out[1]["status"]) == ("R", 1, 1, "human")
    assert (out[2]["hand"], out[2]["finger"], out[2]["pig_finger"], out[2]["status"]) == ("L", 5, -5, "human")
    assert out[2]["probs"][4] == 1.0 and sum(out[2]["probs"]) == 1.0 and out[2]["confidence"] == 1.0
    assert out[0] == rows[0] and out[3] == rows[3]


def test_bad_corrections_are_input_errors(results: Path, tmp_path: Path) -> None:
    notes = load_results(results).notes
    with pytest.raises(InputError, match="does not match"):
        apply_corrections(notes, [Correction(1, 99, 0.0, "R", 1)])
    with pytest.raises(InputError, match="no such note"):
        apply_corrections(notes, [Correction(42, 60, 0.0, "R", 1)])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"video_id": "tiny", "corrections": [{"note_index": 1, "hand": "X"}]}))
    with pytest.raises(InputError):
        load_corrections(bad)
    bad.write_text("{not json")
    with pytest.raises(InputError):
        load_corrections(bad)


def view_app() -> typer.Typer:
    from apfd.cli.view import app

    return app


def test_view_commands(results: Path, tmp_path: Path) -> None:
    app, runner = view_app(), CliRunner()
    r = runner.invoke(app, ["export-pig", str(results), "--out", str(tmp_path / "v.txt")])
    assert r.exit_code == 0, r.output
    assert "3 notes (1 without a finger left out)" in " ".join(r.output.split())
    r = runner.invoke(app, ["export-midi", str(results), "--out", str(tmp_path / "v.mid")])
    assert r.exit_code == 0 and (tmp_path / "v.mid").stat().st_size > 0
    r = runner.invoke(app, ["review", str(results), "--out", str(tmp_path / "r.html")])  # video.mp4 in the folder
    assert r.exit_code == 0 and "3 notes to review" in " ".join(r.output.split())


def test_view_command_errors_are_one_line(tmp_path: Path) -> None:
    app, runner = view_app(), CliRunner()
    for args in (["overlay", str(tmp_path / "missing")],
                 ["export-musicxml", str(tmp_path), "--out", str(tmp_path / "x.musicxml")]):
        r = runner.invoke(app, args)
        assert r.exit_code == 2
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("apfd: error:"), r.output
    assert not (tmp_path / "x.musicxml").exists()


class _Chromium:
    """Headless Chromium driven over the DevTools protocol (websockets, which Prefect brings)."""

    def __init__(self, browser: str, profile: str) -> None:
        import re
        import time

        self.proc = subprocess.Popen([browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                      "--disable-background-networking", "--disable-component-update",
                                      "--disable-sync", "--remote-debugging-port=0", f"--user-data-dir={profile}",
                                      "about:blank"], stderr=subprocess.PIPE, text=True)
        deadline, url = time.monotonic() + 60, None
        while url is None and time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            url = m.group(1) if m else None
        assert url, "Chromium did not start its DevTools endpoint"
        from websockets.sync.client import connect

        self.ws = connect(url, max_size=None)
        self.n = 0

    def call(self, method: str, session: str | None = None, **params):
        self.n += 1
        msg = {"id": self.n, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv(timeout=60))
            if reply.get("id") == self.n:
                assert "error" not in reply, reply
                return reply.get("result", {})

    def close(self) -> None:
        self.ws.close()
        self.proc.terminate()
        self.proc.wait(timeout=30)


def test_pick_save_and_the_build_reads_the_saved_file(results: Path, tmp_path: Path, monkeypatch) -> None:
    """In the page: the guess is pre-selected, a click picks a finger, Save downloads the file the build reads."""
    import time

    from apfd.dataset.plan import corrections_file

    page = tmp_path / "review.html"
    write_review(results / "video.mp4", results, page)
    browser = _chromium()
    if browser is None:
        pytest.skip("headless Chromium not installed (apt-get install chromium) - page not driven")
    downloads = tmp_path / "corrections"
    downloads.mkdir()
    rows = load_results(results).notes.to_pylist()
    first, second = REVIEW_INDICES[0], REVIEW_INDICES[1]
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:  # Chromium may still be writing
        c = _Chromium(browser, profile)
        try:
            c.call("Browser.setDownloadBehavior", behavior="allow", downloadPath=str(downloads))
            target = c.call("Target.createTarget", url="about:blank")["targetId"]
            session = c.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            c.call("Page.navigate", session, url=page.as_uri())
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:  # until the page's own script has drawn the rows
                try:
                    ready = c.call("Runtime.evaluate", session, returnByValue=True,
                                   expression="location.protocol==='file:'&&!!document.body&&!!document.body.dataset.rows")
                    if ready["result"].get("value"):
                        break
                except AssertionError:  # the context went away while navigating
                    pass
                time.sleep(0.1)
            js = ("(async()=>{while(!document.body||!document.body.dataset.rows)await new Promise(r=>setTimeout(r,50));"
                  "const row=i=>document.querySelector('tr.note-row[data-note-index=\"'+i+'\"]');"
                  "const guess=row(%d).querySelector('button.guess').dataset.finger;"
                  "row(%d).querySelector('button.guess').click();"
                  "row(%d).querySelector('button[data-finger=\"R1\"]').click();"
                  "const legend=document.querySelectorAll('#legend .sw i').length;"
                  "const frames=row(%d).querySelectorAll('.frames img').length;"
                  "document.getElementById('save').click();"
                  "return JSON.stringify({guess,legend,frames,picks:document.body.dataset.picks});})()"
                  % (first, first, second, first))
            got = json.loads(c.call("Runtime.evaluate", session, expression=js, awaitPromise=True,
                                    returnByValue=True)["result"]["value"])
            deadline = time.monotonic() + 30
            while not list(downloads.glob("*.json")) and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            c.close()
    assert got == {"guess": "L3", "legend": 10, "frames": 3, "picks": "2"}  # C#4's guess is L3 (0.3)
    saved = list(downloads.glob("*.json"))
    assert [p.name for p in saved] == ["tiny.json"]
    monkeypatch.setenv("APFD_CORRECTIONS", str(downloads))
    assert corrections_file("tiny") == saved[0]  # the file the build merges, under the name it was saved
    merged = {r["note_index"]: r for r in apply_corrections(load_results(results).notes,
                                                            load_corrections(saved[0])).to_pylist()}
    assert (merged[first]["hand"], merged[first]["finger"], merged[first]["status"]) == ("L", 3, "human")
    assert (merged[second]["hand"], merged[second]["finger"], merged[second]["status"]) == ("R", 1, "human")
    assert merged[first]["pitch"] == rows[first]["pitch"]


def test_every_command_has_help_with_an_example() -> None:
    """``--help`` of each command: exits 0, one example at least, flags without ``<bool>``, choices and defaults."""
    from apfd.cli import app

    runner = CliRunner()
    names = [c.name or c.callback.__name__ for c in app.registered_commands]
    assert {"build", "refresh", "versions", "export", "extract", "overlay", "review", "export-musicxml"} <= set(names)
    for name in names:
        r = runner.invoke(app, [name, "--help"], terminal_width=120)
        assert r.exit_code == 0, (name, r.output)
        text = " ".join(r.output.split())
        assert "<bool>" not in text and "{" not in text.split("Usage:")[1].split("\n")[0], (name, text[:300])
        if name != "keyboard":  # the keyboard command's help belongs to its module
            assert "Examples:" in text and "$ apfd " in text, name
    def help_of(name: str) -> str:
        return " ".join(runner.invoke(app, [name, "--help"], terminal_width=200).output.replace("│", " ").split())

    build = help_of("build")
    assert "<improved|paper>" in build and "(default: 3;" in build and "APFD_CATALOG" in build and "--quiet" in build
    refresh = help_of("refresh")
    assert "--mode" in refresh and "./catalog.yaml or APFD_HOME/catalog.yaml when it exists" in refresh
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output.startswith("apfd ")
    assert "--install-completion" in runner.invoke(app, ["--help"], terminal_width=200).output


def test_versions_of_a_missing_dataset_is_an_error(tmp_path: Path) -> None:
    from apfd.cli import app

    r = CliRunner().invoke(app, ["versions", "--dataset", str(tmp_path / "nonexistent")])
    assert r.exit_code == 2 and "apfd: error: no dataset at" in r.output


def test_review_and_overlay_find_the_video_that_video_json_records(results: Path, tmp_path: Path) -> None:
    """A results folder without video.mp4 beside it: the commands read video.json's source_video."""
    folder = tmp_path / "out"
    folder.mkdir()
    for name in ("notes.parquet", "hands.npz"):
        shutil.copy(results / name, folder / name)
    meta = json.loads((results / "video.json").read_text())
    meta["source_video"] = str((results / "video.mp4").resolve())
    (folder / "video.json").write_text(json.dumps(meta))
    app, runner = view_app(), CliRunner()
    r = runner.invoke(app, ["review", str(folder), "--out", str(tmp_path / "r.html")])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["overlay", str(folder), "--out", str(tmp_path / "o.mp4")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o.mp4").stat().st_mode & 0o777 == 0o666 & ~_umask()  # as open() makes files


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_default_video_ids_identify_the_video(tmp_path: Path) -> None:
    from apfd.pipeline.params import safe_video_id

    assert safe_video_id(None, tmp_path / "take-3" / "video.mp4") == "take-3"  # a generic name: the folder's
    assert safe_video_id(None, tmp_path / "take-3" / "bach prelude.mp4") == "bach_prelude"
    assert safe_video_id("mine", tmp_path / "video.mp4") == "mine"
