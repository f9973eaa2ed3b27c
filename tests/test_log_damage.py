"""Logs that say what they are (issue 15, items 3, 4, 9): a flipped byte in a chunk, in the
summary or in a length field, a cut-off file; inspect names the damage, repair keeps every
intact chunk, every `log` command gives a clean answer, nothing draws an empty figure."""

from __future__ import annotations

import re
import struct

import pytest

from test_log_helpers import python_read, rerun_entities, write_run


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("damage") / "run.mcap")


@pytest.fixture(scope="module")
def layout(log):
    """The log's chunks (offset, length, messages from their message indexes) and total."""
    import io

    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import MessageIndex

    data = log.read_bytes()
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = []
    for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        n = 0
        for off in c.message_index_offsets.values():
            (length,) = struct.unpack_from("<Q", data, off + 1)
            n += len(MessageIndex.read(ReadDataStream(io.BytesIO(data[off + 9:off + 9 + length]))).records)
        chunks.append((c.chunk_start_offset, c.chunk_length, n, c.message_start_time, c.message_end_time))
    assert sum(c[2] for c in chunks) == summary.statistics.message_count
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)[0]
    return {"chunks": chunks, "total": summary.statistics.message_count, "summary": summary_start}


def _biggest(layout) -> int:
    """The index of the chunk with the most messages, not the first (schemas live there)."""
    chunks = layout["chunks"]
    return max(range(1, len(chunks)), key=lambda i: chunks[i][2])


def _damaged(log, tmp_path, name: str, flips: list[int], cut: int | None = None):
    data = bytearray(log.read_bytes())
    for at in flips:
        data[at] ^= 0x20
    out = tmp_path / f"{name}.mcap"
    out.write_bytes(bytes(data[:cut]))
    return out


