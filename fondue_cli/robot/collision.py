"""The collision model of a scene: Panda arms, the objects, a table, held objects.

Bodies, each with a name that says what it is:

* ``arm 'left' panda_link5``: every link, the hand and both fingers of every arm, as the
  capsules of :mod:`.capsules` (which contain the URDF's collision geometry);
* ``object 'caquelon'``: every object with a shape (sphere, box, cylinder) and its
  ``parts`` (a pot's handle), where the scene puts it;
* ``the table``: a box whose top is at ``Table.height``;
* ``held 'wine_bottle' (arm 'right')``: an object attached to the tool frame of the arm
  that holds it, at a fixed pose in that frame.

**Pairs.** :attr:`CollisionModel.pairs` lists every pair of bodies that is checked;
:attr:`CollisionModel.excluded` every other pair with the reason (in this order of
precedence): an object held in that hand (the hand and fingers that hold it), an object
being grasped (:class:`CollisionModel` ``grasps``: the fingers of that arm and the object),
pairs a recipe step allows (``allowed``, e.g. ``allow_contact: [spatula, caquelon]``),
adjacent links, bodies fixed together (on the same joint, or both fixed in the world: they
cannot move relative to each other), link1 of an arm standing upright on the table (it
turns about the vertical: its distance to the table never changes) and link pairs that
never come within 1 cm (:mod:`.self_collision`, by sampling). Every other pair — each link
against every link of the other arms, every object, the table and every held object,
non-adjacent links of one arm, held objects against everything but their hand — is checked.

**Signed distance** ``d``: the distance between two bodies when apart, minus the depth of
penetration (the shortest translation that separates them) when they overlap — coal's
convention with ``enable_signed_distance``. ``d < 0`` is a collision. For a pair made of
several shapes (a pot and its handle) d is the smallest over its shape pairs.

**One configuration** (:meth:`~CollisionModel.distances`, :meth:`~CollisionModel.closest`,
:meth:`~CollisionModel.jacobians`): one Pinocchio model of all arms (their 7 joints each,
arm after arm, each with its base placement) and a Pinocchio ``GeometryModel`` of coal
primitives (``Capsule``, ``Sphere``, ``Box``, ``Cylinder``), one ``computeDistances`` for
every checked shape pair (GJK/EPA tolerance 1e-12). (A ``GeometryModel`` per arm and coal
calls from Python for the pairs across arms is 3 to 14 times slower per configuration in
two runs of benchmarks/collision.py.) The
linearisation of a pair's distance with witness points ``p_a`` (on a), ``p_b`` (on b) and
unit normal ``n`` from a to b (``p_b − p_a = d n``)::

    ∂d/∂q = nᵀ (J_b(p_b) − J_a(p_a)),    J_x(p) = J_v,x − [p − o_x]× J_ω,x

with ``J_v, J_ω`` the joint Jacobian (``LOCAL_WORLD_ALIGNED``) of the joint that carries the
body, ``o_x`` its origin: the velocity of the material point of x at p. It holds where the
witness points are unique (almost everywhere); at a flat contact (parallel faces) d is only
directionally differentiable. Against a cylinder, coal places the witness points on the
curved side to about 1e-6 m, so ∂d/∂q is good to a few 1e-6 m/rad there (exact to
rounding for capsules, spheres and boxes).

**A trajectory** (:meth:`~CollisionModel.sweep`): batched forward kinematics
(:mod:`.batch_kinematics`) and numpy distances over every sample at once, exact where it
matters. Per shape pair and window of consecutive samples, a lower bound first, from
bounding spheres swept over the window (for a fixed box or cylinder, from the distance to
its box); only in windows where it is below ``threshold`` every sample exactly: closed form
for capsule–capsule and capsule–box, a golden-section search for capsule–cylinder
(:mod:`.distance`), coal for the rest (box–box, cylinder–cylinder, box–cylinder, and a
capsule inside a cylinder) after a tighter bound from bounding capsules and boxes. A
distance below the threshold is therefore always exact (it equals
:meth:`~CollisionModel.distances` to 1e-10 m); one at or above it may be a lower bound.
On benchmarks/collision.py's 5 s two-arm plan (5,001 samples, 250 pairs) the sweep exact
below 5 cm takes 0.06–0.09 s (two runs on 2 shared cores), 3,400–5,300 times less than the
URDF meshes would.

Coal's penetration depth against a cylinder is not the shortest separating translation when
the other shape's core is inside the cylinder (measured: up to 3 cm too deep for a sphere
whose centre is inside a 10 cm cylinder); apart, and in shallow contact, it is exact. The
model reports coal's number.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from fondue_cli.geometry import quaternion as quat

from . import panda
from .batch_kinematics import Chain
from .capsules import CAPSULES, LINKS
from .distance import point_box, segment_box, segment_cylinder, segment_segment
from .model import PandaModel
from .self_collision import ADJACENT, NEVER_CLOSE

Shape = Mapping[str, Any]
"""``{"type": "sphere", "radius": r}``, ``{"type": "box", "size": [x, y, z]}`` or
``{"type": "cylinder", "radius": r, "height": h}`` (axis = the object's z), metres."""

FINGERS: tuple[str, str] = ("panda_leftfinger", "panda_rightfinger")
HAND: tuple[str, ...] = ("panda_hand",) + FINGERS
TOLERANCE = 1e-12  # GJK and EPA tolerance of every coal distance (m)
TABLE_MARGIN = 1.2  # m: the default table reaches this far beyond the bases (as the simulator's)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_CAPSULE, _BOX, _CYLINDER = 0, 1, 2  # shape kinds
_CC, _CB_STATIC, _CB_MOVING, _OTHER = 0, 1, 2, 3  # narrow phases of the sweep


# ---------------------------------------------------------------------- the scene's parts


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


@dataclass(frozen=True)
class Pair:
    """Two bodies, by name (``a`` comes first in :attr:`CollisionModel.bodies`)."""

    a: str
    b: str

    def __str__(self) -> str:
        return f"{self.a} – {self.b}"


@dataclass(frozen=True)
class Exclusion:
    """A pair that is not checked, and why."""

    pair: Pair
    reason: str


@dataclass(frozen=True)
class Closest:
    """The closest checked pair: signed distance, witness points (world) on a and b, and the
    unit normal from a to b (``point_b − point_a = distance · normal``)."""

    distance: float
    pair: Pair
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True)
class Linearization:
    """The pairs closer than a threshold and ``∂d/∂q`` of each (see the module docstring).

    ``jacobian`` (m, 7 · len(arms)): arm blocks of 7 columns in ``arms`` order;
    :meth:`of` gives one arm's block. ``index`` are the pairs' indices in
    :attr:`CollisionModel.pairs`.
    """

    arms: tuple[str, ...]
    pairs: tuple[Pair, ...]
    index: np.ndarray
    distance: np.ndarray
    jacobian: np.ndarray
    points_a: np.ndarray
    points_b: np.ndarray
    normals: np.ndarray

    def of(self, arm: str) -> np.ndarray:
        """``∂d/∂q_arm`` (m, 7)."""
        k = self.arms.index(arm)
        return self.jacobian[:, 7 * k:7 * k + 7]


