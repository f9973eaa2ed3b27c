"""Task file -> validated :class:`~fondue_cli.task.model.Task` (docs/task-format.md).

All mistakes of a file are collected and raised together as one FondueError, each with
file:line:column, what is wrong and what would be right. The reach of every pose is checked
with the robot model (:mod:`fondue_cli.task.reach`) once the file itself is well formed.
"""

from __future__ import annotations

import difflib
import math
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fondue_cli.errors import Diagnostic, Diagnostics, FondueError, Mark
from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot import panda
from fondue_cli.task import model as m
from fondue_cli.task.reader import Reader
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, YSeq, parse_yaml

FORMAT_VERSION = 1
SYSTEMS = ("double_integrator", "single_integrator")
ROBOTS = ("panda",)
PRIORITIES = ("position", "orientation", "none")
SENSES = ("eq", "le", "ge")
AXES = {"x": 0, "y": 1, "z": 2}
DEFAULT_DT = 0.001
DEFAULT_KNOT_DT = 0.01
DEFAULT_CONTROL_WEIGHT = 1e-6
MAX_KNOTS = 100_001
QUATERNION_NORM_TOLERANCE = 1e-2  # written quaternions this close to unit are normalised

TIME_KEYS = ("at", "at_s")
WINDOW_KEYS = ("during", "during_s")
CONSTRAINT_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # type: (required keys, optional keys) besides type/arm/arms/name
    "via": ((), TIME_KEYS + ("position", "velocity", "axes", "sense", "relative_to")),
    "approach": (("axis", "distance"), TIME_KEYS + ("straight",)),
    "halfspace": (("normal", "offset"), WINDOW_KEYS),
    "box": ((), WINDOW_KEYS + ("position_min", "position_max", "speed_max")),
    "meet": ((), TIME_KEYS + ("offset", "velocity")),
    "keep_out": ((), WINDOW_KEYS + ("center", "radius", "relative_to", "around", "clearance", "point")),
    "separation": (("distance",), WINDOW_KEYS),
    "orientation_via": (("orientation",), TIME_KEYS),
    "linear": (("terms", "sense", "rhs"), ()),
}
TWO_ARM_TYPES = ("meet", "separation")
MULTI_ARM_TYPES = ("linear",)


def load_task(path: str | Path, check_reach: bool = True) -> m.Task:
    """Read, parse and validate a task file; raise FondueError listing every mistake."""
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FondueError([Diagnostic(f"no such file: {file}", None, "check the path")])
    except (OSError, UnicodeDecodeError) as err:
        raise FondueError([Diagnostic(f"cannot read {file}: {err}", None, None)])
    return load_task_text(text, file, check_reach=check_reach)


def load_task_text(text: str, file: str = "<task>", check_reach: bool = True) -> m.Task:
    """Validate a task given as text (``file`` names it in messages)."""
    root = parse_yaml(text, file)
    diags = Diagnostics(file)
    builder = _TaskBuilder(Reader(diags), file, text)
    task = builder.build(root)
    if check_reach:  # on every arm and constraint that could be read, so all errors come at once
        from fondue_cli.task.reach import check_reach as reach

        reach(builder.arms, builder.constraints, diags)
    diags.raise_if_any()
    assert task is not None
    return task


@dataclass
class StepContext:
    """What a recipe's motion step takes from its recipe and the world instead of its text.

    ``objects``: the scene's objects (and their frames, ``name.frame``) where they are now;
    ``bases``: each arm's base (position, [w,x,y,z]); ``starts``: each arm's current pose
    (None = home); ``defaults``: the recipe's dt / system / planner / tracking nodes.
    """

    objects: dict[str, m.SceneObject]
    bases: dict[str, tuple[np.ndarray, np.ndarray]]
    starts: dict[str, m.Pose | None]
    defaults: dict[str, YNode]
    name: str


