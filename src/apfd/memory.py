"""Keep a long extraction's memory to what it holds (issue 35: a whole extract within 500 MB).

glibc serves a large allocation (a decoded 1080p frame is 6 MB, a model batch a few) with its own
mapping and gives it back on free, but after the first such free it raises that threshold up to
32 MB, so later frames come from the heap, whose freed space the process keeps: Für Elise's
1080p survey grew the resident set by ~270 MB that `malloc_trim` could have returned. Fixing the
threshold at 1 MiB keeps every frame-sized buffer mapped (peak of a whole Für Elise extract 547 ->
455 MB, docs/speed.md).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

M_MMAP_THRESHOLD = -3  # mallopt's parameter number (malloc.h)
MMAP_THRESHOLD = 1 << 20


@functools.lru_cache(maxsize=1)
def map_large_buffers(threshold: int = MMAP_THRESHOLD) -> bool:
    """Set glibc's fixed mmap threshold for this process (once); False where there is no glibc."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        return bool(libc.mallopt(M_MMAP_THRESHOLD, threshold))
    except (OSError, AttributeError):  # not glibc (musl, macOS): its allocator is left as it is
        return False
