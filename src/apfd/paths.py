"""The one path policy: how every path handed to apfd is read, whoever hands it (a command-line
option, a setting, a deployment's parameter, a catalog entry, an inbox file).

- :func:`expand`: an empty value or one with a NUL is refused (an empty path meant the working
  folder itself), ``~`` and ``~user`` are expanded (deltalake would expand them on its own, the lock
  file and the printed path would not), a ``~user`` of nobody on this machine is refused;
- :func:`inside`: whether a path, symlinks resolved, lies in one of some folders;
- :func:`check_inside`: the path resolved when it does, else one ``InputError`` line that names the
  setting that would allow it.
"""

from __future__ import annotations

from pathlib import Path

from apfd.errors import InputError


def expand(value: str | Path) -> Path:
    """``value`` as a path, ``~`` expanded; ValueError (its reason) for an empty value, a NUL or a
    home folder of no user here."""
    text = str(value)
    if not text.strip():
        raise ValueError("must not be empty (unset it for the default)")
    if "\x00" in text:
        raise ValueError("contains a NUL character")
    try:
        return Path(text).expanduser()
    except RuntimeError:  # ~name of no user on this machine
        raise ValueError(f"{text.split('/')[0]!r} is no user's home folder here") from None


def inside(path: str | Path, roots: list[Path]) -> bool:
    """Whether ``path``, symlinks resolved, lies in one of ``roots``."""
    try:
        real = Path(path).resolve()
        return any(real.is_relative_to(Path(r).resolve()) for r in roots)
    except (OSError, RuntimeError, ValueError):  # a symlink loop, an undecodable name: not inside
        return False


def check_inside(path: str | Path, roots: list[Path]) -> Path:
    """``path`` resolved, when it lies inside ``roots`` (checked again when a build reads it: a
    symlink swapped after the catalog was loaded does not get out); else InputError."""
    if not inside(path, roots):
        raise InputError(f"path outside the allowed folders: {path} (APFD_ALLOWED_ROOTS adds folders)")
    return Path(path).resolve()
