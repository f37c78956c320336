"""A corpus of bad (or odd) inputs, generated on the spot: no third-party files.

Every case is a ``Case``: how to make its files in a folder, and its DOCUMENTED outcome
(docs/bad-inputs.md): either a clean error whose one-line message contains ``message``, or a
processed video whose notes carry the listed statuses (and nothing outside ``STATUSES``).
Frames are small (320x180 .. 640x360) and videos short, so the whole corpus runs in seconds;
the 4K case has 2 frames.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import cv2
import mido
import numpy as np

from apfd.keyboard.geometry import KeyboardGeometry, KeyboardLayout
from tests.keyboard_render import render as render_keyboard

SIZE = (640, 360)
FPS = 10


# ------------------------------------------------------------------ pictures


def keyboard_frame(size: tuple[int, int] = SIZE, seed: int = 0) -> np.ndarray:
    """A top-down 88-key keyboard (drawn from ``KeyboardGeometry.key_polygons``), no hands."""
    w, h = size
    kw, kh = 0.94 * w, 0.94 * w * 0.13
    corners = np.array([[w / 2 - kw / 2, h / 2 - kh / 2], [w / 2 + kw / 2, h / 2 - kh / 2],
                        [w / 2 + kw / 2, h / 2 + kh / 2], [w / 2 - kw / 2, h / 2 + kh / 2]])
    geo = KeyboardGeometry(corners, KeyboardLayout(21, 88))
    return render_keyboard(geo, size, np.random.default_rng(seed))


def noise_frame(size: tuple[int, int] = SIZE, seed: int = 0) -> np.ndarray:
    """A scene without a keyboard: smooth blobs and noise."""
    w, h = size
    rng = np.random.default_rng(seed)
    img = cv2.resize(rng.uniform(0, 255, (9, 16, 3)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
    img += rng.normal(0, 10, img.shape).astype(np.float32)
    for _ in range(12):
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        cv2.circle(img, c, int(rng.integers(5, h // 3)), tuple(float(v) for v in rng.uniform(0, 255, 3)), -1)
    return np.clip(img, 0, 255).astype(np.uint8)


def write_frames(path: Path, frames: list[np.ndarray], fps: float = FPS,
                 pts_ms: list[int] | None = None) -> Path:
    """H.264 (PyAV); ``pts_ms`` gives explicit, possibly irregular, presentation times (VFR)."""
    import av

    h, w = frames[0].shape[:2]
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=Fraction(fps).limit_denominator(1000))
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        s.options = {"crf": "28", "preset": "ultrafast"}
        if pts_ms is not None:
            s.codec_context.time_base = Fraction(1, 1000)
        for i, img in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(img, format="bgr24")
            if pts_ms is not None:
                frame.pts, frame.time_base = pts_ms[i], Fraction(1, 1000)
            for packet in s.encode(frame):
                out.mux(packet)
        for packet in s.encode():
            out.mux(packet)
    return path


def steady_video(path: Path, seconds: float, frame: np.ndarray, fps: float = FPS) -> Path:
    """A still camera on ``frame`` with a little sensor noise per frame."""
    rng = np.random.default_rng(1)
    n = max(1, int(round(seconds * fps)))
    frames = [np.clip(frame.astype(np.int16) + rng.integers(-2, 3, frame.shape), 0, 255).astype(np.uint8)
              for _ in range(n)]
    return write_frames(path, frames, fps)


def zero_frame_video(path: Path) -> Path:
    """A valid AVI with a 10 fps MJPEG video stream and not one frame in it."""
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (320, 180))
    w.release()
    return path


def trackless_mp4(path: Path) -> Path:
    """A valid MP4 container (ftyp + moov) that holds no stream at all."""
    import av

    with av.open(str(path), "w", format="mp4") as out:
        s = out.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = 320, 180, "yuv420p"
        out.start_encoding()
    return path


# ------------------------------------------------------------------ MIDI


def midi_file(path: Path, tracks: list[list[mido.Message | mido.MetaMessage]], midi_type: int = 1,
              ticks_per_beat: int = 480) -> Path:
    """Write tracks of (delta-time) messages with mido."""
    mf = mido.MidiFile(type=midi_type, ticks_per_beat=ticks_per_beat)
    for msgs in tracks:
        mf.tracks.append(mido.MidiTrack(msgs))
    buf = io.BytesIO()
    mf.save(file=buf)
    path.write_bytes(buf.getvalue())
    return path


def note_track(notes: list[tuple[int, float, float, int]], channel: int = 0, tempo: int = 500000,
               ticks_per_beat: int = 480) -> list:
    """(pitch, start s, end s, velocity) at a constant tempo as delta-time messages."""
    events = []
    for p, s, e, v in notes:
        events.append((mido.second2tick(s, ticks_per_beat, tempo), 1, p, v))
        events.append((mido.second2tick(e, ticks_per_beat, tempo), 0, p, 0))
    events.sort(key=lambda t: (t[0], t[1]))
    msgs, now = [mido.MetaMessage("set_tempo", tempo=tempo, time=0)], 0
    for tick, on, p, v in events:
        tick = int(round(tick))
        kind = "note_on" if on else "note_off"
        msgs.append(mido.Message(kind, note=p, velocity=v, channel=channel, time=tick - now))
        now = tick
    msgs.append(mido.MetaMessage("end_of_track", time=0))
    return msgs


#: A few notes inside the first 1.8 s, in the middle of an 88-key keyboard.
PHRASE = [(60, 0.2, 0.5, 80), (64, 0.5, 0.8, 80), (67, 0.8, 1.1, 80), (72, 1.1, 1.6, 90)]


def good_midi(path: Path) -> Path:
    return midi_file(path, [note_track(PHRASE)])


# ------------------------------------------------------------------ cases


@dataclass(frozen=True)
class Case:
    """A bad input and its documented outcome.

    ``kind`` 'error': extraction ends with ``apfd.errors.ApfdError`` whose one-line message
    contains ``message``; in a build, a ``failed`` row with that reason and no notes.
    ``kind`` 'processed': contract-valid notes whose statuses are a subset of ``statuses``
    and include every status of ``must``; ``n_notes`` when the count is known.
    """

    name: str
    make: Callable[[Path], tuple[Path, Path]]  # folder -> (video, midi)
    kind: str
    message: str = ""
    statuses: frozenset[str] = frozenset()
    must: frozenset[str] = frozenset()
    n_notes: int | None = None
    offset: float | None = 0.0  # given offset (no alignment search) unless None
    cli: bool = False  # also run through `apfd extract` (subprocess)
    build: bool = False  # also put into the build catalog
    check: Callable | None = field(default=None, compare=False)  # extra check(table, folder)


def _kb_video(d: Path, seconds: float = 2.0, name: str = "keys.mp4") -> Path:
    p = d / name
    if not p.exists():
        steady_video(p, seconds, keyboard_frame())
    return p


def _with_good_midi(make_video: Callable[[Path], Path]) -> Callable[[Path], tuple[Path, Path]]:
    def make(d: Path) -> tuple[Path, Path]:
        return make_video(d), good_midi(d / "ok.mid")
    return make


def _with_kb_video(make_midi: Callable[[Path], Path]) -> Callable[[Path], tuple[Path, Path]]:
    def make(d: Path) -> tuple[Path, Path]:
        return _kb_video(d), make_midi(d)
    return make


def _bytes(name: str, data: bytes) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        (d / name).write_bytes(data)
        return d / name
    return make


def _truncated_video(d: Path) -> Path:
    whole = _kb_video(d, name="whole.mp4").read_bytes()
    (d / "truncated.mp4").write_bytes(whole[: len(whole) // 3])
    return d / "truncated.mp4"


def _still_image(d: Path) -> Path:
    ok, png = cv2.imencode(".png", keyboard_frame())
    (d / "still.mp4").write_bytes(png.tobytes())
    return d / "still.mp4"


def _jpeg_still(d: Path) -> Path:
    ok, jpg = cv2.imencode(".jpg", keyboard_frame())
    (d / "photo.mp4").write_bytes(jpg.tobytes())
    return d / "photo.mp4"


def _short_video(d: Path) -> Path:
    return steady_video(d / "short.mp4", 0.6, keyboard_frame())


def _vfr_video(d: Path) -> Path:
    frame = keyboard_frame()
    gaps = [40, 120, 40, 80, 200, 40] * 4  # 25, 8.3, 12.5, 5 fps ... in one file
    pts = list(np.cumsum([0, *gaps]))
    return write_frames(d / "vfr.mp4", [frame] * len(pts), fps=FPS, pts_ms=[int(p) for p in pts])


def _uhd_video(d: Path) -> Path:
    return write_frames(d / "uhd.mp4", [keyboard_frame((3840, 2160))] * 2, fps=FPS)


def _over_uhd_video(d: Path) -> Path:
    return write_frames(d / "huge.mp4", [np.zeros((2160, 4096 + 64, 3), np.uint8)] * 1, fps=FPS)


def _no_keyboard(d: Path) -> Path:
    return steady_video(d / "scene.mp4", 1.0, noise_frame())


def _odd_path(d: Path) -> tuple[Path, Path]:
    sub = d / "Étude für Klavier — 練習曲 copy (1)"
    sub.mkdir(exist_ok=True)
    return _kb_video(sub, name="take one ü.mp4"), good_midi(sub / "mélodie ä.mid")


def _type0(d: Path) -> Path:
    msgs = note_track(PHRASE)
    return midi_file(d / "type0.mid", [msgs], midi_type=0)


def _type1(d: Path) -> Path:
    """Type 1: a tempo/conductor track, then the right and left hand on two tracks."""
    conductor = [mido.MetaMessage("set_tempo", tempo=500000, time=0), mido.MetaMessage("end_of_track", time=0)]
    right = note_track(PHRASE[2:])[1:]
    left = note_track([(48, 0.2, 1.0, 70), (43, 1.0, 1.6, 70)], channel=1)[1:]
    return midi_file(d / "type1.mid", [conductor, right, left], midi_type=1)


def _tempo_changes(d: Path) -> Path:
    """Four quarter notes at 60 bpm, then a switch to 240 bpm: onsets 0, 1, 2, 3, then 3.25 ..."""
    tpb = 480
    msgs = [mido.MetaMessage("set_tempo", tempo=1_000_000, time=0)]
    for i in range(4):
        msgs += [mido.Message("note_on", note=60 + i, velocity=80, time=0),
                 mido.Message("note_off", note=60 + i, velocity=0, time=tpb // 2),
                 mido.Message("note_on", note=0, velocity=0, time=tpb // 2)]  # velocity 0: a note-off
    msgs.append(mido.MetaMessage("set_tempo", tempo=250_000, time=0))
    for i in range(4):
        msgs += [mido.Message("note_on", note=70 + i, velocity=80, time=0),
                 mido.Message("note_off", note=70 + i, velocity=0, time=tpb)]
    msgs.append(mido.MetaMessage("end_of_track", time=0))
    return midi_file(d / "tempo.mid", [msgs], midi_type=0, ticks_per_beat=tpb)


TEMPO_ONSETS = [0.0, 1.0, 2.0, 3.0, 4.0, 4.25, 4.5, 4.75]


def _check_tempo(table, d: Path) -> None:
    onsets = sorted(round(v, 3) for v in table.column("onset_s").to_pylist())
    assert onsets == TEMPO_ONSETS, onsets


def _drums_only(d: Path) -> Path:
    return midi_file(d / "drums.mid", [note_track([(36, 0.1, 0.2, 100), (38, 0.5, 0.6, 100)], channel=9)])


def _pedal_only(d: Path) -> Path:
    msgs = [mido.Message("control_change", control=64, value=v, time=240) for v in (127, 0, 127, 0)]
    msgs += [mido.Message("program_change", program=0, time=0), mido.MetaMessage("end_of_track", time=0)]
    return midi_file(d / "pedal.mid", [msgs])


def _no_events(d: Path) -> Path:
    return midi_file(d / "silent.mid", [[mido.MetaMessage("end_of_track", time=0)]])


def _outside_range(d: Path) -> Path:
    return midi_file(d / "range.mid", [note_track([(5, 0.2, 0.6, 80), (60, 0.3, 0.7, 80), (120, 0.5, 0.9, 80),
                                                    (127, 1.0, 1.2, 80)])])


def _check_range(table, d: Path) -> None:
    rows = sorted(zip(table.column("pitch").to_pylist(), table.column("status").to_pylist()))
    assert [s for p, s in rows if p in (5, 120, 127)] == ["outside_keyboard"] * 3, rows


def _overlap(d: Path) -> Path:
    """Same pitch struck again before its note-off (a second note_on, then two note_offs)."""
    msgs = [mido.Message("note_on", note=60, velocity=80, time=0),
            mido.Message("note_on", note=60, velocity=90, time=240),
            mido.Message("note_off", note=60, velocity=0, time=240),
            mido.Message("note_off", note=60, velocity=0, time=240),
            mido.Message("note_on", note=64, velocity=70, time=0),
            mido.Message("note_off", note=64, velocity=0, time=240),
            mido.MetaMessage("end_of_track", time=0)]
    return midi_file(d / "overlap.mid", [msgs])


def _check_overlap(table, d: Path) -> None:
    pitches = table.column("pitch").to_pylist()
    assert pitches.count(60) == 2 and pitches.count(64) == 1, pitches
    assert all(e >= s for s, e in zip(table.column("onset_s").to_pylist(), table.column("offset_s").to_pylist()))


def _long_midi(d: Path) -> Path:
    """Five minutes of MIDI for a 2 s video: a note every 2 s."""
    notes = [(60 + (i % 12), 0.2 + 2.0 * i, 0.6 + 2.0 * i, 80) for i in range(150)]
    return midi_file(d / "long.mid", [note_track(notes)])


def _check_long(table, d: Path) -> None:
    st = dict(zip(table.column("onset_s").to_pylist(), table.column("status").to_pylist()))
    assert all(s == "outside_video" for t, s in st.items() if t > 2.0), st
    assert all(s != "outside_video" for t, s in st.items() if t < 1.0), st


def _truncated_midi(d: Path) -> Path:
    data = good_midi(d / "whole.mid").read_bytes()
    (d / "cut.mid").write_bytes(data[: len(data) // 2])
    return d / "cut.mid"


# ------------------------------------------------------------------ hostile files (issue 19)


def timed_video(path: Path, rate: int, pts: list[int], size: tuple[int, int] = (320, 180),
                fmt: str | None = None) -> Path:
    """Black H.264 frames at the given pts (time base 1/rate): a stream whose rate x duration claims far
    more frames than it holds (3 frames at 30000 fps, the last at 600 s: OpenCV counts 18 million)."""
    import av

    with av.open(str(path), "w", format=fmt) as out:
        s = out.add_stream("libx264", rate=rate)
        s.width, s.height, s.pix_fmt = size[0], size[1], "yuv420p"
        s.codec_context.time_base = Fraction(1, rate)
        for p in pts:
            frame = av.VideoFrame.from_ndarray(np.zeros((size[1], size[0], 3), np.uint8), format="bgr24")
            frame.pts, frame.time_base = p, Fraction(1, rate)
            for packet in s.encode(frame):
                out.mux(packet)
        for packet in s.encode():
            out.mux(packet)
    return path


def _frame_count_bomb(d: Path) -> Path:
    return timed_video(d / "bomb.mkv", 30000, [0, 1, 600 * 30000], fmt="matroska")


def _vfr_bomb(d: Path) -> Path:
    return timed_video(d / "vfr bomb.mkv", 1000, [0, 1, 3600 * 1000], fmt="matroska")


def faststart_video(path: Path, frames: list[np.ndarray], fps: int = FPS, gop: int = 5) -> Path:
    """H.264 MP4 with its index (``moov``) before the data, a keyframe every ``gop`` frames."""
    import av

    rng = np.random.default_rng(0)
    h, w = frames[0].shape[:2]
    with av.open(str(path), "w", options={"movflags": "faststart"}) as out:
        s = out.add_stream("libx264", rate=fps)
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        s.options = {"crf": "28", "preset": "ultrafast", "g": str(gop)}
        for img in frames:
            img = np.clip(img.astype(np.int16) + rng.integers(-8, 9, img.shape), 0, 255).astype(np.uint8)
            for packet in s.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                out.mux(packet)
        for packet in s.encode():
            out.mux(packet)
    return path


def _cut_faststart(d: Path) -> Path:
    """An MP4 whose index lists 30 frames, cut to 40 % of its bytes: a third of them decode."""
    whole = faststart_video(d / "whole fs.mp4", [keyboard_frame()] * 30).read_bytes()
    (d / "cut40.mp4").write_bytes(whole[: int(len(whole) * 0.4)])
    return d / "cut40.mp4"


def _cut_mkv(d: Path) -> Path:
    """A Matroska file (no frame count, only its duration: 3 s) cut to 40 % of its bytes."""
    import av

    rng = np.random.default_rng(0)
    with av.open(str(d / "whole.mkv"), "w") as out:
        s = out.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = SIZE[0], SIZE[1], "yuv420p"
        s.options = {"preset": "ultrafast", "g": "5"}
        for _ in range(30):
            img = np.clip(keyboard_frame().astype(np.int16) + rng.integers(-8, 9, (SIZE[1], SIZE[0], 3)), 0, 255)
            for packet in s.encode(av.VideoFrame.from_ndarray(img.astype(np.uint8), format="bgr24")):
                out.mux(packet)
        for packet in s.encode():
            out.mux(packet)
    whole = (d / "whole.mkv").read_bytes()
    (d / "cut40.mkv").write_bytes(whole[: int(len(whole) * 0.4)])
    return d / "cut40.mkv"


def set_display_rotation(path: Path, degrees_cw: int) -> Path:
    """Patch the MP4 track header's matrix so players turn the frames ``degrees_cw`` clockwise."""
    import struct

    u, w = 0x10000, 0x40000000
    matrix = {90: (0, u, 0, -u, 0, 0, 0, 0, w), 180: (-u, 0, 0, 0, -u, 0, 0, 0, w),
              270: (0, -u, 0, u, 0, 0, 0, 0, w)}[degrees_cw]
    data = bytearray(path.read_bytes())
    i = data.find(b"tkhd")
    at = i + 4 + 4 + (20 if data[i + 4] == 0 else 32) + 8 + 8
    data[at:at + 36] = struct.pack(">9i", *matrix)
    path.write_bytes(bytes(data))
    return path


