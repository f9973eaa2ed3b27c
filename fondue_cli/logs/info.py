"""What ``fondue log inspect`` shows: a log's facts from its summary section alone.

A complete MCAP ends with a footer that points at its summary section and at the summary
offsets (where each group of summary records starts). :func:`read_info` reads the footer,
the offsets, then only the groups it needs — schemas, channels, statistics, metadata and
attachment indexes — and the few metadata records fondue writes; it never reads a chunk, so
its time does not grow with the log (the chunk index, which does, is skipped).

A log without a valid footer (the run was killed, the disk filled) is *truncated*:
:func:`read_info` then scans what is there (:mod:`fondue_cli.logs.recover`) and says so.
Bad input — a missing file, not an MCAP — raises :class:`~fondue_cli.errors.FondueError`.

Integrity: the summary section's CRC (in the footer) is always checked — a summary that
fails it is not believed, and the log is scanned instead. With ``verify`` (what ``fondue log
inspect`` does unless ``--quick``) the data section's CRC is checked too, one pass over the
bytes without decompressing anything; only when it fails is every chunk decompressed and
checked against its own CRC, to name the damaged ones with their time ranges and message
counts (:class:`~fondue_cli.logs.recover.Damage`) — as for a file written without a data
section CRC, whose chunks are each checked.

This module imports no numpy: ``fondue log inspect`` starts in about a tenth of a second.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import AttachmentIndex, Channel, Metadata, MetadataIndex, Schema, Statistics

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.logs import channels as ch
from fondue_cli.logs.facts import ChannelInfo, LogInfo, decode_metadata
from fondue_cli.logs.recover import Damage, Index, Recovery, describe_damage, iter_records, scan

MAGIC = b"\x89MCAP0\r\n"
FOOTER_RECORD = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
OP_SCHEMA, OP_CHANNEL, OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX = 0x03, 0x04, 0x08, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_FOOTER = 0x0B, 0x0C, 0x0D, 0x0E, 0x02
OP_DATA_END = 0x0F
DATA_END_RECORD = 1 + 8 + 4  # opcode, length, data_section_crc
_WANTED = (OP_SCHEMA, OP_CHANNEL, OP_STATISTICS, OP_METADATA_INDEX, OP_ATTACHMENT_INDEX)
_FONDUE_META = (ch.META_RUN, ch.META_PLAN, ch.META_SUMMARY, ch.META_REPORT, ch.META_SEGMENTATION, "fondue.repair")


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


def read_info(path: str | os.PathLike, verify: bool = False) -> LogInfo:
    """The facts of the log at ``path`` from its summary; a scan if it is truncated or its
    summary is damaged. ``verify``: also check every byte of the data section (module
    docstring); damaged chunks are then in ``info.damaged`` and ``info.complete`` is False."""
    p = check_file(path)
    size = p.stat().st_size
    with open(p, "rb") as f:
        profile = _profile(f)
        problem = _footer_problem(f, size)
        if problem is None:
            bad = _summary_damage(f, size)
            if bad is not None:
                return scan(p, f"its summary section is damaged ({bad.why}); what follows is from a scan "
                            "of the data", profile, truncated=False, damaged=[bad])
            try:
                info = _from_summary(f, p, size, profile)
            except Exception as err:
                bad = Damage("summary", _footer(f, size)[0], 0, f"it does not parse: {type(err).__name__}")
                return scan(p, "its summary section is damaged; what follows is from a scan of the data",
                            profile, truncated=False, damaged=[bad])
            if info is not None:
                if verify:
                    _verify(f, p, size, info)
                return info
            problem = "it has a footer but no summary section (written without one)"
    return scan(p, problem, profile)


def _summary_damage(f, size: int) -> Damage | None:
    """A Damage if the summary section (and the footer's fields) fail the footer's CRC."""
    footer_at = size - len(MAGIC) - FOOTER_RECORD
    summary_start, _ = _footer(f, size)
    f.seek(footer_at + 1 + 8 + 8 + 8)
    (crc,) = struct.unpack("<I", f.read(4))
    if summary_start == 0:
        return None
    if not len(MAGIC) <= summary_start <= footer_at:
        return Damage("summary", footer_at, FOOTER_RECORD, f"the footer points at byte {summary_start}, "
                      "outside the file")
    if crc == 0:  # written without a summary CRC
        return None
    f.seek(summary_start)
    actual = zlib.crc32(f.read(footer_at + 1 + 8 + 8 + 8 - summary_start))
    if actual != crc:
        return Damage("summary", summary_start, footer_at + FOOTER_RECORD - summary_start,
                      f"CRC mismatch: stored {crc:08x}, computed {actual:08x}")
    return None


def summary_index(path: str | os.PathLike) -> Index | None:
    """What an intact summary says about the data (schemas, channels, chunk offsets), for a
    walk of a damaged log; None when there is no summary that passes its CRC."""
    from mcap.reader import make_reader

    p = Path(path)
    size = p.stat().st_size
    with open(p, "rb") as f:
        if _footer_problem(f, size) is not None or _summary_damage(f, size) is not None:
            return None
        summary_start, _ = _footer(f, size)
        if summary_start == 0:
            return None
        try:
            f.seek(0)
            summary = make_reader(f).get_summary()
        except Exception:
            return None
    if summary is None:
        return None
    return Index(dict(summary.schemas), dict(summary.channels),
                 {c.chunk_start_offset: c for c in summary.chunk_indexes}, summary_start)


def _verify(f, p: Path, size: int, info: LogInfo) -> None:
    """Check the data section's CRC; if it fails, find the damaged chunks and records."""
    import mmap

    summary_start, _ = _footer(f, size)
    data_end = summary_start - DATA_END_RECORD
    f.seek(data_end)
    tail = f.read(DATA_END_RECORD)
    stored = struct.unpack_from("<I", tail, 9)[0] if tail[:1] == bytes([OP_DATA_END]) else 0
    if stored:
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            actual = zlib.crc32(memoryview(mm)[:data_end])
        finally:
            mm.close()
        if actual == stored:
            info.verified = True
            return
    rec = Recovery()
    for _ in iter_records(p, rec, index=summary_index(p), contents=False):
        pass
    info.verified = True
    damaged = rec.damaged
    if not damaged and stored:
        damaged = [Damage("bytes", 0, data_end, "the data section fails its CRC though every chunk "
                          "passes its own: a byte outside the chunks (metadata, an index) is damaged")]
    if damaged:
        start = _run_start(info)
        info.damaged = [d.as_dict(start) for d in damaged]
        info.complete = False
        info.problem = describe_damage(info.damaged)


def _run_start(info: LogInfo) -> int | None:
    run = info.metadata.get(ch.META_RUN) or {}
    try:
        return int(run["start_ns"])
    except (KeyError, TypeError, ValueError):
        return info.start_ns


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
    magic, footer = tail[-len(MAGIC):] == MAGIC, tail[0] == OP_FOOTER and tail[1:9] == bytes([20]) + bytes(7)
    if magic and not footer:
        return "its footer is damaged (the file ends with the MCAP magic, but not after a footer record)"
    if footer and not magic:
        return "its closing magic bytes are damaged"
    if not magic:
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
                                    count / duration if duration > 0 else None, dict(c.metadata)))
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
