"""The scene as the collision model is given it: the table, objects fixed in the world, and
objects held in a hand.

Each is a frozen description, read from a task's or a recipe scene's objects (``of``):

* :class:`Table`: a box whose top is at ``height``, by default under the arms' bases and
  :data:`TABLE_MARGIN` around them (:meth:`Table.outline`);
* :class:`Obstacle`: a shape (:data:`Shape`) and its ``parts`` at a pose in the world;
* :class:`Held`: the same at a fixed pose in the tool frame of the arm that holds it
  (:meth:`Held.grasped`: from its world pose and the tool's).

The bodies and pairs they become are :class:`~fondue_cli.robot.collision.CollisionModel`'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fondue_cli.geometry import quaternion as quat

Shape = Mapping[str, Any]
"""``{"type": "sphere", "radius": r}``, ``{"type": "box", "size": [x, y, z]}`` or
``{"type": "cylinder", "radius": r, "height": h}`` (axis = the object's z), metres."""

TABLE_MARGIN = 1.2  # m: the default table reaches this far beyond the bases (as the simulator's)


@dataclass(frozen=True)
class Table:
    """A table: a box whose top is at ``height`` (m).

    ``center`` and ``size`` (x, y, m) default to the simulator's table: the arms' bases and
    1.2 m around them.
    """

    height: float = 0.0
    center: tuple[float, float] | None = None
    size: tuple[float, float] | None = None
    thickness: float = 0.05

    @classmethod
    def of(cls, table: Any) -> Table | None:
        """From anything with ``center``, ``size`` and ``height`` (a recipe scene's table)."""
        if table is None:
            return None
        (cx, cy), (sx, sy) = (map(float, v) for v in (table.center, table.size))
        return cls(float(table.height), (cx, cy), (sx, sy))

    def outline(self, bases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The table's centre and size (x, y): given, or the bases (n, 3) and 1.2 m around them."""
        lo, hi = bases[:, :2].min(0) - TABLE_MARGIN, bases[:, :2].max(0) + TABLE_MARGIN
        center = np.asarray(self.center if self.center is not None else 0.5 * (lo + hi), float)
        size = np.asarray(self.size if self.size is not None else hi - lo, float)
        return center, size


@dataclass(frozen=True)
class Obstacle:
    """An object fixed in the world: ``shape`` centred at ``position`` with axes
    ``orientation`` ([w, x, y, z]), and ``parts``: more shapes, each (shape, position,
    orientation) in the object's frame."""

    name: str
    position: np.ndarray
    orientation: np.ndarray
    shape: Shape
    parts: tuple[tuple[Shape, np.ndarray, np.ndarray], ...] = ()

    @classmethod
    def of(cls, obj: Any) -> Obstacle | None:
        """From anything with ``name``, ``position``, ``orientation``, ``shape`` and
        optionally ``parts`` (a task's SceneObject, a scene's ObjectSpec); None when it has
        no shape (a marker)."""
        if getattr(obj, "shape", None) is None:
            return None
        return cls(obj.name, np.asarray(obj.position, float), np.asarray(obj.orientation, float),
                   obj.shape, tuple(getattr(obj, "parts", ()) or ()))


@dataclass(frozen=True)
class Held:
    """An object in the hand of ``arm``: ``shape`` (and ``parts``) at ``position`` and
    ``orientation`` ([w, x, y, z]) in that arm's tool frame."""

    arm: str
    name: str
    shape: Shape
    position: np.ndarray
    orientation: np.ndarray
    parts: tuple[tuple[Shape, np.ndarray, np.ndarray], ...] = ()

    @classmethod
    def grasped(cls, arm: str, obj: Obstacle | Any, tool: tuple[np.ndarray, np.ndarray]) -> Held:
        """``obj`` (world pose) held by ``arm`` whose tool frame is at ``tool`` = (p, R):
        the object's pose in the tool frame is ``(Rᵀ (p_obj − p), Rᵀ R_obj)``."""
        o = obj if isinstance(obj, Obstacle) else Obstacle.of(obj)
        if o is None:
            raise ValueError(f"object '{obj.name}' has no shape to hold")
        p, R = (np.asarray(x, float) for x in tool)
        Ro = quat.to_matrix(o.orientation)
        return cls(arm, o.name, o.shape, R.T @ (o.position - p), quat.from_matrix(R.T @ Ro), o.parts)