class _TaskBuilder:
    def __init__(self, reader: Reader, file: str, text: str, context: StepContext | None = None):
        self.r = reader
        self.file = file
        self.text = text
        self.context = context
        self.K: int | None = None
        self.duration: float | None = None
        self.knot_dt: float | None = None
        self.objects: dict[str, m.SceneObject] = {}
        self.arm_names: list[str] = []
        self.arms: dict[str, m.Arm] = {}  # the arms and constraints that could be read
        self.constraints: list[m.Constraint] = []

    # -- top level -------------------------------------------------------------------------

    def build(self, root: YNode) -> m.Task | None:
        r = self.r
        ctx = self.context
        if ctx is None:
            top = r.mapping(
                root, "the task file", required=("fondue", "duration", "arms"),
                optional=("name", "dt", "system", "planner", "constraints", "tracking", "objects"),
            )
        else:  # a recipe's motion step: the scene gives objects and bases, the recipe defaults
            top = r.mapping(root, "the motion", required=("duration", "arms"),
                            optional=("name", "dt", "system", "planner", "constraints", "tracking"))
            if top is not None:
                top = YMap(top.mark, {**{k: v for k, v in ctx.defaults.items() if k not in top},
                                      **top.entries}, dict(top.key_marks))
        if top is None:
            return None
        version = top.get("fondue") if ctx is None else None
        if version is not None:
            v = version.value if isinstance(version, YScalar) else None
            if v != FORMAT_VERSION or isinstance(v, bool):
                r.error(f"unsupported format version {v!r}", version,
                        f"this fondue reads `fondue: {FORMAT_VERSION}`")
        default_name = Path(self.file).stem if ctx is None else ctx.name
        name = r.string(top.get("name"), "name") if "name" in top else default_name
        duration = r.number(top.get("duration"), "duration", positive=True, unit="s")
        dt = r.number(top.get("dt"), "dt", positive=True, unit="s") if "dt" in top else DEFAULT_DT
        system = (r.string(top.get("system"), "system", SYSTEMS) if "system" in top
                  else "double_integrator")
        knot_dt, weight = self._planner(top.get("planner"))
        self._timing(top, duration, dt, knot_dt)
        self.objects = self._objects(top.get("objects")) if ctx is None else ctx.objects
        arms = self._arms(top.get("arms"), system)
        constraints = self._constraints(top.get("constraints"), arms, system)
        if arms is not None:
            self._check_keep_out_ends(arms, constraints)
        tracking = self._tracking(top.get("tracking"))
        if None in (name, duration, dt, system, knot_dt, weight, tracking) or arms is None:
            return None
        return m.Task(
            file=self.file, name=name, duration=duration, dt=dt, system=system, knot_dt=knot_dt,
            control_weight=weight, arms=arms, constraints=tuple(constraints), tracking=tracking,
            objects=self.objects, text=self.text,
        )

    def _planner(self, node: YNode | None) -> tuple[float | None, float | None]:
        r = self.r
        if node is None:
            return DEFAULT_KNOT_DT, DEFAULT_CONTROL_WEIGHT
        pm = r.mapping(node, "planner", optional=("knot_dt", "control_weight"))
        if pm is None:
            return None, None
        knot_dt = (r.number(pm.get("knot_dt"), "planner.knot_dt", positive=True, unit="s")
                   if "knot_dt" in pm else DEFAULT_KNOT_DT)
        weight = (r.number(pm.get("control_weight"), "planner.control_weight", positive=True)
                  if "control_weight" in pm else DEFAULT_CONTROL_WEIGHT)
        return knot_dt, weight

    def _timing(self, top: YMap, duration: float | None, dt: float | None, knot_dt: float | None) -> None:
        """knot_dt must be a whole multiple of dt and divide the duration."""
        r = self.r
        if dt is None or knot_dt is None or duration is None:
            return
        where = top.get("planner").get("knot_dt") if isinstance(top.get("planner"), YMap) and \
            "knot_dt" in top.get("planner") else top.get("planner") or top.get("duration")
        ratio = knot_dt / dt
        ok = True
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            r.error(f"planner.knot_dt = {knot_dt:g} s is not a whole multiple of dt = {dt:g} s",
                    where, f"use e.g. knot_dt: {max(1, round(ratio)) * dt:g}")
            ok = False
        steps = duration / knot_dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
            lower = max(1, math.floor(steps))
            r.error(f"planner.knot_dt = {knot_dt:g} s does not divide duration = {duration:g} s "
                    f"({steps:g} intervals)", where,
                    f"use a duration of {lower * knot_dt:g} or {(lower + 1) * knot_dt:g} s, "
                    f"or a knot_dt that divides {duration:g}")
            ok = False
        if ok and round(steps) + 1 > MAX_KNOTS:
            r.error(f"{round(steps) + 1} knots is more than fondue plans ({MAX_KNOTS})", where,
                    f"use a larger planner.knot_dt (at least {duration / (MAX_KNOTS - 1):g} s)")
            ok = False
        if ok:
            self.K = int(round(steps)) + 1
            self.duration = duration
            self.knot_dt = knot_dt

    # -- objects, poses, orientations ------------------------------------------------------

    def _objects(self, node: YNode | None) -> dict[str, m.SceneObject]:
        r = self.r
        out: dict[str, m.SceneObject] = {}
        om = r.mapping(node, "objects", optional=node.keys() if isinstance(node, YMap) else ())
        if om is None:
            return out
        for name in om.keys():
            item = r.mapping(om.get(name), f"object '{name}'", required=("position",),
                             optional=("orientation", "shape"))
            if item is None:
                continue
            p = r.vector(item.get("position"), f"objects.{name}.position", unit="m")
            q = self._orientation(item.get("orientation"), f"objects.{name}.orientation") \
                if "orientation" in item else np.array([1.0, 0, 0, 0])
            shape = self._shape(item.get("shape"), name) if "shape" in item else None
            if p is not None and q is not None:
                out[name] = m.SceneObject(name, p, q, shape, item.mark)
        return out

    def _shape(self, node: YNode, name: str) -> dict | None:
        r = self.r
        sm = r.mapping(node, f"objects.{name}.shape", optional=("sphere", "box", "cylinder"))
        if sm is None:
            return None
        if len(sm.keys()) != 1:
            r.error(f"objects.{name}.shape must be exactly one of sphere, box, cylinder", sm)
            return None
        kind = sm.keys()[0]
        spec = {"sphere": ("radius",), "box": ("size",), "cylinder": ("radius", "height")}[kind]
        dm = r.mapping(sm.get(kind), f"objects.{name}.shape.{kind}", required=spec)
        if dm is None:
            return None
        out: dict = {"type": kind}
        for key in spec:
            if key == "size":
                v = r.vector(dm.get(key), f"objects.{name}.shape.box.size", unit="m")
                if v is not None and np.any(v <= 0):
                    r.error("box sizes must be positive", dm.get(key))
                    v = None
            else:
                v = r.number(dm.get(key), f"objects.{name}.shape.{kind}.{key}", positive=True, unit="m")
            if v is None:
                return None
            out[key] = v
        return out

    def _orientation(self, node: YNode | None, what: str) -> np.ndarray | None:
        """One of {w,x,y,z}, {rpy_deg}, {rpy}, {axis, angle_deg}, {axis, angle} -> [w,x,y,z]."""
        r = self.r
        om = r.mapping(node, what, optional=("w", "x", "y", "z", "rpy_deg", "rpy", "axis",
                                              "angle_deg", "angle"))
        if om is None:
            return None
        keys = set(om.keys())
        forms = {
            "quaternion": {"w", "x", "y", "z"},
            "rpy_deg": {"rpy_deg"},
            "rpy": {"rpy"},
            "axis_angle_deg": {"axis", "angle_deg"},
            "axis_angle": {"axis", "angle"},
        }
        matches = [f for f, ks in forms.items() if keys == ks]
        hint = ("write one of {w: 1, x: 0, y: 0, z: 0}, {rpy_deg: [180, 0, 0]} or "
                "{axis: [0, 0, 1], angle_deg: 90}")
        if not matches:
            if keys & {"w", "x", "y", "z"} and keys <= {"w", "x", "y", "z"}:
                missing = sorted({"w", "x", "y", "z"} - keys)
                r.error(f"{what} is a quaternion missing {', '.join(missing)}", om, hint)
            else:
                r.error(f"{what} mixes or lacks orientation forms (has {', '.join(sorted(keys)) or 'nothing'})",
                        om, hint)
            return None
        form = matches[0]
        if form == "quaternion":
            vals = [r.number(om.get(k), f"{what}.{k}") for k in "wxyz"]
            if any(v is None for v in vals):
                return None
            q = np.array(vals, float)
            norm = float(np.linalg.norm(q))
            if norm < 1e-9:
                r.error(f"{what} has zero norm and is no rotation", om,
                        "the identity is {w: 1, x: 0, y: 0, z: 0}")
                return None
            if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
                r.error(f"{what} has norm {norm:.4g}, not 1: a rotation quaternion is a unit vector",
                        om, f"divide by the norm: {{w: {q[0] / norm:.6g}, x: {q[1] / norm:.6g}, "
                            f"y: {q[2] / norm:.6g}, z: {q[3] / norm:.6g}}}")
                return None
            return q / norm
        if form in ("rpy_deg", "rpy"):
            v = r.vector(om.get(form), f"{what}.{form}", unit="degrees" if form == "rpy_deg" else "rad")
            if v is None:
                return None
            if form == "rpy_deg":
                v = np.radians(v)
            return quat.from_rpy(*v)
        axis = r.vector(om.get("axis"), f"{what}.axis")
        key = "angle_deg" if form == "axis_angle_deg" else "angle"
        angle = r.number(om.get(key), f"{what}.{key}")
        if axis is None or angle is None:
            return None
        if np.linalg.norm(axis) < 1e-9:
            r.error(f"{what}.axis has zero length", om.get("axis"), "give a direction such as [0, 0, 1]")
            return None
        if form == "axis_angle_deg":
            angle = math.radians(angle)
        return quat.from_axis_angle(axis / np.linalg.norm(axis), angle)

    def _relative(self, node: YMap, what: str) -> m.SceneObject | None | bool:
        """The object named by ``relative_to`` (None when absent, False when unknown)."""
        if "relative_to" not in node:
            return None
        name = self.r.string(node.get("relative_to"), f"{what}.relative_to")
        if name is None:
            return False
        if name not in self.objects:
            known = ", ".join(self.objects) or "none are defined (add an `objects:` section)"
            self.r.error(f"{what} is relative to the unknown object '{name}'", node.get("relative_to"),
                         f"known objects: {known}")
            return False
        return self.objects[name]

    def _pose(self, node: YNode | None, what: str, home: m.Pose | None, goal: bool) -> m.Pose | None:
        r = self.r
        if node is None:
            return None
        if isinstance(node, YScalar) and node.value == "home":
            if home is None:
                return None
            return m.Pose(home.position, home.orientation, np.zeros(3), np.zeros(3), node.mark,
                          node.mark, "home")
        if isinstance(node, YScalar) and isinstance(node.value, str):
            r.error(f"{what} must be `home` or a pose, not the text '{node.value}'", node,
                    "write `home` or {position: [x, y, z], orientation: {rpy_deg: [180, 0, 0]}}")
            return None
        pm = r.mapping(node, what, required=("position",),
                       optional=("orientation", "velocity", "angular_velocity", "relative_to"))
        if pm is None:
            return None
        p = r.vector(pm.get("position"), f"{what}.position", unit="m")
        q = self._orientation(pm.get("orientation"), f"{what}.orientation") if "orientation" in pm else None
        v = self._rate(pm.get("velocity"), f"{what}.velocity", goal, "m/s")
        w = self._rate(pm.get("angular_velocity"), f"{what}.angular_velocity", goal, "rad/s")
        rel = self._relative(pm, what)
        if p is None or ("orientation" in pm and q is None) or v is False or w is False or rel is False:
            return None
        if rel is not None:
            Rm = quat.to_matrix(rel.orientation)
            p = rel.position + Rm @ p
            q = quat.multiply(rel.orientation, q) if q is not None else None
            v = Rm @ v if v is not None else None
            w = Rm @ w if w is not None else None
        return m.Pose(p, q, v, w, pm.mark, pm.get("orientation").mark if q is not None else None)

    def _rate(self, node: YNode | None, what: str, allow_free: bool, unit: str):
        """A velocity vector, zero when absent, None when `free` (goals only); False if bad."""
        if node is None:
            return np.zeros(3)
        if isinstance(node, YScalar) and node.value == "free":
            if allow_free:
                return None
            self.r.error(f"{what} cannot be `free` here: the start state is known", node,
                         "give a vector or leave it out (zero)")
            return False
        v = self.r.vector(node, what, unit=unit)
        return False if v is None else v

    # -- arms ------------------------------------------------------------------------------

    def _arms(self, node: YNode | None, system: str | None) -> dict[str, m.Arm] | None:
        r = self.r
        am = r.mapping(node, "arms", optional=node.keys() if isinstance(node, YMap) else ())
        if am is None:
            return None
        self.arm_names = am.keys()
        if not am.keys():
            r.error("arms is empty", am, "name at least one arm, e.g. `arms: {right: {...}}`")
            return None
        arms = self.arms
        ok = True
        for name in am.keys():
            arm = self._arm(name, am.get(name), am.key_mark(name), system)
            if arm is None:
                ok = False
            else:
                arms[name] = arm
        return arms if ok else None

    def _arm(self, name: str, node: YNode, key_mark: Mark, system: str | None) -> m.Arm | None:
        r = self.r
        what = f"arms.{name}"
        if self.context is not None:
            return self._step_arm(name, node, key_mark, system)
        am = r.mapping(node, what, required=("goal",), optional=("robot", "base", "start", "address"))
        if am is None:
            return None
        address = r.string(am.get("address"), f"{what}.address") if "address" in am else None
        robot = r.string(am.get("robot"), f"{what}.robot", ROBOTS) if "robot" in am else "panda"
        base_p, base_q = np.zeros(3), np.array([1.0, 0, 0, 0])
        if "base" in am:
            bm = r.mapping(am.get("base"), f"{what}.base", required=("position",),
                           optional=("orientation",))
            if bm is None:
                return None
            base_p = r.vector(bm.get("position"), f"{what}.base.position", unit="m")
            if "orientation" in bm:
                base_q = self._orientation(bm.get("orientation"), f"{what}.base.orientation")
            if base_p is None or base_q is None:
                return None
        from fondue_cli.task.reach import home_pose

        hp, hq = home_pose(base_p, base_q)
        home = m.Pose(hp, hq, np.zeros(3), np.zeros(3), am.mark, None, "home")
        start = self._pose(am.get("start"), f"{what}.start", home, goal=False) if "start" in am else None
        if start is not None and start.orientation is None:  # a start without one: as at home
            start = dataclasses.replace(start, orientation=home.orientation)
        goal = self._pose(am.get("goal"), f"{what}.goal", home, goal=True)
        if ("start" in am and start is None) or goal is None or robot is None:
            return None
        if system == "single_integrator" and goal.velocity is not None and np.any(goal.velocity != 0):
            r.error(f"{what}.goal.velocity must be zero for a single_integrator plan, which plans "
                    "positions only and stops at the goal", am.get("goal"),
                    "leave velocity out, or plan with system: double_integrator")
            return None
        return m.Arm(name, robot, base_p, base_q, home, start, goal, key_mark, address)

    def _step_arm(self, name: str, node: YNode, key_mark: Mark, system: str | None) -> m.Arm | None:
        """An arm of a recipe's motion: base from the scene, start where the arm is now."""
        r, ctx = self.r, self.context
        what = f"arms.{name}"
        if name not in ctx.bases:
            r.error(f"the scene has no arm '{name}'", key_mark, f"the scene's arms are: {', '.join(ctx.bases)}")
            return None
        if isinstance(node, YMap) and "start" in node:
            r.error(f"{what}.start: in a recipe each arm starts where the previous step left it",
                    node.key_mark("start"), "remove `start`; add a motion step before this one to go there")
            return None
        if isinstance(node, YMap) and "base" in node:
            r.error(f"{what}.base: the scene places the arms", node.key_mark("base"), "remove `base`")
            return None
        am = r.mapping(node, what, required=("goal",))
        if am is None:
            return None
        base_p, base_q = ctx.bases[name]
        from fondue_cli.task.reach import home_pose

        hp, hq = home_pose(base_p, base_q)
        home = m.Pose(hp, hq, np.zeros(3), np.zeros(3), am.mark, None, "home")
        start = ctx.starts.get(name)
        gnode = am.get("goal")
        if isinstance(gnode, YScalar) and gnode.value == "here":  # hold still during this motion
            here = start if start is not None else home
            return m.Arm(name, "panda", base_p, base_q, home, start,
                         dataclasses.replace(here, mark=gnode.mark, kind="pose"), key_mark)
        goal = self._pose(gnode, f"{what}.goal", home, goal=True)
        if goal is None:
            return None
        return m.Arm(name, "panda", base_p, base_q, home, start, goal, key_mark)

    # -- times -----------------------------------------------------------------------------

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
            if self.K is None:
                return None
            k = int(math.floor(f * (self.K - 1) + 0.5))
        else:
            s = r.number(node.get("at_s"), f"{what}.at_s", unit="s")
            if s is None or self.K is None:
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
        if self.K is None:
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

    # -- constraints -----------------------------------------------------------------------

    def _constraints(self, node: YNode | None, arms: dict[str, m.Arm] | None, system: str | None):
        r = self.r
        out = self.constraints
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
        required, optional = CONSTRAINT_KEYS[ctype]
        arm_keys = ("arms",) if ctype in TWO_ARM_TYPES else () if ctype in MULTI_ARM_TYPES else ("arm",)
        cm = r.mapping(node, what, required=("type",) + required + arm_keys,
                       optional=optional + ("name",))
        if cm is None:
            return None
        if ctype not in TWO_ARM_TYPES + MULTI_ARM_TYPES and "arms" in cm:
            pass  # reported as unknown key by mapping(); keep going
        arm = self._arm_name(cm.get("arm"), f"{what}.arm", arms) if "arm" in arm_keys else None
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
        rel = self._relative(cm, what)
        bad = t is None or axes is None or sense is None or rel is False or arm is None
        if ("position" in cm and p is None) or ("velocity" in cm and v is None) or bad:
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

    def _axes(self, node: YNode, what: str) -> tuple[int, ...] | None:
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
        if None in (t, distance, straight, arm) or axis is None:
            return None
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
        names = None
        seq = r.sequence(cm.get("arms"), f"{what}.arms")
        if seq is not None:
            if len(seq) != 2:
                r.error(f"{what}.arms must name two arms, not {len(seq)}", seq, "e.g. arms: [left, right]")
            else:
                names = [self._arm_name(item, f"{what}.arms", arms) for item in seq]
                if None in names:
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
        rel = self._relative(cm, what)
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
        names = [self._arm_name(item, f"{what}.arms", None) for item in seq]
        if None in names:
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
        q = self._orientation(cm.get("orientation"), f"{what}.orientation")
        if t is None or q is None or arm is None:
            return None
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
            tm = r.mapping(item, tw, required=("arm", "quantity", "weights"), optional=TIME_KEYS)
            if tm is None:
                ok = False
                continue
            name = self._arm_name(tm.get("arm"), f"{tw}.arm", arms)
            t = self._time(tm, tw)
            qty = r.string(tm.get("quantity"), f"{tw}.quantity", ("position", "velocity"))
            wnode = tm.get("weights")
            if isinstance(wnode, YSeq) and len(wnode) and isinstance(wnode.items[0], YSeq):
                W = r.matrix(wnode, f"{tw}.weights")
            else:
                w = r.vector(wnode, f"{tw}.weights")
                W = None if w is None else np.diag(w)
            if None in (name, t, qty) or W is None:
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

    def _check_keep_out_ends(self, arms: dict[str, m.Arm], constraints: list[m.Constraint]) -> None:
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

    # -- tracking --------------------------------------------------------------------------

    def _tracking(self, node: YNode | None) -> m.Tracking | None:
        r = self.r
        if node is None:
            return m.Tracking()
        tm = r.mapping(node, "tracking", optional=("controller", "priority", "horizon",
                                                   "max_position_error", "max_orientation_error",
                                                   "bandwidth", "posture", "integral"))
        if tm is None:
            return None
        d = m.Tracking()
        controller = r.string(tm.get("controller"), "tracking.controller", m.CONTROLLERS) \
            if "controller" in tm else d.controller
        priority = r.string(tm.get("priority"), "tracking.priority", PRIORITIES) \
            if "priority" in tm else d.priority
        horizon = r.integer(tm.get("horizon"), "tracking.horizon", lo=2) if "horizon" in tm else d.horizon
        pe = r.number(tm.get("max_position_error"), "tracking.max_position_error", positive=True,
                      unit="m") if "max_position_error" in tm else d.max_position_error
        oe = r.number(tm.get("max_orientation_error"), "tracking.max_orientation_error",
                      positive=True, unit="rad") if "max_orientation_error" in tm else d.max_orientation_error
        bw = r.number(tm.get("bandwidth"), "tracking.bandwidth", positive=True, unit="rad/s") \
            if "bandwidth" in tm else d.bandwidth
        if bw is not None and bw > 200.0:
            r.error(f"tracking.bandwidth = {bw:g} rad/s is too high for a 1 kHz loop", tm.get("bandwidth"),
                    "use at most 200 rad/s (the default is 50)")
            bw = None
        integral = r.number(tm.get("integral"), "tracking.integral", nonnegative=True, unit="rad/s") \
            if "integral" in tm else d.integral
        if integral is not None and bw is not None and integral > 2.0 * bw:
            r.error(f"tracking.integral = {integral:g} rad/s is faster than twice the bandwidth "
                    f"({bw:g} rad/s)", tm.get("integral"),
                    f"use at most {2.0 * bw:g} rad/s (the default is 25; 0 turns the integral action off)")
            integral = None
        posture = d.posture
        if "posture" in tm:
            posture = r.vector(tm.get("posture"), "tracking.posture", 7, unit="rad")
            if posture is not None:
                from fondue_cli.robot import panda

                outside = [i + 1 for i in range(7)
                           if not panda.Q_MIN[i] <= posture[i] <= panda.Q_MAX[i]]
                if outside:
                    r.error(f"tracking.posture: joint{'s' if len(outside) > 1 else ''} "
                            f"{', '.join(map(str, outside))} outside the Panda's joint range",
                            tm.get("posture"), "q_min = " + str(panda.Q_MIN.tolist()) + ", q_max = "
                            + str(panda.Q_MAX.tolist()) + " rad")
                    posture = None
            if posture is None:
                return None
        if None in (controller, priority, horizon, pe, oe, bw, integral):
            return None
        return m.Tracking(controller, priority, horizon, pe, oe, bw, posture, integral)


def build_motion(node: YNode, file: str, text: str, context: StepContext, diags: Diagnostics,
                 check_reach: bool = True) -> m.Task | None:
    """A recipe's motion step as a Task, every mistake recorded in ``diags`` (None if any)."""
    n_before = len(diags)
    builder = _TaskBuilder(Reader(diags), file, text, context)
    task = builder.build(node)
    if check_reach:
        from fondue_cli.task.reach import check_reach as reach

        reach(builder.arms, builder.constraints, diags)
    return task if len(diags) == n_before else None


def read_orientation(reader: Reader, node: YNode, what: str) -> np.ndarray | None:
    """An orientation in any of the task format's forms -> [w, x, y, z] (or None, recorded)."""
    return _TaskBuilder(reader, "", "")._orientation(node, what)


def read_shape(reader: Reader, node: YNode, name: str) -> dict | None:
    """A shape mapping ({sphere|box|cylinder: {...}}) -> dict (or None, recorded)."""
    return _TaskBuilder(reader, "", "")._shape(node, name)


def _vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"
