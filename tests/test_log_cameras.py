"""Cameras in the log (issue 17, item 2): frames rendered by PyBullet (a box and a cylinder,
fondue_cli/backends/camera.py) written by the run's writer (in its own process, as `fondue
run` does, and in this one), read back by the MCAP Python reader (PNG decoded by Pillow: exact
pixels; depth, segmentation, calibration, the optical frame on /tf), Foxglove's @mcap/core in
node, Rerun's `rerun mcap convert` and its own reader of the .rrd (EncodedImage, DepthImage,
Image, Pinhole), `fondue log inspect`, `read_log` and `fondue log view`'s blueprint; damaged,
truncated and malformed image messages; wrong frames refused on the caller's side; labels
and frames given to the run's sink before the plan."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pybullet as pb
import pytest

from fondue_cli.backends import camera as cam
from fondue_cli.geometry import pinhole
from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs import channels as ch

from test_log_helpers import node_read, python_read, rerun_convert, rerun_entities, two_arm_run

START_NS = 1_765_000_000_000_000_000
K = pinhole.Intrinsics.from_fov(160, 120, 55.0, 0.05, 3.0)
TIMES = (0.0, 0.5, 1.0, 1.5)  # s: 2 Hz over the 2 s of samples written
SAMPLES = 2000


@pytest.fixture(scope="module")
def frames():
    """(labels, frames): a camera circling a box and a cylinder on a plane."""
    cid = pb.connect(pb.DIRECT)
    try:
        plane = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.3, 0.3, 0.01],
                                                              physicsClientId=cid), -1, [0.55, 0.0, -0.01],
                                   physicsClientId=cid)
        box = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.08, 0.05, 0.04],
                                                            physicsClientId=cid), -1, [0.5, -0.05, 0.04],
                                 physicsClientId=cid)
        cyl = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.04, height=0.16,
                                                            physicsClientId=cid), -1, [0.6, 0.12, 0.08],
                                 physicsClientId=cid)
        pb.changeVisualShape(box, -1, rgbaColor=[0.9, 0.3, 0.1, 1], physicsClientId=cid)
        pb.changeVisualShape(cyl, -1, rgbaColor=[0.2, 0.4, 0.9, 1], physicsClientId=cid)
        labels = pinhole.Labels()
        lut = {(plane, -1): labels.add("the table"), (box, -1): labels.add("cheese_pack"),
               (cyl, -1): labels.add("wine_bottle")}
        out = []
        for i, t in enumerate(TIMES):
            a = 0.4 * i
            eye = np.array([0.55 + 0.45 * np.sin(a), -0.45 * np.cos(a), 0.6])
            out.append(cam.render(cid, "scene", t, eye, pinhole.look_at(eye, np.array([0.55, 0.03, 0.05])), K,
                                  labels=lut))
    finally:
        pb.disconnect(cid)
    assert all(np.isnan(f.depth).any() and (f.segmentation == 2).any() and (f.segmentation == 3).any()
               for f in out)  # every frame sees both objects and some sky
    return labels, out


def _write(path, frames, writer_cls):
    task, plan, run = two_arm_run()
    labels, fs = frames
    w = writer_cls(path, task, plan, info={"backend": "synthetic"}, start_ns=START_NS)
    w.step_started(0.0, "track")
    w.set_labels(labels)
    k = 0
    for i in range(0, SAMPLES, 100):
        w.write_samples(run.chunk(i, i + 100))
        while k < len(fs) and fs[k].t <= run.t[i + 99]:
            w.write_frame(fs[k])
            k += 1
    w.step_finished(run.t[SAMPLES - 1], "track", True)
    return w.close()


@pytest.fixture(scope="module")
def log(tmp_path_factory, frames):
    """Written as `fondue run` writes: by the background writer process."""
    from fondue_cli.logs.background import BackgroundLogWriter

    return _write(tmp_path_factory.mktemp("cameras") / "run.mcap", frames, BackgroundLogWriter)


def _decoder(schema, channel):
    if schema.encoding == "ros2msg":
        from mcap_ros2._dynamic import generate_dynamic

        return generate_dynamic(schema.name, schema.data.decode())[schema.name]
    from mcap_protobuf.decoder import DecoderFactory

    return DecoderFactory().decoder_for(channel.message_encoding, schema)


def _messages(log, topic):
    rows = python_read(log)[topic]
    decode = _decoder(rows[0][0], rows[0][1])
    return rows[0][0], rows[0][1], [(m.log_time, decode(m.data)) for _, _, m in rows]


def _png(data: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        assert im.format == "PNG" and im.mode == "RGB"
        return np.asarray(im)


def test_the_images_read_back_exactly_with_the_mcap_reader(log, frames):
    _, fs = frames
    times = [START_NS + round(f.t * 1e9) for f in fs]
    schema, channel, rgb = _messages(log, ch.camera_topic("scene", "rgb"))
    assert schema.name == "foxglove.CompressedImage" and channel.metadata["width"] == "160"
    assert [t for t, _ in rgb] == times
    for f, (t, m) in zip(fs, rgb):
        assert m.format == "png" and m.frame_id == "camera/scene"
        assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == t
        np.testing.assert_array_equal(_png(m.data), f.rgb)
    schema, channel, depth = _messages(log, ch.camera_topic("scene", "depth"))
    assert schema.name == "sensor_msgs/msg/Image" and channel.message_encoding == "cdr"
    for f, (t, m) in zip(fs, depth):
        assert (m.encoding, m.width, m.height, m.step, m.is_bigendian) == ("32FC1", 160, 120, 640, 0)
        assert m.header.frame_id == "camera/scene" and m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
        d = np.frombuffer(bytes(m.data), "<f4").reshape(120, 160)
        np.testing.assert_array_equal(d, f.depth)  # NaN where f.depth is NaN, metres elsewhere
    schema, _, seg = _messages(log, ch.camera_topic("scene", "segmentation"))
    assert schema.name == "foxglove.RawImage"
    for f, (t, m) in zip(fs, seg):
        assert (m.encoding, m.width, m.height, m.step) == ("mono16", 160, 120, 320)
        assert m.frame_id == "camera/scene" and m.timestamp.seconds * 10**9 + m.timestamp.nanos == t
        np.testing.assert_array_equal(np.frombuffer(m.data, "<u2").reshape(120, 160), f.segmentation)
    _, _, cal = _messages(log, ch.camera_topic("scene", "calibration"))
    assert [t for t, _ in cal] == times
    m = cal[0][1]
    assert (m.frame_id, m.width, m.height, m.distortion_model) == ("camera/scene", 160, 120, "plumb_bob")
    np.testing.assert_array_equal(np.reshape(m.K, (3, 3)), K.K)
    np.testing.assert_array_equal(np.reshape(m.P, (3, 4)), K.P)
    np.testing.assert_array_equal(m.R, np.eye(3).reshape(-1))
    assert list(m.D) == [0.0] * 5


def test_the_optical_frame_is_on_tf_at_each_images_time(log, frames):
    _, fs = frames
    _, _, tf = _messages(log, ch.TF)
    found = {t: tr for t, m in tf for tr in m.transforms if tr.child_frame_id == "camera/scene"}
    assert len(found) == len(fs)
    for f in fs:
        tr = found[START_NS + round(f.t * 1e9)]
        assert tr.parent_frame_id == "world"
        p, r = tr.translation, tr.rotation
        np.testing.assert_allclose([p.x, p.y, p.z], f.position, atol=1e-12)
        assert quat.angle_between(quat.from_xyzw([r.x, r.y, r.z, r.w]), f.orientation) < 1e-9


def test_the_labels_are_in_the_metadata(log, frames):
    from mcap.reader import make_reader

    labels, _ = frames
    with open(log, "rb") as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name == ch.META_SEGMENTATION]
    assert len(records) == 1
    assert json.loads(records[0].metadata["json"]) == {"0": "nothing", "1": "the table", "2": "cheese_pack",
                                                       "3": "wine_bottle"}
    assert records[0].metadata["3"] == "wine_bottle"
    assert labels.names == ["nothing", "the table", "cheese_pack", "wine_bottle"]


def test_foxglove_mcap_core_reads_the_cameras_in_node(log):
    r = node_read(log)
    for kind, schema, enc in (("rgb", "foxglove.CompressedImage", "protobuf"),
                              ("depth", "sensor_msgs/msg/Image", "cdr"),
                              ("segmentation", "foxglove.RawImage", "protobuf"),
                              ("calibration", "foxglove.CameraCalibration", "protobuf")):
        topic = ch.camera_topic("scene", kind)
        assert r["schemas"][topic] == {"schema": schema, "encoding": enc}
        assert r["counts"][topic] == len(TIMES)
    assert r["counts"][ch.TF] == SAMPLES + len(TIMES)
    assert r["statistics"]["messageCount"] == sum(r["counts"].values()) and r["ordered"]
    assert ch.META_SEGMENTATION in r["metadata"]


def test_rerun_converts_the_cameras_to_images_depth_and_a_pinhole(log, frames, tmp_path):
    import pyarrow as pa
    from rerun.chunk import RrdReader

    _, fs = frames
    rrd = tmp_path / "run.rrd"
    out = rerun_convert(log, rrd)
    assert out.returncode == 0, out.stderr
    e = rerun_entities(rrd)
    assert {"EncodedImage:blob", "EncodedImage:media_type", "CoordinateFrame:frame"} <= e["/cameras/scene/rgb"]
    assert {"DepthImage:buffer", "DepthImage:format"} <= e["/cameras/scene/depth"]
    assert {"Image:buffer", "Image:format"} <= e["/cameras/scene/segmentation"]
    assert {"Pinhole:image_from_camera", "Pinhole:resolution", "Pinhole:parent_frame",
            "Pinhole:child_frame"} <= e["/cameras/scene/calibration"]
    depth, pinholes, planes = {}, [], set()
    for c in RrdReader(rrd).stream().to_chunks():
        rb = c.to_record_batch()
        names = rb.schema.names
        if c.entity_path.startswith("/cameras/") and "CoordinateFrame:frame" in names:
            planes |= {x[0] for x in rb.column("CoordinateFrame:frame").to_pylist()}
        if c.entity_path == "/cameras/scene/depth" and "DepthImage:buffer" in names:
            ns = rb.column("message_log_time").cast(pa.int64()).to_pylist()
            for t, buf, fmt in zip(ns, rb.column("DepthImage:buffer").to_pylist(),
                                   rb.column("DepthImage:format").to_pylist()):
                assert (fmt[0]["width"], fmt[0]["height"]) == (160, 120)
                depth[t] = np.frombuffer(bytes(buf[0]), "<f4").reshape(120, 160)
        if c.entity_path == "/cameras/scene/calibration" and "Pinhole:image_from_camera" in names:
            for m, res, parent, child in zip(*(rb.column(f"Pinhole:{k}").to_pylist() for k in (
                    "image_from_camera", "resolution", "parent_frame", "child_frame"))):
                pinholes.append((np.array(m[0]).reshape(3, 3).T, res[0], parent[0], child[0]))
    assert planes == {"camera/scene_image_plane"}  # the images are drawn in the pinhole's image plane
    assert len(pinholes) == len(fs)
    for m, res, parent, child in pinholes:
        np.testing.assert_allclose(m, K.K, rtol=1e-6)  # float32 in Rerun
        assert res == [160.0, 120.0] and parent == "camera/scene" and child == ch.image_plane_frame("scene")
    assert sorted(depth) == [START_NS + round(f.t * 1e9) for f in fs]
    for f in fs:
        np.testing.assert_array_equal(depth[START_NS + round(f.t * 1e9)], f.depth)


def test_inspect_lists_the_cameras_with_rates_and_sizes(log, run_cli):
    r = run_cli("log", "inspect", str(log))
    assert r.code == 0, r.err
    lines = r.out.splitlines()
    for kind in ("rgb", "depth", "segmentation", "calibration"):
        row = next(ln for ln in lines if ln.split()[:2] == ["scene", kind])
        assert row.split()[2:] == ["4", "2.00", "160×120"], row
    assert "segmentation labels (4): 0: nothing, 1: the table, 2: cheese_pack, 3: wine_bottle" in r.out
    d = json.loads(run_cli("log", "inspect", str(log), "--json").out)
    (c,) = d["cameras"]
    assert (c["name"], c["width"], c["height"], c["frames"]) == ("scene", 160, 120, 4)
    assert c["images"]["depth"]["schema"] == "sensor_msgs/msg/Image"
    assert c["images"]["rgb"]["rate_hz"] == pytest.approx(len(TIMES) / 1.999)
    assert d["metadata"][ch.META_SEGMENTATION]["2"] == "cheese_pack"


def test_read_log_has_the_cameras(log, frames):
    import fondue_cli

    labels, fs = frames
    data = fondue_cli.read_log(log)
    assert not data.truncated and data.labels == dict(enumerate(labels.names))
    c = data.cameras["scene"]
    assert (c.width, c.height) == (160, 120) and np.array_equal(c.K, K.K)
    np.testing.assert_array_equal(c.t, TIMES)
    np.testing.assert_array_equal(c.t_rgb, TIMES)
    np.testing.assert_array_equal(c.rgb, np.stack([f.rgb for f in fs]))
    np.testing.assert_array_equal(c.depth, np.stack([f.depth for f in fs]))
    np.testing.assert_array_equal(c.segmentation, np.stack([f.segmentation for f in fs]))
    np.testing.assert_allclose(c.position, np.stack([f.position for f in fs]), atol=1e-12)
    for q, f in zip(c.orientation, fs):
        assert quat.angle_between(q, f.orientation) < 1e-9


def test_the_writer_in_this_process_writes_the_same(tmp_path, log, frames):
    from fondue_cli.logs.writer import RunLogWriter

    other = _write(tmp_path / "here.mcap", frames, RunLogWriter)
    a, b = python_read(log), python_read(other)
    for kind in (*ch.CAMERA_IMAGES, ch.CALIBRATION):
        topic = ch.camera_topic("scene", kind)
        assert [m.data for _, _, m in a[topic]] == [m.data for _, _, m in b[topic]]


def test_the_view_lays_the_cameras_out_beside_the_scene(log, frames, tmp_path, run_cli):
    from rerun.chunk import RrdReader

    labels, fs = frames
    out = tmp_path / "view.rrd"
    r = run_cli("log", "view", str(log), "--rrd", str(out))
    assert r.code == 0, r.err
    assert "cameras scene (4 frames)" in r.out
    e = rerun_entities(out)
    assert "Pinhole:image_from_camera" in e["/cameras/scene/calibration"]
    assert "DepthImage:buffer" in e["/cameras/scene/depth"] and "EncodedImage:blob" in e["/cameras/scene/rgb"]
    assert {"SegmentationImage:buffer", "CoordinateFrame:frame"} <= e["/fondue/cameras/scene/segmentation"]
    assert "AnnotationContext:context" in e["/fondue/cameras"]
    seg, names, views = [], [], set()
    for c in RrdReader(out).stream().to_chunks():
        rb = c.to_record_batch()
        cols = rb.schema.names
        if c.entity_path == "/fondue/cameras/scene/segmentation" and "SegmentationImage:buffer" in cols:
            seg += [np.frombuffer(bytes(b[0]), "<u2").reshape(120, 160)
                    for b in rb.column("SegmentationImage:buffer").to_pylist()]
        if c.entity_path == "/fondue/cameras" and "AnnotationContext:context" in cols:
            names = [(d["class_description"]["info"]["id"], d["class_description"]["info"]["label"])
                     for d in rb.column("AnnotationContext:context").to_pylist()[0][0]]
    np.testing.assert_array_equal(np.stack(seg), np.stack([f.segmentation for f in fs]))
    assert names == list(enumerate(labels.names))
    reader = RrdReader(out)
    views, frames_of_views = {}, {}  # the blueprint's views: name -> kind; view entity -> target frame
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            views[rb.column("ViewBlueprint:display_name").to_pylist()[0][0]] = (
                c.entity_path, rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0])
        if "SpatialInformation:target_frame" in rb.schema.names:
            target = rb.column("SpatialInformation:target_frame").to_pylist()[0][0]
            frames_of_views[c.entity_path.rsplit("/", 1)[0]] = target
    assert views["scene (world frame)"][1] == "3D"
    for name in ("scene: image + segmentation", "scene: depth (m)"):
        path, kind = views[name]
        assert kind == "2D" and frames_of_views[path] == "camera/scene_image_plane"


def _rewrite(src, dst, change):
    """Copy a log with the MCAP project's writer, ``change(topic, data, i) -> data`` per message."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        w = Writer(g, compression=CompressionType.ZSTD)
        w.start(profile="fondue")
        schema_ids, channel_ids, seen = {}, {}, {}
        for schema, channel, m in reader.iter_messages():
            if schema.id not in schema_ids:
                schema_ids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                channel_ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                             schema_ids[schema.id], channel.metadata)
            i = seen[channel.topic] = seen.get(channel.topic, -1) + 1
            w.add_message(channel_ids[channel.id], m.log_time, change(channel.topic, m.data, i), m.publish_time)
        for md in make_reader(open(src, "rb")).iter_metadata():
            w.add_metadata(md.name, md.metadata)
        w.finish()


