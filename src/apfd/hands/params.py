"""The tracker's knobs (:class:`TrackerParams`), in frame units; measured effects: docs/speed.md."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace

from apfd.hands.detect import KEYBOARD_TILE_SIDES, TilePlan

#: the survey's palm tiles: the middle keyboard tile size alone (22 white keys, ~3 hands)
SURVEY_TILE_SIDES = (KEYBOARD_TILE_SIDES[1],)


@dataclass
class TrackerParams:
    """Knobs of the tracker (frame units)."""

    #: a palm search every this many frames even while both hands are tracked and clear
    #: (None: never, as MediaPipe's tracking graph; each search runs the palm model on every
    #: tile)
    redetect_every: int | None = None
    retry_every: int = 2  # first palm search period while fewer than two hands are tracked ...
    retry_max: int = 4  # ... doubling after each search that finds nothing, up to this
    fade_presence: float = 0.8  # a tracked hand below this triggers a palm search, backing
    # off up to fade_retry_max: a fading hand is still tracked, and a search skips palms
    # inside tracked hands, so repeated searches rarely add anything
    fade_retry_max: int = 250
    vote_decay: float = 0.97
    same_hand_iou: float = 0.3
    slot_memory: int = 50  # frames a lost slot's last position still counts
    fps: float = 25.0
    #: the tracker runs on every anchor_every-th frame; a frame between gets the landmark
    #: model only where a hand's wrist or a fingertip moved more than fill_motion white-key
    #: widths across the gap, or a hand came, went or changed track (bisecting the gap)
    anchor_every: int = 3
    fill_motion: float = 0.25
    #: while no hand needed a look in the last gap, the next one doubles, up to stretch x
    #: anchor_every frames (not with anchor_every 1, which means the model on every frame)
    stretch: int = 2
    #: note-planned model frames (docs/speed.md): a survey pass steps on every ``survey_every``-th
    #: frame (looks between only where a hand moved far, came, went or changed track; frames no
    #: anchor needs are not even decoded where nothing depends on them) and the offset is found from it;
    #: a second pass runs the landmark model on the first ``press_frames`` frames of each note's
    #: press, for the hand(s) within ``cover_margin`` white keys of its key. ``model_frames``:
    #: "notes" for that (``--model-frames notes``), "motion" (the default) for the motion tracker
    #: above; notes still lose a note here and there on the synthetic suites (docs/speed.md)
    model_frames: str = "motion"
    survey_every: int = 12
    #: the survey looks between its anchors where a wrist or fingertip moved more than this many
    #: white keys (the motion tracker's ``fill_motion``, coarser)
    survey_motion: float = 1.0
    #: a lost hand is looked for along the keyboard from its last region, in one model call,
    #: instead of in re-centred, enlarged regions one call after another (the survey's)
    sweep: bool = False
    #: a tracked hand's region is moved where the hand's patch went (:mod:`apfd.hands.glimpse`)
    #: when that is more than this many white keys from where the model last saw it, before the
    #: model looks (None: never). The survey's and so the press looks' is ``survey_glimpse``; the
    #: motion tracker's is off, so the default's notes stay as they were (docs/speed.md)
    glimpse: float | None = None
    survey_glimpse: float | None = 0.5
    press_frames: int = 1
    cover_margin: float = 2.0
    #: palm search tiles: the keyboard band alone when known (searches repeat
    #: over frames, so the cheaper set suffices)
    tiles: TilePlan = field(default_factory=lambda: TilePlan(with_keyboard="keyboard"))


def survey_params(params: TrackerParams) -> TrackerParams:
    """The survey pass's tracker: anchors ``survey_every`` frames apart (a hand that moved is
    looked for where its patch went, ``survey_glimpse``); looks between anchors only where a hand
    moved more than ``survey_motion`` white keys, came, went or changed track; a lost hand looked
    for along the keyboard (``sweep``); palm searches on one tile size (:data:`SURVEY_TILE_SIDES`),
    as they repeat while a hand is missing. Measured effects: docs/speed.md."""
    return replace(params, anchor_every=params.survey_every, stretch=1, fill_motion=params.survey_motion,
                   sweep=True, glimpse=params.survey_glimpse,
                   tiles=replace(params.tiles, keyboard_sides=SURVEY_TILE_SIDES))


MODEL_FRAMES = ("motion", "notes")


def plans_notes(params: TrackerParams, frame_step: int) -> bool:
    """Whether the landmark model's frames are planned from the notes (``model_frames``; never with
    a frame step above 1)."""
    return params.model_frames == "notes" and frame_step == 1


def with_settings(params: TrackerParams, settings: Iterable[str]) -> TrackerParams:
    """``params`` with ``NAME=VALUE`` settings (the experiment scripts' ``--set``), each value read
    as its field's type (``none`` for an optional one); ValueError, in one line, for an unknown
    name, a field that is not a number, a word or a switch, or a value of the wrong type."""
    kinds = {f.name: str(f.type) for f in fields(TrackerParams)}
    changes: dict[str, object] = {}
    for setting in settings:
        name, sep, text = setting.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or name not in kinds:
            raise ValueError(f"not a tracker setting: {setting!r} (NAME=VALUE, NAME one of "
                             f"{', '.join(n for n, k in kinds.items() if _reader(k))})")
        read = _reader(kinds[name])
        if read is None:
            raise ValueError(f"{name} cannot be set from the command line")
        try:
            changes[name] = None if text.lower() == "none" and "None" in kinds[name] else read(text)
        except ValueError:
            raise ValueError(f"{name} wants {kinds[name]}, not {text!r}") from None
    if changes.get("model_frames", MODEL_FRAMES[0]) not in MODEL_FRAMES:
        raise ValueError(f"model_frames must be one of {', '.join(MODEL_FRAMES)}, not {changes['model_frames']!r}")
    return replace(params, **changes)


def _switch(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(text)


def _reader(kind: str):
    """How a setting of a field annotated ``kind`` is read from text (None: it is not settable)."""
    base = kind.replace(" | None", "")
    return {"int": int, "float": float, "str": str, "bool": _switch}.get(base)