@dataclass(frozen=True)
class Sweep:
    """Distances over a trajectory of N samples (see :meth:`CollisionModel.sweep`).

    ``distances`` (N, P): per sample and checked pair, exact where below ``threshold``,
    otherwise a lower bound at or above it. ``min_distance`` (N,) and ``closest`` (N,) are
    each sample's smallest distance and the index of its pair; ``minimum`` at ``sample`` for
    ``pair`` the overall smallest. ``exact`` counts the shape pairs × samples computed exactly
    by each narrow phase (``capsule-capsule``, ``capsule-box``, ``capsule-cylinder``,
    ``coal``) out of ``shape_pairs`` (all shape pairs × samples).
    """

    pairs: tuple[Pair, ...]
    threshold: float
    distances: np.ndarray
    min_distance: np.ndarray
    closest: np.ndarray
    minimum: float
    sample: int
    pair: Pair
    exact: dict[str, int]
    shape_pairs: int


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


# ---------------------------------------------------------------------- internals


@dataclass(frozen=True)
class _Body:
    name: str
    kind: str  # "link" | "held" | "object" | "table"
    arm: str | None  # the arm of a link, the holder of a held object
    label: str  # the link or object name


@dataclass
class _Piece:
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
        if self.kind == _BOX:
            k = int(np.argmax(self.half))
            axis = self.R[:, k] * self.half[k]
            r = float(np.sqrt(np.sum(np.delete(self.half, k) ** 2)))
        else:
            axis = self.R[:, 2] * self.half[2]
            r = self.radius
        return self.p - axis, self.p + axis, r

    def bounding_radius(self) -> float:
        """The radius of the smallest sphere about the centre that contains the shape."""
        if self.kind == _CAPSULE:
            return float(self.half[2] + self.radius)
        if self.kind == _CYLINDER:
            return float(np.hypot(self.radius, self.half[2]))
        return float(np.linalg.norm(self.half))


def _axis_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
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


