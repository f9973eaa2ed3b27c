"""The ``constraints:`` of a task file (or of a recipe's motion) -> :mod:`~fondue_cli.task.model` constraints.

One reader per constraint type (``via``, ``approach``, ``halfspace``, ``box``, ``meet``,
``keep_out``, ``separation``, ``orientation_via``, ``linear``; docs/task-format.md), and the
times (``at``, ``at_s``) and windows (``during``, ``during_s``) they bind at, on the knot
grid of the task. Every mistake is recorded in the :class:`Reader` (file:line:column, what
is wrong, what would be right) and the constraint is left out, so that one round reports
them all.
"""

from __future__ import annotations

import difflib
import math

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot import panda
from fondue_cli.task import model as m
from fondue_cli.task.poses import read_orientation, relative_object
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, YSeq

SENSES = ("eq", "le", "ge")
AXES = {"x": 0, "y": 1, "z": 2}
TIME_KEYS = ("at", "at_s")
WINDOW_KEYS = ("during", "during_s")
CONSTRAINT_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # constraint type: (required keys, optional keys) besides type/arm/arms/name
    "via": ((), TIME_KEYS + ("position", "velocity", "axes", "sense", "relative_to")),
    "approach": (("axis", "distance"), TIME_KEYS + ("straight", "relative_to")),
    "halfspace": (("normal", "offset"), WINDOW_KEYS),
    "box": ((), WINDOW_KEYS + ("position_min", "position_max", "speed_max")),
    "meet": ((), TIME_KEYS + ("offset", "velocity")),
    "keep_out": ((), WINDOW_KEYS + ("center", "radius", "relative_to", "around", "clearance", "point")),
    "separation": (("distance",), WINDOW_KEYS),
    "orientation_via": (("orientation",), TIME_KEYS + ("relative_to",)),
    "linear": (("terms", "sense", "rhs"), ()),
}
TWO_ARM_TYPES = ("meet", "separation")
MULTI_ARM_TYPES = ("linear",)
QUANTITIES = ("position", "velocity")  # what a term of a `linear` constraint weighs
LINEAR_TERM_KEYS = Keys(("arm", "quantity", "weights"), TIME_KEYS)


def constraint_keys(ctype: str) -> Keys:
    """All keys of a constraint of type ``ctype``: its own (:data:`CONSTRAINT_KEYS`), ``type``,
    ``name``, and the arm it binds (``arm``; ``arms`` for two arms; none for ``linear``, whose
    terms name theirs)."""
    required, optional = CONSTRAINT_KEYS[ctype]
    arm_keys = ("arms",) if ctype in TWO_ARM_TYPES else () if ctype in MULTI_ARM_TYPES else ("arm",)
    return Keys(("type",) + required + arm_keys, optional + ("name",))


