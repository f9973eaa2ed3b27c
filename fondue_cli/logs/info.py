"""What ``fondue log inspect`` shows: a log's facts from its summary section alone.

A complete MCAP ends with a footer that points at its summary section and at the summary
offsets (where each group of summary records starts). :func:`read_info` reads the footer,
the offsets, then only the groups it needs — schemas, channels, statistics, metadata and
attachment indexes — and the few metadata records fondue writes; it never reads a chunk, so
its time does not grow with the log (the chunk index, which does, is skipped).

A log without a valid footer (the run was killed, the disk filled) is *truncated*:
:func:`read_info` then scans what is there (:mod:`fondue_cli.logs.recover`) and says so.
Bad input — a missing file, not an MCAP — raises :class:`~fondue_cli.errors.FondueError`.

This module imports no numpy: ``fondue log inspect`` starts in about a tenth of a second.
"""

from __future__ import annotations

import io
import os
import struct
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import AttachmentIndex, Channel, Metadata, MetadataIndex, Schema, Statistics

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.logs import channels as ch
from fondue_cli.logs.facts import ChannelInfo, LogInfo, decode_metadata
from fondue_cli.logs.recover import scan

MAGIC = b"\x89MCAP0\r\n"
FOOTER_RECORD = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
OP_SCHEMA, OP_CHANNEL, OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX = 0x03, 0x04, 0x08, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_FOOTER = 0x0B, 0x0C, 0x0D, 0x0E, 0x02
_WANTED = (OP_SCHEMA, OP_CHANNEL, OP_STATISTICS, OP_METADATA_INDEX, OP_ATTACHMENT_INDEX)
_FONDUE_META = (ch.META_RUN, ch.META_PLAN, ch.META_SUMMARY, ch.META_REPORT, "fondue.repair")


def check_file(path: str | os.PathLike) -> Path:
    """The path of an existing, readable file that starts like an MCAP, else FondueError."""
    p = Path(path)
    if not p.exists():
        from fondue_cli.logs.writer import partial_path  # lazy: the writer brings Pinocchio, ~0.5 s

        hint = "check the path; logs are written by `fondue run --log FILE.mcap` and `fondue plan -o FILE.mcap`"
        if partial_path(p).exists():
            hint = (f"{partial_path(p)} exists: the run writing it did not finish; inspect or "
                    f"repair that file (fondue log repair {partial_path(p)} -o {p})")
        raise FondueError([Diagnostic(f"{p}: no such file", hint=hint)], exit_code=2)
    if p.is_dir():
        raise FondueError([Diagnostic(f"{p}: is a directory, not an MCAP log")], exit_code=2)
    try:
        with open(p, "rb") as f:
            head = f.read(len(MAGIC))
    except OSError as err:
        raise FondueError([Diagnostic(f"{p}: cannot be read: {err.strerror}")], exit_code=2) from None
    if head != MAGIC:
        what = "empty" if not head else "not an MCAP file (it does not start with the MCAP magic bytes)"
        raise FondueError([Diagnostic(f"{p}: {what}", hint="fondue logs are MCAP files written by "
                                      "`fondue run --log` and `fondue plan -o X.mcap`")], exit_code=2)
    return p


def read_info(path: str | os.PathLike) -> LogInfo:
    """The facts of the log at ``path`` from its summary; a scan if it is truncated."""
    p = check_file(path)
    size = p.stat().st_size
    with open(p, "rb") as f:
        profile = _profile(f)
        problem = _footer_problem(f, size)
        if problem is None:
            info = _from_summary(f, p, size, profile)
            if info is not None:
                return info
            problem = "it has a footer but no summary section (written without one)"
    return scan(p, problem, profile)


def _profile(f) -> str:
    """The Header record's profile (right after the magic)."""
    f.seek(len(MAGIC))
    head = f.read(9)
    if len(head) < 9 or head[0] != 0x01:
        return ""
    (length,) = struct.unpack("<Q", head[1:9])
    body = f.read(min(length, 4096))
    if len(body) < 4:
        return ""
    (n,) = struct.unpack("<I", body[:4])
    return body[4:4 + n].decode("utf-8", "replace")


