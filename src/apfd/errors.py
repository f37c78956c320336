"""User-facing errors: each one is printed as a single line by the CLI."""


class ApfdError(Exception):
    """An expected failure caused by the input (bad file, no keyboard, ...).

    The message must be one line that names the reason; the CLI prints it to
    stderr and exits non-zero, the build flow records it as ``status='failed'``.
    """

    exit_code = 2


class InputError(ApfdError):
    """A missing, unreadable or malformed input file."""


class NoKeyboardError(ApfdError):
    """No keyboard could be found in the sampled frames."""


class ModelError(ApfdError):
    """An ONNX model is missing or does not match its pinned sha256."""


class ConfigError(ApfdError):
    """An ``APFD_*`` setting has a bad value."""


class UnpairedMidiError(ApfdError):
    """The MIDI does not match the video (``apfd.pairing``) or its offset is ambiguous."""
