"""A pinhole camera rendered by PyBullet: intrinsics, the optical frame, images, back-projection.

Conventions (those of ROS ``sensor_msgs/CameraInfo``, Foxglove's ``CameraCalibration`` and
Rerun's ``Pinhole``, so that every viewer reads the same numbers):

* the **optical frame**: x to the right of the image, y down, z forward (out of the lens);
  a camera's pose ``(p, q)`` is that frame's pose in the world (``q`` as [w, x, y, z]);
* **intrinsics** ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels with pixel *centres*
  at integer coordinates (OpenCV's convention): a point ``c = (x, y, z)`` of the optical frame
  is seen at column ``u = fx x / z + cx`` and row ``v = fy y / z + cy``;
* **depth** is ``z`` of the optical frame in metres (not the range along the ray), NaN where
  the ray meets nothing before ``far``;
* **segmentation**: the PyBullet body seen at each pixel (-1: none) and its link (-1: the base).

PyBullet's renderer takes OpenGL matrices (camera looking along its −z, y up, column-major).
:func:`view_matrix` and :func:`projection_matrix` build them from the optical pose and ``K``;
:func:`linear_depth` undoes OpenGL's depth buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from fondue_cli.geometry import quaternion as quat

RGB, DEPTH, SEGMENTATION = "rgb", "depth", "segmentation"
IMAGES = (RGB, DEPTH, SEGMENTATION)
TINY, OPENGL = "tiny", "opengl"  # PyBullet's CPU renderer; its hardware one (EGL or a window)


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

    ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 m; ``body`` and ``link`` (H, W) int32.
    """

    camera: str
    t: float
    position: np.ndarray  # (3,) the optical frame's origin in the world
    orientation: np.ndarray  # (4,) [w, x, y, z], the optical frame in the world
    intrinsics: Intrinsics
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    body: np.ndarray | None = None
    link: np.ndarray | None = None


def view_matrix(p: np.ndarray, q: np.ndarray) -> list[float]:
    """PyBullet's view matrix of a camera whose optical frame has pose ``(p, q)``: the eye at
    ``p``, looking along the optical z axis ``R e_z``, the image's up being ``−R e_y``."""
    R = quat.to_matrix(np.asarray(q, float))
    p = np.asarray(p, float)
    return list(pb.computeViewMatrix(p.tolist(), (p + R[:, 2]).tolist(), (-R[:, 1]).tolist()))


#: Where each renderer samples pixel (column u, row v from the top) in OpenGL's window
#: coordinates, as (x_w − u, (H − v) − y_w) offsets: PyBullet's CPU renderer rasterises at the
#: pixel's corner (x_w = u, y_w = H − 1 − v; measured in tests/test_camera.py), OpenGL at its
#: centre (u + ½, H − v − ½).
PIXEL_SAMPLE = {TINY: (0.0, 1.0), OPENGL: (0.5, 0.5)}


def projection_matrix(k: Intrinsics, renderer: str = TINY) -> list[float]:
    """The OpenGL projection of ``K`` (column-major, as PyBullet takes it)::

        [[2 fx / W, 0,        1 − 2 (cx + a) / W,  0               ],
         [0,        2 fy / H, 2 (cy + b) / H − 1,  0               ],
         [0,        0,        −(f + n) / (f − n),  −2 f n / (f − n)],
         [0,        0,        −1,                  0               ]]

    with ``n, f`` the near and far planes and ``(a, b)`` the renderer's :data:`PIXEL_SAMPLE`
    offsets, so that the pixel ``(u, v)`` shows the ray of ``K`` through ``(u, v)``."""
    W, H, n, f = k.width, k.height, k.near, k.far
    a, b = PIXEL_SAMPLE[renderer]
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * k.fx / W
    m[1, 1] = 2.0 * k.fy / H
    m[0, 2] = 1.0 - 2.0 * (k.cx + a) / W
    m[1, 2] = 2.0 * (k.cy + b) / H - 1.0
    m[2, 2] = -(f + n) / (f - n)
    m[2, 3] = -2.0 * f * n / (f - n)
    m[3, 2] = -1.0
    return m.T.reshape(-1).tolist()


def linear_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """The optical ``z`` (m) of OpenGL depth-buffer values ``d`` in [0, 1]:
    ``z = f n / (f − (f − n) d)``; NaN where ``d`` is 1 (nothing before the far plane)."""
    d = np.asarray(buffer, np.float64)
    z = far * near / (far - (far - near) * d)
    z[d >= 1.0] = np.nan
    return z.astype(np.float32)


def render(client: int, camera: str, t: float, p: np.ndarray, q: np.ndarray, k: Intrinsics,
           images: tuple[str, ...] = IMAGES, renderer: str = TINY) -> Frame:
    """Render the images of a camera at optical pose ``(p, q)`` in PyBullet ``client``."""
    flags = pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if SEGMENTATION in images else pb.ER_NO_SEGMENTATION_MASK
    kind = pb.ER_BULLET_HARDWARE_OPENGL if renderer == OPENGL else pb.ER_TINY_RENDERER
    w, h, rgba, depth, seg = pb.getCameraImage(k.width, k.height, view_matrix(p, q), projection_matrix(k, renderer),
                                               renderer=kind, flags=flags, physicsClientId=client)
    frame = Frame(camera, float(t), np.asarray(p, float).copy(), np.asarray(q, float).copy(), k)
    if RGB in images:
        frame.rgb = np.ascontiguousarray(np.reshape(np.asarray(rgba, np.uint8), (h, w, 4))[:, :, :3])
    if DEPTH in images:
        frame.depth = linear_depth(np.reshape(np.asarray(depth, np.float32), (h, w)), k.near, k.far)
    if SEGMENTATION in images:
        s = np.reshape(np.asarray(seg, np.int64), (h, w))
        body = np.where(s < 0, -1, s & ((1 << 24) - 1))
        link = np.where(s < 0, -1, (s >> 24) - 1)
        frame.body, frame.link = body.astype(np.int32), link.astype(np.int32)
    return frame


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
