"""A pinhole camera rendered by PyBullet (the model: :mod:`fondue_cli.geometry.pinhole`).

PyBullet's renderer takes OpenGL matrices (camera looking along its −z, y up, column-major).
:func:`view_matrix` and :func:`projection_matrix` build them from the optical pose and ``K``;
:func:`linear_depth` undoes OpenGL's depth buffer; :func:`link_pose` is where a camera
mounted on a link is carried; :func:`render` returns a
:class:`~fondue_cli.geometry.pinhole.Frame` whose ``body``/``link`` are PyBullet's ids and
whose ``segmentation`` maps them to stable labels through a lookup table.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import DEPTH, IMAGES, RGB, SEGMENTATION, Frame, Intrinsics

TINY, OPENGL = "tiny", "opengl"  # PyBullet's CPU renderer; its hardware one (EGL or a window)


def view_matrix(p: np.ndarray, q: np.ndarray) -> list[float]:
    """PyBullet's view matrix of a camera whose optical frame has pose ``(p, q)``: the eye at
    ``p``, looking along the optical z axis ``R e_z``, the image's up being ``−R e_y``."""
    R = quat.to_matrix(np.asarray(q, float))
    p = np.asarray(p, float)
    return list(pb.computeViewMatrix(p.tolist(), (p + R[:, 2]).tolist(), (-R[:, 1]).tolist()))


#: Where each renderer samples pixel (column u, row v from the top) in OpenGL's window
#: coordinates, as (x_w − u, (H − v) − y_w) offsets: PyBullet's CPU renderer rasterises at the
#: pixel's corner (x_w = u, y_w = H − 1 − v), OpenGL (the EGL plugin, Mesa llvmpipe) at its
#: centre (u + ½, H − v − ½); both measured in tests/test_camera.py.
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


def link_pose(client: int, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
    """The world pose (p, [w, x, y, z]) of ``link``'s URDF frame of ``body`` as PyBullet has it
    now (link −1: the base): where a camera mounted on that link is carried
    (:meth:`~fondue_cli.task.cameras.CameraSpec.world_pose` adds the mount's offset)."""
    if link < 0:
        p, q = pb.getBasePositionAndOrientation(body, physicsClientId=client)
    else:
        ls = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
        p, q = ls[4], ls[5]
    return np.asarray(p, float), quat.from_xyzw(np.asarray(q, float))


def render(client: int, camera: str, t: float, p: np.ndarray, q: np.ndarray, k: Intrinsics,
           images: tuple[str, ...] = IMAGES, renderer: str = TINY,
           labels: dict[tuple[int, int], int] | None = None) -> Frame:
    """Render the images of a camera at optical pose ``(p, q)`` in PyBullet ``client``.

    ``labels`` maps PyBullet's ``(body, link)`` (link −1: the base) to a stable label for
    ``frame.segmentation`` (uint16); ``(body, None)``-less pairs it does not name get 0."""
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
        if labels is not None:
            frame.segmentation = segment(frame.body, frame.link, labels)
    return frame


def segment(body: np.ndarray, link: np.ndarray, labels: dict[tuple[int, int], int]) -> np.ndarray:
    """The stable label (uint16) of every pixel: ``labels[(body, link)]``, 0 where unnamed."""
    out = np.zeros(body.shape, np.uint16)
    for (b, lk), label in labels.items():
        out[(body == b) & (link == lk)] = label
    return out
