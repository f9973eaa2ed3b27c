"""Reading a truncated log: every record up to where the file stops being whole.

A writer killed mid-run leaves the header, the metadata written at the start and every
chunk it had closed (at most about a second of data is lost), but no summary. The MCAP
reader's :class:`~mcap.stream_reader.StreamReader` reads records in file order; it raises at
the first incomplete one, and everything before is what can be recovered. :func:`iter_records`
yields those records and remembers why it stopped; :func:`scan` turns them into the same
:class:`~fondue_cli.logs.facts.LogInfo` as a complete log, with ``truncated`` set.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema

from fondue_cli.logs import channels as ch
from fondue_cli.logs.facts import ChannelInfo, LogInfo, decode_metadata


@dataclass
class Recovery:
    """Filled while :func:`iter_records` runs."""

    stopped: str | None = None  # why the scan stopped before the end, None if it did not
    records: int = 0
    bytes_read: int = 0


def iter_records(path: str | Path, rec: Recovery, validate_crcs: bool = True):
    """Header, Schema, Channel, Message, Metadata, Attachment records, in file order.

    Stops quietly at the first record that is cut off or fails its CRC (``rec.stopped``).
    """
    from mcap.stream_reader import StreamReader, breakup_chunk  # lazy: ~25 ms, to scan a log, not to inspect one

    keep = (Header, Schema, Channel, Message, Metadata, Attachment)
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=validate_crcs, emit_chunks=True)
        try:
            for record in reader.records:
                rec.records += 1
                if isinstance(record, Chunk):
                    for inner in breakup_chunk(record, validate_crc=validate_crcs):
                        if isinstance(inner, keep):
                            yield inner
                elif isinstance(record, keep):
                    yield record
                rec.bytes_read = f.tell()
        except (McapError, EOFError, struct.error, ValueError, OSError) as err:
            rec.stopped = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
        except Exception as err:  # zstd/lz4 errors of a cut-off chunk have their own types
            rec.stopped = f"{type(err).__name__}: {err}"


@dataclass
class _Channel:
    topic: str
    schema: str
    encoding: str
    schema_id: int
    count: int = 0
    data: list = field(default_factory=list)  # payloads kept for decoding (errors, events)


def scan(path: Path, problem: str, profile: str) -> LogInfo:
    """A :class:`LogInfo` of a truncated log from the records that can be read."""
    rec = Recovery()
    schemas: dict[int, Schema] = {}
    chans: dict[int, _Channel] = {}
    metadata: dict[str, dict] = {}
    attachments: list[str] = []
    t0 = t1 = None
    total = 0
    for r in iter_records(path, rec):
        if isinstance(r, Message):
            c = chans.get(r.channel_id)
            if c is None:
                continue
            c.count += 1
            total += 1
            t0 = r.log_time if t0 is None else min(t0, r.log_time)
            t1 = r.log_time if t1 is None else max(t1, r.log_time)
            if c.topic == ch.EVENTS or c.topic.endswith("/tracking_error"):
                c.data.append(r.data)
        elif isinstance(r, Channel):
            s = schemas.get(r.schema_id)
            chans.setdefault(r.id, _Channel(r.topic, s.name if s else "", r.message_encoding, r.schema_id))
        elif isinstance(r, Schema):
            schemas[r.id] = r
        elif isinstance(r, Metadata):
            if r.name != ch.META_TASK:
                metadata[r.name] = decode_metadata(r.metadata)
        elif isinstance(r, Attachment):
            attachments.append(r.name)
    duration = (t1 - t0) / 1e9 if t0 is not None and t1 is not None else 0.0  # both set by any message
    channels = [ChannelInfo(c.topic, c.schema, c.encoding, c.count, c.count / duration if duration > 0 else None)
                for _, c in sorted(chans.items())]
    events = _events(chans, schemas, t0_run(metadata, t0))
    recovered = {
        "messages": total,
        "bytes_read": rec.bytes_read,
        "stopped_at": rec.stopped,
        "arms": _errors(chans),
        "steps": steps_from_events(events),
        "errors": [e for e in events if e["level"] in ("error", "fatal")],
    }
    size = path.stat().st_size
    return LogInfo(str(path), size, profile, False, True, problem, t0, t1, total, None, channels, metadata,
                   attachments, events, recovered)


def t0_run(metadata: dict, first_ns: int | None) -> int | None:
    """The run's start (ns since the epoch): from ``fondue.run``, else the first message."""
    run = metadata.get(ch.META_RUN) or {}
    try:
        return int(run["start_ns"])
    except (KeyError, TypeError, ValueError):
        return first_ns


def _events(chans: dict[int, _Channel], schemas: dict, start_ns: int | None) -> list[dict]:
    """The /events log lines, decoded with the schema stored in the file (protobuf)."""
    from mcap_protobuf.decoder import DecoderFactory  # lazy: protobuf, ~70 ms, for a truncated log only

    out = []
    for c in chans.values():
        if c.topic != ch.EVENTS or not c.data:
            continue
        decoder = DecoderFactory().decoder_for(c.encoding, schemas[c.schema_id])
        if decoder is None:
            continue
        for data in c.data:
            m = decoder(data)
            ns = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
            kind, _, text = m.message.partition(": ")
            out.append({"t_s": (ns - start_ns) / 1e9 if start_ns is not None else None,
                        "level": ch.EVENT_LEVELS.get(int(m.level), "unknown"), "kind": kind, "message": text or kind,
                        "step": m.name if m.name != "fondue" else None})
    out.sort(key=lambda e: e["t_s"] or 0.0)
    return out


def steps_from_events(events: list[dict]) -> list[dict]:
    """Steps and outcomes from ``step_started`` / ``step_finished`` / ``step_failed`` lines."""
    steps: list[dict] = []
    for e in events:
        if e["kind"] == "step_started":
            steps.append({"name": e["step"], "ok": None, "t_start_s": e["t_s"], "duration_s": None, "reason": None})
        elif e["kind"] in ("step_finished", "step_failed"):
            for s in reversed(steps):
                if s["name"] == e["step"] and s["ok"] is None:
                    s["ok"] = e["kind"] == "step_finished"
                    s["duration_s"] = e["t_s"] - s["t_start_s"]
                    if not s["ok"]:
                        s["reason"] = e["message"].split("failed: ", 1)[-1]
                    break
    return steps


def _errors(chans: dict[int, _Channel]) -> dict[str, dict]:
    """Tracking-error figures per arm from the recovered /arms/ARM/tracking_error messages."""
    # lazy: numpy and the log's statistics (~0.2 s), for a truncated log only
    import numpy as np

    from fondue_cli.logs.cdr import joint_state_template
    from fondue_cli.logs.stats import figures

    tpl = joint_state_template(ch.ERROR_NAMES, velocities=False, efforts=False)
    out = {}
    for c in chans.values():
        if not c.topic.endswith("/tracking_error") or not c.data:
            continue
        arm = c.topic.split("/")[2]
        whole = [d for d in c.data if len(d) == tpl.size]
        if not whole:
            continue
        v = tpl.decode(b"".join(whole))["position"]
        ok = np.isfinite(v).all(axis=1)
        out[arm] = {"position_error_m": figures(v[ok, 0]), "orientation_error_rad": figures(v[ok, 1]),
                    "samples": int(ok.sum())}
    return out
