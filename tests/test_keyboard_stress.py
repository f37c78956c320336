"""The keyboard stress suite (apfd.synth.keyboards): every size, perspective and rotation to 15°,
barrel and pincushion lenses, uneven light, a cut end, lit keys, reflections, hands at the ends,
640x360; size and lowest pitch right, every key within 0.15 white-key widths, broken scenes an error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from apfd.contract import KeyboardInfo
from apfd.errors import ApfdError, NoKeyboardError
from apfd.keyboard.detect import detect_keyboard
from apfd.keyboard.evaluate import stress_row
from apfd.keyboard.geometry import KeyboardGeometry, KeyboardLayout, Lens
from apfd.keyboard.orientation import Orientation
from apfd.keyboard.verify import KeyboardFitError
from apfd.synth.keyboards import distort_points, render_scene, standard_cases

CASES = standard_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_stress_scene(case) -> None:
    row = stress_row(render_scene(case))
    if case.expect == "error":
        assert row["found"] is None and row["error"], row
        return
    assert row.get("layout_ok"), row
    assert row["worst_key_err"] <= 0.15, row
    assert row["verdict"] == "reliable", row


def test_broken_scenes_say_why() -> None:
    half = next(c for c in CASES if c.name.startswith("BROKEN half"))
    with pytest.raises(KeyboardFitError, match=r"^keyboard fit unreliable: both ends are outside the frame"):
        detect_keyboard(render_scene(half).frames)
    room = next(c for c in CASES if "non-piano" in c.name)
    with pytest.raises(NoKeyboardError):
        detect_keyboard(render_scene(room).frames)


def test_allowed_unreliable_fit_is_marked() -> None:
    half = next(c for c in CASES if c.name.startswith("BROKEN half"))
    geo = detect_keyboard(render_scene(half).frames, allow_unreliable=True)
    d = geo.to_json()
    assert d["fit"]["verdict"] == "unreliable (allowed)" and d["fit"]["reasons"]
    KeyboardInfo(**json.loads(json.dumps(d)))  # video.json's contract takes the record


def test_fit_record_in_video_json() -> None:
    geo = detect_keyboard(render_scene(CASES[0]).frames)
    d = geo.to_json()
    fit = d["fit"]
    assert fit["verdict"] == "reliable" and fit["black_matched"] == fit["black_expected"] == 36
    assert fit["black_worst"] < 0.15 and fit["runner_up"] and fit["runner_up_score"] > fit["layout_score"]
    info = KeyboardInfo(**json.loads(json.dumps(d)))
    back = KeyboardGeometry.from_json(info.model_dump(exclude_none=True))
    np.testing.assert_allclose(back.corners, geo.corners, atol=0.01)


def test_lens_round_trip() -> None:
    lens = Lens.for_frame(0.08, 960, 540)
    pts = np.array([[10.0, 20.0], [900.0, 500.0], [480.0, 270.0]])
    np.testing.assert_allclose(lens.undistort(lens.distort(pts)), pts, atol=1e-6)
    case = next(c for c in CASES if c.name == "barrel lens")
    # the renderer's lens model is the geometry's
    np.testing.assert_allclose(distort_points(case, pts), lens.distort(pts), atol=1e-6)
    geo = KeyboardGeometry(np.array([[100, 200], [860, 200], [880, 320], [80, 320]], float), KeyboardLayout(), lens)
    again = KeyboardGeometry.from_json(geo.to_json())
    q = np.array([[3.5, 0.5], [40.0, 0.9]])
    np.testing.assert_allclose(again.to_image(q), geo.to_image(q), atol=0.05)
    np.testing.assert_allclose(geo.to_rectified(geo.to_image(q)), q, atol=1e-6)


def test_fit_error_is_an_apfd_error() -> None:
    assert issubclass(KeyboardFitError, ApfdError)


TURNED = [("barrel lens", Orientation(180, True)), ("left end cut by the frame", Orientation(90)),
          ("640x360 barrel + rotation 8", Orientation(40)), ("perspective + rotation 10", Orientation(20, True)),
          # the lens measured by the frame's half-diagonal, not the larger canvas's (k stays within reach)
          ("strong barrel lens", Orientation(40)),
          # the turned frame's black corners are off the frame: the cut end is cut, not ended
          ("61 keys, right end cut, MIDI 38-80", Orientation(40))]


@pytest.mark.parametrize("name,turn", TURNED, ids=[f"{n} / {t.describe()}" for n, t in TURNED])
def test_stress_scene_turned(name: str, turn: Orientation) -> None:
    """Scenes as turned and mirrored cameras show them (all of them: scripts/keyboard_stress.py --turns)."""
    case = next(c for c in CASES if c.name == name)
    row = stress_row(render_scene(case), turn=turn)
    assert row["ok"] and row["verdict"] == "reliable", row