def test_a_flipped_byte_in_a_chunk_is_named_with_its_time_range(log, layout, tmp_path, run_cli):
    """It was reported "complete ... 40018 messages": no CRC was checked."""
    i = _biggest(layout)
    off, length, n, t0, t1 = layout["chunks"][i]
    bad = _damaged(log, tmp_path, "chunk", [off + length // 2])
    r = run_cli("log", "inspect", str(bad))
    assert r.code == 1 and "internal error" not in r.err
    assert "DAMAGED MCAP log" in r.out and "complete" not in r.out.splitlines()[0]
    start = 1_765_000_000_000_000_000  # write_run's start_ns
    when = f"t = {(t0 - start) / 1e9:.3f} .. {(t1 - start) / 1e9:.3f} s, {n} messages"
    assert f"chunk at byte {off} (" in r.out and when in r.out, r.out
    assert f"{bad} is damaged" in r.err and "fondue log repair" in r.err
    quick = run_cli("log", "inspect", "--quick", str(bad))  # the summary alone cannot know
    assert quick.code == 0 and "complete MCAP log" in quick.out


def test_repair_skips_the_damaged_chunk_and_keeps_every_intact_one(log, layout, tmp_path, run_cli):
    """It kept 1,209 of 13,217 messages: everything after the bad chunk was dropped."""
    i = _biggest(layout)
    off, length, n, _, _ = layout["chunks"][i]
    bad = _damaged(log, tmp_path, "chunk", [off + length // 2])
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(bad), "-o", str(fixed))
    assert r.code == 0, r.err
    ideal = layout["total"] - n
    assert f"1 damaged chunk skipped, {n} messages dropped" in r.out and f"with {ideal} messages" in r.out
    assert sum(len(v) for v in python_read(fixed).values()) == ideal  # valid, CRCs checked
    assert run_cli("log", "inspect", str(fixed)).code == 0


def test_a_damaged_summary_is_not_believed_and_nothing_is_lost(log, layout, tmp_path, run_cli):
    bad = _damaged(log, tmp_path, "summary", [layout["summary"] + 200])
    r = run_cli("log", "inspect", str(bad))
    assert r.code == 1 and "summary" in r.out and "CRC mismatch" in r.out
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(bad), "-o", str(fixed))
    assert r.code == 0 and "summary section was damaged" in r.out
    assert sum(len(v) for v in python_read(fixed).values()) == layout["total"]


def test_a_damaged_chunk_length_is_read_around(log, layout, tmp_path, run_cli):
    off = layout["chunks"][_biggest(layout)][0]
    bad = _damaged(log, tmp_path, "length", [off + 3])  # the length field's third byte
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(bad), "-o", str(fixed))
    assert r.code == 0 and "nothing lost" in r.out
    assert sum(len(v) for v in python_read(fixed).values()) == layout["total"]


def test_a_cut_off_log_with_a_damaged_chunk_keeps_the_chunks_between(log, layout, tmp_path, run_cli):
    """No summary: the chunks after the damaged one are kept (their channels were defined in
    the chunks before it; a channel defined only in a damaged chunk cannot be, see below)."""
    chunks = layout["chunks"]
    cut_at = chunks[-3][0] + 100  # inside the third-last chunk
    off, length, n, _, _ = chunks[3]
    bad = _damaged(log, tmp_path, "cut", [off + length // 2], cut=cut_at)
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(bad), "-o", str(fixed))
    assert r.code == 0 and "truncated and damaged log" in r.out
    ideal = sum(c[2] for c in chunks[:-3]) - n
    assert sum(len(v) for v in python_read(fixed).values()) == ideal


def test_messages_whose_channel_only_a_damaged_chunk_defined_are_counted(log, layout, tmp_path, run_cli):
    chunks = layout["chunks"]
    off, length, n, _, _ = chunks[2]  # the first chunk of joint states: it defines their channels
    bad = _damaged(log, tmp_path, "cut", [off + length // 2], cut=chunks[-3][0] + 100)
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(bad), "-o", str(fixed))
    assert r.code == 0 and "intact messages of channels defined only in a damaged chunk left out" in r.out
    kept = sum(len(v) for v in python_read(fixed).values())
    orphans = int(re.search(r"(\d+) intact messages of channels", r.out).group(1))
    assert kept + orphans == sum(c[2] for c in chunks[:-3]) - n


@pytest.mark.parametrize("where", ["chunk", "summary", "footer", "cut", "garbage"])
def test_every_log_command_answers_cleanly_on_damage(where, log, layout, tmp_path, run_cli):
    chunks = layout["chunks"]
    size = log.stat().st_size
    flips = {"chunk": [c[0] + c[1] // 2 for c in chunks[1:4]], "summary": [layout["summary"] + 20],
             "footer": [size - 20], "cut": [], "garbage": list(range(8, size, 97))}[where]
    bad = _damaged(log, tmp_path, where, flips, cut=size // 2 if where == "cut" else None)
    for args in (("inspect",), ("inspect", "--json"), ("repair", "-o", str(tmp_path / "r.mcap")),
                 ("plot", "-o", str(tmp_path / "p.png")), ("view", "--rrd", str(tmp_path / "v.rrd"))):
        r = run_cli("log", args[0], str(bad), *args[1:])
        assert r.code in (0, 1), (args, r.err)
        assert "internal error" not in r.err and "Traceback" not in r.err, (args, r.err)
        out = tmp_path / (args[-1] if args[0] != "inspect" else "none")
        if r.code != 0 and args[0] != "inspect":
            assert not out.exists(), f"{args[0]} failed but wrote {out}"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporaries


def test_nothing_to_draw_is_an_error_not_an_empty_figure(log, layout, tmp_path, run_cli):
    """A log with nothing recoverable was drawn into an empty PNG, exit 0."""
    first_chunk = layout["chunks"][0][0]
    bad = tmp_path / "headonly.mcap"
    bad.write_bytes(log.read_bytes()[:first_chunk + 50])
    out = tmp_path / "p.png"
    r = run_cli("log", "plot", str(bad), "-o", str(out))
    assert r.code == 1 and "nothing in it can be drawn" in r.err
    assert not out.exists()


def test_view_rrd_of_a_damaged_log_shows_what_is_intact(log, layout, tmp_path, run_cli):
    i = _biggest(layout)
    off, length, _, _, _ = layout["chunks"][i]
    bad = _damaged(log, tmp_path, "chunk", [off + length // 2])
    out = tmp_path / "v.rrd"
    r = run_cli("log", "view", str(bad), "--rrd", str(out))
    assert r.code == 0 and "damaged" in r.out, r.err
    e = rerun_entities(out)
    assert "LineStrips3D:strips" in e["/fondue/right/measured_path"]
    assert "Scalars:scalars" in e["/arms/left/joint_states/effort"]
