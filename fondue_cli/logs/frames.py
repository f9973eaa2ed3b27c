"""The copy of a camera frame that a log writer keeps: checked, contiguous, the writer's own.

``RunLogWriter.write_frame`` and ``BackgroundLogWriter.write_frame`` call :func:`owned` on
the caller's thread — the only work done there: shape and type checks and one copy of each
image (the caller may reuse its arrays as soon as the call returns; ``copy=False`` when they
are the writer's to keep, as the camera rig's frames are); the renderer's own
``body``/``link`` ids are not logged and not copied. Encoding happens elsewhere (a worker
thread of the writer, in the writer's process). No foxglove import here: the caller's process
of a background writer never loads it.
"""

from __future__ import annotations

import numpy as np

from fondue_cli.geometry.pinhole import Frame, Intrinsics

_KINDS = {"rgb": (np.uint8, 3), "depth": (np.float32, 2), "segmentation": (np.uint16, 2)}


def check_name(camera: str) -> None:
    """ValueError unless ``camera`` can name topics ``/cameras/NAME/...`` (non-empty, no ``/``
    and no surrounding spaces)."""
    if not isinstance(camera, str) or not camera or "/" in camera or camera.strip() != camera:
        raise ValueError(f"a camera's name is a non-empty word without '/', not {camera!r}")


def same_intrinsics(known: dict[str, Intrinsics], camera: str, k: Intrinsics) -> None:
    """Record ``k`` as camera ``camera``'s intrinsics, or ValueError if it had others (a log
    holds one calibration per camera: its images' size and K must not change)."""
    had = known.setdefault(camera, k)
    if had != k:
        raise ValueError(f"camera {camera}: a frame's intrinsics {k} are not the camera's {had}")


def owned(frame: Frame, copy: bool = True) -> Frame:
    """A copy of ``frame`` with its images checked against its intrinsics (``copy`` False:
    the same arrays, which the caller hands over and no longer changes); ValueError if one
    has another shape or dtype (rgb (H, W, 3) uint8, depth (H, W) float32, segmentation
    (H, W) uint16), the frame has no image, its time is not ≥ 0, its pose is not finite or
    the camera's name is not a name (``/`` or empty). Every check before any copy."""
    k = frame.intrinsics
    check_name(frame.camera)
    images = {}
    for kind, (dtype, ndim) in _KINDS.items():
        image = getattr(frame, kind)
        if image is None:
            continue
        shape = (k.height, k.width, 3) if ndim == 3 else (k.height, k.width)
        if image.shape != shape or image.dtype != dtype:
            raise ValueError(f"camera {frame.camera}: {kind} must be {shape} {np.dtype(dtype).name}, "
                             f"not {image.shape} {image.dtype}")
        images[kind] = image
    if not images:
        raise ValueError(f"camera {frame.camera}: the frame at t = {frame.t} s has no image")
    p = np.array(frame.position, float).reshape(3)
    q = np.array(frame.orientation, float).reshape(4)
    if not (np.isfinite(frame.t) and frame.t >= 0.0):
        raise ValueError(f"camera {frame.camera}: a frame's time is s since the run's start (≥ 0), not {frame.t}")
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise ValueError(f"camera {frame.camera}: the pose at t = {frame.t} s is not finite")
    for kind, image in images.items():
        images[kind] = image.copy(order="C") if copy else np.ascontiguousarray(image)
    return Frame(frame.camera, float(frame.t), p, q, k, **images)
