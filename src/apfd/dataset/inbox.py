"""The inbox: a folder where dropping ``NAME.mp4`` + ``NAME.mid`` registers the video ``NAME``.

A file without its partner *waits*: a video for its MIDI (:func:`midi_for`, the one rule of what a
video needs before it is extracted) unless its sound can be transcribed (``APFD_TRANSCRIBE``: the
video alone is then an entry), a MIDI for its video. Each build or refresh lists the waiting
files with how long they have waited (since the file arrived: its last change); one that waits
longer than ``APFD_INBOX_MAX_WAIT_S`` (default 6 h) becomes a ``failed`` row of the dataset with the
reason, once (the row keeps its key while the file stays as it is, so later refreshes commit
nothing new), and a complete pair later replaces that row with the video's notes.
"""

from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from apfd.dataset.catalog import MIDI_SUFFIXES, VIDEO_SUFFIXES, CatalogEntry
from apfd.paths import inside
from apfd.pipeline.params import is_safe_id

log = logging.getLogger("apfd")


@dataclass(frozen=True)
class Waiting:
    """An inbox file that waits for its partner: ``wants`` names what is missing."""

    file: Path
    wants: str  # "s.mid" (a video waits for its MIDI) or "s.mp4 (or .mov, ...)" (a MIDI for its video)
    waited_s: float
    arrived_ns: int
    size: int

    @property
    def video_id(self) -> str:
        return self.file.stem

    def key(self) -> str:
        """The failed row's ``extract_key``: the same while the file stays as it is (no new version per refresh)."""
        return "inbox-waiting-" + hashlib.sha256(f"{self.file.name}\0{self.size}\0{self.arrived_ns}".encode()).hexdigest()


@dataclass
class InboxState:
    entries: list[CatalogEntry] = field(default_factory=list)  # complete pairs, ready to extract
    waiting: list[Waiting] = field(default_factory=list)  # within the allowed wait
    expired: list[Waiting] = field(default_factory=list)  # waited longer: failed rows


def midi_for(video: Path) -> Path | None:
    """The MIDI a video waits for: ``NAME.mid`` (or ``.midi``) beside it; None while there is none."""
    return next((video.with_suffix(s) for s in MIDI_SUFFIXES if video.with_suffix(s).is_file()), None)


def human_age(seconds: float) -> str:
    """``45 s``, ``12 min``, ``3.5 h``, ``2.0 days``."""
    if seconds < 90:
        return f"{max(seconds, 0):.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _arrival(path: Path) -> tuple[int, int]:
    """(when the file arrived, ns; its size): its last change (a copy, a move or a write, whichever is last)."""
    st = path.stat()
    return max(st.st_mtime_ns, st.st_ctime_ns), st.st_size


def to_transcribe(video: Path, inbox: Path) -> CatalogEntry | None:
    """The entry of an inbox video without MIDI whose sound can be transcribed (None: it has none)."""
    from apfd.transcribe.audio import has_sound

    if not is_safe_id(video.stem) or not inside(video, [inbox]) or not has_sound(video):
        return None
    return CatalogEntry(video_id=video.stem, video=str(video.resolve()), title=video.stem)


def transcribing(transcribe: bool | None) -> bool:
    """``transcribe`` as given, else the setting (``APFD_TRANSCRIBE``: on where the model is installed)."""
    if transcribe is not None:
        return transcribe
    from apfd.transcribe.model import transcription_on

    return transcription_on()