def _rotated_video(d: Path) -> Path:
    """A phone-style MP4: the keyboard stored turned a quarter left, a display matrix turning it back."""
    frame = cv2.rotate(keyboard_frame(), cv2.ROTATE_90_COUNTERCLOCKWISE)
    return set_display_rotation(steady_video(d / "rotated.mp4", 2.0, frame), 90)


def _check_rotated(table, d: Path) -> None:
    from apfd.contract import read_video_meta

    meta = read_video_meta(d / "out" / "video.json") if (d / "out" / "video.json").exists() else None
    if meta is not None:
        assert (meta.width, meta.height) == SIZE, (meta.width, meta.height)
        xs = [x for x, _ in meta.keyboard.corners]
        ys = [y for _, y in meta.keyboard.corners]
        assert max(xs) - min(xs) > 4 * (max(ys) - min(ys)), meta.keyboard.corners  # landscape, as displayed


def _narrow_video(d: Path) -> Path:
    return steady_video(d / "narrow.mp4", 1.0, np.full((32, 1024, 3), 128, np.uint8))


def _size_change(d: Path) -> Path:
    """An MPEG-TS of 320x180 frames that goes on at 640x360 (two streams' bytes, one after the other)."""
    import av

    def ts(path: Path, size: tuple[int, int]) -> bytes:
        frame = keyboard_frame(size)
        with av.open(str(path), "w", format="mpegts") as out:
            s = out.add_stream("libx264", rate=FPS)
            s.width, s.height, s.pix_fmt = size[0], size[1], "yuv420p"
            s.options = {"preset": "ultrafast"}
            for _ in range(10):
                for packet in s.encode(av.VideoFrame.from_ndarray(frame, format="bgr24")):
                    out.mux(packet)
            for packet in s.encode():
                out.mux(packet)
        return path.read_bytes()

    data = ts(d / "a.ts", (640, 360)) + ts(d / "b.ts", (1280, 720))
    (d / "grows.ts").write_bytes(data)
    return d / "grows.ts"


