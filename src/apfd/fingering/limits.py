"""Bounded cost for the score formats ``apfd fingering predict`` reads, checked before the work.

A few hundred bytes of MusicXML can ask music21 for gigabytes (one ``<forward>`` of millions of
divisions), a small ``.mxl`` can hold hundreds of megabytes of XML, and a PIG file of a million
lines outgrows memory; each is refused here with one line, before it is parsed.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.etree.ElementTree import ParseError, iterparse

from apfd.errors import InputError

MAX_SCORE_BYTES = 16 * 2**20  # a score file on disk
MAX_XML_BYTES = 32 * 2**20  # MusicXML once out of its .mxl
MAX_MXL_ENTRIES = 256
MAX_SCORE_NOTES = 200_000  # notes of one score (PIG lines, MusicXML <note>s)
MAX_XML_DEPTH = 64  # MusicXML nests about 8 deep
MAX_QUARTERS = 100_000  # longest duration or forward/backup in quarter notes (~7 h at 240 bpm)


def check_size(path: Path) -> None:
    size = Path(path).stat().st_size
    if size > MAX_SCORE_BYTES:
        raise InputError(f"{Path(path).name}: score file of {size / 2**20:.1f} MB, over the limit of "
                         f"{MAX_SCORE_BYTES // 2**20} MB")


def check_pig_text(text: str, source: str) -> None:
    lines = text.count("\n") + 1
    if lines > MAX_SCORE_NOTES + 1:
        raise InputError(f"{source}: {lines} lines, over the limit of {MAX_SCORE_NOTES} notes")


def musicxml_bytes(path: Path) -> bytes:
    """The score's XML (from a ``.mxl``: its first XML entry), within ``MAX_XML_BYTES``."""
    path = Path(path)
    check_size(path)
    if path.suffix.lower() != ".mxl":
        return path.read_bytes()
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
            if len(infos) > MAX_MXL_ENTRIES:
                raise InputError(f"{path.name}: .mxl with {len(infos)} entries, over the limit of {MAX_MXL_ENTRIES}")
            total = sum(i.file_size for i in infos)
            if total > MAX_XML_BYTES:
                raise InputError(f"{path.name}: .mxl holding {total / 2**20:.0f} MB, over the limit of "
                                 f"{MAX_XML_BYTES // 2**20} MB of MusicXML")
            scores = [i for i in infos if i.filename.lower().endswith((".xml", ".musicxml"))
                      and not i.filename.upper().startswith("META-INF/")]
            if not scores:
                raise InputError(f"{path.name}: .mxl without a MusicXML file")
            with z.open(scores[0]) as f:
                data = f.read(MAX_XML_BYTES + 1)  # the header's sizes can lie: read no more than the limit
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise InputError(f"{path.name}: not a readable .mxl file ({exc.__class__.__name__})") from None
    if len(data) > MAX_XML_BYTES:
        raise InputError(f"{path.name}: .mxl holding over {MAX_XML_BYTES // 2**20} MB of MusicXML")
    return data


def check_musicxml(data: bytes, source: str) -> None:
    """Refuse MusicXML past a limit: nesting depth, notes, or a duration / forward / backup longer
    than ``MAX_QUARTERS`` quarter notes at the part's divisions."""
    depth, notes, divisions = 0, 0, 1.0
    try:
        for event, el in iterparse(io.BytesIO(data), events=("start", "end")):
            if event == "start":
                depth += 1
                if depth > MAX_XML_DEPTH:
                    raise InputError(f"{source}: MusicXML nested over {MAX_XML_DEPTH} deep")
                continue
            depth -= 1
            tag = el.tag.rsplit("}", 1)[-1]
            if tag == "divisions":
                divisions = max(_number(el.text, source, tag), 1e-9)
            elif tag == "duration" and _number(el.text, source, tag) > MAX_QUARTERS * divisions:
                raise InputError(f"{source}: a MusicXML duration of {el.text.strip()} divisions "
                                 f"({_number(el.text, source, tag) / divisions:.0f} quarter notes), over the limit "
                                 f"of {MAX_QUARTERS}")
            elif tag == "note":
                notes += 1
                if notes > MAX_SCORE_NOTES:
                    raise InputError(f"{source}: over {MAX_SCORE_NOTES} notes")
            if depth > 2:
                el.clear()  # keep memory flat: only the counts matter here
    except ParseError as exc:
        raise InputError(f"{source}: not a readable MusicXML file ({str(exc).splitlines()[0]})") from None


def _number(text: str | None, source: str, tag: str) -> float:
    try:
        value = float((text or "").strip())
    except ValueError:
        raise InputError(f"{source}: MusicXML <{tag}> is not a number: {(text or '').strip()[:20]!r}") from None
    if not value == value or value < 0 or value == float("inf"):  # NaN, negative, infinite
        raise InputError(f"{source}: MusicXML <{tag}> of {value}")
    return value
