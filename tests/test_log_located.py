"""What a recipe's locate step found, in the log (issue 17, item 4): the fitted points as a
foxglove.PointCloud and the estimate as a foxglove.PoseInFrame on /locate/OBJECT/*, written by
both writers, read back by the MCAP Python reader (the points' bytes decoded by hand from the
fields the message declares), by @mcap/core in node, by `read_log`, and drawn by `fondue log
view`; bad points refused on the caller's side."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs import channels as ch

from test_log_helpers import node_read, python_read, rerun_entities, two_arm_run

RNG = np.random.default_rng(7)
POT = RNG.normal([0.55, 0.05, 0.12], 0.03, (400, 3))
BOTTLE = RNG.normal([0.45, -0.2, 0.2], 0.02, (150, 3))
Q_POT = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.3)


def _write(path, writer_cls):
    task, plan, run = two_arm_run()
    w = writer_cls(path, task, plan, info={"backend": "synthetic"}, start_ns=1_765_000_000_000_000_000)
    w.step_started(0.0, "look")
    w.write_samples(run.chunk(0, 100))
    w.write_located(0.05, "caquelon", POT, [0.551, 0.049, 0.0], Q_POT)
    w.write_located(0.05, "wine_bottle", BOTTLE, [0.45, -0.2, 0.0], quat.IDENTITY)
    w.write_located(0.09, "caquelon", POT[:10], [0.552, 0.048, 0.0], Q_POT)  # a second look
    w.step_finished(0.1, "look", True)
    return w.close()


@pytest.fixture(scope="module", params=["process", "here"])
def log(request, tmp_path_factory):
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.writer import RunLogWriter

    cls = BackgroundLogWriter if request.param == "process" else RunLogWriter
    return _write(tmp_path_factory.mktemp(request.param) / "located.mcap", cls)


def test_the_points_and_the_pose_read_back_exactly(log):
    from mcap_protobuf.decoder import DecoderFactory

    msgs = python_read(log)
    factory = DecoderFactory()
    (s, c, m), second = msgs[ch.located_topic("caquelon", "points")]
    pc = factory.decoder_for(c.message_encoding, s)(m.data)
    assert s.name == "foxglove.PointCloud" and pc.frame_id == "world" and pc.point_stride == 12
    assert [(f.name, f.offset) for f in pc.fields] == [("x", 0), ("y", 4), ("z", 8)]
    got = np.frombuffer(pc.data, dtype="<f4").reshape(-1, 3)
    np.testing.assert_array_equal(got, POT.astype(np.float32))
    assert (m.log_time - 1_765_000_000_000_000_000) == 50_000_000
    assert len(factory.decoder_for(c.message_encoding, s)(second[2].data).data) == 10 * 12
    (s, c, m), _ = msgs[ch.located_topic("caquelon", "pose")]
    pose = factory.decoder_for(c.message_encoding, s)(m.data)
    assert s.name == "foxglove.PoseInFrame" and pose.frame_id == "world"
    assert [pose.pose.position.x, pose.pose.position.y] == pytest.approx([0.551, 0.049], abs=1e-15)
    q = np.array([pose.pose.orientation.w, pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z])
    assert quat.angle_between(q, Q_POT) < 1e-12
    assert c.metadata["object"] == "caquelon"


def test_node_reads_the_located_channels(log):
    d = node_read(log)
    assert d["counts"][ch.located_topic("caquelon", "points")] == 2
    assert d["counts"][ch.located_topic("wine_bottle", "pose")] == 1
    assert d["schemas"][ch.located_topic("wine_bottle", "points")]["schema"] == "foxglove.PointCloud"


def test_read_log_has_what_was_located(log):
    import fondue_cli

    data = fondue_cli.read_log(log)
    assert set(data.located) == {"caquelon", "wine_bottle"} and not data.truncated
    pot = data.located["caquelon"]
    np.testing.assert_allclose(pot.t, [0.05, 0.09], atol=1e-9)
    np.testing.assert_allclose(pot.position[1], [0.552, 0.048, 0.0], atol=1e-15)
    assert quat.angle_between(pot.orientation[0], Q_POT) < 1e-12
    np.testing.assert_array_equal(pot.points[0], POT.astype(np.float32))
    assert pot.points[1].shape == (10, 3)


def test_bad_points_are_refused_by_the_caller(tmp_path):
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, _ = two_arm_run()
    w = RunLogWriter(tmp_path / "bad.mcap", task, plan)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        w.write_located(0.0, "caquelon", POT[:, :2], [0, 0, 0], quat.IDENTITY)
    with pytest.raises(ValueError, match="finite"):
        w.write_located(0.0, "caquelon", np.full((3, 3), np.nan), [0, 0, 0], quat.IDENTITY)
    w.close()


def test_the_view_draws_the_located_points(log, tmp_path, run_cli):
    out = tmp_path / "view.rrd"
    r = run_cli("log", "view", str(log), "--rrd", str(out))
    assert r.code == 0, r.err
    ents = rerun_entities(out)
    assert any(c.startswith("Points3D") for c in ents.get("/fondue/located/caquelon/points", set())), sorted(ents)
    assert "/fondue/located/wine_bottle/estimate" in ents
