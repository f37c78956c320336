"""Overlay video on a tiny results folder with known notes, hands and colours."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from apfd.contract import NOTES_SCHEMA, VideoMeta, write_notes, write_video_meta
from apfd.hands.result import HandTrack
from apfd.keyboard.geometry import KeyboardGeometry, KeyboardLayout
from apfd.outputs.drawing import FINGER_COLOURS, HAND_COLOURS, hand_box
from apfd.outputs.overlay import FILL_ALPHA, render_overlay
from apfd.results import load_results

FPS, W, H, N_FRAMES, GREY = 25.0, 320, 240, 50, 120
CORNERS = [[10.0, 150.0], [310.0, 150.0], [310.0, 230.0], [10.0, 230.0]]
LAYOUT = KeyboardLayout(48, 25)  # C3..C5: 15 white keys, 20 px each

#: (pitch, video start s, duration s, hand, finger, confidence, status)
NOTES = [
    (60, 0.4, 0.8, "R", 2, 0.9, "ok"),
    (61, 0.8, 0.8, "L", 3, 0.3, "ok"),
    (64, 1.0, 0.4, None, None, None, "no_hand"),
    (67, 1.2, 0.3, "R", 5, 0.45, "ok"),
]


def notes_table(video_id: str = "tiny", offset: float = -0.25) -> pa.Table:
    rows = {k: [] for k in NOTES_SCHEMA.names}
    for i, (pitch, start, dur, hand, finger, conf, status) in enumerate(NOTES):
        probs = None
        if hand is not None:
            k = (0 if hand == "L" else 5) + finger - 1
            probs = [(1.0 - conf) / 9.0] * 10
            probs[k] = conf
        rows["video_id"].append(video_id)
        rows["note_index"].append(i)
        rows["pitch"].append(pitch)
        rows["onset_s"].append(start - offset)
        rows["offset_s"].append(start - offset + dur)
        rows["video_time_s"].append(start)
        rows["velocity"].append(70 + i)
        rows["hand"].append(hand)
        rows["finger"].append(finger)
        rows["pig_finger"].append(None if hand is None else (finger if hand == "R" else -finger))
        rows["confidence"].append(conf)
        rows["probs"].append(probs)
        rows["n_frames"].append(6)
        rows["status"].append(status)
        rows["transcription_confidence"].append(None)
        rows["doubts"].append(None)
    return pa.Table.from_pydict(rows, schema=NOTES_SCHEMA)


def hand_landmarks() -> np.ndarray:
    """A right hand above the upper keys in frames 10..29, nothing elsewhere."""
    lm = np.full((N_FRAMES, 2, 21, 3), np.nan, np.float32)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(230, 290, 21), rng.uniform(60, 120, 21), np.zeros(21)])
    lm[10:30, 1] = pts
    return lm


def write_grey_video(path: Path, n_frames: int = N_FRAMES) -> None:
    import av

    with av.open(str(path), mode="w", format="mp4") as c:
        s = c.add_stream("libx264", rate=Fraction(25))
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.options = {"crf": "10"}
        for i in range(n_frames):
            f = av.VideoFrame.from_ndarray(np.full((H, W, 3), GREY, np.uint8), format="bgr24")
            f.pts = i
            for p in s.encode(f):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def make_results(root: Path) -> Path:
    """A results folder as 'apfd extract --out' writes it, plus its video.mp4."""
    out = root / "tiny"
    out.mkdir(parents=True, exist_ok=True)
    write_grey_video(out / "video.mp4")
    geo = KeyboardGeometry(np.array(CORNERS), LAYOUT)
    write_notes(notes_table(), out / "notes.parquet")
    meta = VideoMeta(video_id="tiny", fps=FPS, n_frames=N_FRAMES, width=W, height=H, midi_to_video_offset_s=-0.25,
                     alignment_method="given", keyboard=geo.to_json(), n_notes=len(NOTES), piece_confidence=0.5,
                     mean_log_confidence=-0.5, models={}, timings_s={})
    write_video_meta(meta, out / "video.json")
    lm = hand_landmarks()
    HandTrack(lm, np.where(np.isfinite(lm[:, :, 0, 0]), 0.9, 0.0).astype(np.float32),
              np.ones(N_FRAMES, bool)).save(out / "hands.npz")
    return out


def decode(path: Path) -> list[np.ndarray]:
    import av

    with av.open(str(path)) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264" and s.codec_context.pix_fmt == "yuv420p"
        return [f.to_ndarray(format="bgr24") for f in c.decode(s)]


def key_pixel(pitch: int, depth: float) -> tuple[int, int]:
    geo = KeyboardGeometry(np.array(CORNERS), LAYOUT)
    x, y = geo.to_image(np.array([[LAYOUT.centre_x(pitch), depth]]))[0]
    return int(round(x)), int(round(y))


def expected_fill(index: int, under: np.ndarray) -> np.ndarray:
    return FILL_ALPHA * np.array(FINGER_COLOURS[index]) + (1 - FILL_ALPHA) * under.astype(float)


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    return make_results(tmp_path_factory.mktemp("overlay"))


@pytest.fixture(scope="module")
def rendered(results: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(overlay frames, source frames), both decoded."""
    out = results / "overlay.mp4"
    res = render_overlay(results / "video.mp4", results, out, preview=results / "preview.png",
                         clip=results / "clip.mp4", clip_seconds=1.0)
    assert res.n_frames == N_FRAMES and res.clip_start_s is not None
    return decode(out), decode(results / "video.mp4")


