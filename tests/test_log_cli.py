"""`fondue log inspect|repair|view|plot`, `fondue plan -o X.mcap` and a real simulated run
logged through the run loop's sink; bad input gets a message, never a traceback."""

from __future__ import annotations

import json

import pytest

from fondue_cli.logs import channels as ch

from test_log_helpers import ROOT, node_read, python_read, rerun_check, rerun_entities, write_run


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("cli") / "run.mcap")


@pytest.mark.parametrize("command", [("inspect",), ("view", "--rrd", "OUT"), ("plot", "-o", "OUT"),
                                     ("repair", "-o", "OUT")])
def test_bad_input_is_a_message_not_a_traceback(tmp_path, run_cli, command):
    out = str(tmp_path / "out")
    args = [a if a != "OUT" else out for a in command[1:]]
    missing = run_cli("log", command[0], str(tmp_path / "missing.mcap"), *args)
    assert missing.code == 2 and "no such file" in missing.err and "Traceback" not in missing.err
    text = tmp_path / "notes.mcap"
    text.write_text("fondue: 1\n")
    bad = run_cli("log", command[0], str(text), *args)
    assert bad.code == 2 and "not an MCAP file" in bad.err and "hint:" in bad.err
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    r = run_cli("log", command[0], str(empty), *args)
    assert r.code == 2 and "empty" in r.err
    r = run_cli("log", command[0], str(tmp_path), *args)
    assert r.code == 2 and "directory" in r.err


def test_missing_log_points_at_its_partial_file(tmp_path, run_cli):
    (tmp_path / "run.partial.mcap").write_bytes(b"\x89MCAP0\r\n")
    r = run_cli("log", "inspect", str(tmp_path / "run.mcap"))
    assert r.code == 2 and "run.partial.mcap exists" in r.err


def test_inspect_text_and_json(log, run_cli):
    r = run_cli("log", "inspect", str(log))
    assert r.code == 0, r.err
    assert "complete MCAP log" in r.out and "two-arms-meet" in r.out
    assert "track        ok 4.000 s" in r.out and "/arms/left/joint_states" in r.out and "1000.2 Hz" in r.out
    r = run_cli("log", "inspect", str(log), "--json")
    d = json.loads(r.out)
    assert d["complete"] and d["duration_s"] == pytest.approx(4.0)
    counts = {c["topic"]: c["messages"] for c in d["channels"]}
    assert counts[ch.TF] == 4001 and counts[ch.EVENTS] == 5
    assert d["metadata"][ch.META_SUMMARY]["warnings"] == 1


def test_inspect_reads_only_the_summary(log, tmp_path):
    """Chunks are never read: corrupting every chunk's bytes changes nothing inspect says."""
    from mcap.reader import make_reader

    from fondue_cli.logs.info import read_info

    data = bytearray(log.read_bytes())
    with open(log, "rb") as f:
        idx = make_reader(f).get_summary().chunk_indexes
    for c in idx:
        start = c.chunk_start_offset + 9 + 8 * 4 + 4 + len(c.compression) + 8 + 16
        data[start:c.chunk_start_offset + c.chunk_length] = bytes(c.chunk_start_offset + c.chunk_length - start)
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    a, b = read_info(log), read_info(broken)
    assert b.complete and a.channels == b.channels and a.metadata == b.metadata


def test_repair_of_a_complete_log_reindexes_it(log, tmp_path, run_cli):
    out = tmp_path / "copy.mcap"
    r = run_cli("log", "repair", str(log), "-o", str(out))
    assert r.code == 0 and "re-indexed" in r.out
    assert sum(len(v) for v in python_read(out).values()) == sum(len(v) for v in python_read(log).values())
    r = run_cli("log", "repair", str(log), "-o", str(log))
    assert r.code == 2 and "another file" in r.err


