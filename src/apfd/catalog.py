"""The catalog of videos a build processes (YAML), validated entry by entry."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from apfd.errors import InputError
from apfd.extract import VIDEO_ID


class CatalogEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    video_id: str
    video: Path
    midi: Path
    audio: Path | None = None
    offset: float | None = Field(default=None, description="known MIDI-to-video offset (s); skips alignment")
    title: str | None = None
    composer: str | None = None
    piece: str | None = None
    performer: str | None = None
    source_url: str | None = None
    licence: str | None = None

    @field_validator("video_id")
    @classmethod
    def _safe_id(cls, v: str) -> str:
        if not VIDEO_ID.match(v) or v in (".", ".."):
            raise ValueError("video_id must be 1-128 of A-Z a-z 0-9 . _ -")
        return v


class Catalog(BaseModel):
    model_config = ConfigDict(extra="forbid")
    videos: list[CatalogEntry]


def load_catalog(path: Path) -> list[CatalogEntry]:
    """Read a catalog; relative paths are resolved against the catalog's folder."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"catalog not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text())
        catalog = Catalog.model_validate(raw)
    except yaml.YAMLError as exc:
        raise InputError(f"catalog is not valid YAML: {path} ({type(exc).__name__})") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise InputError(f"invalid catalog {path}: {where}: {first['msg']}") from None
    ids = [e.video_id for e in catalog.videos]
    if len(ids) != len(set(ids)):
        raise InputError(f"invalid catalog {path}: duplicate video_id")
    base = path.resolve().parent
    for e in catalog.videos:
        for name in ("video", "midi", "audio"):
            p = getattr(e, name)
            if p is not None and not p.is_absolute():
                setattr(e, name, base / p)
    return catalog.videos
