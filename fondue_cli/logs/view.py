"""``fondue log view LOG [--rrd OUT]``: the log in Rerun with a ready layout.

Rerun's own MCAP loader (in the SDK) reads the log — transforms, poses, joint states,
tracking errors, temperatures, events — and this module adds what a person needs beside
it, on the same ``message_log_time`` timeline:

* ``/fondue/ARM/planned_path`` and ``/fondue/ARM/measured_path``: LineStrips3D in ``world``;
* ``/fondue/scene/NAME``: the scene objects (Boxes3D, Ellipsoids3D, Cylinders3D) in ``world``;
* ``/fondue/located/NAME/points`` and ``.../estimate``: what a recipe's locate steps found of
  object NAME, the points they fitted (Points3D) and the estimated frame (axes), at each look;
* ``/fondue/ARM/torque_fraction``: τ_i / τ_max,i per joint with the ±1 limits as series;
* ``/fondue/ARM/robot``: the arm itself, its URDF's link meshes at its base, moved by the
  logged joint states (:mod:`fondue_cli.logs.arms_view`);
* ``/fondue/cameras/NAME/segmentation``: each camera's segmentation as a SegmentationImage
  in the camera's image plane, named by an AnnotationContext on ``/fondue/cameras`` (the
  log's ``fondue.segmentation`` labels). The rest of a camera is Rerun's loader's: the
  Pinhole of ``/cameras/NAME/calibration`` (``camera/NAME`` → ``camera/NAME_image_plane``),
  the PNG as an EncodedImage, the depth as a DepthImage (metres), the pose from ``/tf``;

and a blueprint: the 3-D scene on the left (with each camera's pinhole, image and depth
points); a column of cameras (per camera, tabs of a 2-D view of the image with the
segmentation over it, and of the depth); tracking error, torques against limits and
temperature plots on the right, the event log below. ``--rrd`` writes all of it to a file
without a viewer (headless, CI). A truncated log is first repaired into a temporary file
(:func:`fondue_cli.logs.repair.repair`), so what could be recovered is shown.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs import channels as ch
from fondue_cli.output.atomic import atomic_path
from fondue_cli.quiet import quiet_rerun
from fondue_cli.robot import panda

TIMELINE = "message_log_time"  # the timeline Rerun's MCAP loader puts every message on
ARM_COLORS = ((255, 140, 0), (148, 103, 189), (23, 190, 207), (140, 86, 75))


def blueprint(arms: list[str], sensors: list[str], cameras: dict[str, tuple[str, ...]] | None = None):
    """The layout: 3-D scene | cameras | tracking error / torques vs limits / temperature; events.

    ``cameras``: name -> the kinds of image it has (rgb, depth, segmentation)."""
    quiet_rerun()  # before the SDK is imported: no analytics banner (fondue_cli/quiet.py)
    import rerun.blueprint as rrb

    cameras = cameras or {}
    error = [f"/arms/{a}/tracking_error/position" for a in arms]
    torque = [f"/fondue/{a}/torque_fraction" for a in arms] + ["/fondue/torque_limit"]
    temperature = [f"/sensors/{s}/temperature" for s in sensors] or ["/sensors/**"]
    scene = ["/tf/**", "/tf_static/**", "/fondue/scene/**"]
    for a in arms:
        scene += [f"/arms/{a}/pose", f"/arms/{a}/target", f"/fondue/{a}/planned_path", f"/fondue/{a}/measured_path",
                  f"/fondue/{a}/robot/**"]
    for c, kinds in cameras.items():  # the pinhole, the image in its plane, the depth as points
        scene += [ch.camera_topic(c, k) for k in (ch.CALIBRATION, "rgb", "depth") if k == ch.CALIBRATION or k in kinds]
    columns: list[rrb.Container | rrb.View] = [rrb.Spatial3DView(name="scene (world frame)", origin="/",
                                                                 contents=scene)]
    if cameras:
        columns.append(rrb.Vertical(*[camera_views(c, kinds) for c, kinds in cameras.items()]))
    columns.append(rrb.Vertical(
        rrb.TimeSeriesView(name="tracking error (m, rad)", origin="/", contents=error),
        rrb.TimeSeriesView(name="joint torques / limits", origin="/", contents=torque),
        rrb.TimeSeriesView(name="temperature (°C)", origin="/", contents=temperature),
    ))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(*columns, column_shares=[3, 2, 2] if cameras else [3, 2]),
            rrb.TextLogView(name="events", origin="/events"),
            row_shares=[4, 1],
        ),
        collapse_panels=True,
    )


def segmentation_entity(camera: str) -> str:
    return f"/fondue/cameras/{camera}/segmentation"


def camera_views(camera: str, kinds: tuple[str, ...]):
    """A camera's tabs: its image with the segmentation over it; its depth (2-D views in the
    camera's image plane, where Rerun's loader draws the images)."""
    import rerun.blueprint as rrb
    from rerun.blueprint.archetypes import SpatialInformation

    plane = SpatialInformation(target_frame=ch.image_plane_frame(camera))
    image = [ch.camera_topic(camera, "rgb")] if "rgb" in kinds else []
    if "segmentation" in kinds:
        image.append(segmentation_entity(camera))
    views = []
    if image:
        views.append(rrb.Spatial2DView(name=f"{camera}: image" + (" + segmentation" if "segmentation" in kinds else ""),
                                       origin=f"/cameras/{camera}", contents=image, spatial_information=plane))
    if "depth" in kinds:
        views.append(rrb.Spatial2DView(name=f"{camera}: depth (m)", origin=f"/cameras/{camera}",
                                       contents=[ch.camera_topic(camera, "depth")], spatial_information=plane))
    return rrb.Tabs(*views, name=f"camera {camera}")


def build(log: str | os.PathLike, rrd: str | os.PathLike | None = None, spawn: bool = False,
          viewer: str | None = None) -> dict:
    """Load ``log`` into a Rerun recording; write it to ``rrd`` or send it to a viewer.

    ``viewer``: the gRPC address of a running viewer (:func:`fondue_cli.logs.viewer.start_viewer`);
    ``spawn`` without one lets the SDK start it (on every interface: the command does not).
    A truncated or damaged log is repaired into a temporary file first, so that Rerun's own
    loader reads only whole, CRC-checked chunks. Returns what was added (arms, sensors,
    points per path) for the command to print.
    """
    quiet_rerun()  # before the SDK is imported: no analytics banner (fondue_cli/quiet.py)
    import rerun as rr

    from fondue_cli.logs.info import check_file, read_info
    from fondue_cli.logs.load import load_log

    src = check_file(log)
    info = read_info(src, verify=True)
    tmpdir = None
    try:
        if not info.intact:
            from fondue_cli.logs.repair import repair

            tmpdir = tempfile.mkdtemp(prefix="fondue-view-")
            fixed = Path(tmpdir) / (src.stem + ".repaired.mcap")
            repair(src, fixed)
            src_for_rerun = fixed
        else:
            src_for_rerun = src
        data = load_log(src_for_rerun, pose_every=10, images=("segmentation",))
        arms = list(data.arms)
        sensors = list(data.temperatures)
        bp = blueprint(arms, sensors, {name: _kinds(c) for name, c in data.cameras.items()})
        rec = rr.RecordingStream("fondue", recording_id=f"fondue-{src.stem}")
        with contextlib.ExitStack() as stack:
            if rrd is not None:
                tmp = stack.enter_context(atomic_path(rrd))
                rec.save(str(tmp), default_blueprint=bp)
            elif viewer is not None:
                rec.connect_grpc(viewer, default_blueprint=bp)
            elif spawn:
                rec.spawn(default_blueprint=bp)
            rec.log_file_from_path(str(src_for_rerun))
            added = _extras(rec, data)
            added["cameras"] = _cameras(rec, data)
            added["arm_links"] = _arms(rec, data, Path(tmpdir or stack.enter_context(tempfile.TemporaryDirectory(
                prefix="fondue-view-"))))
            try:
                rec.flush(timeout_sec=120.0 if rrd is not None else 20.0)
            except Exception as err:
                raise FondueError([Diagnostic(f"the recording did not reach the Rerun viewer: {err}",
                                              hint="is the viewer still open? --rrd OUT.rrd writes a file "
                                              "instead")], exit_code=1) from None
            if rrd is not None:
                rec.disconnect()
        return {"arms": arms, "sensors": sensors, "truncated": not info.intact, **added}
    finally:
        if tmpdir is not None:
            import shutil

            shutil.rmtree(tmpdir, ignore_errors=True)


def _kinds(c) -> tuple[str, ...]:
    """The kinds of image a camera of the log has."""
    return tuple(k for k in ch.CAMERA_IMAGES if len(getattr(c, f"t_{k}")))


def _cameras(rec, data) -> dict[str, int]:
    """Each camera's segmentation as a SegmentationImage in its image plane, named by the
    log's labels; -> camera -> frames (calibrations) in the log."""
    quiet_rerun()
    import rerun as rr
    from rerun.encodings import ChannelDatatype, ImageFormat

    if not data.cameras:
        return {}
    if data.labels:
        infos = [rr.AnnotationInfo(id=i, label=name, color=(0, 0, 0, 0) if i == 0 else None)
                 for i, name in sorted(data.labels.items())]
        rec.log("/fondue/cameras", rr.AnnotationContext(infos), static=True)
    out = {}
    for name, c in data.cameras.items():
        out[name] = int(len(c.t))
        seg = c.segmentation
        if seg is None or not len(seg):
            continue
        path = segmentation_entity(name)
        rec.log(path, rr.CoordinateFrame(ch.image_plane_frame(name)), static=True)
        ns = (data.start_ns + np.round(c.t_segmentation * 1e9)).astype("datetime64[ns]")
        fmt = ImageFormat(width=seg.shape[2], height=seg.shape[1], channel_datatype=ChannelDatatype.U16)
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, timestamp=ns)],
                         columns=rr.SegmentationImage.columns(buffer=[s.tobytes() for s in seg],
                                                              format=[fmt] * len(seg), opacity=[0.5] * len(seg),
                                                              draw_order=[1.0] * len(seg)))
    return out


