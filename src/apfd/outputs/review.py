"""A single-file HTML page to correct a video's doubtful notes.

The page lists the notes a reader should look at (confidence below a threshold,
or no hand seen), each with a crop of the frame at its onset around its key and
the model's top three fingers. The reviewer picks fingers and saves a JSON file;
``apply_corrections`` turns it into contract rows with status ``human``. No
server: images are embedded as base64 JPEG, the rows are drawn by the page's
script from embedded JSON. Reading and merging the saved file: ``apfd.corrections``.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa

from apfd.contract import FINGERS, atomic_write_bytes
from apfd.keyboard.geometry import KeyboardGeometry, note_name

THRESHOLD = 0.5
CROP_WIDTH = 360  # px of the embedded crops
AROUND_S = (-0.15, 0.0, 0.15)  # the frames shown per note: before, at and after its onset (video time)


MAX_PAGE_NOTES = 400  # a page's rows at most (3 JPEG crops each, ~70 KB): a page stays under ~30 MB


def notes_to_review(notes: pa.Table, threshold: float = THRESHOLD, limit: int | None = None) -> list[dict]:
    """Rows (as dicts) of the notes below ``threshold`` confidence or with no hand seen, in note
    order; with ``limit``, the ``limit`` least sure of them (no hand seen counts as 0)."""
    rows = []
    for r in notes.to_pylist():
        conf = r["confidence"]
        if r["status"] == "no_hand" or (r["status"] == "ok" and conf is not None and conf < threshold):
            rows.append(r)
    if limit is not None and len(rows) > limit:
        keep = sorted(range(len(rows)), key=lambda i: (rows[i]["confidence"] or 0.0, i))[:limit]
        rows = [rows[i] for i in sorted(keep)]
    return rows


def top_fingers(probs: list[float] | None, k: int = 3) -> list[dict]:
    if probs is None:
        return []
    order = np.argsort(-np.asarray(probs))[:k]
    return [{"finger": FINGERS[i], "p": round(float(probs[i]), 3)} for i in order]


def crop_box(keyboard: KeyboardGeometry, pitch: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): about 14 white keys around the key, and the hands in front of the keys."""
    lay = keyboard.layout
    cx = lay.centre_x(pitch) if lay.contains(pitch) else float(np.clip(
        lay.centre_x(max(lay.lowest_pitch, min(pitch, lay.highest_pitch))), 0, lay.n_white))
    pts = keyboard.to_image(np.array([[cx - 7, 0.0], [cx + 7, 0.0], [cx + 7, 1.0], [cx - 7, 1.0]]))
    x0, x1 = pts[:, 0].min(), pts[:, 0].max()
    y_top, y_bot = pts[:, 1].min(), pts[:, 1].max()
    key_h = max(y_bot - y_top, 1.0)
    y0, y1 = y_top - 0.3 * key_h, y_bot + 1.0 * key_h  # the player's hands come from the front edge
    h, w = shape
    return (int(max(0, x0)), int(max(0, y0)), int(min(w, max(x1, x0 + 2))), int(min(h, max(y1, y0 + 2))))


def note_crop(frame: np.ndarray, keyboard: KeyboardGeometry, pitch: int, hands: np.ndarray | None) -> np.ndarray:
    """The frame around the key, the key outlined in yellow and the hands drawn as in the overlay."""
    from apfd.outputs.drawing import draw_hand

    img = frame.copy()
    if hands is not None:
        for side in (0, 1):
            draw_hand(img, hands[side], side)
    if keyboard.layout.contains(pitch):
        poly = np.round(keyboard.to_image(keyboard.layout.polygon(pitch))).astype(np.int32)
        cv2.polylines(img, [poly], True, (0, 255, 255), 2, cv2.LINE_AA)
    x0, y0, x1, y1 = crop_box(keyboard, pitch, img.shape[:2])
    crop = img[y0:y1, x0:x1]
    if crop.shape[1] > CROP_WIDTH:
        crop = cv2.resize(crop, (CROP_WIDTH, max(1, round(crop.shape[0] * CROP_WIDTH / crop.shape[1]))),
                          interpolation=cv2.INTER_AREA)
    return crop


def _jpeg_b64(img: np.ndarray) -> str:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    return base64.b64encode(buf.tobytes()).decode() if ok else ""


