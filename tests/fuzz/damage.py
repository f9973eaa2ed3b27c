"""Damaged copies of a real log: cut off, bytes flipped inside chunks, in a chunk's length
field, in the metadata before the chunks, in the summary, in the footer, a zeroed block.

:func:`layout` reads the intact log's chunks (offset, length, messages) with the MCAP
project's reader; each :class:`DamagedLog` knows which chunks it touched, so the messages
an ideal repair recovers — every message of every chunk that is whole and untouched — are
known, and the fuzzer compares ``fondue log repair``'s count with it.
"""

from __future__ import annotations

import io
import random
import struct
from dataclasses import dataclass
from pathlib import Path

KINDS = ("cut", "chunk", "chunks", "length", "metadata", "summary", "footer", "zeros", "cut+chunk")


@dataclass(frozen=True)
class Layout:
    size: int
    chunks: tuple[tuple[int, int, int], ...]  # (offset, length, messages) in file order
    first_chunk: int
    summary_start: int
    messages: int


@dataclass(frozen=True)
class DamagedLog:
    kind: str
    what: str
    data: bytes
    ideal: int  # messages of the chunks left whole and untouched

    @property
    def label(self) -> str:
        return f"log [{self.kind}] {self.what}"


def layout(path: Path) -> Layout:
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import MessageIndex

    data = path.read_bytes()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = []
    for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        n = 0
        for off in c.message_index_offsets.values():
            (length,) = struct.unpack_from("<Q", data, off + 1)
            n += len(MessageIndex.read(ReadDataStream(io.BytesIO(data[off + 9:off + 9 + length]))).records)
        chunks.append((c.chunk_start_offset, c.chunk_length, n))
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    return Layout(len(data), tuple(chunks), chunks[0][0], summary_start, summary.statistics.message_count)


def _ideal(lay: Layout, touched: list[tuple[int, int]], cut: int | None) -> int:
    """Messages of the chunks that no touched range overlaps and that end before the cut."""
    total = 0
    for off, length, n in lay.chunks:
        if cut is not None and off + length > cut:
            continue
        if any(a < off + length and off < b for a, b in touched):
            continue
        total += n
    return total


def damaged(original: bytes, lay: Layout, kind: str, rng: random.Random) -> DamagedLog:
    """One damaged copy of ``original`` (the bytes of the log of ``lay``)."""
    data = bytearray(original)
    touched: list[tuple[int, int]] = []
    cut = None

    def flip(at: int) -> None:
        data[at] ^= 1 << rng.randrange(8)

    body = [(off + 40, off + length) for off, length, _ in lay.chunks if length > 60]  # past the header
    what = ""
    if kind in ("cut", "cut+chunk"):
        cut = rng.randrange(lay.first_chunk, lay.size - 1)
        what = f"cut at byte {cut} of {lay.size}"
    if kind in ("chunk", "chunks", "cut+chunk"):
        for _ in range(1 if kind != "chunks" else rng.randrange(2, 5)):
            a, b = _pick(rng, body)
            at = rng.randrange(a, b)
            flip(at)
            touched.append((at, at + 1))
        what = (what + "; " if what else "") + f"bits flipped at bytes {sorted(t[0] for t in touched)}"
    elif kind == "length":
        off, _, _ = _pick(rng, [c for c in lay.chunks])
        at = off + 1 + rng.randrange(2, 5)  # a byte of the length field that matters
        flip(at)
        what = f"a bit of the length field of the chunk at byte {off} flipped"
    elif kind == "metadata":
        at = rng.randrange(8 + 9, lay.first_chunk)
        flip(at)
        what = f"a bit flipped at byte {at}, before the first chunk (header, metadata, attachment)"
    elif kind == "summary":
        at = rng.randrange(lay.summary_start, lay.size - 8 - 29)
        flip(at)
        what = f"a bit flipped at byte {at}, in the summary"
    elif kind == "footer":
        at = rng.randrange(lay.size - 8 - 29, lay.size)
        flip(at)
        what = f"a bit flipped at byte {at}, in the footer"
    elif kind == "zeros":
        at = rng.randrange(lay.first_chunk, lay.summary_start - 4096)
        data[at:at + 4096] = bytes(4096)
        touched.append((at, at + 4096))
        what = f"4 KiB zeroed at byte {at}"
    out = bytes(data[:cut]) if cut is not None else bytes(data)
    return DamagedLog(kind, what, out, _ideal(lay, touched, cut))


def _pick(rng: random.Random, seq):
    return seq[rng.randrange(len(seq))]


def damaged_logs(original: bytes, lay: Layout, n: int, seed: int) -> list[DamagedLog]:
    """``n`` damaged copies, the kinds in turn."""
    rng = random.Random(f"{seed}:log")
    return [damaged(original, lay, KINDS[i % len(KINDS)], rng) for i in range(n)]