def test_an_image_that_does_not_decode_is_left_out_not_a_crash(log, frames, tmp_path, run_cli):
    _, fs = frames
    bad = tmp_path / "bad.mcap"
    rgb, seg = ch.camera_topic("scene", "rgb"), ch.camera_topic("scene", "segmentation")
    # rgb frame 1: a PNG cut in half (valid protobuf, broken PNG); segmentation frame 2: not protobuf
    _rewrite(log, bad, lambda topic, data, i: data[:len(data) // 2] if (topic, i) == (rgb, 1) else
             b"\xff" * 9 if (topic, i) == (seg, 2) else data)
    r = run_cli("log", "inspect", str(bad))
    assert r.code == 0, r.err  # every CRC holds: inspect does not decode images
    assert any(ln.split()[:3] == ["scene", "rgb", "4"] for ln in r.out.splitlines())
    from fondue_cli.logs.load import load_log

    data = load_log(bad)
    c = data.cameras["scene"]
    np.testing.assert_array_equal(c.t_rgb, [TIMES[0], TIMES[2], TIMES[3]])
    np.testing.assert_array_equal(c.t_segmentation, [TIMES[0], TIMES[1], TIMES[3]])
    np.testing.assert_array_equal(c.rgb[1], fs[2].rgb)
    np.testing.assert_array_equal(c.depth, np.stack([f.depth for f in fs]))
    why = " ".join(d.why for d in data.damaged)
    assert f"1 message of {rgb} do not decode" in why and f"1 message of {seg} do not decode" in why
    r = run_cli("log", "view", str(bad), "--rrd", str(tmp_path / "bad.rrd"))
    assert r.code == 0, r.err


def test_a_damaged_image_chunk_is_named_by_inspect(log, tmp_path, run_cli):
    """A flipped byte inside the chunk holding a depth image: inspect names the damage (exit
    1, no traceback), read_log keeps the other chunks."""
    from mcap.reader import make_reader

    from fondue_cli.logs.load import load_log

    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        depth_id = next(i for i, c in summary.channels.items() if c.topic == ch.camera_topic("scene", "depth"))
        chunk = next(c for c in summary.chunk_indexes if depth_id in c.message_index_offsets)
    data = bytearray(log.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    r = run_cli("log", "inspect", str(bad))
    assert r.code == 1 and "DAMAGED" in r.out and "Traceback" not in r.err + r.out
    assert "is damaged" in r.err
    got = load_log(bad)
    assert got.truncated and 0 < len(got.cameras["scene"].t_depth) < len(TIMES)


def test_frames_are_checked_on_the_callers_thread(tmp_path, frames):
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, _ = two_arm_run()
    _, fs = frames
    f = fs[0]
    with RunLogWriter(tmp_path / "x.mcap", task, plan, start_ns=START_NS) as w:
        for wrong, what in ((dict(rgb=f.rgb[:, :, 0]), "rgb must be (120, 160, 3) uint8"),
                            (dict(depth=f.depth.astype(np.float64)), "depth must be (120, 160) float32"),
                            (dict(segmentation=f.segmentation.astype(np.int32)), "segmentation must be"),
                            (dict(camera="a/b"), "a camera's name")):
            g = pinhole.Frame(**{**f.__dict__, **wrong})
            with pytest.raises(ValueError, match=re.escape(what)):
                w.write_frame(g)
        w.write_frame(f)
        other = pinhole.Frame(**{**f.__dict__, "intrinsics": pinhole.Intrinsics.from_fov(160, 120, 40.0)})
        with pytest.raises(ValueError, match="intrinsics"):
            w.write_frame(other)


def test_a_log_without_cameras_has_none(tmp_path, run_cli):
    from test_log_helpers import write_run

    log = write_run(tmp_path / "plain.mcap")
    assert not any(t.startswith("/cameras/") for t in python_read(log))
    r = run_cli("log", "inspect", str(log))
    assert r.code == 0 and "cameras:" not in r.out and "segmentation" not in r.out
    assert json.loads(run_cli("log", "inspect", str(log), "--json").out)["cameras"] == []


def _chunks_with(log, topic):
    """(start offset, end offset) of each chunk holding a message of ``topic``, in file order."""
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    cid = next(i for i, c in summary.channels.items() if c.topic == topic)
    return sorted((c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in summary.chunk_indexes
                  if cid in c.message_index_offsets)


def test_a_truncated_log_keeps_the_frames_before_the_cut_and_repairs(log, frames, tmp_path, run_cli):
    """The log cut inside the chunk of the last calibration (a run killed then): inspect lists
    the camera from the channels it scans, read_log has the frames of the intact chunks pixel
    for pixel, and `fondue log repair` makes a log every reader takes, the cameras in it."""
    from fondue_cli.logs.load import load_log

    _, fs = frames
    chunks = _chunks_with(log, ch.camera_topic("scene", "calibration"))
    start, end = chunks[-1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:(start + end) // 2])
    r = run_cli("log", "inspect", str(cut))
    assert r.code == 1 and "TRUNCATED" in r.out and "Traceback" not in r.err + r.out
    rows = {tuple(ln.split()[:2]): ln.split()[2:] for ln in r.out.splitlines() if ln.split()[:1] == ["scene"]}
    assert set(rows) == {("scene", k) for k in (*ch.CAMERA_IMAGES, ch.CALIBRATION)}
    kept = {kind: int(row[0]) for (_, kind), row in rows.items()}  # a frame's images may span two chunks
    assert 0 < kept["calibration"] < len(fs) and rows[("scene", "rgb")][-1] == "160×120"
    data = load_log(cut)
    c = data.cameras["scene"]
    assert data.truncated and len(c.t) == kept["calibration"]
    np.testing.assert_array_equal(c.t, TIMES[:kept["calibration"]])
    for kind in ch.CAMERA_IMAGES:
        n = kept[kind]
        assert n > 0
        np.testing.assert_array_equal(getattr(c, f"t_{kind}"), TIMES[:n])
        np.testing.assert_array_equal(getattr(c, kind), np.stack([getattr(f, kind) for f in fs[:n]]))
    assert data.labels[2] == "cheese_pack"  # the metadata before the cut
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(cut), "-o", str(fixed))
    assert r.code == 0, r.err
    msgs = python_read(fixed)  # CRCs validated, summary present
    for kind in (*ch.CAMERA_IMAGES, ch.CALIBRATION):
        rows_ = msgs[ch.camera_topic("scene", kind)]
        assert len(rows_) == kept[kind] and rows_[0][1].metadata["image"] == kind
    r = run_cli("log", "inspect", str(fixed), "--json")
    (cam_info,) = json.loads(r.out)["cameras"]
    assert cam_info["frames"] == kept["calibration"] and cam_info["width"] == 160
    rrd = tmp_path / "fixed.rrd"
    assert rerun_convert(fixed, rrd).returncode == 0
    e = rerun_entities(rrd)
    assert "Pinhole:image_from_camera" in e["/cameras/scene/calibration"]
    assert "DepthImage:buffer" in e["/cameras/scene/depth"]


def test_a_wrong_frame_is_refused_by_the_caller_and_the_log_goes_on(tmp_path, frames):
    """Other intrinsics for a camera, a time before the start: ValueError on the caller's
    side, by the background writer too (not in its process, where it would end the log);
    the frames before and after are written and nothing went wrong in the writer."""
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, _ = two_arm_run()
    _, fs = frames
    for cls in (RunLogWriter, BackgroundLogWriter):
        path = tmp_path / f"{cls.__name__}.mcap"
        w = cls(path, task, plan, start_ns=START_NS)
        w.write_frame(fs[0])
        with pytest.raises(ValueError, match="intrinsics"):
            w.write_frame(pinhole.Frame(**{**fs[1].__dict__, "intrinsics": pinhole.Intrinsics.from_fov(160, 120, 40)}))
        with pytest.raises(ValueError, match="time"):
            w.write_frame(pinhole.Frame(**{**fs[1].__dict__, "t": -1.0}))
        w.write_frame(fs[2])
        w.close()
        msgs = python_read(path)
        assert [m.log_time for _, _, m in msgs[ch.camera_topic("scene", "calibration")]] == [
            START_NS + round(f.t * 1e9) for f in (fs[0], fs[2])]
        _, _, events = _messages(path, ch.EVENTS)
        assert [m.message.split(":")[0] for _, m in events] == ["run_started", "run_finished"]


def test_labels_and_frames_before_the_plan_wait_for_the_log_to_open(tmp_path, frames):
    """McapSink (what `fondue run --log` streams into): the cameras' labels come when the
    cameras are attached, before run_task gives the plan; the log still has the plan."""
    from fondue_cli.logs.run_sink import McapSink

    task, plan, _ = two_arm_run()
    labels, fs = frames
    sink = McapSink(tmp_path / "sink.mcap", task)
    sink.set_labels(labels)
    sink.write_frame(fs[0])
    sink.begin(plan)
    sink.write_frame(fs[1], copy=False)
    path = sink.finish()
    msgs = python_read(path)
    assert len(msgs[ch.plan_topic("left")]) >= 1
    rgb = [m for _, _, m in msgs[ch.camera_topic("scene", "rgb")]]
    assert [m.log_time for m in rgb] == [rgb[0].log_time, rgb[0].log_time + 500_000_000]
    from fondue_cli.logs.load import load_log

    data = load_log(path)
    assert data.labels == dict(enumerate(labels.names))
    np.testing.assert_array_equal(data.cameras["scene"].rgb, np.stack([fs[0].rgb, fs[1].rgb]))


def test_the_caller_may_reuse_its_arrays_at_once_unless_it_hands_them_over(tmp_path, frames):
    """write_frame copies: the caller's arrays overwritten as soon as it returns (before the
    encoder has run) leave the log as it was given; copy=False writes the arrays handed over."""
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, _ = two_arm_run()
    _, fs = frames
    for cls in (RunLogWriter, BackgroundLogWriter):
        path = tmp_path / f"{cls.__name__}.mcap"
        w = cls(path, task, plan, start_ns=START_NS)
        for f in fs[:2]:
            mine = pinhole.Frame(**{**f.__dict__, "rgb": f.rgb.copy(), "depth": f.depth.copy(),
                                    "segmentation": f.segmentation.copy()})
            w.write_frame(mine)
            mine.rgb[:] = 0
            mine.depth[:] = 7.0
            mine.segmentation[:] = 9
        w.write_frame(pinhole.Frame(**{**fs[2].__dict__, "rgb": fs[2].rgb.copy()}), copy=False)
        w.close()
        from fondue_cli.logs.load import load_log

        c = load_log(path).cameras["scene"]
        np.testing.assert_array_equal(c.rgb, np.stack([f.rgb for f in fs[:3]]))
        np.testing.assert_array_equal(c.depth, np.stack([f.depth for f in fs[:3]]))
        np.testing.assert_array_equal(c.segmentation, np.stack([f.segmentation for f in fs[:3]]))
