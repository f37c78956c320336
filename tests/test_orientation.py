"""The keyboard found whichever way the camera shows it (issue 30): the turns, the orientation
chosen by the layout's evidence, frames decoded upright, the record in video.json, stills."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from apfd.cli import app
from apfd.contract import KeyboardInfo
from apfd.fingerprint import describe
from apfd.keyboard.detect import detect_keyboard, dominant_angle
from apfd.keyboard.geometry import KeyboardGeometry
from apfd.keyboard.orientation import Orientation
from apfd.keyboard.verify import KeyboardFitError
from apfd.synth.keyboards import render_scene, standard_cases

CASES = {c.name: c for c in standard_cases()}
EIGHT = [Orientation(r, m) for m in (False, True) for r in (0, 90, 180, 270)]


def _ids(o: Orientation) -> str:
    return f"{o.rotation_deg:g}{'m' if o.mirrored else ''}"


def test_turns_are_exact_and_undone_by_their_inverse() -> None:
    img = np.arange(6 * 10 * 3, dtype=np.uint8).reshape(6, 10, 3)
    assert Orientation().apply(img) is img  # upright: the frame itself, no copy
    assert np.array_equal(Orientation(90).apply(img), cv2.rotate(img, cv2.ROTATE_90_CLOCKWISE))
    assert np.array_equal(Orientation(0, True).apply(img), img[:, ::-1])
    assert np.array_equal(Orientation(180, True).apply(img), img[::-1])
    for o in EIGHT:
        assert np.array_equal(o.inverse.apply(o.apply(img)), img), o
        w, h = o.size(10, 6)
        assert o.apply(img).shape[:2] == (h, w)
        assert Orientation.from_json(json.loads(json.dumps(o.to_json()))) == o
    # the affine map agrees with the exact turn: pixel (x, y) lands where cv2 puts it
    m = Orientation(90, True).matrix(10, 6)
    x, y = m @ np.array([2.0, 1.0, 1.0])
    turned = Orientation(90, True).apply(img)
    assert np.array_equal(turned[int(round(y)), int(round(x))], img[1, 2])
    assert Orientation(-90) == Orientation(270) and Orientation(360).is_identity


def test_an_angled_turn_keeps_the_whole_frame_and_marks_the_canvas() -> None:
    o = Orientation(30)
    w, h = o.size(200, 100)
    assert (w, h) == (224, 187)  # 200 cos30 + 100 sin30, 200 sin30 + 100 cos30
    out = o.outside(200, 100)
    assert out.shape == (h, w) and out[0, 0] and not out[h // 2, w // 2]
    assert 0.45 < (~out).mean() < 0.5  # the frame's 20000 px of 41888
    assert Orientation(90).outside(200, 100) is None


@pytest.mark.parametrize("turn", EIGHT, ids=_ids)
def test_keyboard_found_and_named_in_every_quarter_turn(turn: Orientation) -> None:
    scene = render_scene(CASES["size 61 from 36"])
    geo = detect_keyboard([turn.apply(f) for f in scene.frames])
    assert geo.orientation == turn.inverse
    assert (geo.n_keys, geo.lowest_pitch) == (61, 36) and geo.fit.reliable
    # in the upright frame the keys lie where the unturned scene has them
    for p in (36, 61, 96):
        c = geo.to_image(np.array([[geo.layout.centre_x(p), 0.8 if p % 12 not in (1, 3, 6, 8, 10) else 0.35]]))[0]
        assert np.linalg.norm(c - scene.centres[p]) / scene.unit[p] < 0.15
    assert geo.to_json()["orientation"] == turn.inverse.to_json()


def test_keyboard_at_an_angle_is_turned_upright() -> None:
    scene = render_scene(replace(CASES["size 76 from 28"], fill=0.7))
    src = Orientation(35).apply(scene.frames[0], 128.0)
    assert abs(dominant_angle(src) - 35) < 3
    geo = detect_keyboard([src])
    assert (geo.n_keys, geo.lowest_pitch) == (76, 28) and not geo.orientation.mirrored
    assert abs(((geo.orientation.rotation_deg + 35 + 180) % 360) - 180) < 3  # about -35°: undone


def test_a_mirrored_keyboard_is_told_by_its_ends() -> None:
    """Mirrored, an 88's ends read as an E..G run no instrument has: the unmirrored view wins."""
    scene = render_scene(CASES["size 88 from 21"])
    geo = detect_keyboard([f[:, ::-1] for f in scene.frames])
    assert geo.orientation == Orientation(0, True) and (geo.n_keys, geo.lowest_pitch) == (88, 21)


def test_a_cut_keyboard_whose_mirror_reads_as_well_is_unreliable() -> None:
    """One end cut: A0 mirrored reads as G7, a 76's top. Without the piece's range the mirror is
    not settled (an error, or a marked fit); the range that only one reading holds settles it."""
    case = CASES["right end cut by the frame, MIDI 24-88"]
    frames = [f[:, ::-1] for f in render_scene(case).frames]
    with pytest.raises(KeyboardFitError, match="the orientation is not settled"):
        detect_keyboard(frames)
    marked = detect_keyboard(frames, allow_unreliable=True)
    assert marked.fit.verdict == "unreliable (allowed)"
    geo = detect_keyboard(frames, case.pitch_range)
    assert geo.orientation.mirrored and (geo.n_keys, geo.lowest_pitch) == (73, 21) and geo.fit.reliable