def _arms(rec, data, directory: Path) -> dict[str, list[str]]:
    """Each arm with joint states drawn from the URDF, moving with them (:mod:`.arms_view`)."""
    from fondue_cli.logs.arms_view import display_urdf, log_arm

    urdf = display_urdf(directory)
    out = {}
    for name, a in data.arms.items():
        if len(a.t):
            ns = data.start_ns + np.round(a.t * 1e9).astype(np.int64)
            out[name] = log_arm(rec, urdf, name, ch.base_frame(name), ns, a.q, TIMELINE)["links"]
    return out


def _extras(rec, data) -> dict:
    quiet_rerun()
    import rerun as rr

    world = rr.CoordinateFrame(ch.WORLD)
    out: dict = {"planned_points": 0, "measured_points": 0}
    for i, (name, a) in enumerate(data.arms.items()):
        color = ARM_COLORS[i % len(ARM_COLORS)]
        if a.plan:
            rec.log(f"/fondue/{name}/planned_path", rr.LineStrips3D([p for p in a.plan], colors=[color],
                                                                   radii=[0.002]), world, static=True)
            out["planned_points"] += sum(len(p) for p in a.plan)
        if len(a.position):
            rec.log(f"/fondue/{name}/measured_path", rr.LineStrips3D([a.position], colors=[(60, 60, 60)],
                                                                    radii=[0.0015]), world, static=True)
            out["measured_points"] += len(a.position)
        if len(a.t):
            ns = (data.start_ns + np.round(a.t * 1e9)).astype("datetime64[ns]")
            frac = a.tau / np.asarray(panda.TAU_MAX)
            rec.log(f"/fondue/{name}/torque_fraction",
                    rr.SeriesLines(names=[f"{name} joint {j + 1}" for j in range(frac.shape[1])]), static=True)
            rec.send_columns(f"/fondue/{name}/torque_fraction", indexes=[rr.TimeColumn(TIMELINE, timestamp=ns)],
                             columns=rr.Scalars.columns(scalars=frac))
            ends = ns[[0, -1]]
            rec.log("/fondue/torque_limit", rr.SeriesLines(names=["+limit", "-limit"], colors=[(0, 0, 0)] * 2),
                    static=True)
            rec.send_columns("/fondue/torque_limit", indexes=[rr.TimeColumn(TIMELINE, timestamp=ends)],
                             columns=rr.Scalars.columns(scalars=np.array([[1.0, -1.0], [1.0, -1.0]])))
    for o in data.objects:
        path = f"/fondue/scene/{o['name']}"
        q = rr.Quaternion(xyzw=quat.to_xyzw(o["orientation"]))
        s = o["size"]
        if o["kind"] == "box":
            arch = rr.Boxes3D(centers=[o["position"]], sizes=[s], quaternions=[q], colors=[(150, 150, 165)],
                              labels=[o["name"]])
        elif o["kind"] == "cylinder":
            arch = rr.Cylinders3D(centers=[o["position"]], lengths=[s[2]], radii=[s[0] / 2], quaternions=[q],
                                  colors=[(150, 150, 165)], labels=[o["name"]])
        else:
            arch = rr.Ellipsoids3D(centers=[o["position"]], half_sizes=[s / 2], quaternions=[q],
                                   colors=[(150, 150, 165)], labels=[o["name"]])
        rec.log(path, arch, world, static=True)
    out["objects"] = len(data.objects)
    for name, got in data.located.items():  # a recipe's locate steps: each look's points and estimate
        for t, pts in zip(got.t_points, got.points):
            rec.set_time(TIMELINE, timestamp=np.datetime64(data.start_ns + round(t * 1e9), "ns"))
            rec.log(f"/fondue/located/{name}/points", rr.Points3D(pts, colors=[(230, 120, 20)], radii=[0.002]),
                    world)
        for t, p, q in zip(got.t, got.position, got.orientation):
            rec.set_time(TIMELINE, timestamp=np.datetime64(data.start_ns + round(t * 1e9), "ns"))
            rec.log(f"/fondue/located/{name}/estimate", rr.Transform3D(translation=p, quaternion=rr.Quaternion(
                xyzw=quat.to_xyzw(q))), rr.TransformAxes3D(0.08), world)
    out["located"] = sorted(data.located)
    return out
