"""Task file -> validated :class:`~fondue_cli.task.model.Task` (docs/task-format.md).

All mistakes of a file are collected and raised together as one FondueError, each with
file:line:column, what is wrong and what would be right. This module reads the top level,
the timing, the arms and the tracking; objects and poses are read by
:mod:`fondue_cli.task.poses`, the constraints by :mod:`fondue_cli.task.constraints`. The
reach of every pose is checked with the robot model (:mod:`fondue_cli.task.reach`) once the
file itself is well formed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fondue_cli.errors import Diagnostics, Mark
from fondue_cli.robot import panda
from fondue_cli.robot.model import limits_of
from fondue_cli.task import model as m
from fondue_cli.task.cameras import read_cameras
from fondue_cli.task.constraints import ConstraintReader
from fondue_cli.task.poses import MAX_CLEARANCE, read_contacts, read_objects, read_orientation, read_pose
from fondue_cli.task.reach import check_reach as reach
from fondue_cli.task.reach import home_pose
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, parse_yaml, read_source

FORMAT_VERSION = 1
SYSTEMS = ("double_integrator", "single_integrator")
ROBOTS = panda.ROBOTS  # panda, fr3: the same kinematics, their own joint limits
PRIORITIES = ("position", "orientation", "none")
DEFAULT_DT = 0.001
DEFAULT_KNOT_DT = 0.01
DEFAULT_CONTROL_WEIGHT = 1e-6
MAX_KNOTS = 100_001
MAX_HORIZON = 1000  # control steps of the mpc horizon (1 s at 1 kHz)
MAX_SAMPLES = 10_000_001  # control samples of one motion (10 000 s at 1 kHz)
MAX_BANDWIDTH = 200.0  # rad/s: tracking.bandwidth of a 1 kHz loop

# The keys of each mapping (docs/task-format.md); the JSON Schemas are made from them.
TASK_KEYS = Keys(("fondue", "duration", "arms"),
                 ("name", "dt", "system", "planner", "constraints", "tracking", "objects", "allow_contact",
                  "cameras"))
#: a recipe's motion step: the scene gives the objects, the recipe the version
MOTION_KEYS = Keys(("duration", "arms"),
                   ("name", "dt", "system", "planner", "constraints", "tracking", "allow_contact"))
PLANNER_KEYS = Keys((), ("knot_dt", "control_weight", "clearance"))
ARM_KEYS = Keys(("goal",), ("robot", "base", "start", "address"))
BASE_KEYS = Keys(("position",), ("orientation",))
STEP_ARM_KEYS = Keys(("goal",))  # an arm of a recipe's motion: the scene places it, it starts where it is
TRACKING_KEYS = Keys((), ("controller", "priority", "horizon", "max_position_error", "max_orientation_error",
                          "bandwidth", "posture", "integral"))


def load_task(path: str | Path, check_reach: bool = True) -> m.Task:
    """Read, parse and validate a task file; raise FondueError listing every mistake."""
    file = str(path)
    return load_task_text(read_source(path), file, check_reach=check_reach)


def load_task_text(text: str, file: str = "<task>", check_reach: bool = True) -> m.Task:
    """Validate a task given as text (``file`` names it in messages)."""
    root = parse_yaml(text, file)
    diags = Diagnostics(file)
    builder = _TaskBuilder(Reader(diags), file, text)
    task = builder.build(root)
    if check_reach:  # on every arm and constraint that could be read, so all errors come at once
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
    starts: Mapping[str, m.Pose | None]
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
        self.robots: list[str] = ["panda"]  # the arms' robots: the posture must be in each one's range

    # -- top level -------------------------------------------------------------------------

    def build(self, root: YNode) -> m.Task | None:
        r = self.r
        ctx = self.context
        if ctx is None:
            top = r.mapping(root, "the task file", *TASK_KEYS)
        else:  # a recipe's motion step: the scene gives objects and bases, the recipe defaults
            top = r.mapping(root, "the motion", *MOTION_KEYS)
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
        knot_dt, weight, clearance = self._planner(top.get("planner"))
        self._timing(top, duration, dt, knot_dt)
        self.objects = read_objects(r, top.get("objects")) if ctx is None else ctx.objects
        arms = self._arms(top.get("arms"), system)
        reader = ConstraintReader(r, self.K, self.duration, self.knot_dt, self.objects, self.arm_names)
        constraints = self.constraints = reader.read(top.get("constraints"), arms, system)
        if arms is not None:
            reader.check_ends(arms, constraints)
        if arms:
            self.robots = sorted({a.robot for a in arms.values()})
        tracking = self._tracking(top.get("tracking"))
        allowed = read_contacts(r, top.get("allow_contact"), self.objects, self.arm_names) \
            if "allow_contact" in top else ()
        cameras = read_cameras(r, top.get("cameras"), self.arm_names) if "cameras" in top else {}
        if (name is None or duration is None or dt is None or system is None or knot_dt is None
                or weight is None or tracking is None or arms is None):
            return None
        return m.Task(
            file=self.file, name=name, duration=duration, dt=dt, system=system, knot_dt=knot_dt,
            control_weight=weight, arms=arms, constraints=tuple(constraints), tracking=tracking,
            objects=self.objects, text=self.text, clearance=clearance, allowed=allowed,
            cameras=cameras,
        )

    def _planner(self, node: YNode | None) -> tuple[float | None, float | None, float | None]:
        r = self.r
        if node is None:
            return DEFAULT_KNOT_DT, DEFAULT_CONTROL_WEIGHT, None
        pm = r.mapping(node, "planner", *PLANNER_KEYS)
        if pm is None:
            return None, None, None
        knot_dt = (r.number(pm.get("knot_dt"), "planner.knot_dt", positive=True, unit="s")
                   if "knot_dt" in pm else DEFAULT_KNOT_DT)
        weight = (r.number(pm.get("control_weight"), "planner.control_weight", positive=True)
                  if "control_weight" in pm else DEFAULT_CONTROL_WEIGHT)
        clearance = (r.number(pm.get("clearance"), "planner.clearance", lo=0.0, hi=MAX_CLEARANCE,
                              unit="m")
                     if "clearance" in pm else None)
        return knot_dt, weight, clearance

    def _timing(self, top: YMap, duration: float | None, dt: float | None, knot_dt: float | None) -> None:
        """knot_dt must be a whole multiple of dt and divide the duration.

        The ratios are checked for size before anything is rounded: a duration of 1e308 s
        or a dt of 1e-320 s gives ratios that are infinite (or beyond exact integers), and
        each is reported at the value that makes it so.
        """
        r = self.r
        if dt is None or knot_dt is None or duration is None:
            return
        planner = top.get("planner")
        where = (planner.get("knot_dt") if isinstance(planner, YMap) and "knot_dt" in planner
                 else planner or top.get("duration"))
        steps = duration / knot_dt
        ratio = knot_dt / dt
        if steps < 1 - 1e-9:
            r.error(f"duration = {duration:g} s is shorter than one knot interval "
                    f"(planner.knot_dt = {knot_dt:g} s)", top.get("duration"),
                    f"a motion lasts at least one knot_dt: use a duration of {knot_dt:g} s or more, "
                    "or a smaller planner.knot_dt")
            return
        if not steps < MAX_KNOTS:  # also inf: nothing below may round it
            need = duration / (MAX_KNOTS - 1)  # the smallest knot_dt that would do
            count = f"{steps:.3g}" if math.isfinite(steps) else "an infinite number of"
            r.error(f"duration = {duration:g} s at planner.knot_dt = {knot_dt:g} s is {count} knot "
                    f"intervals, more than fondue plans ({MAX_KNOTS - 1})",
                    where if need <= 1.0 else top.get("duration"),
                    f"use a larger planner.knot_dt (at least {need:.3g} s)" if need <= 1.0 else
                    "a motion of fondue lasts seconds or minutes: give the duration in seconds")
            return
        if not ratio * (steps + 1) <= MAX_SAMPLES:
            n = ratio * steps + 1
            count = f"{n:.3g}" if math.isfinite(n) else "an infinite number of"
            r.error(f"dt = {dt:g} s gives {count} control samples, more than fondue "
                    f"plans ({MAX_SAMPLES})", top.get("dt") or where,
                    f"the Panda's control period is {DEFAULT_DT:g} s; use dt of at least "
                    f"{duration / (MAX_SAMPLES - 1):.3g} s")
            return
        ok = True
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            r.error(f"planner.knot_dt = {knot_dt:g} s is not a whole multiple of dt = {dt:g} s",
                    where, f"use e.g. knot_dt: {max(1, round(ratio)) * dt:g}")
            ok = False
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
            arm = self._arm(name, am.entries[name], am.key_mark(name), system)
            if arm is None:
                ok = False
            else:
                arms[name] = arm
        return arms if ok else None

    def _arm(self, name: str, node: YNode, key_mark: Mark, system: str | None) -> m.Arm | None:
        r = self.r
        what = f"arms.{name}"
        if self.context is not None:
            return self._step_arm(self.context, name, node, key_mark, system)
        am = r.mapping(node, what, *ARM_KEYS)
        if am is None:
            return None
        address = r.string(am.get("address"), f"{what}.address") if "address" in am else None
        robot = r.string(am.get("robot"), f"{what}.robot", ROBOTS) if "robot" in am else "panda"
        base_p, base_q = np.zeros(3), np.array([1.0, 0, 0, 0])
        if "base" in am:
            bm = r.mapping(am.get("base"), f"{what}.base", *BASE_KEYS)
            if bm is None:
                return None
            base_p = r.vector(bm.get("position"), f"{what}.base.position", unit="m")
            if "orientation" in bm:
                base_q = read_orientation(r, bm.get("orientation"), f"{what}.base.orientation")
            if base_p is None or base_q is None:
                return None
        hp, hq = home_pose(base_p, base_q)
        home = m.Pose(hp, hq, np.zeros(3), np.zeros(3), am.mark, None, "home")
        start = read_pose(r, am.get("start"), f"{what}.start", home, False, self.objects) if "start" in am else None
        if start is not None and start.orientation is None:  # a start without one: as at home
            start = dataclasses.replace(start, orientation=home.orientation)
        goal = read_pose(r, am.get("goal"), f"{what}.goal", home, True, self.objects)
        if ("start" in am and start is None) or goal is None or robot is None:
            return None
        if system == "single_integrator" and goal.velocity is not None and np.any(goal.velocity != 0):
            r.error(f"{what}.goal.velocity must be zero for a single_integrator plan, which plans "
                    "positions only and stops at the goal", am.get("goal"),
                    "leave velocity out, or plan with system: double_integrator")
            return None
        return m.Arm(name, robot, base_p, base_q, home, start, goal, key_mark, address)

    def _step_arm(self, ctx: StepContext, name: str, node: YNode, key_mark: Mark,
                  system: str | None) -> m.Arm | None:
        """An arm of a recipe's motion: base from the scene (``ctx``), start where the arm is now."""
        r = self.r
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
        am = r.mapping(node, what, *STEP_ARM_KEYS)
        if am is None:
            return None
        base_p, base_q = ctx.bases[name]
        hp, hq = home_pose(base_p, base_q)
        home = m.Pose(hp, hq, np.zeros(3), np.zeros(3), am.mark, None, "home")
        start = ctx.starts.get(name)
        gnode = am.get("goal")
        if isinstance(gnode, YScalar) and gnode.value == "here":  # hold still during this motion
            here = start if start is not None else home
            return m.Arm(name, "panda", base_p, base_q, home, start,
                         dataclasses.replace(here, mark=gnode.mark, kind="pose"), key_mark)
        goal = read_pose(r, gnode, f"{what}.goal", home, True, self.objects)
        if goal is None:
            return None
        return m.Arm(name, "panda", base_p, base_q, home, start, goal, key_mark)

    # -- tracking --------------------------------------------------------------------------

    def _tracking(self, node: YNode | None) -> m.Tracking | None:
        r = self.r
        if node is None:
            return m.Tracking()
        tm = r.mapping(node, "tracking", *TRACKING_KEYS)
        if tm is None:
            return None
        d = m.Tracking()
        controller = r.string(tm.get("controller"), "tracking.controller", m.CONTROLLERS) \
            if "controller" in tm else d.controller
        priority = r.string(tm.get("priority"), "tracking.priority", PRIORITIES) \
            if "priority" in tm else d.priority
        horizon = r.integer(tm.get("horizon"), "tracking.horizon", lo=2, hi=MAX_HORIZON) \
            if "horizon" in tm else d.horizon
        pe = r.number(tm.get("max_position_error"), "tracking.max_position_error", positive=True,
                      unit="m") if "max_position_error" in tm else d.max_position_error
        oe = r.number(tm.get("max_orientation_error"), "tracking.max_orientation_error",
                      positive=True, unit="rad") if "max_orientation_error" in tm else d.max_orientation_error
        bw = r.number(tm.get("bandwidth"), "tracking.bandwidth", positive=True, unit="rad/s") \
            if "bandwidth" in tm else d.bandwidth
        if bw is not None and bw > MAX_BANDWIDTH:
            r.error(f"tracking.bandwidth = {bw:g} rad/s is too high for a 1 kHz loop", tm.get("bandwidth"),
                    f"use at most {MAX_BANDWIDTH:g} rad/s (the default is 50)")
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
            wanted = posture if posture is not None else np.asarray(panda.READY_Q)
            for robot in self.robots:
                lim = limits_of(robot)  # every arm's robot (panda, fr3) must have the posture in range
                outside = [i + 1 for i in range(7)
                           if not lim.q_min[i] <= wanted[i] <= lim.q_max[i]]
                if outside:
                    who = "Panda" if robot == "panda" else "FR3"
                    r.error(f"tracking.posture: joint{'s' if len(outside) > 1 else ''} "
                            f"{', '.join(map(str, outside))} outside the {who}'s joint range",
                            tm.get("posture"), "q_min = " + str(lim.q_min.tolist()) + ", q_max = "
                            + str(lim.q_max.tolist()) + " rad")
                    posture = None
                    break
            if posture is None:
                return None
        if (controller is None or priority is None or horizon is None or pe is None or oe is None
                or bw is None or integral is None):
            return None
        return m.Tracking(controller, priority, horizon, pe, oe, bw, posture, integral)


def build_motion(node: YNode, file: str, text: str, context: StepContext, diags: Diagnostics,
                 check_reach: bool = True) -> m.Task | None:
    """A recipe's motion step as a Task, every mistake recorded in ``diags`` (None if any)."""
    n_before = len(diags)
    builder = _TaskBuilder(Reader(diags), file, text, context)
    task = builder.build(node)
    if check_reach:
        reach(builder.arms, builder.constraints, diags)
    return task if len(diags) == n_before else None
