"""The collision model of a scene: Panda arms, the objects, a table, held objects.

Bodies, each with a name that says what it is:

* ``arm 'left' panda_link5``: every link, the hand and both fingers of every arm, as the
  capsules of :mod:`.capsules` (which contain the URDF's collision geometry);
* ``object 'caquelon'``: every object with a shape (sphere, box, cylinder) and its
  ``parts`` (a pot's handle), where the scene puts it;
* ``the table``: a box whose top is at ``Table.height``;
* ``held 'wine_bottle' (arm 'right')``: an object attached to the tool frame of the arm
  that holds it, at a fixed pose in that frame.

The scene comes as :mod:`.collision_scene`'s :class:`~.collision_scene.Table`,
:class:`~.collision_scene.Obstacle` and :class:`~.collision_scene.Held`; each body is made of
the convex pieces of :mod:`.collision_shapes`; the answers are :mod:`.collision_results`'.

**Pairs.** :attr:`CollisionModel.pairs` lists every pair of bodies that is checked;
:attr:`CollisionModel.excluded` every other pair with the reason: an object held in that
hand, an object being grasped, pairs a recipe step allows, adjacent links, bodies fixed
together, link1 of an arm standing on the table and link pairs that never come within 1 cm
(:mod:`.collision_pairs`, in that order of precedence).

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

**A trajectory** (:meth:`~CollisionModel.sweep`): every sample at once, exact below a
threshold (:mod:`.collision_sweep`).

Coal's penetration depth against a cylinder is not the shortest separating translation when
the other shape's core is inside the cylinder (measured: up to 3 cm too deep for a sphere
whose centre is inside a 10 cm cylinder); apart, and in shallow contact, it is exact. The
model reports coal's number.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from fondue_cli.geometry import quaternion as quat

from . import panda
from .batch_kinematics import Chain
from .capsules import LINKS
from .collision_pairs import checked_pairs, standing_on_table
from .collision_results import Closest, Exclusion, Linearization, Pair, Sweep
from .collision_scene import Held, Obstacle, Table
from .collision_shapes import (
    BOX,
    CAPSULE,
    KIND_NAMES,
    Body,
    BodyPiece,
    Piece,
    link_capsule,
    object_shapes,
    shape_geometry,
)
from .collision_sweep import Sweeper
from .model import PandaModel

TOLERANCE = 1e-12  # GJK and EPA tolerance of every coal distance (m)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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
        bodies: list[Body] = []
        pieces: list[BodyPiece] = []
        model = pin.Model()
        self._chains: list[Chain] = []
        self._tool: dict[str, pin.SE3] = {}
        self._joint_ids: dict[str, list[int]] = {}
        anchor_joint = [0]  # anchor -> joint id of the combined model (0 = world)

        def add(body: Body, anchor: int, X: pin.SE3, kind: int, radius: float, half: np.ndarray,
                geometry: Any) -> None:
            if body.name not in names:
                names[body.name] = len(bodies)
                bodies.append(body)
            pieces.append(BodyPiece(names[body.name], anchor, kind, X.rotation.copy(),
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
                joint, X, radius, half, geometry = link_capsule(m, link)
                anchor = 0 if joint == 0 else 1 + 7 * k + joint - 1
                add(Body(f"arm '{arm}' {link}", "link", arm, link), anchor, X, CAPSULE, radius, half, geometry)
        for h in self.held:
            k = self.arms.index(h.arm)
            X_obj = self._tool[h.arm] * pin.SE3(quat.to_matrix(h.orientation), np.asarray(h.position, float))
            body = Body(f"held '{h.name}' (arm '{h.arm}')", "held", h.arm, h.name)
            for shape, X in object_shapes(h.shape, h.parts, X_obj, f"held '{h.name}'"):
                kind, r, half, geometry = shape_geometry(shape, f"held '{h.name}'")
                add(body, 1 + 7 * k + 6, X, kind, r, half, geometry)
        for o in self.objects:
            X_obj = pin.SE3(quat.to_matrix(o.orientation), np.asarray(o.position, float))
            body = Body(f"object '{o.name}'", "object", None, o.name)
            for shape, X in object_shapes(o.shape, o.parts, X_obj, f"object '{o.name}'"):
                kind, r, half, geometry = shape_geometry(shape, f"object '{o.name}'")
                add(body, 0, X, kind, r, half, geometry)
        if self.table is not None:
            t = self.table
            center, size = t.outline(self._bases())
            full = np.array([size[0], size[1], t.thickness])
            X = pin.SE3(np.eye(3), np.array([center[0], center[1], t.height - 0.5 * t.thickness]))
            add(Body("the table", "table", None, "table"), 0, X, BOX, 0.0, 0.5 * full, coal.Box(*full))
        self._bodies = bodies
        self._pieces = pieces
        self._anchor_joint = anchor_joint
        self.bodies: tuple[str, ...] = tuple(b.name for b in bodies)
        self._model = model
        self._data = model.createData()
        self._pairs_and_exclusions()
        self._geometry()
        self._sweeper = Sweeper(pieces, self._shape_pairs, self._starts, self._multi, self._chains,
                                self.pairs, self._request)

    def _bases(self) -> np.ndarray:
        """The arms' base positions (arms, 3)."""
        return np.array([self.arm_models[a].base.translation for a in self.arms])

    def _pairs_and_exclusions(self) -> None:
        B = self._bodies
        anchors = {i: {p.anchor for p in self._pieces if p.body == i} for i in range(len(B))}
        pairs, excluded = checked_pairs(B, anchors, self.arms, self.grasps, self.allowed,
                                        standing_on_table(self.table, self.arm_models))
        self._pair_bodies = pairs
        self.pairs: tuple[Pair, ...] = tuple(Pair(B[i].name, B[j].name) for i, j in pairs)
        self.excluded: tuple[Exclusion, ...] = tuple(excluded)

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
        for p in self._pieces:
            if p.body != i:
                continue
            if p.anchor == 0:
                arm, joint = None, 0
            else:
                k, j = divmod(p.anchor - 1, 7)
                arm, joint = self.arms[k], j + 1
            out.append(Piece(KIND_NAMES[p.kind], arm, joint, p.R.copy(), p.p.copy(), p.radius, p.half.copy()))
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
        return self._sweeper.sweep(full, N, threshold, window)