def test_plot_writes_a_png(log, tmp_path, run_cli):
    out = tmp_path / "run.png"
    r = run_cli("log", "plot", str(log), "-o", str(out))
    assert r.code == 0, r.err
    head = out.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    assert width > 1000 and height > 700


def test_view_rrd_has_the_layout_and_the_paths(log, tmp_path, run_cli):
    out = tmp_path / "view.rrd"
    r = run_cli("log", "view", str(log), "--rrd", str(out))
    assert r.code == 0, r.err
    e = rerun_entities(out)
    for arm in ("left", "right"):
        assert "LineStrips3D:strips" in e[f"/fondue/{arm}/planned_path"]
        assert "LineStrips3D:strips" in e[f"/fondue/{arm}/measured_path"]
        assert "Scalars:scalars" in e[f"/fondue/{arm}/torque_fraction"]
        assert "Scalars:scalars" in e[f"/arms/{arm}/tracking_error/position"]
        assert "Asset3D:blob" in e[f"/fondue/{arm}/robot/visual_geometries/panda_link4/visual_0"]  # the arm
        assert "Transform3D:quaternion" in e[f"/fondue/{arm}/robot/joints/panda_joint4"]
    assert "InstancePoses3D:translations" in e["/arms/left/pose"]
    assert "Measurements:values" in e["/sensors/pot/temperature"]
    assert "ViewportBlueprint:root_container" in e["/viewport"]  # the blueprint came along


def test_plan_writes_an_mcap_log(tmp_path, run_cli):
    out = tmp_path / "vase.mcap"
    r = run_cli("plan", str(ROOT / "tasks" / "vase.yaml"), "-o", str(out))
    assert r.code == 0, r.err
    assert "MCAP log" in r.out
    assert rerun_check(out).returncode == 0
    n = node_read(out)
    assert n["counts"]["/arms/right/target"] == 4001 and n["counts"][ch.TF] == 4001
    assert ch.META_PLAN in n["metadata"]
    from fondue_cli.logs.load import load_log

    data = load_log(out)
    assert {o["name"] for o in data.objects} == {"vase", "cap", "bottle"}
    vase = next(o for o in data.objects if o["name"] == "vase")
    assert vase["kind"] == "cylinder" and vase["size"] == pytest.approx([0.1, 0.1, 0.3])
    json_out = tmp_path / "vase.json"
    assert run_cli("plan", str(ROOT / "tasks" / "vase.yaml"), "-o", str(json_out)).code == 0
    assert json.loads(json_out.read_text())["task"] == "vase"


def test_a_simulated_run_through_the_sink(tmp_path):
    """The run side's loop feeding McapSink (writer process): steps, stop, figures."""
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.logs.info import read_info
    from fondue_cli.logs.run_sink import McapSink
    from fondue_cli.run.loop import run_task
    from fondue_cli.run.report import build_report
    from fondue_cli.task.load import load_task

    task = load_task(ROOT / "tasks" / "reach.yaml")
    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    sink = McapSink(tmp_path / "sim.mcap", task, info={"backend": "sim"})
    with SimBackend(specs, dt=task.dt, objects=task.objects.values()) as sim:
        result = run_task(task, sim, sink=sink)
    report = build_report(result, str(tmp_path / "sim.mcap"))
    path = sink.finish(report)
    assert rerun_check(path).returncode == 0
    info = read_info(path)
    s = info.metadata[ch.META_SUMMARY]
    steps = [x["name"] for x in s["steps"]]
    assert steps[:2] == ["approach", "settle"] and "track" in steps
    assert info.metadata[ch.META_REPORT]["ok"] == result.ok
    arm = next(iter(task.arms))
    if result.ok:
        assert s["arms"][arm]["position_error_m"]["max"] == pytest.approx(
            report["arms"][arm]["position_error_m"]["max"], rel=1e-9)
    n = sum(a.n for a in result.record.arms.values())
    counts = {c.topic: c.messages for c in info.channels}
    assert counts[ch.joints_topic(arm)] == n
