"""A camera's frames as log messages: the channels of one camera and what each frame writes.

Per frame at time t (``log_time`` = start + t, the messages' timestamps the same):

* ``/cameras/NAME/rgb``: foxglove.CompressedImage, ``format: png`` (:mod:`fondue_cli.logs.png`);
* ``/cameras/NAME/depth``: sensor_msgs/msg/Image (ROS 2 CDR, encoded by ``mcap_ros2``),
  ``32FC1``: the optical z in metres as little-endian float32, NaN where nothing was seen;
* ``/cameras/NAME/segmentation``: foxglove.RawImage ``mono16``: the stable labels
  (little-endian uint16) named by the log's ``fondue.segmentation`` metadata;
* ``/cameras/NAME/calibration``: foxglove.CameraCalibration: K and P = [K | 0] row-major,
  R = I, ``plumb_bob`` with D = 0, width and height;
* ``/tf``: ``world`` → ``camera/NAME``, the optical frame's pose.

Every image's ``frame_id`` is ``camera/NAME``. Each channel's metadata says which camera and
image it holds and the image's size (``camera``, ``image``, ``width``, ``height``), so that
``fondue log inspect`` lists the cameras from the summary alone.
"""

from __future__ import annotations

import foxglove
import numpy as np
from foxglove import channels as fc
from foxglove.messages import (
    CameraCalibration,
    CompressedImage,
    FrameTransform,
    FrameTransforms,
    Quaternion,
    RawImage,
    Timestamp,
    Vector3,
)
from mcap_ros2._dynamic import serialize_dynamic

from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import Frame, Intrinsics
from fondue_cli.logs import channels as ch
from fondue_cli.logs.png import encode_rgb

_UNITS = {"rgb": "8-bit sRGB", "depth": "m (optical z; NaN: nothing)",
          "segmentation": f"label (see the {ch.META_SEGMENTATION} metadata)", ch.CALIBRATION: "px"}
_ENCODE_IMAGE = None


def _image_encoder():
    global _ENCODE_IMAGE
    if _ENCODE_IMAGE is None:
        _ENCODE_IMAGE = serialize_dynamic(ch.IMAGE, ch.IMAGE_DEF)[ch.IMAGE]
    return _ENCODE_IMAGE


def _stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class CameraChannels:
    """The channels of camera ``name`` in ``ctx`` (its calibration, and an image channel per
    kind the first time a frame has it; the MCAP file gets a channel with its first message);
    :meth:`write` logs a frame."""

    def __init__(self, ctx: foxglove.Context, name: str, k: Intrinsics, tf: fc.FrameTransformsChannel):
        self.ctx, self.name, self.k, self._tf = ctx, name, k, tf
        self.frame_id = ch.camera_frame(name)
        self._calibration = fc.CameraCalibrationChannel(ch.camera_topic(name, ch.CALIBRATION), context=ctx,
                                                        metadata=self._metadata(ch.CALIBRATION))
        self._rgb: fc.CompressedImageChannel | None = None
        self._depth: foxglove.Channel | None = None
        self._segmentation: fc.RawImageChannel | None = None
        self.count = 0

    def _metadata(self, image: str) -> dict[str, str]:
        return {"camera": self.name, "image": image, "width": str(self.k.width), "height": str(self.k.height),
                "units": _UNITS[image]}

    def add(self, image: str) -> None:
        """The channel of ``image`` (rgb, depth or segmentation), if it is not there yet."""
        if image not in ch.CAMERA_IMAGES:
            raise ValueError(f"camera {self.name}: no image kind {image!r} (one of {', '.join(ch.CAMERA_IMAGES)})")
        topic, meta = ch.camera_topic(self.name, image), self._metadata(image)
        if image == "rgb":
            if self._rgb is None:
                self._rgb = fc.CompressedImageChannel(topic, context=self.ctx, metadata=meta)
        elif image == "depth":
            if self._depth is None:
                schema = foxglove.Schema(name=ch.IMAGE, encoding="ros2msg", data=ch.IMAGE_DEF.encode())
                self._depth = foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=self.ctx,
                                               metadata=meta)
        elif self._segmentation is None:
            self._segmentation = fc.RawImageChannel(topic, context=self.ctx, metadata=meta)

    def write(self, frame: Frame, ns: int) -> None:
        """Log ``frame`` (an :func:`~fondue_cli.logs.frames.owned` copy) at ``ns``."""
        k, ts, fid = frame.intrinsics, _stamp(ns), self.frame_id
        w, h = k.width, k.height
        if frame.rgb is not None:
            self.add("rgb")
            assert self._rgb is not None
            self._rgb.log(CompressedImage(timestamp=ts, frame_id=fid, data=encode_rgb(frame.rgb),
                                                    format="png"), log_time=ns)
        if frame.depth is not None:
            self.add("depth")
            assert self._depth is not None
            data = frame.depth.astype("<f4", copy=False).tobytes()
            msg = _image_encoder()({"header": {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
                                               "frame_id": fid},
                                    "height": h, "width": w, "encoding": ch.DEPTH_ENCODING, "is_bigendian": 0,
                                    "step": 4 * w, "data": data})
            self._depth.log(msg, log_time=ns)
        if frame.segmentation is not None:
            self.add("segmentation")
            assert self._segmentation is not None
            self._segmentation.log(RawImage(
                timestamp=ts, frame_id=fid, width=w, height=h, encoding=ch.SEGMENTATION_ENCODING, step=2 * w,
                data=frame.segmentation.astype("<u2", copy=False).tobytes()), log_time=ns)
        K = k.K
        self._calibration.log(CameraCalibration(
            timestamp=ts, frame_id=fid, width=w, height=h, distortion_model="plumb_bob", D=[0.0] * 5,
            K=K.reshape(-1).tolist(), R=np.eye(3).reshape(-1).tolist(), P=k.P.reshape(-1).tolist()), log_time=ns)
        p, r = frame.position, quat.to_xyzw(frame.orientation)
        self._tf.log(FrameTransforms(transforms=[FrameTransform(
            timestamp=ts, parent_frame_id=ch.WORLD, child_frame_id=fid,
            translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=Quaternion(x=float(r[0]), y=float(r[1]), z=float(r[2]), w=float(r[3])))]), log_time=ns)
        self.count += 1