def review_items(video: Path, keyboard: KeyboardGeometry, landmarks: np.ndarray | None, notes: pa.Table,
                 threshold: float = THRESHOLD) -> list[dict]:
    """The page's rows: note facts, top fingers, and the crop (frames read in order, one at a time)."""
    from apfd.video import iter_frames, probe

    info = probe(video)
    rows = notes_to_review(notes, threshold, MAX_PAGE_NOTES)
    wanted: dict[int, list[tuple[int, int]]] = {}  # frame -> (note_index, position in AROUND_S)
    for r in rows:
        for k, dt in enumerate(AROUND_S):
            idx = int(np.clip(round((r["video_time_s"] + dt) * info.fps), 0, info.n_frames - 1))
            wanted.setdefault(idx, []).append((r["note_index"], k))
    pitch = {r["note_index"]: int(r["pitch"]) for r in rows}
    images: dict[tuple[int, int], str] = {}
    last = max(wanted, default=-1)
    frames = iter_frames(info.path, 0, last + 1, orientation=keyboard.orientation) if wanted else ()
    for idx, frame in frames:  # one pass, the frames upright as the pipeline saw them; only crops kept
        if idx not in wanted:
            continue
        hands = landmarks[idx] if landmarks is not None and idx < len(landmarks) else None
        for note_index, k in wanted[idx]:
            images[note_index, k] = _jpeg_b64(note_crop(frame, keyboard, pitch[note_index], hands))
    at = AROUND_S.index(0.0)
    return [{"note_index": r["note_index"], "pitch": r["pitch"], "name": note_name(r["pitch"]),
             "onset_s": r["onset_s"], "video_time_s": round(r["video_time_s"], 3), "status": r["status"],
             "hand": r["hand"], "finger": r["finger"],
             "confidence": None if r["confidence"] is None else round(float(r["confidence"]), 3),
             "top": top_fingers(r["probs"]), "image": images.get((r["note_index"], at), ""),
             "frames": [{"dt": dt, "image": images.get((r["note_index"], k), "")} for k, dt in enumerate(AROUND_S)]}
            for r in rows]


