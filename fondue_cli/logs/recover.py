"""Reading a truncated or damaged log: every record that is whole, and what is not.

A writer killed mid-run leaves the header, the metadata written at the start and every
chunk it had closed (at most about a second of data is lost), but no summary. A flipped bit
on a disk or in a copy damages one chunk (or one record) and nothing else. :func:`iter_records`
walks the file record by record (opcode, length, body — the MCAP project's record classes
parse each body) and yields the records of every chunk that decompresses and matches its
CRC; a chunk that does not, or a record that does not parse, is skipped and described in
:attr:`Recovery.damaged` (:class:`Damage`: where, which message times, how many messages its
message indexes say it held, why), and the walk goes on with the record after it. When a
length field itself is damaged, the walk resumes at the next chunk: the summary's chunk
index says where (:class:`Index`, when the summary is intact), otherwise the next place
whose bytes read as a chunk header and whose chunk passes its CRC. The walk ends at the data
section's end, or where the file stops being whole (:attr:`Recovery.stopped`).

:func:`scan` turns the records into the same :class:`~fondue_cli.logs.facts.LogInfo` as a
complete log, with ``truncated`` (no footer) or ``damaged`` parts set.
"""

from __future__ import annotations

import io
import mmap
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fondue_cli.logs import channels as ch
from fondue_cli.logs.facts import ChannelInfo, LogInfo, decode_metadata

