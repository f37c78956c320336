"""Synthetic piano performances with known fingering: the built-in sample and test data."""

from apfd.synth.render import RenderOptions
from apfd.synth.sample import render_sample

__all__ = ["RenderOptions", "render_sample"]
