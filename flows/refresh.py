"""Flows for the scheduled dataset refresh.

``refresh``: the catalog plus the inbox, new or changed videos only, one commit.
``watch-inbox``: emits ``apfd.video.discovered`` for each inbox video the dataset does
not hold yet; the automation in ``deploy/prefect.yaml`` runs ``refresh`` on it.
"""

from __future__ import annotations

from pathlib import Path

from prefect import flow, get_run_logger
from prefect.events import emit_event

from apfd.dataset import tables as ds
from apfd.dataset.inbox import scan_inbox
from apfd.config import settings
from apfd.dataset.plan import refresh_sources
from apfd.tasks.parameters import checked
from apfd.flows.build_dataset import build_dataset, now_name

DISCOVERED = "apfd.video.discovered"


@flow(name="refresh", flow_run_name=now_name("refresh"))
def refresh(catalog: Path | None = None, inbox: Path | None = None, dataset: Path | None = None,
            work: Path | None = None, mode: str = "improved", frame_step: int = 1,
            track_every: int | None = None, model_frames: str | None = None) -> dict:
    catalog, inbox, dataset, work = checked(catalog=catalog, inbox=inbox, dataset=dataset, work=work)
    catalog, inbox = refresh_sources(catalog, inbox)
    result = build_dataset(catalog=catalog, dataset=dataset, work=work, mode=mode, inbox=inbox,
                           frame_step=frame_step, track_every=track_every, model_frames=model_frames)
    if isinstance(result, dict):  # the refresh's own run tells what it did (the build's run has the details)
        from prefect.artifacts import create_markdown_artifact

        recomputed = result.get("recomputed") or []
        create_markdown_artifact(key="apfd-refresh", description="what this refresh did", markdown=(
            f"# Refresh\n\n- {len(recomputed)} videos new or changed: {', '.join(recomputed) or 'none'}\n"
            f"- version {result.get('name') or 'none'} ({'committed' if result.get('committed') else 'nothing new committed'})\n"
            f"- dataset: {result.get('n_videos')} videos, {result.get('n_notes')} notes, {result.get('n_failed')} failed\n"
            f"- at {result.get('location')}\n"
            + "".join(f"- failed {vid}: {why}\n" for vid, why in (result.get("failed") or {}).items())))
    return result


@flow(name="watch-inbox", flow_run_name=now_name("watch-inbox"))
def watch_inbox(inbox: Path | None = None, dataset: Path | None = None) -> list[str]:
    """Announce inbox videos that the dataset does not hold; returns their ids."""
    log = get_run_logger()
    s = settings()
    inbox, dataset = checked(inbox=inbox, dataset=dataset)
    inbox = Path(inbox) if inbox else s.inbox_dir
    held = ds.current_keys(Path(dataset) if dataset else s.dataset_dir)
    new = [e for e in scan_inbox(inbox) if e.video_id not in held]
    for e in new:
        emit_event(event=DISCOVERED, resource={"prefect.resource.id": f"apfd.video.{e.video_id}",
                                               "prefect.resource.name": e.video_id},
                   payload={"video": e.video, "midi": e.midi})
        log.info("discovered %s", e.video_id)
    return [e.video_id for e in new]