def nearest_finger(px: np.ndarray, under: np.ndarray) -> int:
    """Which finger's fill (over the source pixel) the overlay pixel is closest to."""
    return int(np.argmin([np.abs(px - expected_fill(i, under)).sum() for i in range(10)]))


def same(a: np.ndarray, b: np.ndarray, tol: float = 8) -> bool:
    return bool(np.abs(a.astype(float) - b.astype(float)).max() < tol)


def test_frame_count_and_size(rendered) -> None:
    frames, _ = rendered
    assert len(frames) == N_FRAMES
    assert frames[0].shape == (H, W, 3)


def test_pressed_keys_take_their_finger_colour(rendered) -> None:
    frames, src = rendered
    (wx, wy), (bx, by) = key_pixel(60, 0.72), key_pixel(61, 0.35)  # C4 below the black keys; C#4
    r2, l3 = 6, 2  # contract indices of R2 and L3
    assert nearest_finger(frames[15][wy, wx], src[15][wy, wx]) == r2  # 0.6 s: C4 down, R2
    assert same(frames[15][wy, wx], expected_fill(r2, src[15][wy, wx]), 25)
    assert same(frames[5][wy, wx], src[5][wy, wx])  # before the note
    assert same(frames[35][wy, wx], src[35][wy, wx])  # after it
    assert nearest_finger(frames[25][by, bx], src[25][by, bx]) == l3
    assert same(frames[25][by, bx], expected_fill(l3, src[25][by, bx]), 25)
    assert same(frames[10][by, bx], src[10][by, bx])


def test_unknown_finger_is_grey_and_hands_are_boxed(rendered) -> None:
    frames, src = rendered
    x, y = key_pixel(64, 0.72)
    px = frames[27][y, x].astype(int)
    assert not same(px, src[27][y, x], 10) and np.ptp(px) < 12  # tinted, but neutral grey
    box = hand_box(hand_landmarks()[15, 1])
    assert box is not None
    mid_y = (box[1] + box[3]) // 2
    assert same(frames[15][mid_y, box[0]], np.array(HAND_COLOURS[1]), 40)  # light green edge
    assert same(frames[40][mid_y, box[0]], src[40][mid_y, box[0]])  # hand gone


def test_preview_and_clip(results: Path, rendered) -> None:
    import cv2

    img = cv2.imread(str(results / "preview.png"))
    assert img is not None and img.shape == (H, W, 3)
    assert len(decode(results / "clip.mp4")) == 25
    assert not list(results.glob(".*"))  # no temporary files left


def test_results_folder_is_loaded(results: Path) -> None:
    res = load_results(results)
    assert res.video_id == "tiny" and res.landmarks is not None and res.notes.num_rows == len(NOTES)


def test_clip_alone_draws_only_its_frames(results: Path, tmp_path: Path) -> None:
    res = render_overlay(results / "video.mp4", results, None, clip=tmp_path / "c.mp4", clip_seconds=0.4,
                         small_width=160)
    frames = decode(tmp_path / "c.mp4")
    assert res.video is None and res.n_frames == len(frames) == 10
    assert frames[0].shape == (120, 160, 3)


def test_nothing_to_write_is_an_input_error(results: Path) -> None:
    from apfd.errors import InputError

    with pytest.raises(InputError, match="nothing to write"):
        render_overlay(results / "video.mp4", results, None)


def _contrast(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    def lum(bgr):
        c = [((v / 255) / 12.92 if v / 255 <= 0.03928 else ((v / 255 + 0.055) / 1.055) ** 2.4) for v in bgr[::-1]]
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    hi, lo = sorted((lum(a), lum(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


def test_every_label_reads_on_its_colour() -> None:
    """Key and hand labels are black or white on their colour: contrast 4.5:1 or better (WCAG AA)."""
    from apfd.outputs.drawing import FINGER_COLOURS, HAND_COLOURS, UNKNOWN_COLOUR, text_colour

    for colour in (*FINGER_COLOURS, *HAND_COLOURS, UNKNOWN_COLOUR):
        assert _contrast(colour, text_colour(colour)) >= 4.5, colour


def test_overlay_frames_carry_the_legend_off_the_keyboard(rendered, results: Path) -> None:
    """All ten finger colours appear, as legend boxes, in a corner away from the keys."""
    from apfd.outputs.drawing import FINGER_COLOURS

    frames, _ = rendered
    frame = frames[0]
    res = load_results(results)
    kb_top, kb_bottom = res.keyboard.corners[:, 1].min(), res.keyboard.corners[:, 1].max()
    for colour in FINGER_COLOURS:
        hits = np.argwhere(np.abs(frame.astype(int) - np.array(colour)).sum(2) < 40)
        assert len(hits) > 10, colour
        assert ((hits[:, 0] > kb_bottom) | (hits[:, 0] < kb_top - 40)).mean() > 0.8, colour
