"""Fetching catalog URLs: YouTube (and other sites) through yt-dlp as a library, plain
files through ``file://``. Nothing is ever passed to a shell.

Offline (as on the build machines, which reach only package registries), a fetch
fails with one clear line instead of a stack of socket errors.
"""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote, urlparse, urlunparse

from apfd.contract import atomic_write_bytes
from apfd.errors import InputError
from apfd.paths import inside

ALLOWED_SCHEMES = ("https", "http", "file")


#: ``scheme:`` at the start of a value (RFC 3986: a letter, then letters, digits, + - .)
_SCHEME = re.compile(r"^\s*([A-Za-z][A-Za-z0-9+.-]*):")



def _scheme(value: str) -> str | None:
    m = _SCHEME.match(value)
    return m.group(1).lower() if m else None


def is_url(value: str) -> bool:
    """A URL is ``scheme://...`` in any letter case, or ``file:`` in any spelling (``file:x``,
    ``FILE:/x``, ``File:///x``); anything else is a path."""
    scheme = _scheme(value)
    return scheme is not None and (scheme == "file" or "://" in value)


def is_file_url(value: str) -> bool:
    return _scheme(value) == "file"


def normalise_url(url: str) -> str:
    """The URL as every check sees it: surrounding blanks dropped, scheme and host lower-cased."""
    url = url.strip()
    parsed = urlparse(url)
    return urlunparse(parsed._replace(scheme=parsed.scheme.lower(), netloc=parsed.netloc.lower()))


def check_url(url: str) -> str:
    """The normalised URL, or InputError when its scheme is not allowed or it has no host."""
    if any(ord(c) < 32 for c in url):
        raise InputError(f"URL contains control characters: {url!r}")
    url = normalise_url(url)
    scheme = urlparse(url).scheme
    if scheme not in ALLOWED_SCHEMES:
        raise InputError(f"URL scheme {scheme or '(none)'!r} not allowed (allowed: {', '.join(ALLOWED_SCHEMES)}): {url}")
    if scheme != "file" and not urlparse(url).hostname:
        raise InputError(f"URL has no host: {url}")
    return url


def file_url_path(url: str) -> Path:
    """The local path of a ``file:`` URL in any spelling, percent-decoded (``%2e%2e`` is ``..``:
    the caller resolves and checks the result, never the text)."""
    parsed = urlparse(normalise_url(url))
    if parsed.scheme != "file":
        raise InputError(f"not a file URL: {url}")
    if parsed.netloc not in ("", "localhost"):
        raise InputError(f"file URL must be local: {url}")
    path = unquote(parsed.path)
    if not path or "\x00" in path:
        raise InputError(f"file URL has no path: {url}")
    return Path(path)


class _QuietLogger:
    """yt-dlp prints errors itself even when quiet; ours become one InputError line."""

    def debug(self, msg: str) -> None: ...

    def info(self, msg: str) -> None: ...

    def warning(self, msg: str) -> None: ...

    def error(self, msg: str) -> None: ...


class Downloader:
    """Fetches one URL into a folder; subclass or replace ``_download`` to change transport."""

    def __init__(self, dest_dir: Path, roots: list[Path] | None = None):
        self.dest_dir = Path(dest_dir)
        self.roots = roots  # folders a file: URL may point into (None: not checked here)

    def fetch(self, url: str, name: str) -> Path:
        """Download ``url`` as ``dest_dir/name.*`` (reused while it came from the same URL); return its path.

        ``dest_dir/name.url`` records the URL a download came from: when the catalog's URL changes,
        the old download is dropped and the new URL fetched (a changed URL is a changed input).
        """
        url = check_url(url)
        self.dest_dir.mkdir(parents=True, exist_ok=True)
        record = self.dest_dir / f"{name}.url"
        existing = sorted(p for p in self.dest_dir.glob(f"{name}.*") if p != record)
        done = [p for p in existing if not p.name.endswith((".part", ".tmp", ".ytdl"))]
        same_source = record.is_file() and record.read_text(encoding="utf-8", errors="replace") == url
        if done and same_source and self._inside_dest(done[0]):
            return done[0]
        for p in existing:  # another URL's download, or a leftover: never reused
            p.unlink(missing_ok=True)
        record.unlink(missing_ok=True)
        if urlparse(url).scheme == "file":
            src = file_url_path(url)
            if self.roots is not None:
                if not inside(src, self.roots):
                    raise InputError(f"path outside the allowed folders: {url}")
            if not src.is_file():
                raise InputError(f"file URL not found: {url}")
            out = self.dest_dir / f"{name}{src.suffix}"
            atomic_write_bytes(out, src.read_bytes())
        else:
            out = self._download(url, name)
        if not self._inside_dest(out):
            out.unlink(missing_ok=True)
            raise InputError(f"download of {url} landed outside {self.dest_dir}")
        atomic_write_bytes(record, url.encode())
        return out

    def _inside_dest(self, path: Path) -> bool:
        """A download is a plain file inside ``dest_dir`` (no symlink planted there)."""
        return not path.is_symlink() and path.resolve().parent == self.dest_dir.resolve() and path.is_file()

    def _download(self, url: str, name: str) -> Path:
        import yt_dlp

        options = {
            "outtmpl": str(self.dest_dir / f"{name}.%(ext)s"),
            "format": "mp4/bestvideo[ext=mp4]+bestaudio/best",
            "quiet": True,
            "no_warnings": True,
            "noprogress": True,
            "socket_timeout": 20,
            "retries": 2,
            "logger": _QuietLogger(),
        }
        try:
            with yt_dlp.YoutubeDL(options) as ydl:
                info = ydl.extract_info(url, download=True)
                path = Path(ydl.prepare_filename(info))
        except Exception as exc:  # yt-dlp wraps network failures in DownloadError
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            if any(k in text.lower() for k in ("resolve", "network", "connection", "timed out", "unreachable")):
                raise InputError(f"cannot download {url}: network unreachable") from None
            raise InputError(f"cannot download {url}: {text[:200]}") from None
        if not path.is_file():
            raise InputError(f"download of {url} produced no file")
        return path