def legend_html() -> str:
    """The ten finger colours and the two hand colours, as in the overlay (``apfd.outputs.drawing``)."""
    from apfd.outputs.drawing import FINGER_COLOURS, HAND_COLOURS

    def hexc(bgr: tuple[int, int, int]) -> str:
        return "#%02x%02x%02x" % (bgr[2], bgr[1], bgr[0])

    names = ("thumb", "index", "middle", "ring", "little")
    cells = []
    for side, hand in enumerate(("L", "R")):
        row = [f'<span class="sw hand" style="border-color:{hexc(HAND_COLOURS[side])}">'
               f'{"left" if hand == "L" else "right"} hand</span>']
        row += [f'<span class="sw"><i style="background:{hexc(FINGER_COLOURS[side * 5 + f])}"></i>'
                f'{hand}{f + 1} {names[f]}</span>' for f in range(5)]
        cells.append("<div>" + "".join(row) + "</div>")
    return '<div class="legend" id="legend">' + "".join(cells) + "</div>"


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Review fingering: __TITLE__</title>
<style>
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse}td{white-space:pre-line}
td,th{border-bottom:1px solid #ddd;padding:6px 10px;vertical-align:top;text-align:left}
img{display:block;max-width:360px}.top span{display:inline-block;margin-right:.6em}
.frames{display:flex;gap:4px}.frames figure{margin:0}.frames img{max-width:240px}
.frames figcaption{font-size:.8em;color:#666;text-align:center}.frames figure.at img{outline:2px solid #e0b000}
.legend{margin:.6em 0 1em}.legend div{margin:2px 0}.sw{display:inline-block;margin-right:1em;font-size:.9em}
.sw i{display:inline-block;width:.9em;height:.9em;margin-right:.3em;vertical-align:-.1em;border:1px solid #555}
.sw.hand{border:3px solid;padding:0 .4em;font-weight:600}
.pick button.guess{border:2px dashed #2a7;background:#eafaf1}
.pick{white-space:nowrap}.pick button{margin:1px;padding:3px 7px;border:1px solid #888;background:#fafafa;cursor:pointer}
.pick button.on{background:#2a7;color:#fff;border-color:#2a7}#save{font-size:1.1em;padding:.4em 1em}
</style></head><body>
<h1>Review fingering: __TITLE__</h1>
<p>Notes with confidence below __THRESHOLD__ or no hand seen. Each row shows the frames just before, at
(outlined) and just after the note's onset, cropped around its key, which is outlined in yellow. The hands are
boxed (left light blue, right light green) and each fingertip is a dot in its finger's colour, the same colours
the overlay video fills keys with:</p>
__LEGEND__
<p>The model's guess is pre-selected (dashed). Click it to confirm it, or click the finger that played the note;
click a confirmed finger again to undo. Only confirmed or changed notes are saved.</p>
<p><button id="save">Save corrections</button> <span id="status"></span></p>
<p class="hint">Save downloads <code>__FILE__</code>: put it in <code>data/corrections/</code> (or
<code>$APFD_CORRECTIONS</code>) and run <code>apfd build</code>; it merges those notes as <code>human</code>.</p>
__SCORE__
<table><thead><tr><th>#</th><th>note</th><th>frames around the onset</th><th>model's top fingers</th>
<th>your finger</th></tr></thead><tbody id="rows"></tbody></table>
<script type="application/json" id="data">__DATA__</script>
<script>
const DATA = JSON.parse(document.getElementById('data').textContent);
const FINGERS = ['L1','L2','L3','L4','L5','R1','R2','R3','R4','R5'];
const picks = {};
const body = document.getElementById('rows');
function el(tag, attrs, text){const e=document.createElement(tag);Object.assign(e,attrs||{});
  if(text!==undefined)e.textContent=text;return e;}
function status(){const n=Object.keys(picks).length;
  document.getElementById('status').textContent=DATA.notes.length+' notes to review, '+n+' confirmed or corrected';
  document.body.dataset.rows=String(body.querySelectorAll('tr.note-row').length);
  document.body.dataset.picks=String(n);}
DATA.notes.forEach(function(n){
  const tr=el('tr',{className:'note-row'}); tr.dataset.noteIndex=n.note_index;
  tr.appendChild(el('td',{},String(n.note_index)));
  tr.appendChild(el('td',{},n.name+' (pitch '+n.pitch+')\\nvideo '+n.video_time_s.toFixed(2)+' s\\n'+n.status+
    (n.confidence===null?'':' '+n.confidence.toFixed(2))));
  const im=el('td',{}); const strip=el('div',{className:'frames'});
  (n.frames||[{dt:0,image:n.image}]).forEach(function(f){if(!f.image)return;
    const fig=el('figure',{className:f.dt===0?'at':''});
    fig.appendChild(el('img',{src:'data:image/jpeg;base64,'+f.image,alt:'frame '+(f.dt>0?'+':'')+f.dt+' s around '+n.name}));
    fig.appendChild(el('figcaption',{},f.dt===0?'onset':(f.dt>0?'+':'')+f.dt.toFixed(2)+' s'));strip.appendChild(fig);});
  im.appendChild(strip); tr.appendChild(im);
  const top=el('td',{className:'top'}); if(!n.top.length)top.textContent='no hand seen';
  n.top.forEach(function(t){top.appendChild(el('span',{},t.finger+' '+(100*t.p).toFixed(0)+'%'));});
  tr.appendChild(top);
  const pick=el('td',{className:'pick'});
  const guess=n.top.length?n.top[0].finger:null;
  FINGERS.forEach(function(f){const b=el('button',{type:'button'},f);b.dataset.finger=f;
    if(f===guess){b.classList.add('guess');b.title="the model's guess: click to confirm";}
    b.onclick=function(){const on=!b.classList.contains('on');
      pick.querySelectorAll('button').forEach(function(x){x.classList.remove('on');});
      if(on){b.classList.add('on');picks[n.note_index]={note_index:n.note_index,pitch:n.pitch,
        onset_s:n.onset_s,hand:f[0],finger:Number(f[1])};}else{delete picks[n.note_index];}
      status();};
    pick.appendChild(b);if(f==='L5')pick.appendChild(el('br'));});
  tr.appendChild(pick); body.appendChild(tr);});
document.getElementById('save').onclick=function(){
  const list=Object.values(picks).sort(function(a,b){return a.note_index-b.note_index;});
  const out={video_id:DATA.video_id,corrections:list};
  const blob=new Blob([JSON.stringify(out,null,1)],{type:'application/json'});
  const a=el('a',{href:URL.createObjectURL(blob),download:DATA.file});
  document.body.appendChild(a);a.click();a.remove();};
status();
</script></body></html>
"""


def render_review_html(video_id: str, items: list[dict], threshold: float = THRESHOLD,
                       score_svg: str | None = None) -> str:
    file = corrections_name(video_id)
    data = json.dumps({"video_id": video_id, "threshold": threshold, "file": file, "notes": items},
                      separators=(",", ":"))
    data = data.replace("</", "<\\/")  # never close the script element early
    return (_PAGE.replace("__TITLE__", html.escape(video_id)).replace("__THRESHOLD__", f"{threshold:g}")
            .replace("__LEGEND__", legend_html()).replace("__FILE__", html.escape(file))
            .replace("__SCORE__", _score_block(score_svg)).replace("__DATA__", data))


def _score_block(svg: str | None) -> str:
    if not svg:
        return ""
    body = svg[svg.find("<svg"):] if "<svg" in svg else svg  # inline: drop the XML declaration
    return ('<details class="score"><summary>The fingered score as the model reads it now (first page)</summary>'
            f'<div style="max-width:1100px">{body}</div></details>')


def corrections_name(video_id: str) -> str:
    """The saved file's name: the one the build reads from the corrections folder."""
    return f"{video_id}.json"


def write_review(video: Path, results: Path, out_path: Path, threshold: float = THRESHOLD) -> int:
    """Write the review page of a results folder; returns the number of rows."""
    from apfd.results import check_video_matches, load_results

    res = load_results(Path(results))
    check_video_matches(video, res)
    items = review_items(video, res.keyboard, res.landmarks, res.notes, threshold)
    from apfd.outputs.exports.musicxml import score_svg

    try:
        score = score_svg(res.notes, res.video_id) if res.notes.num_rows else None
    except Exception:  # the score is context for the reviewer, never a reason to fail the page
        score = None
    page = render_review_html(res.video_id, items, threshold, score)
    left_out = len(notes_to_review(res.notes, threshold)) - len(items)
    if left_out:  # the page says so: the least sure come first, the next page after they are corrected
        page = page.replace("<p>Notes with confidence below", f"<p><b>{left_out} more notes are below the threshold "
                            f"and not on this page</b> (at most {MAX_PAGE_NOTES}, the least sure): correct these, "
                            "rebuild, and review again. Notes with confidence below", 1)
    atomic_write_bytes(Path(out_path), page.encode())
    return len(items)
