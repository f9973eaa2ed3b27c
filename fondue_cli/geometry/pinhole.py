"""A pinhole camera's model: intrinsics, the optical frame, a frame of images, back-projection.

Conventions (those of ROS ``sensor_msgs/CameraInfo``, Foxglove's ``CameraCalibration`` and
Rerun's ``Pinhole``, so that every viewer reads the same numbers):

* the **optical frame**: x to the right of the image, y down, z forward (out of the lens);
  a camera's pose ``(p, q)`` is that frame's pose in the world (``q`` as [w, x, y, z]);
* **intrinsics** ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels with pixel *centres*
  at integer coordinates (OpenCV's convention): a point ``c = (x, y, z)`` of the optical frame
  is seen at column ``u = fx x / z + cx`` and row ``v = fy y / z + cy``;
* **depth** is ``z`` of the optical frame in metres (not the range along the ray), NaN where
  the ray meets nothing before the far plane;
* **segmentation**: a stable label per pixel (0: nothing), named by :class:`Labels`.

Rendering is the backend's (:mod:`fondue_cli.backends.camera`); this module is plain numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.geometry import quaternion as quat

RGB, DEPTH, SEGMENTATION = "rgb", "depth", "segmentation"
IMAGES = (RGB, DEPTH, SEGMENTATION)


@dataclass(frozen=True)
class Intrinsics:
    """Image size (pixels), focal lengths and principal point (pixels), clipping planes (m)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.05
    far: float = 5.0

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float, near: float = 0.05,
                 far: float = 5.0) -> Intrinsics:
        """Square pixels, the principal point at the image's centre and ``fov_deg`` the
        *vertical* field of view: ``fy = fx = (height / 2) / tan(fov / 2)``,
        ``cx = (width − 1) / 2``, ``cy = (height − 1) / 2``."""
        f = 0.5 * height / math.tan(0.5 * math.radians(fov_deg))
        return cls(int(width), int(height), f, f, 0.5 * (width - 1), 0.5 * (height - 1),
                   float(near), float(far))

    @property
    def K(self) -> np.ndarray:
        """The 3×3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def P(self) -> np.ndarray:
        """The 3×4 projection matrix of ``CameraInfo`` (a monocular camera: ``[K | 0]``)."""
        return np.hstack([self.K, np.zeros((3, 1))])


@dataclass
class Frame:
    """What a camera saw at time ``t``: the images asked for (the others None).

    ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 m; ``segmentation`` (H, W) uint16
    labels (:class:`Labels`); ``body`` and ``link`` (H, W) int32, the renderer's own ids
    (PyBullet's body and link, -1: none), kept for the backend that made them.
    """

    camera: str
    t: float
    position: np.ndarray  # (3,) the optical frame's origin in the world
    orientation: np.ndarray  # (4,) [w, x, y, z], the optical frame in the world
    intrinsics: Intrinsics
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    segmentation: np.ndarray | None = None
    body: np.ndarray | None = None
    link: np.ndarray | None = None


@dataclass
class Labels:
    """The segmentation's stable labels: ``names[i]`` is what label ``i`` shows (0: nothing;
    e.g. ``the table``, an object's name, ``left/panda_link3``), the same for every frame of a
    run so that a log's id→name table holds for all its images."""

    names: list[str] = field(default_factory=lambda: ["nothing"])

    def add(self, name: str) -> int:
        """The label of ``name``, new if it had none."""
        if name not in self.names:
            self.names.append(name)
        return self.names.index(name)

    def of(self, name: str) -> int:
        return self.names.index(name)


def back_project(depth: np.ndarray, k: Intrinsics, mask: np.ndarray | None = None) -> np.ndarray:
    """The optical-frame points (N, 3) of the pixels in ``mask`` (all with a depth if None):
    ``x = (u − cx) z / fx``, ``y = (v − cy) z / fy``, ``z = depth[v, u]``."""
    ok = np.isfinite(depth)
    if mask is not None:
        ok &= mask
    v, u = np.nonzero(ok)
    z = depth[v, u].astype(np.float64)
    return np.column_stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z])


def to_world(points: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Optical-frame points (N, 3) in the world: ``R c + p``."""
    return points @ quat.to_matrix(np.asarray(q, float)).T + np.asarray(p, float)


def look_at(eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """The optical frame's orientation [w, x, y, z] of a camera at ``eye`` looking at ``target``
    with the world's ``up`` at the top of the image: ``z = (target − eye)/‖·‖``,
    ``x = z × up / ‖·‖`` (to the right), ``y = z × x`` (down)."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: the image's top is the world's +x
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    return quat.from_matrix(np.column_stack([x, np.cross(z, x), z]))