class ConstraintReader:
    """Reads constraints with what the rest of the file gave: the knot grid (``K`` knots
    ``knot_dt`` apart over ``duration``; None when the timing itself is wrong, and then
    every time and window is left unread), the scene's ``objects`` and the task's arm names.
    """

    def __init__(self, reader: Reader, K: int | None, duration: float | None, knot_dt: float | None,
                 objects: dict[str, m.SceneObject], arm_names: list[str]):
        self.r = reader
        self.K = K
        self.duration = duration
        self.knot_dt = knot_dt
        self.objects = objects
        self.arm_names = arm_names

    def _time(self, node: YMap, what: str) -> tuple[int, float] | None:
        """`at` (fraction) or `at_s` (seconds) -> (knot, its time)."""
        r = self.r
        has = [k for k in TIME_KEYS if k in node]
        if len(has) != 1:
            r.error(f"{what} needs exactly one of `at` (fraction 0..1) or `at_s` (seconds)"
                    + (", not both" if len(has) == 2 else ""), node)
            return None
        key = has[0]
        if key == "at":
            f = r.number(node.get("at"), f"{what}.at")
            if f is None:
                return None
            if not 0.0 <= f <= 1.0:
                r.error(f"{what}.at = {f:g} is outside the motion", node.get("at"),
                        "`at` is a fraction of the motion between 0 and 1 (use at_s for seconds)")
                return None
            if self.K is None or self.knot_dt is None:
                return None
            k = int(math.floor(f * (self.K - 1) + 0.5))
        else:
            s = r.number(node.get("at_s"), f"{what}.at_s", unit="s")
            if s is None or self.K is None or self.duration is None or self.knot_dt is None:
                return None
            if not -1e-12 <= s <= self.duration * (1 + 1e-12):
                r.error(f"{what}.at_s = {s:g} s is outside the motion (0 .. {self.duration:g} s)",
                        node.get("at_s"))
                return None
            k = min(self.K - 1, max(0, int(math.floor(s / self.knot_dt + 0.5))))
        return k, k * self.knot_dt

    def _window(self, node: YMap, what: str) -> m.Window | None:
        """`during: [from, to]` (fractions) or `during_s` (seconds); the whole motion if absent."""
        r = self.r
        has = [k for k in WINDOW_KEYS if k in node]
        if len(has) > 1:
            r.error(f"{what} gives both `during` and `during_s`", node, "keep one")
            return None
        if self.K is None or self.duration is None or self.knot_dt is None:
            return None
        if not has:
            return m.Window(0, self.K - 1, 0.0, self.duration)
        key = has[0]
        unit = "s" if key == "during_s" else ""
        v = r.vector(node.get(key), f"{what}.{key}", 2, unit=unit)
        if v is None:
            return None
        span = 1.0 if key == "during" else self.duration
        if not (-1e-12 <= v[0] <= v[1] <= span * (1 + 1e-12)):
            r.error(f"{what}.{key} = [{v[0]:g}, {v[1]:g}] is not a window inside the motion",
                    node.get(key), f"write [from, to] with 0 <= from <= to <= {span:g}")
            return None
        if key == "during":
            k0 = int(math.floor(v[0] * (self.K - 1) + 0.5))
            k1 = int(math.floor(v[1] * (self.K - 1) + 0.5))
        else:
            k0 = int(math.floor(v[0] / self.knot_dt + 0.5))
            k1 = int(math.floor(v[1] / self.knot_dt + 0.5))
        k0, k1 = max(0, k0), min(self.K - 1, k1)
        return m.Window(k0, k1, k0 * self.knot_dt, k1 * self.knot_dt)

    def read(self, node: YNode | None, arms: dict[str, m.Arm] | None, system: str | None
             ) -> list[m.Constraint]:
        """The constraints that could be read (the others' mistakes are recorded)."""
        r = self.r
        out: list[m.Constraint] = []
        if node is None:
            return out
        seq = r.sequence(node, "constraints")
        if seq is None:
            return out
        for index, item in enumerate(seq):
            c = self._constraint(index, item, arms, system)
            if c is not None:
                out.append(c)
        return out

    def _arm_name(self, node: YNode | None, what: str, arms: dict[str, m.Arm] | None) -> str | None:
        name = self.r.string(node, what)
        if name is None or not self.arm_names:
            return name
        if name not in self.arm_names:
            close = difflib.get_close_matches(name, self.arm_names, n=1)
            hint = f"did you mean '{close[0]}'?" if close else f"the task's arms are: {', '.join(self.arm_names)}"
            self.r.error(f"{what} names the unknown arm '{name}'", node, hint)
            return None
        return name

    def _constraint(self, index: int, node: YNode, arms, system) -> m.Constraint | None:
        r = self.r
        what = f"constraints[{index}]"
        if not isinstance(node, YMap):
            r.error(f"{what} must be a mapping with a `type`, not {node.describe()}", node)
            return None
        if "type" not in node:
            r.error(f"{what} has no `type`", node, f"use one of: {', '.join(CONSTRAINT_KEYS)}")
            return None
        ctype = r.string(node.get("type"), f"{what}.type", CONSTRAINT_KEYS)
        if ctype is None:
            return None
        what = f"constraints[{index}] ({ctype})"
        keys = constraint_keys(ctype)
        cm = r.mapping(node, what, *keys)
        if cm is None:
            return None
        arm = self._arm_name(cm.get("arm"), f"{what}.arm", arms) if "arm" in keys.required else None
        label = r.string(cm.get("name"), f"{what}.name") if "name" in cm else None
        base = dict(index=index, mark=cm.mark, name=label)
        build = getattr(self, f"_c_{ctype}")
        return build(cm, what, arm, base, arms, system)

    def _c_via(self, cm: YMap, what, arm, base, arms, system):
        r = self.r
        t = self._time(cm, what)
        if "position" not in cm and "velocity" not in cm:
            r.error(f"{what} constrains nothing", cm, "give `position:` and/or `velocity:`")
            return None
        p = r.vector(cm.get("position"), f"{what}.position", unit="m", allow_null=False) if "position" in cm else None
        v = r.vector(cm.get("velocity"), f"{what}.velocity", unit="m/s") if "velocity" in cm else None
        axes = (0, 1, 2)
        if "axes" in cm:
            axes = self._axes(cm.get("axes"), f"{what}.axes")
        sense = r.string(cm.get("sense"), f"{what}.sense", SENSES) if "sense" in cm else "eq"
        rel = relative_object(self.r, cm, what, self.objects)
        if (("position" in cm and p is None) or ("velocity" in cm and v is None) or t is None or axes is None
                or sense is None or rel is False or arm is None):
            return None
        if rel is not None:
            Rm = quat.to_matrix(rel.orientation)
            if axes != (0, 1, 2) and not np.allclose(np.abs(Rm), np.eye(3)):
                r.error(f"{what}: `axes` are world axes and cannot combine with `relative_to` "
                        f"an object that is turned", cm.get("relative_to"),
                        "constrain all three axes, or use a `linear` constraint")
                return None
            p = rel.position + Rm @ p if p is not None else None
            v = Rm @ v if v is not None else None
        k, tk = t
        return m.Via(**base, arm=arm, k=k, t=tk, position=p, velocity=v, axes=axes, sense=sense)

    def _axes(self, node: YNode | None, what: str) -> tuple[int, ...] | None:
        r = self.r
        seq = r.sequence(node, what)
        if seq is None:
            return None
        out: list[int] = []
        for item in seq:
            a = r.string(item, f"entry of {what}", AXES)
            if a is None:
                return None
            if AXES[a] in out:
                r.error(f"{what} lists '{a}' twice", item)
                return None
            out.append(AXES[a])
        if not out:
            r.error(f"{what} is empty", node, "list some of x, y, z, or leave `axes` out for all three")
            return None
        return tuple(sorted(out))

    def _c_approach(self, cm: YMap, what, arm, base, arms, system):
        r = self.r
        t = self._time(cm, what)
        axis = r.vector(cm.get("axis"), f"{what}.axis")
        distance = r.number(cm.get("distance"), f"{what}.distance", nonnegative=True, unit="m")
        straight = r.boolean(cm.get("straight"), f"{what}.straight") if "straight" in cm else True
        if axis is not None and np.linalg.norm(axis) < 1e-9:
            r.error(f"{what}.axis has zero length", cm.get("axis"), "give the direction the arm arrives from")
            axis = None
        rel = relative_object(self.r, cm, what, self.objects)
        if (t is None or distance is None or straight is None or arm is None or axis is None or self.K is None
                or rel is False):
            return None
        if rel is not None:  # the axis in that object's (or frame's) axes
            axis = quat.to_matrix(rel.orientation) @ axis
        k, tk = t
        if k == self.K - 1 and distance > 0:
            r.error(f"{what} binds at the last knot, where the arm must already be at its goal",
                    cm.get("at") or cm.get("at_s"), "approach earlier, e.g. at: 0.75")
            return None
        return m.Approach(**base, arm=arm, k=k, t=tk, axis=axis / np.linalg.norm(axis),
                          distance=distance, straight=straight)

    def _c_halfspace(self, cm: YMap, what, arm, base, arms, system):
        r = self.r
        n = r.vector(cm.get("normal"), f"{what}.normal")
        off = r.number(cm.get("offset"), f"{what}.offset", unit="m")
        win = self._window(cm, what)
        if n is not None and np.linalg.norm(n) < 1e-9:
            r.error(f"{what}.normal has zero length", cm.get("normal"), "e.g. [0, 0, 1] for 'stay above'")
            n = None
        if n is None or off is None or win is None or arm is None:
            return None
        norm = float(np.linalg.norm(n))
        return m.Halfspace(**base, arm=arm, normal=n / norm, offset=off / norm, window=win)

    def _c_box(self, cm: YMap, what, arm, base, arms, system):
        r = self.r
        win = self._window(cm, what)
        lo = r.vector(cm.get("position_min"), f"{what}.position_min", unit="m", allow_null=True) \
            if "position_min" in cm else None
        hi = r.vector(cm.get("position_max"), f"{what}.position_max", unit="m", allow_null=True) \
            if "position_max" in cm else None
        vmax = None
        if "speed_max" in cm:
            node = cm.get("speed_max")
            if isinstance(node, YSeq):
                vmax = r.vector(node, f"{what}.speed_max", unit="m/s", allow_null=True)
            else:
                s = r.number(node, f"{what}.speed_max", positive=True, unit="m/s")
                vmax = None if s is None else np.full(3, s)
            if vmax is not None and np.any(vmax[~np.isnan(vmax)] <= 0):
                r.error(f"{what}.speed_max must be positive", node)
                vmax = None
        if not any(k in cm for k in ("position_min", "position_max", "speed_max")):
            r.error(f"{what} bounds nothing", cm, "give position_min, position_max and/or speed_max")
            return None
        if lo is not None and hi is not None:
            both = ~np.isnan(lo) & ~np.isnan(hi)
            if np.any(lo[both] > hi[both]):
                r.error(f"{what}: position_min exceeds position_max on some axis", cm.get("position_min"))
                return None
        bad = [(k in cm and v is None) for k, v in
               (("position_min", lo), ("position_max", hi), ("speed_max", vmax))]
        if any(bad) or win is None or arm is None:
            return None
        return m.Box(**base, arm=arm, window=win, position_min=lo, position_max=hi, speed_max=vmax)

    def _c_meet(self, cm: YMap, what, arm, base, arms, system):
        r = self.r
        t = self._time(cm, what)
        names: list[str] | None = None
        seq = r.sequence(cm.get("arms"), f"{what}.arms")
        if seq is not None:
            if len(seq) != 2:
                r.error(f"{what}.arms must name two arms, not {len(seq)}", seq, "e.g. arms: [left, right]")
            else:
                got = [self._arm_name(item, f"{what}.arms", arms) for item in seq]
                names = [n for n in got if n is not None]
                if len(names) < len(got):
                    names = None
                elif names[0] == names[1]:
                    r.error(f"{what}.arms names '{names[0]}' twice", seq, "a meeting needs two different arms")
                    names = None
        off = r.vector(cm.get("offset"), f"{what}.offset", unit="m") if "offset" in cm else np.zeros(3)
        match = False
        if "velocity" in cm:
            vnode = cm.get("velocity")
            if isinstance(vnode, YScalar) and vnode.value == "match":
                match = True
            else:
                r.error(f"{what}.velocity must be `match`", vnode,
                        "write `velocity: match` for equal velocities, or leave it out")
                return None
        if t is None or names is None or off is None:
            return None
        k, tk = t
        return m.Meet(**base, arm_a=names[0], arm_b=names[1], k=k, t=tk, offset=off, match_velocity=match)

    def _c_keep_out(self, cm: YMap, what, arm, base, arms, system):
        """A sphere (``center``, ``radius``, optionally ``relative_to`` an object) or the
        space ``around`` an object's shape with a ``clearance``; kept by the tool point or by
        a ``point`` of the hand (a name of :data:`~fondue_cli.robot.panda.HAND_POINTS` or
        [x, y, z] m in the tool frame)."""
        r = self.r
        win = self._window(cm, what)
        point = self._hand_point(cm, what)
        half = np.zeros(3)
        if "around" in cm:
            for key in ("center", "radius", "relative_to"):
                if key in cm:
                    r.error(f"{what}: `{key}` does not go with `around` (the object's shape gives "
                            "the space kept out of)", cm.get(key),
                            "remove it, or drop `around` and give `center` and `radius`")
                    return None
            clearance = r.number(cm.get("clearance"), f"{what}.clearance", nonnegative=True,
                                 unit="m") if "clearance" in cm else 0.0
            around = self._around(cm.get("around"), what)
            if around is None or clearance is None or win is None or point is None or arm is None:
                return None
            c, half, rad = around
            return m.KeepOut(**base, arm=arm, center=c, radius=rad + clearance, window=win, half=half,
                             point=point, around=r.string(cm.get("around"), what))
        missing = [k for k in ("center", "radius") if k not in cm]
        if missing:
            r.error(f"{what} needs {' and '.join(f'`{k}`' for k in missing)}", cm,
                    "give `center: [x, y, z]` and `radius:` (m), or `around: OBJECT` with a "
                    "`clearance:`")
            return None
        if "clearance" in cm:
            r.error(f"{what}: `clearance` goes with `around`", cm.get("clearance"),
                    "add it to `radius`, or keep out `around: OBJECT`")
            return None
        c = r.vector(cm.get("center"), f"{what}.center", unit="m")
        rad = r.number(cm.get("radius"), f"{what}.radius", positive=True, unit="m")
        rel = relative_object(self.r, cm, what, self.objects)
        if c is None or rad is None or win is None or rel is False or arm is None or point is None:
            return None
        if rel is not None:
            c = rel.position + quat.to_matrix(rel.orientation) @ c
        return m.KeepOut(**base, arm=arm, center=c, radius=rad, window=win, point=point)

    def _hand_point(self, cm: YMap, what: str) -> np.ndarray | None:
        """``point:``: a named hand point or [x, y, z] in the tool frame (default: the tool)."""
        node = cm.get("point")
        if node is None:
            return np.zeros(3)
        if isinstance(node, YScalar) and isinstance(node.value, str):
            name = self.r.string(node, f"{what}.point", tuple(panda.HAND_POINTS))
            return None if name is None else np.array(panda.HAND_POINTS[name], float)
        return self.r.vector(node, f"{what}.point", unit="m")

    def _around(self, node: YNode | None, what: str) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The segment and radius that cover an object's shape: a sphere is itself, a
        cylinder the capsule on its axis with its radius (ends: the faces' centres), a box
        the capsule on its longest axis with the half-diagonal of the other two."""
        name = self.r.string(node, f"{what}.around")
        if name is None:
            return None
        obj = self.objects.get(name)
        if obj is None:
            known = ", ".join(self.objects) or "none are defined (add an `objects:` section)"
            close = difflib.get_close_matches(name, list(self.objects), n=1)
            self.r.error(f"{what} keeps out around the unknown object '{name}'", node,
                         f"did you mean '{close[0]}'?" if close else f"known objects: {known}")
            return None
        s = obj.shape
        if not s:
            self.r.error(f"{what}: object '{name}' has no shape to keep out of", node,
                         "give the object a `shape:`, or keep out a sphere (`center`, `radius`)")
            return None
        R = quat.to_matrix(obj.orientation)
        kind = s["type"]
        if kind == "sphere":
            return obj.position.copy(), np.zeros(3), float(s["radius"])
        if kind == "cylinder":
            return obj.position.copy(), R[:, 2] * (0.5 * float(s["height"])), float(s["radius"])
        size = np.asarray(s["size"], float)
        i = int(np.argmax(size))
        rest = np.delete(size, i)
        return obj.position.copy(), R[:, i] * (0.5 * size[i]), 0.5 * float(np.hypot(*rest))

    def _two_arms(self, cm: YMap, what: str) -> list[str] | None:
        r = self.r
        seq = r.sequence(cm.get("arms"), f"{what}.arms")
        if seq is None:
            return None
        if len(seq) != 2:
            r.error(f"{what}.arms must name two arms, not {len(seq)}", seq, "e.g. arms: [left, right]")
            return None
        got = [self._arm_name(item, f"{what}.arms", None) for item in seq]
        names = [n for n in got if n is not None]
        if len(names) < len(got):
            return None
        if names[0] == names[1]:
            r.error(f"{what}.arms names '{names[0]}' twice", seq, "it relates two different arms")
            return None
        return names

    def _c_separation(self, cm: YMap, what, arm, base, arms, system):
        names = self._two_arms(cm, what)
        d = self.r.number(cm.get("distance"), f"{what}.distance", positive=True, unit="m")
        win = self._window(cm, what)
        if names is None or d is None or win is None:
            return None
        return m.Separation(**base, arm_a=names[0], arm_b=names[1], distance=d, window=win)

    def _c_orientation_via(self, cm: YMap, what, arm, base, arms, system):
        t = self._time(cm, what)
        q = read_orientation(self.r, cm.get("orientation"), f"{what}.orientation")
        rel = relative_object(self.r, cm, what, self.objects)
        if t is None or q is None or arm is None or rel is False:
            return None
        if rel is not None:  # q_world = q_rel ⊗ q, as a goal's orientation relative to it
            q = quat.multiply(rel.orientation, q)
        k, tk = t
        return m.OrientationVia(**base, arm=arm, k=k, t=tk, orientation=q)

    def _c_linear(self, cm: YMap, what, arm, base, arms, system):
        r = self.r
        sense = r.string(cm.get("sense"), f"{what}.sense", SENSES)
        seq = r.sequence(cm.get("terms"), f"{what}.terms")
        rhs_node = cm.get("rhs")
        terms: list[m.LinearTerm] = []
        rows: int | None = None
        ok = seq is not None
        if seq is not None and len(seq) == 0:
            r.error(f"{what}.terms is empty", seq, "give at least one {arm, at, quantity, weights}")
            ok = False
        for i, item in enumerate(seq or []):
            tw = f"{what}.terms[{i}]"
            tm = r.mapping(item, tw, *LINEAR_TERM_KEYS)
            if tm is None:
                ok = False
                continue
            name = self._arm_name(tm.get("arm"), f"{tw}.arm", arms)
            t = self._time(tm, tw)
            qty = r.string(tm.get("quantity"), f"{tw}.quantity", QUANTITIES)
            wnode = tm.get("weights")
            if isinstance(wnode, YSeq) and len(wnode) and isinstance(wnode.items[0], YSeq):
                W = r.matrix(wnode, f"{tw}.weights")
            else:
                w = r.vector(wnode, f"{tw}.weights")
                W = None if w is None else np.diag(w)
            if name is None or t is None or qty is None or W is None:
                ok = False
                continue
            if rows is not None and W.shape[0] != rows:
                r.error(f"{tw}.weights has {W.shape[0]} rows but earlier terms have {rows}", wnode)
                ok = False
                continue
            rows = W.shape[0]
            terms.append(m.LinearTerm(name, t[0], t[1], qty, W))
        rhs = None
        if rows is not None:
            if isinstance(rhs_node, YScalar) and rows == 1:
                v = r.number(rhs_node, f"{what}.rhs")
                rhs = None if v is None else np.array([v])
            else:
                rhs = r.vector(rhs_node, f"{what}.rhs", rows)
        if not ok or sense is None or rhs is None:
            return None
        if all(np.allclose(t.W, 0) for t in terms):
            r.error(f"{what} has only zero weights and constrains nothing", cm.get("terms"))
            return None
        return m.Linear(**base, terms=tuple(terms), sense=sense, rhs=rhs)

    def check_ends(self, arms: dict[str, m.Arm], constraints: list[m.Constraint]) -> None:
        """A keep-out sphere (or a separation) that holds at the start or the end must hold there."""
        for c in constraints:
            if isinstance(c, m.Separation) and c.arm_a in arms and c.arm_b in arms and self.K is not None:
                for label, k, pa, pb in (("start", 0, arms[c.arm_a].planned_start, arms[c.arm_b].planned_start),
                                         ("goal", self.K - 1, arms[c.arm_a].goal, arms[c.arm_b].goal)):
                    d = float(np.linalg.norm(pa.position - pb.position))
                    if c.window.k0 <= k <= c.window.k1 and d < c.distance:
                        self.r.error(f"{c.describe()}: at the {label} the arms' tools are {d:.3f} m apart, "
                                     f"closer than {c.distance:g} m", c.mark,
                                     "move the poses apart or shorten the window")
            if not isinstance(c, m.KeepOut) or c.arm not in arms or self.K is None:
                continue
            arm = arms[c.arm]
            for label, k, pose in (("start", 0, arm.planned_start), ("goal", self.K - 1, arm.goal)):
                if not c.window.k0 <= k <= c.window.k1:
                    continue
                x = pose.position
                if c.on_hand:
                    qo = pose.orientation if pose.orientation is not None else arm.planned_start.orientation
                    assert qo is not None  # a start has an orientation (the given one, or home's)
                    x = x + quat.to_matrix(qo) @ c.point
                d = float(c.distance(x))
                if d < c.radius:
                    what = "start" + (" (home)" if pose.kind == "home" else "") if label == "start" else "goal"
                    whose = "" if not c.on_hand else " (its hand point " + _vec(c.point) + ")"
                    where = (f"around '{c.around}' ({d:.3f} m from it, {c.radius:g} m kept)" if c.around
                             else f"sphere ({d:.3f} m from its centre, radius {c.radius:g} m)")
                    self.r.error(
                        f"{c.describe()}: the {what} of arm '{arm.name}'{whose} is inside the keep-out "
                        f"{where}", c.mark,
                        "move the sphere or the pose, or start the window later / end it earlier")


def _vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"