def _slowest_tempo(d: Path) -> Path:
    """The slowest tempo MIDI allows (16.8 s a beat) and a long rest: a second note at 87 hours."""
    msgs = [mido.MetaMessage("set_tempo", tempo=16_777_215, time=0),
            mido.Message("note_on", note=60, velocity=80, time=0), mido.Message("note_off", note=60, time=480),
            mido.Message("note_on", note=62, velocity=80, time=9_000_000), mido.Message("note_off", note=62, time=480),
            mido.MetaMessage("end_of_track", time=0)]
    return midi_file(d / "slow.mid", [msgs])


NOT_OK = frozenset({"no_hand", "outside_keyboard", "outside_video"})
ALL = frozenset({"ok", *NOT_OK})
G = _with_good_midi

CASES: list[Case] = [
    # --- videos
    Case("video missing", lambda d: (d / "missing.mp4", good_midi(d / "ok.mid")), "error", "video not found",
         build=True),
    Case("video empty", G(_bytes("empty.mp4", b"")), "error", "video is empty"),
    Case("video is a folder", lambda d: ((d / "folder.mp4").mkdir(exist_ok=True) or d / "folder.mp4",
                                         good_midi(d / "ok.mid")), "error", "video is not a file", cli=True),
    Case("video truncated", G(_truncated_video), "error", "video", build=True),
    Case("video random bytes", G(_bytes("random.mp4", np.random.default_rng(3).bytes(50_000))), "error",
         "unreadable video", build=True),
    Case("still PNG renamed .mp4", G(_still_image), "error", "still image", build=True),
    Case("still JPEG renamed .mp4", G(_jpeg_still), "error", "still image"),
    Case("zero-frame video (AVI, 1 stream, 0 frames)", G(lambda d: zero_frame_video(d / "zero.avi")), "error",
         "video has no decodable frames", cli=True, build=True),
    Case("MP4 without any stream", G(lambda d: trackless_mp4(d / "trackless.mp4")), "error", "no video stream"),
    Case("video under 1 s", G(_short_video), "processed", statuses=frozenset({"no_hand", "outside_video"}),
         must=frozenset({"outside_video"}), n_notes=4),
    Case("variable frame rate", G(_vfr_video), "processed", statuses=frozenset({"no_hand", "outside_video"}),
         must=frozenset({"no_hand"}), n_notes=4),
    Case("4K UHD frames (3840x2160)", G(_uhd_video), "processed", statuses=frozenset({"no_hand", "outside_video"}),
         n_notes=4),
    Case("frames over 4K (4160x2160)", G(_over_uhd_video), "error", "over the limit of 8294400 pixels"),
    Case("scene without a keyboard", G(_no_keyboard), "error", "no keyboard found", build=True),
    Case("keyboard without hands", lambda d: (_kb_video(d), good_midi(d / "ok.mid")), "processed",
         statuses=frozenset({"no_hand", "outside_video"}), must=frozenset({"no_hand"}), n_notes=4),
    # no hand to tell the offset or whether the MIDI belongs to the video (issue 31)
    Case("keyboard without hands, offset searched", lambda d: (_kb_video(d), good_midi(d / "ok.mid")), "error",
         "the MIDI does not match the video", offset=None, cli=True, build=True),
    Case("paths with spaces and non-ASCII", _odd_path, "processed", statuses=frozenset({"no_hand"}), n_notes=4,
         cli=True),
    # --- MIDI
    Case("MIDI missing", lambda d: (_kb_video(d), d / "missing.mid"), "error", "MIDI file not found"),
    Case("MIDI empty (0 bytes)", _with_kb_video(_bytes("empty.mid", b"")), "error", "MIDI file is empty"),
    Case("MIDI not MIDI (text)", _with_kb_video(_bytes("text.mid", b"MThd? no: just some text\n" * 20)), "error",
         "not a readable MIDI file", build=True),
    Case("MIDI random bytes", _with_kb_video(_bytes("random.mid", np.random.default_rng(4).bytes(3000))), "error",
         "not a readable MIDI file"),
    Case("MIDI truncated", _with_kb_video(_truncated_midi), "error", "MIDI file", cli=True),
    Case("MIDI without events", _with_kb_video(_no_events), "error", "no (non-drum) notes"),
    Case("MIDI drums only", _with_kb_video(_drums_only), "error", "no (non-drum) notes", build=True),
    Case("MIDI pedal events only", _with_kb_video(_pedal_only), "error", "no (non-drum) notes", cli=True),
    Case("MIDI pitches outside 21-108", _with_kb_video(_outside_range), "processed",
         statuses=frozenset({"no_hand", "outside_keyboard"}), must=frozenset({"outside_keyboard"}), n_notes=4,
         check=_check_range),
    Case("MIDI overlapping notes, same pitch", _with_kb_video(_overlap), "processed",
         statuses=frozenset({"no_hand"}), n_notes=3, check=_check_overlap),
    Case("MIDI minutes longer than the video", _with_kb_video(_long_midi), "processed",
         statuses=frozenset({"no_hand", "outside_video"}), must=frozenset({"outside_video"}), n_notes=150,
         check=_check_long),
    Case("MIDI type 0", _with_kb_video(_type0), "processed", statuses=frozenset({"no_hand"}), n_notes=4),
    Case("MIDI type 1 (3 tracks)", _with_kb_video(_type1), "processed", statuses=frozenset({"no_hand"}), n_notes=4),
    Case("MIDI tempo changes", _with_kb_video(_tempo_changes), "processed",
         statuses=frozenset({"no_hand", "outside_video"}), n_notes=8, check=_check_tempo),
    # --- hostile files (issue 19): costs bounded by what is there, videos not what they seem
    Case("frame-count bomb (3 frames, 30000 fps claimed over 600 s, MKV)", G(_frame_count_bomb), "error",
         "frame times do not match its frame rate", cli=True, build=True),
    Case("VFR bomb (1000 fps claimed, last frame at 1 h, MKV)", G(_vfr_bomb), "error",
         "frame times do not match its frame rate"),
    Case("MP4 cut to 40 % (index first)", G(_cut_faststart), "error", "video is truncated", cli=True, build=True),
    Case("MKV cut to 40 %", G(_cut_mkv), "error", "video is truncated: its frames end at"),
    Case("rotated 90 degrees (display matrix)", G(_rotated_video), "processed",
         statuses=frozenset({"no_hand", "outside_video"}), must=frozenset({"no_hand"}), n_notes=4,
         check=_check_rotated),
    Case("frames 1024x32 (aspect 32:1)", G(_narrow_video), "error", "not a picture of a keyboard or hands"),
    Case("frame size changes midway (MPEG-TS)", G(_size_change), "error", "changes its frame size midway"),
    Case("offset nan", G(lambda d: _kb_video(d)), "error", "offset must be a finite number", offset=float("nan")),
    Case("offset 1e9 s", G(lambda d: _kb_video(d)), "error", "offset must be a finite number", offset=1e9),
    Case("MIDI notes at 87 hours (slowest tempo)", _with_kb_video(_slowest_tempo), "error",
         "over the limit of 86400 s", build=True),
]
