"""Where a build's videos come from: a catalog file and an inbox folder, validated entry by entry.

``catalog.yaml``::

    videos:
      - {video_id: bach-prelude, video: videos/bach.mp4, midi: videos/bach.mid,
         title: Prelude in C, composer: J.S. Bach, licence: CC0}
      - {video_id: yt-123, video: "https://www.youtube.com/watch?v=...", midi: midi/yt-123.mid}

An entry without ``midi`` gets its notes from a transcription of its sound (``audio``, else the
video's own track) when transcription is on (``APFD_TRANSCRIBE``; on by default where the model is
installed); otherwise the build records it as failed, with the reason.

``video``/``midi``/``audio`` are paths (relative to the catalog's folder) or URLs
(https, http, file). Values are normalised before any check (scheme in any letter case,
``file:`` in every spelling, percent-encoding decoded); every local path, a ``file:`` URL's
included, must resolve, symlinks followed, inside an allowed root (the catalog's folder, the
inbox, ``APFD_ALLOWED_ROOTS``), and is checked again when the build reads it. The inbox
(``apfd.dataset.inbox``) is a folder where dropping ``NAME.mp4`` + ``NAME.mid`` registers the video ``NAME``.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from apfd.errors import InputError
from apfd.pipeline.params import is_safe_id
from apfd.dataset.fetch import check_url, file_url_path, is_file_url, is_url
from apfd.paths import inside

VIDEO_SUFFIXES = (".mp4", ".mov", ".mkv", ".webm", ".avi", ".m4v")
MIDI_SUFFIXES = (".mid", ".midi")
MAX_ENTRIES = 100_000


class CatalogEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    video_id: str
    video: str = Field(max_length=4096)
    #: absent: the notes are transcribed from the sound (``APFD_TRANSCRIBE``; ``apfd.transcribe``)
    midi: str | None = Field(default=None, max_length=4096)
    audio: str | None = Field(default=None, max_length=4096)
    offset: float | None = Field(default=None, ge=-3600, le=3600,
                                 description="known MIDI-to-video offset (s); skips alignment")
    title: str | None = Field(default=None, max_length=500)
    composer: str | None = Field(default=None, max_length=500)
    piece: str | None = Field(default=None, max_length=500)
    performer: str | None = Field(default=None, max_length=500)
    source_url: str | None = Field(default=None, max_length=4096)
    licence: str | None = Field(default=None, max_length=200)

    @field_validator("video_id")
    @classmethod
    def _safe_id(cls, v: str) -> str:
        if not is_safe_id(v):
            raise ValueError("video_id must be 1-128 of A-Z a-z 0-9 . _ -")
        return v

    @field_validator("video", "midi", "audio", "source_url")
    @classmethod
    def _location(cls, v: str | None) -> str | None:
        if v is None:
            return v
        if not v.strip() or "\x00" in v:
            raise ValueError("empty or contains NUL")
        if is_url(v):
            try:
                return check_url(v)  # normalised: lower-case scheme and host
            except InputError as exc:
                raise ValueError(str(exc)) from None
        return v

    def locations(self) -> dict[str, str]:
        return {k: v for k, v in (("video", self.video), ("midi", self.midi), ("audio", self.audio)) if v}


class Catalog(BaseModel):
    model_config = ConfigDict(extra="forbid")
    videos: list[CatalogEntry] = Field(default_factory=list, max_length=MAX_ENTRIES)


def resolve_local(value: str, base: Path, roots: list[Path]) -> Path:
    """A catalog path (or ``file:`` URL, any spelling) as an absolute path inside an allowed root, or InputError."""
    p = file_url_path(value) if is_file_url(value) else Path(value)
    p = p if p.is_absolute() else base / p
    if not inside(p, roots):
        raise InputError(f"path outside the allowed folders: {value}")
    return p.resolve()


def allowed_roots(catalog: Path | None, inbox: Path | None) -> list[Path]:
    """The folders a build's local inputs may be in: the catalog's, the inbox, ``APFD_ALLOWED_ROOTS``."""
    from apfd.config import settings

    roots = [Path(catalog).resolve().parent] if catalog else []
    return [*roots, *([Path(inbox)] if inbox else []), *settings().allowed_roots]


MAX_CATALOG_BYTES = 16 * 2**20
MAX_YAML_DEPTH = 32  # a catalog nests 3 deep; PyYAML builds nested values recursively


def check_yaml_cost(text: str, path: Path) -> None:
    """Refuse a catalog past a size or nesting limit before it is built (PyYAML's parser walks its
    events without recursion; its composer, which ``safe_load`` runs, recurses once per level)."""
    if len(text) > MAX_CATALOG_BYTES:
        raise InputError(f"catalog is over {MAX_CATALOG_BYTES // 2**20} MB: {path}")
    depth = 0
    for event in yaml.parse(text):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise InputError(f"catalog nests over {MAX_YAML_DEPTH} levels deep: {path}")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1


def load_catalog(path: Path, roots: list[Path] | None = None) -> list[CatalogEntry]:
    """Read and validate a catalog; local paths become absolute and are checked against roots."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"catalog not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
        check_yaml_cost(text, path)
        raw = yaml.safe_load(text)
        catalog = Catalog.model_validate(raw if raw is not None else {})
    except yaml.YAMLError as exc:
        raise InputError(f"catalog is not valid YAML: {path} ({type(exc).__name__})") from None
    except UnicodeDecodeError:
        raise InputError(f"catalog is not UTF-8 text: {path}") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise InputError(f"invalid catalog {path}: {where}: {first['msg']}".replace("\n", " ")) from None
    ids = [e.video_id for e in catalog.videos]
    if len(ids) != len(set(ids)):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise InputError(f"invalid catalog {path}: duplicate video_id {dup!r}")
    from apfd.config import settings

    base = path.resolve().parent
    allowed = [base, *(roots or []), *settings().allowed_roots]
    out = []
    for e in catalog.videos:
        try:
            updates = {k: str(resolve_local(v, base, allowed)) for k, v in e.locations().items()
                       if not is_url(v) or is_file_url(v)}
        except InputError as exc:
            raise InputError(f"invalid catalog {path}: video {e.video_id}: {exc} (allowed: the catalog's folder, "
                             "the inbox and APFD_ALLOWED_ROOTS, a JSON list of folders)") from None
        out.append(e.model_copy(update=updates))
    return out


def merge_sources(catalog: list[CatalogEntry], inbox: list[CatalogEntry]) -> list[CatalogEntry]:
    """Catalog entries first; an inbox file whose id the catalog already has is ignored."""
    ids = {e.video_id for e in catalog}
    return [*catalog, *(e for e in inbox if e.video_id not in ids)]