def _shape(shape: Shape, what: str) -> tuple[int, float, np.ndarray, Any]:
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
        return _CAPSULE, r, np.zeros(3), coal.Sphere(r)
    if kind == "box":
        size = positive("size", 3)
        return _BOX, 0.0, 0.5 * size, coal.Box(*map(float, size))
    if kind == "cylinder":
        r, h = float(positive("radius")[0]), float(positive("height")[0])
        return _CYLINDER, r, np.array([r, r, 0.5 * h]), coal.Cylinder(r, h)
    raise ValueError(f"{what}: unknown shape {shape!r}; expected a sphere {{radius}}, "
                     "a box {size: [x, y, z]} or a cylinder {radius, height}")


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class CollisionModel:
    """The bodies of a scene and the signed distances of its checked pairs.

    Args:
        arms: the arms by name (their :class:`~fondue_cli.robot.model.PandaModel` give the
            base placements); configurations are given per arm, 7 joints each.
        objects: :class:`Obstacle` (or anything :meth:`Obstacle.of` reads); those without a
            shape are left out.
        table: a :class:`Table`, the height of its top (m), or None for no table.
        held: :class:`Held` objects in the arms' hands.
        grasps: (arm, object) pairs: the fingers of that arm may touch that object.
        allowed: pairs of names that may touch: an object's name, ``table``, an arm's name
            (all its links), ``arm:link`` (``left:panda_hand``; ``left:hand`` is the hand
            and both fingers, ``left:fingers`` the fingers) or a body's full name.
    """

    def __init__(
        self,
        arms: Mapping[str, PandaModel],
        objects: Iterable[Obstacle | Any] = (),
        table: Table | float | None = None,
        held: Iterable[Held] = (),
        grasps: Iterable[tuple[str, str]] = (),
        allowed: Iterable[tuple[str, str]] = (),
    ) -> None:
        if not arms:
            raise ValueError("a collision model needs at least one arm")
        self.arm_models: dict[str, PandaModel] = dict(arms)
        self.arms: tuple[str, ...] = tuple(self.arm_models)
        self.objects: tuple[Obstacle, ...] = tuple(
            o for o in (x if isinstance(x, Obstacle) else Obstacle.of(x) for x in objects) if o is not None)
        self.table: Table | None = Table(float(table)) if isinstance(table, (int, float)) else table
        self.held: tuple[Held, ...] = tuple(held)
        self.grasps: tuple[tuple[str, str], ...] = tuple((str(a), str(o)) for a, o in grasps)
        self.allowed: tuple[tuple[str, str], ...] = tuple((str(a), str(b)) for a, b in allowed)
        names = [o.name for o in self.objects] + [h.name for h in self.held]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"object names must be unique: {', '.join(twice)} appear twice "
                             "(a held object is no longer among the fixed objects)")
        for h in self.held:
            if h.arm not in self.arm_models:
                raise ValueError(f"held '{h.name}': unknown arm '{h.arm}' (arms: {', '.join(self.arms)})")
        self._build()

    def replace(self, **changes: Any) -> CollisionModel:
        """A model like this one with some of the constructor's arguments changed (e.g.
        ``held=…, objects=…`` after a grasp, ``allowed=…`` for another step)."""
        args: dict[str, Any] = {"arms": self.arm_models, "objects": self.objects, "table": self.table,
                                "held": self.held, "grasps": self.grasps, "allowed": self.allowed}
        unknown = set(changes) - set(args)
        if unknown:
            raise TypeError(f"replace() got unknown arguments: {', '.join(sorted(unknown))}")
        args.update(changes)
        return CollisionModel(**args)

    # ------------------------------------------------------------------ construction

    def _build(self) -> None:
        bodies: list[_Body] = []
        pieces: list[_Piece] = []
        model = pin.Model()
        self._chains: list[Chain] = []
        self._tool: dict[str, pin.SE3] = {}
        self._joint_ids: dict[str, list[int]] = {}
        anchor_joint = [0]  # anchor -> joint id of the combined model (0 = world)

        def add(body: _Body, anchor: int, X: pin.SE3, kind: int, radius: float, half: np.ndarray,
                geometry: Any) -> None:
            if body.name not in names:
                names[body.name] = len(bodies)
                bodies.append(body)
            pieces.append(_Piece(names[body.name], anchor, kind, X.rotation.copy(),
                                 X.translation.copy(), radius, np.asarray(half, float), geometry))

        names: dict[str, int] = {}
        for k, arm in enumerate(self.arms):
            m = self.arm_models[arm].model
            self._chains.append(Chain(m))
            ids = []
            parent = 0
            for j in range(1, 8):
                parent = model.addJoint(parent, pin.JointModelRZ(), m.jointPlacements[j], f"{arm}/{m.names[j]}")
                ids.append(parent)
                anchor_joint.append(parent)
            self._joint_ids[arm] = ids
            tool = m.frames[m.getFrameId(panda.TOOL_FRAME)]
            self._tool[arm] = tool.placement  # in joint 7
            for link in LINKS:
                c = CAPSULES[link]
                frame = m.frames[m.getFrameId(link)]
                a = frame.placement.act(np.array(c.a))
                b = frame.placement.act(np.array(c.b))
                anchor = 0 if frame.parentJoint == 0 else 1 + 7 * k + frame.parentJoint - 1
                R = _axis_frame(a, b)
                half_len = 0.5 * float(np.linalg.norm(b - a))
                geometry = coal.Capsule(c.radius, 2 * half_len) if half_len > 0 else coal.Sphere(c.radius)
                add(_Body(f"arm '{arm}' {link}", "link", arm, link), anchor, pin.SE3(R, 0.5 * (a + b)),
                    _CAPSULE, c.radius, np.array([0.0, 0.0, half_len]), geometry)
        for h in self.held:
            k = self.arms.index(h.arm)
            X_obj = self._tool[h.arm] * pin.SE3(quat.to_matrix(h.orientation), np.asarray(h.position, float))
            body = _Body(f"held '{h.name}' (arm '{h.arm}')", "held", h.arm, h.name)
            for shape, X in self._shapes(h.shape, h.parts, X_obj, f"held '{h.name}'"):
                kind, r, half, geometry = _shape(shape, f"held '{h.name}'")
                add(body, 1 + 7 * k + 6, X, kind, r, half, geometry)
        for o in self.objects:
            X_obj = pin.SE3(quat.to_matrix(o.orientation), np.asarray(o.position, float))
            body = _Body(f"object '{o.name}'", "object", None, o.name)
            for shape, X in self._shapes(o.shape, o.parts, X_obj, f"object '{o.name}'"):
                kind, r, half, geometry = _shape(shape, f"object '{o.name}'")
                add(body, 0, X, kind, r, half, geometry)
        if self.table is not None:
            t = self.table
            center, size = self._table_outline()
            full = np.array([size[0], size[1], t.thickness])
            X = pin.SE3(np.eye(3), np.array([center[0], center[1], t.height - 0.5 * t.thickness]))
            add(_Body("the table", "table", None, "table"), 0, X, _BOX, 0.0, 0.5 * full, coal.Box(*full))
        self._bodies = bodies
        self._pieces = pieces
        self._anchor_joint = anchor_joint
        self.bodies: tuple[str, ...] = tuple(b.name for b in bodies)
        self._model = model
        self._data = model.createData()
        self._pairs_and_exclusions()
        self._geometry()
        self._sweep_tables()

    @staticmethod
    def _shapes(shape: Shape, parts: Iterable, X_obj: pin.SE3, what: str) -> list[tuple[Shape, pin.SE3]]:
        out = [(shape, X_obj)]
        for i, part in enumerate(parts):
            try:
                s, p, q = part
            except (TypeError, ValueError):
                raise ValueError(f"{what}: parts[{i}] must be (shape, position, orientation)") from None
            out.append((s, X_obj * pin.SE3(quat.to_matrix(q), np.asarray(p, float))))
        return out

    def _resolve(self, name: str, what: str) -> set[int]:
        """Body indices a user's name stands for (see the constructor's ``allowed``)."""
        if name in self.bodies:
            return {self.bodies.index(name)}
        if name in ("table", "the table"):
            found = {i for i, b in enumerate(self._bodies) if b.kind == "table"}
        elif name in self.arm_models:
            found = {i for i, b in enumerate(self._bodies) if b.kind == "link" and b.arm == name}
        elif ":" in name:
            arm, _, link = name.partition(":")
            # ``hand``: the hand and both fingers (what closes on an object); ``fingers``: both
            links = set(FINGERS) if link == "fingers" else set(HAND) if link == "hand" else {link, f"panda_{link}"}
            found = {i for i, b in enumerate(self._bodies)
                     if b.kind == "link" and b.arm == arm and b.label in links}
        else:
            found = {i for i, b in enumerate(self._bodies) if b.kind in ("object", "held") and b.label == name}
        if not found:
            objects = sorted({b.label for b in self._bodies if b.kind in ("object", "held")})
            raise ValueError(
                f"{what}: '{name}' names no body of the collision model; use an object "
                f"({', '.join(objects) or 'none'}), 'table', an arm ({', '.join(self.arms)}) "
                "or arm:link (e.g. left:hand, left:fingers, left:panda_link5)")
        return found

    def _pairs_and_exclusions(self) -> None:
        B = self._bodies
        anchors = {i: {p.anchor for p in self._pieces if p.body == i} for i in range(len(B))}
        special: dict[frozenset[int], str] = {}
        for arm, obj in self.grasps:
            if arm not in self.arm_models:
                raise ValueError(f"grasp: unknown arm '{arm}' (arms: {', '.join(self.arms)})")
            for i in self._resolve(f"{arm}:fingers", "grasp"):
                for j in self._resolve(obj, f"grasp by arm '{arm}'"):
                    special.setdefault(frozenset((i, j)), f"the fingers of arm '{arm}' grasp '{obj}'")
        for x, y in self.allowed:
            for i in self._resolve(x, "allowed contact"):
                for j in self._resolve(y, "allowed contact"):
                    if i != j:
                        special.setdefault(frozenset((i, j)), f"allowed to touch ({x}, {y})")
        standing = self._standing_on_table()
        pairs, excluded = [], []
        for i, j in itertools.combinations(range(len(B)), 2):
            a, b = B[i], B[j]
            reason = None
            held, other = (a, b) if a.kind == "held" else (b, a)
            if held.kind == "held" and other.kind == "link" and other.arm == held.arm and other.label in HAND:
                reason = "held in this hand"
            elif frozenset((i, j)) in special:
                reason = special[frozenset((i, j))]
            elif a.kind == b.kind == "link" and a.arm == b.arm and frozenset((a.label, b.label)) in ADJACENT:
                reason = "adjacent links"
            elif len(anchors[i]) == 1 and anchors[i] == anchors[j]:
                reason = "both fixed in the world" if anchors[i] == {0} else "fixed together (same joint)"
            elif (b.kind == "table" and a.kind == "link" and a.label == "panda_link1"
                  and a.arm in standing):
                reason = "link1 turns about the vertical axis of a base on the table (constant distance)"
            elif a.kind == b.kind == "link" and a.arm == b.arm and frozenset((a.label, b.label)) in NEVER_CLOSE:
                reason = (f"never within 1 cm (sampled minimum "
                          f"{NEVER_CLOSE[frozenset((a.label, b.label))] * 1e3:.1f} mm)")
            if reason is None:
                pairs.append((i, j))
            else:
                excluded.append(Exclusion(Pair(a.name, b.name), reason))
        self._pair_bodies = pairs
        self.pairs: tuple[Pair, ...] = tuple(Pair(B[i].name, B[j].name) for i, j in pairs)
        self.excluded: tuple[Exclusion, ...] = tuple(excluded)

    def _table_outline(self) -> tuple[np.ndarray, np.ndarray]:
        """The table's centre and size (x, y): given, or the bases and 1.2 m around them."""
        t = self.table if self.table is not None else Table()
        bases = np.array([self.arm_models[a].base.translation for a in self.arms])
        lo, hi = bases[:, :2].min(0) - TABLE_MARGIN, bases[:, :2].max(0) + TABLE_MARGIN
        center = np.asarray(t.center if t.center is not None else 0.5 * (lo + hi), float)
        size = np.asarray(t.size if t.size is not None else hi - lo, float)
        return center, size

    def _standing_on_table(self) -> set[str]:
        """Arms whose base stands upright on the table's top, inside its outline."""
        if self.table is None:
            return set()
        t = self.table
        center, size = self._table_outline()
        out = set()
        for arm in self.arms:
            base = self.arm_models[arm].base
            p, z = base.translation, base.rotation[:, 2]
            inside = np.all(np.abs(p[:2] - center) <= 0.5 * size)
            if inside and abs(p[2] - t.height) <= 1e-3 and z[2] >= 1.0 - 1e-9:
                out.add(arm)
        return out

    def _geometry(self) -> None:
        gm = pin.GeometryModel()
        for n, piece in enumerate(self._pieces):
            X = pin.SE3(piece.R, piece.p)
            gm.addGeometryObject(pin.GeometryObject(f"{self._bodies[piece.body].name} #{n}",
                                                    self._anchor_joint[piece.anchor], X, piece.geometry))
        by_body: dict[int, list[int]] = {}
        for n, piece in enumerate(self._pieces):
            by_body.setdefault(piece.body, []).append(n)
        shape_pairs, owner = [], []
        for k, (i, j) in enumerate(self._pair_bodies):
            for u in by_body[i]:
                for v in by_body[j]:
                    shape_pairs.append((u, v))
                    owner.append(k)
        for u, v in shape_pairs:
            gm.addCollisionPair(pin.CollisionPair(u, v))
        gd = pin.GeometryData(gm)
        for req in gd.distanceRequests:
            req.gjk_tolerance = TOLERANCE
            req.epa_tolerance = TOLERANCE
            req.gjk_max_iterations = 256
            req.epa_max_iterations = 256
        self._gmodel, self._gdata = gm, gd
        # references into gd's results (they stay valid and are refilled by every
        # computeDistances): reading them is 4x faster than iterating gd.distanceResults
        self._results = [gd.distanceResults[k] for k in range(len(shape_pairs))]
        self._shape_pairs = shape_pairs
        self._owner = np.asarray(owner, int)
        # shape pairs are grouped by body pair, in order: each group starts at _starts[k]
        self._starts = np.searchsorted(self._owner, np.arange(len(self._pair_bodies)))
        sizes = np.diff(np.append(self._starts, len(shape_pairs)))
        self._multi = np.nonzero(sizes > 1)[0]  # body pairs of several shape pairs
        self._request = coal.DistanceRequest()
        self._request.gjk_tolerance = TOLERANCE
        self._request.epa_tolerance = TOLERANCE
        self._request.gjk_max_iterations = 256
        self._request.epa_max_iterations = 256

    def pieces(self, body: str) -> list[Piece]:
        """The convex shapes of a body, each in the frame it is fixed to (:class:`Piece`)."""
        if body not in self.bodies:
            raise ValueError(f"no body {body!r} (bodies: {', '.join(self.bodies)})")
        i = self.bodies.index(body)
        out = []
        kinds = {_CAPSULE: "capsule", _BOX: "box", _CYLINDER: "cylinder"}
        for p in self._pieces:
            if p.body != i:
                continue
            if p.anchor == 0:
                arm, joint = None, 0
            else:
                k, j = divmod(p.anchor - 1, 7)
                arm, joint = self.arms[k], j + 1
            out.append(Piece(kinds[p.kind], arm, joint, p.R.copy(), p.p.copy(), p.radius, p.half.copy()))
        return out

    def tool_placement(self, arm: str) -> pin.SE3:
        """The tool frame in the frame of the arm's joint 7."""
        return pin.SE3(self._tool[arm])

    # ------------------------------------------------------------------ one configuration

    @property
    def nq(self) -> int:
        """Joints of all arms together (7 per arm)."""
        return 7 * len(self.arms)

    def configuration(self, q: Mapping[str, Any] | np.ndarray) -> np.ndarray:
        """The stacked configuration (7 · arms,) of ``q``: a mapping arm -> (7,) (every arm),
        or already stacked in :attr:`arms` order."""
        if isinstance(q, Mapping):
            missing = [a for a in self.arms if a not in q]
            if missing:
                raise ValueError(f"configuration: missing arm(s) {', '.join(missing)}")
            parts = [np.asarray(q[a], float).reshape(-1) for a in self.arms]
            if any(p.shape != (7,) for p in parts):
                raise ValueError("configuration: each arm needs 7 joint positions")
            return np.concatenate(parts)
        v = np.asarray(q, float).reshape(-1)
        if v.shape != (self.nq,):
            raise ValueError(f"configuration: expected {self.nq} joint positions "
                             f"({len(self.arms)} arms × 7), got {v.size}")
        return v

    def _compute(self, q: Mapping[str, Any] | np.ndarray) -> np.ndarray:
        qv = self.configuration(q)
        pin.computeDistances(self._model, self._data, self._gmodel, self._gdata, qv)
        return np.fromiter((r.min_distance for r in self._results), float, len(self._results))

    def distances(self, q: Mapping[str, Any] | np.ndarray) -> np.ndarray:
        """Signed distance (m) of every checked pair (:attr:`pairs` order) at ``q``."""
        d = self._compute(q)
        if len(d) == 0:
            return d
        return np.minimum.reduceat(d, self._starts)

    def _witness(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = self._results[k]
        return np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2()), np.array(r.normal)

    def closest(self, q: Mapping[str, Any] | np.ndarray) -> Closest:
        """The checked pair of smallest signed distance at ``q``, with witness points."""
        d = self._compute(q)
        if len(d) == 0:
            raise ValueError("the collision model checks no pair")
        k = int(np.argmin(d))
        pa, pb, n = self._witness(k)
        return Closest(float(d[k]), self.pairs[int(self._owner[k])], pa, pb, n)

    def _point_jacobian(self, anchor: int, point: np.ndarray) -> np.ndarray:
        """``J_v − [p − o]× J_ω`` (3, nq) of the material point at ``point`` of a body on
        ``anchor`` (zero for the world)."""
        jid = self._anchor_joint[anchor]
        if jid == 0:
            return np.zeros((3, self.nq))
        J = pin.getJointJacobian(self._model, self._data, jid, _LWA)
        o = self._data.oMi[jid].translation
        return J[:3] - _skew(point - o) @ J[3:]

    def jacobians(self, q: Mapping[str, Any] | np.ndarray, threshold: float) -> Linearization:
        """Every checked pair closer than ``threshold`` (m) at ``q``: its signed distance d
        and ``∂d/∂q = nᵀ (J_b(p_b) − J_a(p_a))`` (module docstring)."""
        qv = self.configuration(q)
        d = self._compute(qv)
        pin.computeJointJacobians(self._model, self._data, qv)
        rows, dist, Js, pa_l, pb_l, n_l = [], [], [], [], [], []
        body = np.minimum.reduceat(d, self._starts) if len(d) else d
        for k in np.nonzero(body < threshold)[0]:
            lo = self._starts[k]
            hi = self._starts[k + 1] if k + 1 < len(self._starts) else len(d)
            s = lo + int(np.argmin(d[lo:hi]))
            pa, pb, n = self._witness(s)
            u, v = self._shape_pairs[s]
            J = n @ (self._point_jacobian(self._pieces[v].anchor, pb)
                     - self._point_jacobian(self._pieces[u].anchor, pa))
            rows.append(int(k))
            dist.append(d[s])
            Js.append(J)
            pa_l.append(pa)
            pb_l.append(pb)
            n_l.append(n)
        m = len(rows)
        return Linearization(
            self.arms, tuple(self.pairs[k] for k in rows), np.asarray(rows, int), np.asarray(dist, float),
            np.asarray(Js, float).reshape(m, self.nq), np.asarray(pa_l, float).reshape(m, 3),
            np.asarray(pb_l, float).reshape(m, 3), np.asarray(n_l, float).reshape(m, 3))

    # ------------------------------------------------------------------ trajectories

    def _sweep_tables(self) -> None:
        """Index tables of the batched check: per shape, its anchor, proxy capsule, bounding
        sphere and box frame; per shape pair, its narrow phase."""
        P = self._pieces
        self._anchor = np.array([p.anchor for p in P], int)
        self._moving = np.nonzero(self._anchor != 0)[0]
        self._static = np.nonzero(self._anchor == 0)[0]
        prox = [p.proxy() for p in P]
        self._A = np.array([x[0] for x in prox]).reshape(-1, 3)
        self._B = np.array([x[1] for x in prox]).reshape(-1, 3)
        self._r = np.array([x[2] for x in prox], float)
        self._C = np.array([p.p for p in P]).reshape(-1, 3)
        self._R = np.array([p.R for p in P]).reshape(-1, 3, 3)
        self._rho = np.array([p.bounding_radius() for p in P], float)
        self._kind = np.array([p.kind for p in P], int)
        self._half = np.array([p.half for p in P]).reshape(-1, 3)
        boxy = [n for n, p in enumerate(P) if p.kind != _CAPSULE and p.anchor != 0]
        self._moving_box = np.full(len(P), -1, int)  # shape -> index among moving boxes/cylinders
        self._moving_box[boxy] = np.arange(len(boxy))
        self._moving_boxes = np.array(boxy, int)
        u = np.array([p[0] for p in self._shape_pairs], int)
        v = np.array([p[1] for p in self._shape_pairs], int)
        ku, kv = self._kind[u], self._kind[v]
        cls = np.full(len(u), _OTHER, int)
        cls[(ku == _CAPSULE) & (kv == _CAPSULE)] = _CC
        # a capsule against a box or a cylinder: u is then the capsule, v the other
        cb = (ku == _CAPSULE) != (kv == _CAPSULE)
        cap = np.where(ku == _CAPSULE, u, v)
        other = np.where(ku == _CAPSULE, v, u)
        cls[cb & (self._anchor[other] == 0)] = _CB_STATIC
        cls[cb & (self._anchor[other] != 0)] = _CB_MOVING
        self._pu = np.where(cb, cap, u)
        self._pv = np.where(cb, other, v)
        self._class = cls

    def _anchor_frames(self, qs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """World frames of every anchor: R (anchors, 3, 3, n), p (anchors, 3, n)."""
        n = qs[0].shape[0]
        R = np.empty((len(self._anchor_joint), 3, 3, n))
        p = np.empty((len(self._anchor_joint), 3, n))
        R[0] = np.eye(3)[:, :, None]
        p[0] = 0.0
        for k, chain in enumerate(self._chains):
            Rk, pk = chain.frames(qs[k])
            R[1 + 7 * k:8 + 7 * k] = Rk
            p[1 + 7 * k:8 + 7 * k] = pk
        return R, p

    def sweep(self, qs: Mapping[str, Any], threshold: float = 0.05, window: int = 16) -> Sweep:
        """Signed distances of every checked pair at every sample of a trajectory.

        ``qs``: arm -> (N, 7) joint positions (an arm that stands still may give (7,)).
        Exact below ``threshold`` (m), a lower bound at or above it; ``threshold=math.inf``
        computes every distance exactly. ``window`` (samples) only changes the speed: it
        pays when consecutive samples are close (a trajectory); give 1 for unrelated
        configurations.

        The bounds, per shape pair: over windows of ``window`` consecutive samples, the
        swept bounding spheres — centre ``c(t_m)`` at the window's middle sample, radius
        ``ρ + max_t |c(t) − c(t_m)|`` — give ``|c_a − c_b| − R_a − R_b`` (for a fixed box, the
        distance from ``c_a`` to the box minus ``R_a``), a lower bound for every sample of the
        window. Only in windows where it is below ``threshold`` is each sample computed
        exactly (closed form for capsule–capsule and capsule–box, golden-section search for
        capsule–cylinder; for the other pairs, bounds from bounding capsules and boxes and
        then coal).
        """
        arrays = {a: np.asarray(qs[a], float) for a in self.arms if a in qs}
        missing = [a for a in self.arms if a not in arrays]
        if missing:
            raise ValueError(f"sweep: missing arm(s) {', '.join(missing)}")
        N = max((x.shape[0] for x in arrays.values() if x.ndim == 2), default=1)
        full = []
        for a in self.arms:
            x = arrays[a]
            if x.ndim == 1:
                x = np.broadcast_to(x, (N, 7))
            if x.shape != (N, 7):
                raise ValueError(f"sweep: arm '{a}' has joint positions of shape {x.shape}, "
                                 f"expected ({N}, 7) like the others")
            full.append(x)
        if window < 1:
            raise ValueError(f"sweep: window must be at least 1 sample, got {window}")
        S = len(self._shape_pairs)
        counts = {"capsule-capsule": 0, "capsule-box": 0, "capsule-cylinder": 0, "coal": 0}
        if not S:
            return Sweep(self.pairs, float(threshold), np.zeros((N, 0)), np.full(N, np.inf),
                         np.zeros(N, int), math.inf, 0, Pair("", ""), counts, 0)
        frames = self._anchor_frames(full)
        world = self._world(frames, N)
        K = int(window)
        W = -(-N // K)
        samples = np.minimum(np.arange(W)[:, None] * K + np.arange(K), N - 1)  # (W, K)
        out = np.repeat(self._window_bounds(world, samples), K, axis=1)[:, :N]
        sw, ww = np.nonzero(out[:, ::K] < threshold)
        if len(sw):
            ss = np.repeat(sw, K)
            tt = samples[ww].ravel()
            keep = np.ones(len(tt), bool)
            keep[1:] = (tt[1:] != tt[:-1]) | (ss[1:] != ss[:-1])  # the last window's repeats
            self._exact(frames, world, ss[keep], tt[keep], threshold, out, counts)
        d = out[self._starts]
        for k in self._multi:
            lo, hi = self._starts[k], self._starts[k + 1] if k + 1 < len(self._starts) else S
            d[k] = out[lo:hi].min(0)
        d = np.ascontiguousarray(d.T)  # (N, P)
        closest = d.argmin(1)
        mins = d[np.arange(N), closest]
        i = int(np.argmin(mins))
        return Sweep(self.pairs, float(threshold), d, mins, closest, float(mins[i]), i,
                     self.pairs[int(closest[i])], counts, N * S)

    def _world(self, frames: tuple[np.ndarray, np.ndarray], N: int) -> dict[str, np.ndarray]:
        """Every shape's proxy capsule ends A, B and centre C in the world, (3, shapes, N),
        and the world axes RB (3, 3, moving boxes, N) of the boxes and cylinders that move."""
        AR, Ap = frames
        out = {}
        mv, st = self._moving, self._static
        for key, local in (("A", self._A), ("B", self._B), ("C", self._C)):
            w = np.empty((3, len(self._pieces), N))
            w[:, st] = local[st].T[:, :, None]
            for n in mv:
                a, x = self._anchor[n], local[n]
                R = AR[a]
                w[:, n] = Ap[a] + R[:, 0] * x[0] + R[:, 1] * x[1] + R[:, 2] * x[2]
            out[key] = w
        mb = self._moving_boxes
        out["RB"] = np.einsum("bijn,bjk->ikbn", AR[self._anchor[mb]], self._R[mb])
        return out

    def _window_bounds(self, world: dict[str, np.ndarray], samples: np.ndarray) -> np.ndarray:
        """Lower bounds (shape pairs, windows) over windows of samples (W, K) (see sweep)."""
        C = world["C"]
        mid = samples[:, samples.shape[1] // 2]
        Cm = C[:, :, mid]  # (3, shapes, W)
        dev = np.sqrt(((C[:, :, samples] - Cm[:, :, :, None]) ** 2).sum(0)).max(-1)  # (shapes, W)
        radius = self._rho[:, None] + dev
        u, v, cls = self._pu, self._pv, self._class
        D = Cm[:, u] - Cm[:, v]
        lb = np.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2]) - radius[u] - radius[v]
        fixed = np.nonzero(cls == _CB_STATIC)[0]  # the box around a fixed box or cylinder
        if len(fixed):
            U, V = u[fixed], v[fixed]
            rel = Cm[:, U] - self._C[V].T[:, :, None]  # (3, pairs, W)
            R = self._R[V]  # (pairs, 3, 3)
            x = np.stack([R[:, 0, i, None] * rel[0] + R[:, 1, i, None] * rel[1]
                          + R[:, 2, i, None] * rel[2] for i in range(3)])
            lb[fixed] = point_box(x, self._half[V].T[:, :, None]) - radius[U]
        return lb

    def _exact(self, frames, world, ss: np.ndarray, tt: np.ndarray, threshold: float,
               out: np.ndarray, counts: dict[str, int], block: int = 200_000) -> None:
        """Exact distances of the items (shape pair ss, sample tt) into ``out``."""
        A, B, C = world["A"], world["B"], world["C"]
        cls = self._class[ss]
        for c in (_CC, _CB_STATIC, _CB_MOVING, _OTHER):
            sel = np.nonzero(cls == c)[0]
            for b0 in range(0, len(sel), block):
                m = sel[b0:b0 + block]
                s, t = ss[m], tt[m]
                U, V = self._pu[s], self._pv[s]
                if c == _CC:
                    dist, _, _ = segment_segment(A[:, U, t], B[:, U, t], A[:, V, t], B[:, V, t])
                    out[s, t] = dist - self._r[U] - self._r[V]
                    counts["capsule-capsule"] += len(m)
                elif c == _OTHER:
                    self._exact_other(frames, world, s, t, threshold, out, counts)
                else:  # the capsule's segment in the frame of the box or cylinder
                    if c == _CB_STATIC:
                        R, centre = self._R[V], self._C[V].T  # (m, 3, 3), (3, m)
                    else:
                        R = world["RB"][:, :, self._moving_box[V], t].transpose(2, 0, 1)
                        centre = C[:, V, t]
                    P, Q = (np.einsum("mji,jm->im", R, E[:, U, t] - centre) for E in (A, B))
                    box = self._kind[V] == _BOX
                    if np.any(box):
                        k = np.nonzero(box)[0]
                        out[s[k], t[k]] = segment_box(P[:, k], Q[:, k], self._half[V[k]].T) - self._r[U[k]]
                        counts["capsule-box"] += len(k)
                    if not np.all(box):
                        k = np.nonzero(~box)[0]
                        h = self._half[V[k]]
                        sd = segment_cylinder(P[:, k], Q[:, k], h[:, 0], h[:, 2])
                        out[s[k], t[k]] = sd - self._r[U[k]]
                        counts["capsule-cylinder"] += len(k)
                        inside = np.nonzero(sd <= 1e-12)[0]  # overlapping: coal's penetration depth
                        if len(inside):
                            k = k[inside]
                            out[s[k], t[k]] = self._coal(frames, U[k], V[k], t[k])
                            counts["coal"] += len(k)

    def _exact_other(self, frames, world, s: np.ndarray, t: np.ndarray, threshold: float,
                     out: np.ndarray, counts: dict[str, int]) -> None:
        """Two boxes, two cylinders, a box and a cylinder: a lower bound from their bounding
        capsules and the boxes around them; coal where it is below the threshold."""
        A, B, C = world["A"], world["B"], world["C"]
        AR, _ = frames
        U, V = self._pu[s], self._pv[s]
        dist, _, _ = segment_segment(A[:, U, t], B[:, U, t], A[:, V, t], B[:, V, t])
        bound = dist - self._r[U] - self._r[V]
        for X, Y in ((U, V), (V, U)):  # the capsule around X against the box around Y
            Ra = AR[self._anchor[Y], :, :, t]  # (m, 3, 3)
            R = np.einsum("mij,mjk->mik", Ra, self._R[Y])
            c = C[:, Y, t]
            ends = [np.einsum("mji,jm->im", R, E[:, X, t] - c) for E in (A, B)]
            bound = np.maximum(bound, segment_box(ends[0], ends[1], self._half[Y].T) - self._r[X])
        out[s, t] = np.maximum(out[s, t], bound)
        near = np.nonzero(bound < threshold)[0]
        if len(near):
            out[s[near], t[near]] = self._coal(frames, U[near], V[near], t[near])
            counts["coal"] += len(near)

    def _coal(self, frames, U: np.ndarray, V: np.ndarray, t: np.ndarray) -> np.ndarray:
        """coal's signed distance between shapes U and V (arrays) at samples t."""
        AR, Ap = frames
        P = self._pieces
        poses = []
        for Z in (U, V):  # the shapes' world placements
            Ra, pa = AR[self._anchor[Z], :, :, t], Ap[self._anchor[Z], :, t]  # (m, 3, 3), (m, 3)
            poses.append((np.einsum("mij,mjk->mik", Ra, self._R[Z]),
                          pa + np.einsum("mij,mj->mi", Ra, self._C[Z])))
        (Ru, pu), (Rv, pv) = poses
        req, res = self._request, coal.DistanceResult()
        Ta, Tb = coal.Transform3s(), coal.Transform3s()
        values = np.empty(len(t))
        for m in range(len(t)):
            Ta.setTransform(Ru[m], pu[m])
            Tb.setTransform(Rv[m], pv[m])
            res.clear()  # coal keeps a penetration of an earlier call in a reused result
            values[m] = coal.distance(P[U[m]].geometry, Ta, P[V[m]].geometry, Tb, req, res)
        return values
