"""The convex shapes the collision model's bodies are made of, and their coal geometry.

Every body is one or more convex pieces fixed to an anchor — the world, or one joint of an
arm — each a capsule (a sphere is a capsule of zero length), a box or a cylinder:

* an arm's links, hand and fingers: the capsules of :mod:`.capsules` (which contain the
  URDF's collision geometry), placed on the arm's Pinocchio model by :func:`link_capsule`;
* an object's shape and its ``parts`` (:data:`~.collision_scene.Shape` dicts), placed by
  :func:`object_shapes` and read, with a clear error when malformed, by
  :func:`shape_geometry`.

:class:`Piece` is what the model shows of a piece (with its support function);
:class:`Body` and :class:`BodyPiece` are how the model keeps them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from fondue_cli.geometry import quaternion as quat

from .capsules import CAPSULES
from .collision_scene import Shape

CAPSULE, BOX, CYLINDER = 0, 1, 2  # shape kinds
KIND_NAMES = {CAPSULE: "capsule", BOX: "box", CYLINDER: "cylinder"}


@dataclass(frozen=True)
class Piece:
    """One convex shape of a body: ``kind`` (capsule, box, cylinder; a sphere is a capsule
    of zero length) fixed to joint ``joint`` (1..7) of ``arm``, or to the world (arm None,
    joint 0), with axes ``R`` and centre ``p`` in that frame; ``radius`` (capsule,
    cylinder), ``half`` (box half sizes; cylinder (r, r, h/2); capsule (0, 0, L/2)).

    Its support function, the largest ``u · x`` over its points x for a direction u in the
    same frame (:meth:`support`)::

        capsule   u · p + (L/2) |u · z| + r
        box       u · p + Σᵢ hᵢ |u · Rᵢ|
        cylinder  u · p + (h/2) |u · z| + r √(1 − (u · z)²)      (z = R's third column)
    """

    kind: str
    arm: str | None
    joint: int
    R: np.ndarray
    p: np.ndarray
    radius: float
    half: np.ndarray

    def support(self, u: np.ndarray) -> np.ndarray:
        """``max_{x ∈ piece} u · x`` for directions u (..., 3) in the piece's frame."""
        u = np.asarray(u, float)
        base = u @ self.p
        if self.kind == "box":
            return base + np.abs(u @ self.R) @ self.half
        z = u @ self.R[:, 2]
        if self.kind == "capsule":
            return base + self.half[2] * np.abs(z) + self.radius
        return base + self.half[2] * np.abs(z) + self.radius * np.sqrt(np.maximum(0.0, 1.0 - z * z))


@dataclass(frozen=True)
class Body:
    """A body of the model: its full name, and what it is."""

    name: str
    kind: str  # "link" | "held" | "object" | "table"
    arm: str | None  # the arm of a link, the holder of a held object
    label: str  # the link or object name


@dataclass
class BodyPiece:
    """One convex shape of a body, in the frame of its anchor (world or an arm's joint)."""

    body: int
    anchor: int
    kind: int
    R: np.ndarray  # (3, 3): the shape's axes in the anchor frame
    p: np.ndarray  # (3,): its centre
    radius: float  # capsule and cylinder radius
    half: np.ndarray  # (3,): box half sizes; cylinder (r, r, h/2); capsule (0, 0, L/2)
    geometry: coal.CollisionGeometry

    def proxy(self) -> tuple[np.ndarray, np.ndarray, float]:
        """A capsule (a, b, r) in the anchor frame that contains the shape (the shape itself
        for capsules and spheres; for a box, along its longest axis)."""
        if self.kind == BOX:
            k = int(np.argmax(self.half))
            axis = self.R[:, k] * self.half[k]
            r = float(np.sqrt(np.sum(np.delete(self.half, k) ** 2)))
        else:
            axis = self.R[:, 2] * self.half[2]
            r = self.radius
        return self.p - axis, self.p + axis, r

    def bounding_radius(self) -> float:
        """The radius of the smallest sphere about the centre that contains the shape."""
        if self.kind == CAPSULE:
            return float(self.half[2] + self.radius)
        if self.kind == CYLINDER:
            return float(np.hypot(self.radius, self.half[2]))
        return float(np.linalg.norm(self.half))


def axis_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A rotation whose z axis points from a to b (any, if a = b)."""
    d = b - a
    n = float(np.linalg.norm(d))
    if n == 0.0:
        return np.eye(3)
    z = d / n
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def link_capsule(model: pin.Model, link: str) -> tuple[int, pin.SE3, float, np.ndarray, Any]:
    """The capsule of ``link`` (:data:`.capsules.CAPSULES`) on an arm's Pinocchio model: the
    joint it is fixed to (0: the world), its placement in that joint's frame (z along
    the capsule's axis, at its centre), its radius, half sizes (0, 0, L/2) and coal geometry
    (a sphere when L = 0)."""
    c = CAPSULES[link]
    frame = model.frames[model.getFrameId(link)]
    a = frame.placement.act(np.array(c.a))
    b = frame.placement.act(np.array(c.b))
    R = axis_frame(a, b)
    half_len = 0.5 * float(np.linalg.norm(b - a))
    geometry = coal.Capsule(c.radius, 2 * half_len) if half_len > 0 else coal.Sphere(c.radius)
    return frame.parentJoint, pin.SE3(R, 0.5 * (a + b)), c.radius, np.array([0.0, 0.0, half_len]), geometry


def object_shapes(shape: Shape, parts: Iterable, X_obj: pin.SE3, what: str) -> list[tuple[Shape, pin.SE3]]:
    """An object's shape at ``X_obj`` and each of its parts (shape, position, orientation in
    the object's frame) where it is."""
    out = [(shape, X_obj)]
    for i, part in enumerate(parts):
        try:
            s, p, q = part
        except (TypeError, ValueError):
            raise ValueError(f"{what}: parts[{i}] must be (shape, position, orientation)") from None
        out.append((s, X_obj * pin.SE3(quat.to_matrix(q), np.asarray(p, float))))
    return out


def shape_geometry(shape: Shape, what: str) -> tuple[int, float, np.ndarray, Any]:
    """(kind, radius, half, coal geometry) of a shape dict, with a clear error when malformed."""
    kind = shape.get("type") if isinstance(shape, Mapping) else None

    def positive(key: str, n: int = 1) -> np.ndarray:
        v = np.atleast_1d(np.asarray(shape.get(key, np.nan), float))
        if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"{what}: a {kind} needs {key} as {n} positive number(s) in m, "
                             f"got {shape.get(key)!r}")
        return v

    if kind == "sphere":
        r = float(positive("radius")[0])
        return CAPSULE, r, np.zeros(3), coal.Sphere(r)
    if kind == "box":
        size = positive("size", 3)
        return BOX, 0.0, 0.5 * size, coal.Box(*map(float, size))
    if kind == "cylinder":
        r, h = float(positive("radius")[0]), float(positive("height")[0])
        return CYLINDER, r, np.array([r, r, 0.5 * h]), coal.Cylinder(r, h)
    raise ValueError(f"{what}: unknown shape {shape!r}; expected a sphere {{radius}}, "
                     "a box {size: [x, y, z]} or a cylinder {radius, height}")
