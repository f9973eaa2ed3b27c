"""``fondue log repair LOG -o FIXED``: rewrite a truncated log into a valid, indexed one.

Every record that can be read (:func:`fondue_cli.logs.recover.iter_records`) is written again
with the MCAP project's Python writer — same schemas, channels, times, metadata and
attachments, zstd chunks with CRCs, a summary and statistics — plus a ``fondue.summary``
computed from what was recovered (ended: ``truncated``) and a ``fondue.repair`` record
saying where the data came from. A complete log is copied the same way (a re-index).
"""

from __future__ import annotations

import os
from pathlib import Path

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from fondue_cli.errors import FondueError
from fondue_cli.logs import channels as ch
from fondue_cli.logs import meta
from fondue_cli.logs.info import check_file, read_info
from fondue_cli.logs.recover import Recovery, iter_records


def repair(src: str | os.PathLike, dst: str | os.PathLike) -> dict:
    """Rewrite ``src`` into ``dst``; returns what was recovered (messages, stop reason)."""
    src_p = check_file(src)
    dst_p = Path(dst)
    if dst_p.resolve() == src_p.resolve():
        raise FondueError(f"{dst}: the repaired log must go to another file than {src}", exit_code=2)
    if not dst_p.parent.exists():
        raise FondueError(f"{dst}: directory {dst_p.parent} does not exist", exit_code=2)
    info = read_info(src_p)
    rec = Recovery()
    tmp = dst_p.with_name(dst_p.name + ".tmp")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    count = 0
    with open(tmp, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        started = False
        for r in iter_records(src_p, rec):
            if isinstance(r, Header):
                w.start(profile=r.profile, library=f"fondue log repair (was: {r.library})")
                started = True
                continue
            if not started:
                w.start(profile=ch.PROFILE, library="fondue log repair")
                started = True
            if isinstance(r, Schema):
                if r.id not in schema_ids:
                    schema_ids[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel):
                if r.id not in channel_ids:
                    channel_ids[r.id] = w.register_channel(r.topic, r.message_encoding,
                                                           schema_ids.get(r.schema_id, 0), r.metadata)
            elif isinstance(r, Message):
                cid = channel_ids.get(r.channel_id)
                if cid is not None:
                    w.add_message(cid, r.log_time, r.data, r.publish_time, r.sequence)
                    count += 1
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, r.metadata)
            elif isinstance(r, Attachment):
                w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
        if not started:
            w.start(profile=ch.PROFILE, library="fondue log repair")
        if info.truncated:
            w.add_metadata(ch.META_SUMMARY, meta.record(_summary(info)))
        w.add_metadata("fondue.repair", meta.record({
            "source": str(src_p), "truncated": info.truncated, "problem": info.problem,
            "messages": count, "stopped_at": rec.stopped}))
        w.finish()
    os.replace(tmp, dst_p)
    return {"messages": count, "truncated": info.truncated, "stopped_at": rec.stopped,
            "problem": info.problem}


def _summary(info) -> dict:
    """A ``fondue.summary`` for a truncated log, from its recovered figures."""
    r = info.recovered or {}
    run = info.metadata.get(ch.META_RUN) or {}
    start = None
    try:
        start = int(run["start_ns"])
    except (KeyError, TypeError, ValueError):
        start = info.start_ns
    t_first = (info.start_ns - start) / 1e9 if info.start_ns is not None and start is not None else None
    t_last = (info.end_ns - start) / 1e9 if info.end_ns is not None and start is not None else None
    return {
        "ended": f"truncated ({info.problem}); repaired",
        "samples": None,
        "t_first_s": t_first,
        "t_last_s": t_last,
        "duration_s": info.duration_s,
        "arms": r.get("arms", {}),
        "steps": r.get("steps", []),
        "errors": [{"t_s": e["t_s"], "message": f"{e['kind']}: {e['message']}"} for e in r.get("errors", [])],
        "warnings": sum(1 for e in info.events if e["level"] == "warning"),
        "temperatures": {},
    }
