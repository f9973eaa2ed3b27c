"""The MCAP log of a run, read back by outside readers: the MCAP Python reader (CRCs
validated), Rerun's CLI (check, convert, rrd print) and Foxglove's @mcap/core in node."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs import channels as ch
from fondue_cli.robot import panda

from test_log_helpers import node_read, python_read, rerun_check, rerun_convert, rerun_entities, two_arm_run, write_run

ARMS = ("left", "right")
PER_SAMPLE = [ch.joints_topic(a) for a in ARMS] + [ch.error_topic(a) for a in ARMS] + \
    [ch.pose_topic(a) for a in ARMS] + [ch.target_topic(a) for a in ARMS] + [ch.TF, ch.TIMING]


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("log") / "run.mcap")


def test_renamed_on_close_and_no_partial_left(log):
    assert log.name == "run.mcap" and log.exists()
    assert not (log.parent / "run.partial.mcap").exists()


def test_python_reader_reads_every_message_with_crcs(log):
    _, plan, run = two_arm_run()
    msgs = python_read(log)
    n = len(run)
    for topic in PER_SAMPLE:
        assert len(msgs[topic]) == n, topic
    assert len(msgs[ch.temperature_topic("pot")]) == 40
    assert len(msgs[ch.TF_STATIC]) == 1 and len(msgs[ch.plan_topic("left")]) == 1
    # log times: start_ns + t, 1 ms apart
    times = np.array([m.log_time for _, _, m in msgs[ch.joints_topic("right")]])
    assert times[0] == 1_765_000_000_000_000_000 and np.all(np.diff(times) == 1_000_000)


def test_joint_states_decode_with_mcap_ros2(log):
    from mcap_ros2._dynamic import generate_dynamic

    _, _, run = two_arm_run()
    msgs = python_read(log)[ch.joints_topic("left")]
    schema = msgs[0][0]
    assert schema.name == "sensor_msgs/msg/JointState" and schema.encoding == "ros2msg"
    decode = generate_dynamic(schema.name, schema.data.decode())[schema.name]
    a = run.arms["left"]
    for k in (0, 1234, len(run) - 1):
        m = decode(msgs[k][2].data)
        assert tuple(m.name) == panda.JOINT_NAMES
        assert m.header.frame_id == "left/panda_link0"
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == msgs[k][2].log_time
        np.testing.assert_array_equal(m.position, a.q[k])
        np.testing.assert_array_equal(m.velocity, a.dq[k])
        np.testing.assert_array_equal(m.effort, a.tau[k])
    err = decode(python_read(log)[ch.error_topic("right")][500][2].data)
    assert tuple(err.name) == ch.ERROR_NAMES
    assert err.position == pytest.approx([run.arms["right"].position_error[500],
                                          run.arms["right"].orientation_error[500]], rel=0, abs=0)


def test_poses_and_transforms_decode_with_the_stored_protobuf_schema(log):
    from mcap_protobuf.decoder import DecoderFactory

    task, _, run = two_arm_run()
    msgs = python_read(log)
    f = DecoderFactory()
    k = 2000
    schema, channel, m = msgs[ch.pose_topic("right")][k]
    assert schema.name == "foxglove.PoseInFrame"
    pose = f.decoder_for(channel.message_encoding, schema)(m.data)
    assert pose.frame_id == "world"
    a = run.arms["right"]
    p, o = pose.pose.position, pose.pose.orientation
    np.testing.assert_allclose([p.x, p.y, p.z], a.position[k], atol=1e-12)
    # Foxglove's x, y, z, w fields hold fondue's [w, x, y, z] quaternion
    assert quat.angle_between(quat.from_xyzw([o.x, o.y, o.z, o.w]), a.orientation[k]) < 1e-9
    schema, channel, m = msgs[ch.TF][k]
    tf = f.decoder_for(channel.message_encoding, schema)(m.data)
    frames = {(t.parent_frame_id, t.child_frame_id): t for t in tf.transforms}
    assert set(frames) == {(ch.base_frame(x), ch.tool_frame(x)) for x in ARMS} | \
        {(ch.base_frame(x), ch.target_frame(x)) for x in ARMS}
    # world -> base (static) composed with base -> tool = the measured tool pose
    base = task.arms["right"].base_position
    t = frames[(ch.base_frame("right"), ch.tool_frame("right"))].translation
    np.testing.assert_allclose(np.array([t.x, t.y, t.z]) + base, a.position[k], atol=1e-12)


def test_rerun_mcap_check_passes(log):
    out = rerun_check(log)
    assert out.returncode == 0, out.stdout + out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith(("ok", "warn", "error", "fail"))]
    assert len(rows) == 16 and all(r.startswith("ok") for r in rows), out.stdout


def test_rerun_converts_to_archetypes_on_topic_paths(log, tmp_path):
    rrd = tmp_path / "run.rrd"
    out = rerun_convert(log, rrd)
    assert out.returncode == 0, out.stderr
    e = rerun_entities(rrd)
    assert {"Transform3D:child_frame", "Transform3D:translation"} <= e["/tf"]
    assert "Transform3D:parent_frame" in e["/tf_static"]
    for arm in ARMS:
        assert "InstancePoses3D:translations" in e[f"/arms/{arm}/pose"]
        assert "InstancePoses3D:quaternions" in e[f"/arms/{arm}/target"]
        assert "InstancePoses3D:translations" in e[f"/arms/{arm}/plan"]
        for field in ("position", "velocity", "effort"):  # named scalar series of the joints
            assert {"Scalars:scalars", "SeriesLines:names"} <= e[f"/arms/{arm}/joint_states/{field}"]
        assert {"Scalars:scalars", "SeriesLines:names"} <= e[f"/arms/{arm}/tracking_error/position"]
    assert {"TextLog:text", "TextLog:level"} <= e["/events"]
    assert "Measurements:values" in e["/sensors/pot/temperature"]
    drawn = {p for p, cols in e.items() if any(c.split(":")[0] in ("Transform3D", "InstancePoses3D", "Scalars",
                                                                  "TextLog", "Measurements") for c in cols)}
    assert not any(p.startswith("/__") for p in drawn)


def test_foxglove_mcap_core_reads_it_in_node(log):
    r = node_read(log)
    _, _, run = two_arm_run()
    assert r["profile"] == "fondue"
    assert all(r["counts"][t] == len(run) for t in PER_SAMPLE)
    assert r["statistics"]["messageCount"] == sum(r["counts"].values())
    assert r["chunks"] == r["statistics"]["chunkCount"] >= 2
    assert r["ordered"]
    assert r["schemas"][ch.TF]["schema"] == "foxglove.FrameTransforms"
    assert r["schemas"][ch.joints_topic("left")] == {"schema": "sensor_msgs/msg/JointState", "encoding": "cdr"}
    assert {ch.META_RUN, ch.META_TASK, ch.META_PLAN, ch.META_SUMMARY} <= set(r["metadata"])
    assert r["attachments"] == [ch.PLAN_ATTACHMENT]


def test_summary_holds_the_runs_figures(log):
    from fondue_cli.logs.info import read_info

    _, _, run = two_arm_run()
    info = read_info(log)
    assert info.complete and not info.truncated and info.profile == "fondue"
    s = info.metadata[ch.META_SUMMARY]
    assert s["ended"] == "closed" and s["samples"] == len(run)
    for arm in ARMS:
        a = run.arms[arm]
        fig = s["arms"][arm]["position_error_m"]
        assert fig["median"] == pytest.approx(float(np.median(a.position_error)), rel=1e-12)
        assert fig["max"] == pytest.approx(float(a.position_error.max()), rel=1e-12)
        assert s["arms"][arm]["peak_torque_fraction"] == pytest.approx(
            float(np.max(np.abs(a.tau) / panda.TAU_MAX)), rel=1e-12)
    assert s["steps"] == [{"name": "track", "ok": True, "t_start_s": 0.0, "duration_s": 4.0, "reason": None}]
    assert s["temperatures"]["pot"]["max_c"] == pytest.approx(60.0 + 2.0 * 3.9)
    run_meta = info.metadata[ch.META_RUN]
    assert run_meta["task"] == "two-arms-meet" and run_meta["versions"]["fondue"]
    assert "foxglove-sdk" in run_meta["versions"] and run_meta["backend"] == "synthetic"
    counts = {c.topic: c.messages for c in info.channels}
    assert counts[ch.TF] == len(run) and info.chunks >= 2
    assert info.duration_s == pytest.approx(4.0)


def test_task_text_and_plan_file_are_in_the_log(log):
    import json

    from mcap.reader import make_reader

    task, plan, _ = two_arm_run()
    with open(log, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        att = {a.name: a for a in r.iter_attachments()}
    assert meta[ch.META_TASK]["text"] == task.text and "meet" in task.text
    assert "two-arms-meet" in meta[ch.META_PLAN]["summary"]
    plan_file = json.loads(att[ch.PLAN_ATTACHMENT].data)
    np.testing.assert_allclose(plan_file["arms"]["left"]["position"], plan.arms["left"].knots.position)


def test_background_writer_writes_the_same_log(tmp_path, log):
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.info import read_info

    out = write_run(tmp_path / "bg.mcap", writer_cls=BackgroundLogWriter)
    a, b = read_info(out), read_info(log)
    assert {c.topic: c.messages for c in a.channels} == {c.topic: c.messages for c in b.channels}
    assert a.metadata[ch.META_SUMMARY]["arms"] == b.metadata[ch.META_SUMMARY]["arms"]
    assert rerun_check(out).returncode == 0


def test_cdr_template_matches_the_library_encoder():
    from mcap_ros2._dynamic import serialize_dynamic

    from fondue_cli.logs.cdr import joint_state_template

    tpl = joint_state_template(panda.JOINT_NAMES, "right/panda_link0")
    enc = serialize_dynamic(ch.JOINT_STATE, ch.JOINT_STATE_DEF)[ch.JOINT_STATE]
    rng = np.random.default_rng(1)
    q, dq, tau = rng.normal(size=(3, 5, 7))
    ns = 1_765_000_000_123_456_789 + np.arange(5) * 1_000_000
    ours = tpl.encode(ns, position=q, velocity=dq, effort=tau)
    for i in range(5):
        lib = enc({"header": {"stamp": {"sec": int(ns[i] // 10**9), "nanosec": int(ns[i] % 10**9)},
                              "frame_id": "right/panda_link0"}, "name": list(panda.JOINT_NAMES),
                   "position": q[i].tolist(), "velocity": dq[i].tolist(), "effort": tau[i].tolist()})
        assert ours[i].tobytes() == lib
    back = tpl.decode(ours)
    np.testing.assert_array_equal(back["stamp_ns"], ns)
    np.testing.assert_array_equal(back["effort"], tau)