def _footer_problem(f, size: int) -> str | None:
    """None if the file ends with a footer and the magic, else what is wrong."""
    if size < 2 * len(MAGIC) + FOOTER_RECORD:
        return "it ends before its first records are complete"
    f.seek(size - len(MAGIC) - FOOTER_RECORD)
    tail = f.read(FOOTER_RECORD + len(MAGIC))
    if tail[-len(MAGIC):] != MAGIC or tail[0] != OP_FOOTER:
        return "it has no footer: the writer did not close it (the run was killed or crashed)"
    return None


def _footer(f, size: int) -> tuple[int, int]:
    f.seek(size - len(MAGIC) - FOOTER_RECORD + 9)
    summary_start, offset_start = struct.unpack("<QQ", f.read(16))
    return summary_start, offset_start


def _records(data: bytes):
    """(opcode, body) of each record in ``data`` (a run of whole records)."""
    pos, n = 0, len(data)
    while pos + 9 <= n:
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        yield opcode, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def _parse(opcode: int, body: bytes):
    cls: Any = {OP_SCHEMA: Schema, OP_CHANNEL: Channel, OP_STATISTICS: Statistics, OP_METADATA: Metadata,
           OP_METADATA_INDEX: MetadataIndex, OP_ATTACHMENT_INDEX: AttachmentIndex}[opcode]
    return cls.read(ReadDataStream(io.BytesIO(body)))


def _from_summary(f, p: Path, size: int, profile: str) -> LogInfo | None:
    summary_start, offset_start = _footer(f, size)
    if summary_start == 0:
        return None
    footer_at = size - len(MAGIC) - FOOTER_RECORD
    groups: list[tuple[int, int]] = []
    if offset_start:
        f.seek(offset_start)
        for opcode, body in _records(f.read(footer_at - offset_start)):
            if opcode == OP_SUMMARY_OFFSET:
                group_op, start, length = struct.unpack_from("<BQQ", body)
                if group_op in _WANTED:
                    groups.append((start, length))
    else:  # no offsets: read the whole summary section
        groups.append((summary_start, (offset_start or footer_at) - summary_start))
    schemas, chans, stats, meta_index, attach = {}, {}, None, [], []
    for start, length in groups:
        f.seek(start)
        for opcode, body in _records(f.read(length)):
            if opcode not in _WANTED:
                continue
            rec = _parse(opcode, body)
            if opcode == OP_SCHEMA:
                schemas[rec.id] = rec
            elif opcode == OP_CHANNEL:
                chans[rec.id] = rec
            elif opcode == OP_STATISTICS:
                stats = rec
            elif opcode == OP_METADATA_INDEX:
                meta_index.append(rec)
            else:
                attach.append(rec.name)
    if stats is None:
        return None
    duration = (stats.message_end_time - stats.message_start_time) / 1e9 if stats.message_count else 0.0
    channels = []
    for cid, c in sorted(chans.items()):
        count = stats.channel_message_counts.get(cid, 0)
        schema = schemas.get(c.schema_id)
        channels.append(ChannelInfo(c.topic, schema.name if schema else "", c.message_encoding, count,
                                    count / duration if duration > 0 else None))
    metadata = {}
    for mi in meta_index:
        if mi.name in _FONDUE_META:
            f.seek(mi.offset)
            blob = f.read(mi.length)
            for opcode, body in _records(blob):
                if opcode == OP_METADATA:
                    metadata[mi.name] = decode_metadata(_parse(opcode, body).metadata)
    return LogInfo(str(p), size, profile, True, False, None,
                   stats.message_start_time if stats.message_count else None,
                   stats.message_end_time if stats.message_count else None,
                   stats.message_count, stats.chunk_count, channels, metadata, attach)