def read_inbox(inbox: Path, max_wait_s: float, now: float | None = None,
               transcribe: bool | None = None) -> InboxState:
    """The inbox's complete pairs (with ``transcribe``, videos with sound and no MIDI too) and its
    waiting files (no logging: :func:`scan_inbox` says them)."""
    inbox = Path(inbox)
    transcribe = transcribing(transcribe)
    state = InboxState()
    if not inbox.is_dir():
        return state
    now = time.time() if now is None else now
    files = sorted(p for p in inbox.iterdir() if p.is_file())
    by_name: dict[str, list[Path]] = {}
    for p in files:
        if p.suffix.lower() in VIDEO_SUFFIXES:
            by_name.setdefault(p.stem, []).append(p)

    def wait(path: Path, wants: str) -> None:
        if not is_safe_id(path.stem) or not inside(path, [inbox]):
            return
        arrived, size = _arrival(path)
        w = Waiting(path, wants, now - arrived / 1e9, arrived, size)
        (state.expired if w.waited_s > max_wait_s else state.waiting).append(w)

    for name, videos in by_name.items():
        if len(videos) > 1:  # dup.mp4 + dup.mov: which one the MIDI belongs to is unknown
            log.warning("inbox: %s has %d videos (%s): none taken until one is left", name, len(videos),
                        ", ".join(v.name for v in videos))
            continue
        video = videos[0]
        midi = midi_for(video)
        if midi is None and transcribe and (entry := to_transcribe(video, inbox)) is not None:
            state.entries.append(entry)
            continue
        if midi is None:
            wait(video, f"{video.stem}.mid")
            continue
        if not is_safe_id(video.stem) or not inside(video, [inbox]) or not inside(midi, [inbox]):
            continue
        state.entries.append(CatalogEntry(video_id=video.stem, video=str(video.resolve()), midi=str(midi.resolve()),
                                          title=video.stem))
    for p in files:
        if p.suffix.lower() in MIDI_SUFFIXES and p.stem not in by_name:
            wait(p, f"{p.stem}.mp4 (or {', '.join(VIDEO_SUFFIXES[1:])})")
    return state


def max_wait_s() -> float:
    from apfd.config import settings

    return settings().inbox_max_wait_s


def scan_inbox(inbox: Path, now: float | None = None, transcribe: bool | None = None) -> list[CatalogEntry]:
    """Entries for every ``NAME.<video>`` with a ``NAME.mid`` beside it (and, transcribing, every video
    with sound); every waiting file said (how long, and how long it may), never skipped in silence; a
    name with two videos is taken by neither."""
    limit = max_wait_s()
    state = read_inbox(inbox, limit, now, transcribe)
    for w in state.waiting:
        what = "MIDI" if w.file.suffix.lower() in VIDEO_SUFFIXES else "video"
        log.warning("inbox: %s has no %s beside it: it waits for its %s (%s so far; after %s "
                    "(APFD_INBOX_MAX_WAIT_S) it is a failed row)", w.file.name, w.wants, what,
                    human_age(w.waited_s), human_age(limit))
    for w in state.expired:
        log.warning("inbox: %s", expired_reason(w, limit))
    return state.entries


def expired_reason(w: Waiting, limit: float) -> str:
    return (f"{w.file.name} waited longer than {human_age(limit)} (APFD_INBOX_MAX_WAIT_S) for {w.wants}: "
            f"add it to the inbox, or take {w.file.name} out")


def inbox_failures(inbox: Path | None, held: dict[str, tuple[str, str]], listed: set[str],
                   now: float | None = None) -> list[dict]:
    """The ``failed`` rows of the inbox files that waited too long and that the dataset does not hold
    yet as such: none for a video of the catalog (``listed``) or one the dataset holds ``ok``."""
    from apfd.dataset import tables as ds

    if inbox is None:
        return []
    limit = max_wait_s()
    rows = []
    for w in read_inbox(Path(inbox), limit, now).expired:
        have = held.get(w.video_id)
        if w.video_id in listed or (have and have[1] == "ok") or have == (w.key(), "failed"):
            continue
        rows.append(ds.video_row(None, video_id=w.video_id, extract_key=w.key(), video_sha256=None, midi_sha256=None,
                                 reason="inbox: " + expired_reason(w, limit), catalog={"title": w.video_id}))
    return rows
