"""APFD: piano fingering extracted from performance videos.

The package holds the pure domain logic (keyboard, hands, MIDI, alignment,
finger assignment, dataset writing). Prefect orchestration lives in the
top-level ``tasks`` and ``flows`` packages and only wraps these functions.
"""

__version__ = "0.1.0"
