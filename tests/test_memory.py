"""The heap gives frame-sized buffers back (``apfd.memory``): a freed frame does not stay in the
process's resident set behind a small allocation made after it, as it did in Für Elise's survey."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import ctypes, sys
    import numpy as np
    libc = ctypes.CDLL("libc.so.6")
    libc.malloc.restype = ctypes.c_void_p
    if sys.argv[1] == "fixed":
        from apfd.memory import map_large_buffers
        assert map_large_buffers()
    def rss():
        return int(open("/proc/self/status").read().split("VmRSS:")[1].split()[0]) // 1024
    frame = 6 * 2**20  # a 1080p BGR frame
    a = np.ones(2 * frame, np.uint8)
    del a  # glibc's dynamic threshold rises past a frame: later frames would come from the heap
    base = rss()
    frames, pins = [], []
    for _ in range(40):
        frames.append(np.ones(frame, np.uint8))
        pins.append(libc.malloc(4000))  # a small allocation above each frame on the heap
    del frames
    print(rss() - base)
""")


def _kept_mb(mode: str) -> int:
    r = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return int(r.stdout.strip())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator (Linux)")
def test_freed_frames_leave_the_resident_set():
    assert _kept_mb("default") > 150  # the failure this guards against: 240 MB kept on this machine
    assert _kept_mb("fixed") < 20