MAGIC_SIZE = 8
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_METADATA, OP_DATA_END = 0x07, 0x09, 0x0C, 0x0F
KNOWN_OPCODES = frozenset(range(0x01, 0x10))
#: Largest chunk fondue decompresses: its writers cut chunks at 1 MiB; a damaged size field
#: must not make it allocate gigabytes.
MAX_CHUNK_BYTES = 256 << 20
#: A chunk header: start, end, uncompressed size (u64), CRC (u32), then the compression's name.
_CHUNK_NAMES = (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4")
_CHUNK_NAME_AT = 9 + 8 + 8 + 8 + 4  # bytes from a chunk record's opcode to its compression name
_NAMES = {OP_HEADER: "Header", OP_SCHEMA: "Schema", OP_CHANNEL: "Channel", OP_MESSAGE: "Message",
          OP_CHUNK: "Chunk", OP_MESSAGE_INDEX: "MessageIndex", OP_ATTACHMENT: "Attachment",
          OP_METADATA: "Metadata", OP_DATA_END: "DataEnd", OP_FOOTER: "Footer"}


@dataclass
class Damage:
    """A part of a log that cannot be read.

    ``what``: ``chunk`` (does not decompress, or fails its CRC), ``record`` (a record that does
    not parse or fails its CRC), ``header`` (a chunk's damaged length field, read around: nothing
    lost), ``bytes`` (skipped to find the next chunk after a damaged record header),
    ``summary`` (the summary section fails its CRC); ``offset`` and ``length`` in
    bytes; ``start_ns``/``end_ns`` the chunk's message times (ns since the epoch), when known;
    ``messages`` how many messages it held (from its message indexes), None if unknown.
    """

    what: str
    offset: int
    length: int
    why: str
    start_ns: int | None = None
    end_ns: int | None = None
    messages: int | None = None

    def as_dict(self, start_ns: int | None = None) -> dict:
        """The facts, with times also in s since ``start_ns`` (the run's start)."""
        d = {"what": self.what, "offset": self.offset, "length": self.length, "why": self.why,
             "messages": self.messages, "start_ns": self.start_ns, "end_ns": self.end_ns}
        if start_ns is not None and self.start_ns is not None and self.end_ns is not None:
            d["t_start_s"] = (self.start_ns - start_ns) / 1e9
            d["t_end_s"] = (self.end_ns - start_ns) / 1e9
        return d


@dataclass
class Recovery:
    """Filled while :func:`iter_records` runs."""

    stopped: str | None = None  # why the walk stopped before the data section's end, None if it did not
    records: int = 0
    bytes_read: int = 0
    damaged: list[Damage] = field(default_factory=list)
    chunks: int = 0  # chunks read whole

    @property
    def dropped_messages(self) -> int:
        """Messages of the damaged chunks, as far as their message indexes say."""
        return sum(d.messages or 0 for d in self.damaged)


@dataclass
class Index:
    """What an intact summary section tells a walk: the schemas and channels (so that the
    chunks after a damaged first one can still be decoded) and where every chunk starts."""

    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunks: dict = field(default_factory=dict)  # start offset -> mcap ChunkIndex
    data_end: int | None = None  # where the summary starts: the walk ends there

    @property
    def chunk_starts(self) -> list[int]:
        return sorted(self.chunks)


def _parse(opcode: int, body: bytes):
    from mcap.data_stream import ReadDataStream
    from mcap.records import Attachment, Channel, Chunk, Header, Message, MessageIndex, Metadata, Schema

    stream = ReadDataStream(io.BytesIO(body))
    if opcode == OP_MESSAGE:
        return Message.read(stream, len(body))
    cls: Any = {OP_HEADER: Header, OP_SCHEMA: Schema, OP_CHANNEL: Channel, OP_METADATA: Metadata,
           OP_ATTACHMENT: Attachment, OP_CHUNK: Chunk, OP_MESSAGE_INDEX: MessageIndex}[opcode]
    return cls.read(stream)


def _chunk_records(chunk, validate_crc: bool, contents: bool) -> list:
    """The records of a chunk (CRC checked), or raise why it cannot be read."""
    from mcap.stream_reader import breakup_chunk, get_chunk_data_stream

    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(f"its size field says {chunk.uncompressed_size} bytes uncompressed, "
                         f"more than any chunk fondue writes")
    if chunk.compression not in ("zstd", "lz4", ""):
        raise ValueError(f"unknown compression {chunk.compression!r}")
    if not contents:
        get_chunk_data_stream(chunk, validate_crc=validate_crc)
        return []
    return breakup_chunk(chunk, validate_crc=validate_crc)


def _why(err: BaseException) -> str:
    from mcap.stream_reader import CRCValidationError

    if isinstance(err, CRCValidationError):
        return f"CRC mismatch (stored {err.expected:08x}, computed {err.actual:08x})"
    text = str(err)
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def iter_records(path: str | Path, rec: Recovery, validate_crcs: bool = True, index: Index | None = None,
                 contents: bool = True):
    """Header, Schema, Channel, Message, Metadata, Attachment records, in file order.

    Damaged chunks and records are skipped and recorded in ``rec.damaged``; the walk stops
    quietly at the data section's end or where the file is cut off (``rec.stopped``).
    ``index``: from an intact summary (schemas and channels are yielded first; resync by
    its chunk offsets). ``contents`` False checks chunks without parsing their records.
    """
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

    keep = (Header, Schema, Channel, Message, Metadata, Attachment)
    seeded = index is None  # the summary's schemas and channels come right after the header

    def seed():
        nonlocal seeded
        seeded = True
        yield from index.schemas.values()
        yield from index.channels.values()

    with open(path, "rb") as f:
        size = f.seek(0, 2)
        if size <= MAGIC_SIZE:
            rec.stopped = "the file ends after its magic bytes"
            return
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            end = min(size, index.data_end) if index is not None and index.data_end else size
            pos = MAGIC_SIZE
            last_chunk: Damage | None = None  # the chunk before the message indexes being read
            while pos < end:
                if pos + 9 > end:
                    rec.stopped = f"the file ends inside a record header at byte {pos}"
                    break
                opcode = mm[pos]
                (length,) = struct.unpack_from("<Q", mm, pos + 1)
                if opcode == OP_CHUNK:  # a damaged length field: the index (or the chunk itself) knows
                    real = _chunk_length(mm, pos, length, end, index)
                    if real != length:
                        rec.damaged.append(Damage("header", pos, 9, f"the length field of the chunk record says "
                                                  f"{length} bytes, the chunk is {real}: read by its real size",
                                                  messages=0))
                        length = real
                if opcode not in KNOWN_OPCODES or pos + 9 + length > end:
                    nxt = _resync(mm, pos, end, index, validate_crcs)
                    if nxt is None:
                        if opcode in KNOWN_OPCODES and index is None:
                            rec.stopped = (f"the {_NAMES.get(opcode, 'record')} record at byte {pos} is "
                                           f"cut off: it needs {length} bytes, the file has {end - pos - 9}")
                        else:
                            rec.stopped = f"unreadable record header at byte {pos} (opcode 0x{opcode:02x})"
                            rec.damaged.append(Damage("bytes", pos, end - pos, rec.stopped))
                        break
                    why = (f"unreadable record header at byte {pos} (opcode 0x{opcode:02x}, length {length}); "
                           f"resumed at the next chunk, byte {nxt}")
                    lost = [c for s, c in sorted((index.chunks if index else {}).items()) if pos <= s < nxt]
                    rec.damaged += [Damage("chunk", c.chunk_start_offset, c.chunk_length, why,
                                           c.message_start_time, c.message_end_time, _indexed_messages(mm, c))
                                    for c in lost] or [Damage("bytes", pos, nxt - pos, why)]
                    pos = nxt
                    last_chunk = None
                    continue
                body = mm[pos + 9:pos + 9 + length]
                rec.records += 1
                if opcode == OP_CHUNK:
                    try:
                        chunk = _parse(opcode, body)
                    except Exception as err:
                        last_chunk = Damage("chunk", pos, 9 + length, f"its header does not parse: {_why(err)}")
                        rec.damaged.append(last_chunk)
                    else:
                        try:
                            inner = _chunk_records(chunk, validate_crcs, contents)
                        except Exception as err:
                            last_chunk = Damage("chunk", pos, 9 + length, _why(err), chunk.message_start_time,
                                                chunk.message_end_time, 0)
                            rec.damaged.append(last_chunk)
                        else:
                            last_chunk = None
                            rec.chunks += 1
                            if not seeded:
                                yield from seed()
                            for r in inner:
                                if isinstance(r, keep):
                                    yield r
                elif opcode == OP_MESSAGE_INDEX:
                    if last_chunk is not None:
                        try:
                            mi = _parse(opcode, body)
                            last_chunk.messages = (last_chunk.messages or 0) + len(mi.records)
                        except Exception:
                            pass
                elif opcode in (OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_METADATA, OP_ATTACHMENT):
                    last_chunk = None
                    try:
                        r = _parse(opcode, body)
                        if opcode == OP_ATTACHMENT and validate_crcs:
                            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
                            if crc and zlib.crc32(body[:-4]) != crc:
                                raise ValueError(f"CRC mismatch (stored {crc:08x}, computed "
                                                 f"{zlib.crc32(body[:-4]):08x})")
                    except Exception as err:
                        rec.damaged.append(Damage("record", pos, 9 + length,
                                                  f"a {_NAMES[opcode]} record that does not parse: {_why(err)}"))
                    else:
                        if not seeded and opcode != OP_HEADER:
                            yield from seed()
                        yield r
                elif opcode in (OP_DATA_END, OP_FOOTER):
                    rec.bytes_read = pos + 9 + length
                    break
                pos += 9 + length
                rec.bytes_read = pos
        finally:
            mm.close()


def _chunk_length(mm, pos: int, length: int, end: int, index: Index | None) -> int:
    """The length of the chunk record at ``pos``: the summary's, or what its own fields add
    up to when the length field disagrees and the record after that place is whole."""
    if index is not None and pos in index.chunks:
        return int(index.chunks[pos].chunk_length) - 9
    try:
        at = pos + 9 + 8 + 8 + 8 + 4
        (name_len,) = struct.unpack_from("<I", mm, at)
        (data_len,) = struct.unpack_from("<Q", mm, at + 4 + name_len)
    except struct.error:
        return length
    own = 8 + 8 + 8 + 4 + 4 + name_len + 8 + data_len
    nxt = pos + 9 + own
    if own != length and nxt + 9 <= end and mm[nxt] in KNOWN_OPCODES:
        (after,) = struct.unpack_from("<Q", mm, nxt + 1)
        if nxt + 9 + after <= end:
            return own
    return length


def _indexed_messages(mm, chunk_index) -> int | None:
    """How many messages the message indexes of a chunk (from the summary) list."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import MessageIndex

    n = 0
    try:
        for offset in chunk_index.message_index_offsets.values():
            (length,) = struct.unpack_from("<Q", mm, offset + 1)
            n += len(MessageIndex.read(ReadDataStream(io.BytesIO(mm[offset + 9:offset + 9 + length]))).records)
    except Exception:
        return None
    return n


def _resync(mm, pos: int, end: int, index: Index | None, validate_crcs: bool) -> int | None:
    """Where the next readable chunk after ``pos`` starts, or None."""
    if index is not None:
        return next((s for s in index.chunk_starts if s > pos), None)
    search = pos + 1
    while search < end:
        hits = [h for h in (mm.find(name, search + _CHUNK_NAME_AT, end) for name in _CHUNK_NAMES) if h >= 0]
        if not hits:
            return None
        start = min(hits) - _CHUNK_NAME_AT
        search = start + 1
        if mm[start] != OP_CHUNK:
            continue
        (length,) = struct.unpack_from("<Q", mm, start + 1)
        if start + 9 + length > end:
            continue
        try:
            _chunk_records(_parse(OP_CHUNK, mm[start + 9:start + 9 + length]), validate_crcs, False)
        except Exception:
            continue
        return start
    return None


@dataclass
class _Channel:
    topic: str
    schema: str
    encoding: str
    schema_id: int
    count: int = 0
    data: list = field(default_factory=list)  # payloads kept for decoding (errors, events)
    metadata: dict = field(default_factory=dict)


def scan(path: Path, problem: str, profile: str, truncated: bool = True, index: Index | None = None,
         damaged: list[Damage] | None = None) -> LogInfo:
    """A :class:`LogInfo` from the records that can be read: of a truncated log (no footer),
    or of one whose summary is damaged (``truncated`` False; ``damaged`` says what is)."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema

    rec = Recovery(damaged=list(damaged or []))
    schemas: dict[int, Schema] = {}
    chans: dict[int, _Channel] = {}
    metadata: dict[str, dict] = {}
    attachments: list[str] = []
    t0: int | None = None
    t1: int | None = None
    total = 0
    for r in iter_records(path, rec, index=index):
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
            chans.setdefault(r.id, _Channel(r.topic, s.name if s else "", r.message_encoding, r.schema_id,
                                            metadata=dict(r.metadata)))
        elif isinstance(r, Schema):
            schemas[r.id] = r
        elif isinstance(r, Metadata):
            if r.name != ch.META_TASK:
                metadata[r.name] = decode_metadata(r.metadata)
        elif isinstance(r, Attachment):
            attachments.append(r.name)
    duration = (t1 - t0) / 1e9 if t0 is not None and t1 is not None else 0.0  # both set iff total
    channels = [ChannelInfo(c.topic, c.schema, c.encoding, c.count, c.count / duration if duration > 0 else None,
                            c.metadata) for _, c in sorted(chans.items())]
    start = t0_run(metadata, t0)
    events = _events(chans, schemas, start)
    damage = [d.as_dict(start) for d in rec.damaged]
    recovered = {
        "messages": total,
        "bytes_read": rec.bytes_read,
        "stopped_at": rec.stopped,
        "arms": _errors(chans),
        "steps": steps_from_events(events),
        "errors": [e for e in events if e["level"] in ("error", "fatal")],
        "damaged": damage,
        "dropped_messages": rec.dropped_messages,
    }
    if damage and not problem:
        problem = describe_damage(damage)
    size = path.stat().st_size
    return LogInfo(str(path), size, profile, False, truncated, problem, t0, t1, total, rec.chunks, channels,
                   metadata, attachments, events, recovered, damage)


def describe_damage(damage: list[dict]) -> str:
    """One sentence for the damaged parts of a log (chunks with their times and messages)."""
    chunks = [d for d in damage if d["what"] == "chunk"]
    parts = []
    if chunks:
        lost = sum(d["messages"] or 0 for d in chunks)
        parts.append(f"{len(chunks)} damaged chunk{'s' if len(chunks) != 1 else ''} ({lost} messages)")
    other = [d for d in damage if d["what"] != "chunk"]
    for d in other:
        parts.append(f"{d['what']} at byte {d['offset']}: {d['why']}")
    return "; ".join(parts)


def t0_run(metadata: dict, first_ns: int | None) -> int | None:
    """The run's start (ns since the epoch): from ``fondue.run``, else the first message."""
    run = metadata.get(ch.META_RUN) or {}
    try:
        return int(run["start_ns"])
    except (KeyError, TypeError, ValueError):
        return first_ns


def _events(chans: dict[int, _Channel], schemas: dict, start_ns: int | None) -> list[dict]:
    """The /events log lines, decoded with the schema stored in the file (protobuf)."""
    from mcap_protobuf.decoder import DecoderFactory

    out = []
    for c in chans.values():
        if c.topic != ch.EVENTS or not c.data:
            continue
        schema = schemas.get(c.schema_id)
        decoder = DecoderFactory().decoder_for(c.encoding, schema) if schema is not None else None
        if decoder is None:
            continue
        for data in c.data:
            try:
                m = decoder(data)
            except Exception:
                continue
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