def test_orientation_recorded_in_video_json_and_in_cache_keys() -> None:
    geo = detect_keyboard([f[::-1, ::-1] for f in render_scene(CASES["size 49 from 36"]).frames], (38, 82))
    d = json.loads(json.dumps(geo.to_json()))
    assert d["orientation"] == {"rotation_deg": 180.0, "mirrored": False}
    back = KeyboardGeometry.from_json(KeyboardInfo(**d).model_dump())
    assert back.orientation == Orientation(180)
    # an older video.json without the record reads as upright
    old = {k: v for k, v in d.items() if k != "orientation"}
    assert KeyboardInfo(**old).orientation.rotation_deg == 0.0
    assert KeyboardGeometry.from_json(old).orientation.is_identity
    # the stages that read the keyboard are keyed on its orientation too
    assert describe(back) != describe(replace(back, orientation=Orientation()))


def test_still_with_both_ends_cut_prints_keys_without_their_octave(tmp_path) -> None:
    scene = render_scene(CASES["BROKEN half off-frame, no end, no MIDI"])
    path = tmp_path / "still.png"
    cv2.imwrite(str(path), scene.frames[0])
    res = CliRunner().invoke(app, ["keyboard", str(path)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["lowest_pitch"] is None and out["reliable"] is False
    assert any("both ends are outside the frame" in r for r in out["reasons"])
    assert len(out["corners"]) == 4 and out["keys"]
    assert all(k["pitch"] is None and len(k["polygon"]) >= 4 for k in out["keys"])
    # the pitch classes follow the 2+3 pattern: C, C#, D, D#, E, F, ... in order
    classes = [k["pitch_class"] for k in out["keys"]]
    names = ["C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B"]
    first = names.index(classes[0])
    assert classes == [names[(first + i) % 12] for i in range(len(classes))]
    # a video's unreliable fit is still an error; with the flag a still's keys are named (marked)
    named = CliRunner().invoke(app, ["keyboard", str(path), "--allow-unreliable-keyboard"])
    assert named.exit_code == 0 and json.loads(named.stdout.strip().splitlines()[-1])["keys"][0]["pitch"] is not None


@pytest.mark.slow
def test_performance_turned_and_mirrored_gives_the_upright_fingering(tmp_path) -> None:
    """A rendered performance filmed from the far side (turned 180°) and mirrored: the same hand and
    finger as the upright render (the hands seen upright, a mirrored hand un-mirrored), the same
    offset within a frame, and the orientation in video.json."""
    from apfd.assignment.evaluate import evaluate, load_fingering
    from apfd.pipeline.params import VideoInputs
    from apfd.pipeline.run import extract_video
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample
    from apfd.synth.turn import turned_video

    src = tmp_path / "up"
    render_sample(src, seed=7, seconds=8.0, options=RenderOptions(width=640, height=360))
    truth = load_fingering(src / "truth.parquet")
    results = {}
    for name, turn in (("up", Orientation()), ("far-side", Orientation(180)), ("mirrored", Orientation(0, True))):
        video = src / "video.mp4"
        if not turn.is_identity:
            video = tmp_path / f"{name}.mp4"
            turned_video(src / "video.mp4", video, turn)
        meta = extract_video(VideoInputs.of(video, src / "midi.mid", video_id=name), tmp_path / f"out-{name}")
        assert (meta.keyboard.n_keys, meta.keyboard.lowest_pitch) == (88, 21)
        assert Orientation(meta.keyboard.orientation.rotation_deg, meta.keyboard.orientation.mirrored) == turn.inverse
        results[name] = (evaluate(load_fingering(tmp_path / f"out-{name}" / "notes.parquet"), truth)["accuracy"],
                         meta.midi_to_video_offset_s, meta.fps)
    acc, offset, fps = results["up"]
    assert acc >= 0.9
    for name in ("far-side", "mirrored"):
        assert abs(results[name][0] - acc) <= 0.01, results
        assert abs(results[name][1] - offset) <= 1.0 / fps + 1e-6, results


def test_every_frame_reader_turns_the_frames_upright(tmp_path) -> None:
    """The tracker's readers (lazy, needed-only) and OpenCV's (overlay, review page) all give the
    frames turned by the keyboard's orientation, and the frames themselves when it is upright."""
    from apfd.sparse_decode import iter_needed_frames
    from apfd.synth.render import RenderOptions
    from apfd.synth.sample import render_sample
    from apfd.video import as_bgr, iter_frames, iter_lazy_frames

    render_sample(tmp_path, seed=5, seconds=0.4, options=RenderOptions(width=160, height=96))
    video = tmp_path / "video.mp4"
    plain = [f for _, f in iter_frames(video)]
    turn = Orientation(90, True)
    for frames in (iter_frames(video, orientation=turn), iter_lazy_frames(video, orientation=turn),
                   iter_needed_frames(video, lambda i: True, turn)):
        got = [as_bgr(f) for _, f in frames]
        assert len(got) == len(plain)
        for g, p in zip(got, plain):
            assert g.shape == (160, 96, 3)
            assert np.abs(g.astype(int) - turn.apply(p).astype(int)).mean() < 2.0  # PyAV vs OpenCV colour
    same = [as_bgr(f) for _, f in iter_lazy_frames(video, orientation=Orientation())]
    assert all(g.shape == (96, 160, 3) for g in same)
