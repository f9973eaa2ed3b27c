"""``fondue log repair LOG -o FIXED``: rewrite a truncated or damaged log into a valid, indexed one.

Every record that can be read (:func:`fondue_cli.logs.recover.iter_records`) is written again
with the MCAP project's Python writer — same schemas, channels, times, metadata and
attachments, zstd chunks with CRCs, a summary and statistics — plus a ``fondue.summary``
computed from what was recovered (ended: ``truncated``) and a ``fondue.repair`` record
saying where the data came from and what was left out. A damaged chunk (it fails its CRC or
does not decompress) is skipped and every intact chunk after it is kept; the messages it
held (its message indexes say how many) are reported as dropped, with why. A complete log
is copied the same way (a re-index). The output appears only when it is written whole.
"""

from __future__ import annotations

import os
from pathlib import Path

from fondue_cli.errors import FondueError
from fondue_cli.logs import channels as ch
from fondue_cli.logs.info import check_file
from fondue_cli.output.atomic import atomic_path


def repair(src: str | os.PathLike, dst: str | os.PathLike) -> dict:
    """Rewrite ``src`` into ``dst``; returns what was recovered: ``messages`` written,
    ``dropped`` (messages of damaged chunks), ``orphans`` (intact messages of channels that
    only a damaged chunk defined, without an intact summary to define them: left out),
    ``damaged`` (their descriptions), ``truncated``, ``stopped_at``, ``problem``."""
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    from fondue_cli.logs import meta
    from fondue_cli.logs.info import _run_start, read_info, summary_index
    from fondue_cli.logs.recover import Recovery, describe_damage, iter_records

    src_p = check_file(src)
    dst_p = Path(dst)
    if dst_p.resolve() == src_p.resolve():
        raise FondueError(f"{dst}: the repaired log must go to another file than {src}", exit_code=2)
    if not dst_p.parent.exists():
        raise FondueError(f"{dst}: directory {dst_p.parent} does not exist", exit_code=2)
    info = read_info(src_p)
    index = summary_index(src_p) if not info.truncated else None
    rec = Recovery(damaged=[])
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    count = orphans = 0
    with atomic_path(dst_p) as tmp, open(tmp, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        started = False
        for r in iter_records(src_p, rec, index=index):
            if isinstance(r, Header):
                if not started:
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
                else:  # its channel was defined in a damaged chunk: nothing says what it is
                    orphans += 1
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, r.metadata)
            elif isinstance(r, Attachment):
                w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
        if not started:
            w.start(profile=ch.PROFILE, library="fondue log repair")
        damaged = [d for d in info.damaged if d["what"] == "summary"] + \
            [d.as_dict(_run_start(info)) for d in rec.damaged]
        problem = info.problem
        if damaged and not info.truncated:
            problem = describe_damage(damaged)
        if info.truncated:
            w.add_metadata(ch.META_SUMMARY, meta.record(_summary(info)))
        w.add_metadata("fondue.repair", meta.record({
            "source": str(src_p), "truncated": info.truncated, "problem": problem,
            "messages": count, "stopped_at": rec.stopped, "dropped_messages": rec.dropped_messages,
            "orphans": orphans, "damaged": damaged}))
        w.finish()
    return {"messages": count, "truncated": info.truncated, "stopped_at": rec.stopped,
            "problem": problem, "damaged": damaged, "dropped": rec.dropped_messages, "orphans": orphans}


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
