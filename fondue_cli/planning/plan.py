"""The Plan: what `fondue plan` computes and `fondue run` tracks.

:func:`plan_task` takes a validated Task through the stages — constraint rows, one QP per
arm group, orientation, exact upsampling, constraint reports — and returns a
:class:`Plan` holding each arm's trajectory at the knots and at the control rate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.exceptions import JointPlanError, PlanFailed, PlanInfeasible
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning import orientation as ori
from fondue_cli.planning.clearance import (
    SceneClearance,
    between_samples,
    object_clearances,
    scene_model,
    task_clearance,
)
from fondue_cli.planning.constraints import HandRow
from fondue_cli.planning.hand_clearance import WITH_LINK6, clearance_rows, hand_rotations
from fondue_cli.planning.joint_figures import JointTrajectory
from fondue_cli.planning.joint_samples import HandPath
from fondue_cli.planning.joint_sqp import JointPlanStats
from fondue_cli.planning.joints import plan_joints, roll_out
from fondue_cli.planning.position import GroupPlan, arm_groups, plan_group, timeline
from fondue_cli.planning.report import (
    ItemReport,
    approach_details,
    evaluate_blocks,
    item_report,
    keep_out_details,
    separation_details,
)
from fondue_cli.planning.samples import Timeline
from fondue_cli.planning.upsample import knot_velocity, upsample
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.panda import READY_Q
from fondue_cli.task import model as m


@dataclass(frozen=True)
class Trajectory:
    """Samples of one arm's end-effector, world frame.

    t: (n,) s. position (n, 3) m. velocity (n, 3) m/s. acceleration (n, 3) m/s^2 (the
    held control; 0 at the last sample). orientation (n, 4) [w, x, y, z].
    angular_velocity (n, 3) rad/s and angular_acceleration (n, 3) rad/s^2, world frame.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    orientation: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray


@dataclass(frozen=True)
class ArmPlan:
    """One arm's plan at the knots and at the control rate, plus the knot controls."""

    name: str
    knots: Trajectory
    samples: Trajectory
    controls: np.ndarray  # (K-1, 3): acceleration (double) or velocity (single) per interval


@dataclass(frozen=True)
class SolverReport:
    status: str
    iterations: int
    seconds: float  # QP solver time, all groups and keep-out steps
    build_seconds: float  # constraint rows and QP matrices
    form: str
    solves: int
    polished: int  # solves refined to the exact optimum of their active set
    variables: int
    equalities: int
    inequalities: int
    groups: list[list[str]]


@dataclass(frozen=True)
class Plan:
    task: m.Task
    timeline: Timeline
    arms: dict[str, ArmPlan]
    items: list[ItemReport]  # starts, goals, then constraints in the task's order
    solver: SolverReport
    cost: float  # control_weight * sum ||u_k||^2 over arms
    seconds: float  # wall time of plan_task
    orientation: dict[str, ori.ArmOrientation] | None = None  # per arm, with steps and seconds
    orientation_method: str = "sqp"
    orientation_cost: float = 0.0  # control_weight * sum ||a_k||^2 (or ||w_k||^2)
    joints: dict[str, JointTrajectory] | None = None  # per arm (None: a Cartesian plan only)
    joint_stats: JointPlanStats | None = None
    collision: CollisionReport | None = None  # the planned bodies' closest pairs

    @property
    def constraints(self) -> list[ItemReport]:
        return [r for r in self.items if r.key[0] == "constraint"]

    @property
    def satisfied(self) -> bool:
        return all(r.satisfied for r in self.items)


#: Rounds of hand-path changes: plan the hands, plan the joints, add the clearances the
#: joints could not keep to the hands' QP, again.
HAND_ROUNDS = 5


@dataclass(frozen=True)
class CollisionReport:
    """How close the planned bodies come (every checked pair, every control sample).

    ``min_distance`` (m) of ``pair`` at ``t`` (s): the closest pair of the plan, ``clearance``
    (m) the clearance that pair keeps; ``between_samples`` (m) how far a distance can dip
    between two samples below the smaller of theirs
    (:func:`fondue_cli.planning.clearance.between_samples`); ``per_arm``: each arm's closest
    pair with anything but itself (the scene, the table, the other arms: distance, pair,
    t), and ``self_collision`` its two closest links of its own (capsules may touch, not
    overlap: clearance 0); ``hand_rounds`` how many times the hands' path was changed to
    keep clear; ``pairs`` how many pairs were checked.
    """

    min_distance: float
    pair: tuple[str, str]
    t: float
    clearance: float
    between_samples: float
    per_arm: dict[str, tuple[float, tuple[str, str], float]]
    self_collision: dict[str, tuple[float, tuple[str, str], float]]
    hand_rounds: int
    pairs: int


def plan_task(task: m.Task, form: str = "sparse", orientation: str = "sqp", *,
              joints: bool = True, starts: dict[str, np.ndarray] | None = None,
              fixed_starts: frozenset[str] | set[str] = frozenset(),
              scene: SceneClearance | None = None) -> Plan:
    """Plan every arm of ``task``; raise FondueError if it cannot be planned.

    ``form``: the position QP's form (sparse, or the thesis's condensed one);
    ``orientation``: ``sqp`` (whole-horizon, the default) or the thesis's ``mpc``;
    ``joints``: also plan each arm's joint trajectory (:mod:`.joints`), from ``starts``
    (per arm a configuration near its start pose; default READY_Q, the home posture) —
    kept exactly for the arms in ``fixed_starts`` (they are there), and the posture the
    self-motion keeps near — clear of the scene (``scene``; default: the task's objects
    and the table, :func:`fondue_cli.planning.clearance.scene_model`).

    The whole-arm plan: the hands' paths (one QP per arm group), then the joints; where
    the joints cannot keep a pair clear whatever the elbows do, the pair's distance is
    linearised in the hands' positions at its closest samples — ``d ≈ d₀ + Σ_arm gᵀ δp``,
    ``gᵀ = ∂d/∂q J⁺`` restricted to translation (the joints' least motion for a hand
    displacement at fixed orientation) — and ``d₀ + gᵀ δp ≥ c`` joins the hands' QP as a
    row of its own item (named for the two bodies), up to :data:`HAND_ROUNDS` times. An
    infeasible hands' QP then names the conflict (the clearance and the goal or via that
    forces the bodies together) like any other.
    """
    t_start = time.perf_counter()
    orientations = {name: ori.plan_orientation(task, arm, orientation) for name, arm in task.arms.items()}
    rotations = _hand_rotations(task, orientations)
    if joints and scene is None:
        scene = SceneClearance(scene_model(task), task_clearance(task), object_clearances(task))
    hand_rows: list[HandRow] = []
    rounds = 0
    while True:
        groups, arms, cost = _hands(task, form, orientations, rotations, hand_rows)
        joint_plans, joint_stats = None, None
        if not joints:
            break
        tl = groups[0].timeline
        try:
            paths, seeds = _hand_paths(task, tl, arms, starts or {})
            if scene is not None and rounds < HAND_ROUNDS:
                # what the hands carry, against the scene and each other: the elbows cannot
                # change those distances, only the hands' path can
                new = clearance_rows(task, scene, roll_out(paths, seeds, fixed_start=set(fixed_starts)),
                                     {n: ap.samples.position for n, ap in arms.items()}, hand_rotations(arms))
                if new:
                    hand_rows += new
                    rounds += 1
                    continue
            joint_plans, joint_stats = plan_joints(paths, seeds, fixed_start=set(fixed_starts), posture=seeds,
                                                   clearance=scene, d_min=0.0)
            break
        except JointPlanError as err:
            if err.kind == "clearance" and err.detail.get("q") and scene is not None and rounds < HAND_ROUNDS:
                # the elbow could not clear it: what link6 and the hand carry moves with the hands' path
                new = clearance_rows(task, scene, err.detail["q"], {n: ap.samples.position for n, ap in arms.items()},
                                     hand_rotations(arms), joints=WITH_LINK6)
                if new:
                    hand_rows += new
                    rounds += 1
                    continue
            raise FondueError(joint_diagnostics(task, err, moved=_moved_for(hand_rows, task.dt)), exit_code=3) from None
    tl = groups[0].timeline
    items = _reports(task, groups, arms, orientations, rotations)
    stats = [g.stats for g in groups]
    status = next((s.status for s in stats if s.status != "solved"), "solved")
    solver = SolverReport(
        status=status,
        iterations=sum(s.iterations for s in stats),
        seconds=sum(s.seconds for s in stats),
        build_seconds=sum(s.build_seconds for s in stats),
        form=form,
        solves=sum(s.solves for s in stats),
        polished=sum(s.polished for s in stats),
        variables=sum(s.variables for s in stats),
        equalities=sum(s.equalities for s in stats),
        inequalities=sum(s.inequalities for s in stats),
        groups=[g.arms for g in groups],
    )
    o_cost = 0.0
    for o in orientations.values():
        ctrl = o.a if o.order == 2 else o.w
        o_cost += task.control_weight * float(np.sum(ctrl * ctrl))
    collision = None
    if joint_plans is not None and scene is not None:
        collision = collision_report(scene, joint_plans, tl.dt, rounds)
    return Plan(task, tl, arms, items, solver, cost, time.perf_counter() - t_start,
                orientations, orientation, o_cost, joint_plans, joint_stats, collision)


def _hands(task: m.Task, form: str, orientations, rotations, hand_rows: list[HandRow]
           ) -> tuple[list[GroupPlan], dict[str, ArmPlan], float]:
    """The hands' paths: one position QP per arm group, with the hand rows so far."""
    groups: list[GroupPlan] = []
    for group in arm_groups(task, [r.arms for r in hand_rows if len(r.arms) > 1]):
        try:
            groups.append(plan_group(task, group, form, rotations, hand_rows))
        except PlanInfeasible as err:
            raise FondueError(infeasible_diagnostics(task, err), exit_code=3) from None
        except PlanFailed as err:
            raise FondueError(
                [Diagnostic(f"the QP solver (Clarabel) stopped with status '{err.status}' for "
                            f"arm{'s' if len(err.arms) > 1 else ''} {', '.join(err.arms)}", None,
                            "this is a numerical failure, not an infeasibility: try a larger "
                            "planner.knot_dt or report the task file", task.file)],
                exit_code=3) from None
    tl = groups[0].timeline
    t_knots = np.arange(tl.K) * tl.knot_dt
    t_samples = np.arange(tl.N) * tl.dt
    arms: dict[str, ArmPlan] = {}
    cost = 0.0
    for g in groups:
        for i, name in enumerate(g.arms):
            x, u = g.x[i], g.u[i]
            q_k, w_k, dw_k = orientations[name].knots
            q_s, w_s, dw_s = orientations[name].samples(tl)
            acc_k = np.zeros((tl.K, 3))
            if tl.order == 2:
                acc_k[:-1] = u
            knots = Trajectory(t_knots, x[:, :3].copy(), knot_velocity(tl, x, u), acc_k, q_k, w_k, dw_k)
            p, v, a = upsample(tl, x, u)
            samples = Trajectory(t_samples, p, v, a, q_s, w_s, dw_s)
            arms[name] = ArmPlan(name, knots, samples, u)
            cost += task.control_weight * float(np.sum(u * u))
    return groups, {name: arms[name] for name in task.arms}, cost  # the task's order


def collision_report(scene: SceneClearance, joints: dict[str, JointTrajectory], dt: float,
                     rounds: int) -> CollisionReport:
    """The closest pairs of the planned joints at every sample (:class:`CollisionReport`)."""
    q = {name: jt.q for name, jt in joints.items()}
    sw = scene.sweep(q)
    pairs = scene.model.pairs
    if not len(pairs):
        return CollisionReport(float("inf"), ("", ""), 0.0, scene.clearance, 0.0, {}, {}, rounds, 0)

    def closest(cols: list[int]) -> tuple[float, tuple[str, str], float]:
        sub = sw.distances[:, cols]
        s, c = np.unravel_index(int(np.argmin(sub)), sub.shape)
        p = pairs[cols[c]]
        return float(sub[s, c]), (p.a, p.b), float(s * dt)

    per_arm, own = {}, {}
    for arm in joints:
        tag = f"arm '{arm}'"
        mine = [k for k, p in enumerate(pairs) if p.a.startswith(tag) or p.b.startswith(tag)
                or p.a.endswith(f"({tag})") or p.b.endswith(f"({tag})")]
        self_pairs = [k for k in mine if pairs[k].a.startswith(tag) and pairs[k].b.startswith(tag)]
        others = [k for k in mine if k not in self_pairs]
        if others:
            per_arm[arm] = closest(others)
        if self_pairs:
            own[arm] = closest(self_pairs)
    bound = between_samples(scene.model, q, dt)
    return CollisionReport(float(sw.minimum), (sw.pair.a, sw.pair.b), float(sw.sample * dt),
                           scene.clearance_of((sw.pair.a, sw.pair.b)), bound, per_arm, own, rounds, len(pairs))


def _hand_paths(task: m.Task, tl: Timeline, arms: dict[str, ArmPlan], starts: dict[str, np.ndarray]
                ) -> tuple[dict[str, tuple[PandaModel, HandPath]], dict[str, np.ndarray]]:
    """The joint stage's inputs: each arm's model and planned hand path, and its seed."""
    paths, seeds = {}, {}
    for name, ap in arms.items():
        arm = task.arms[name]
        model = PandaModel(base=(arm.base_position, quat.to_matrix(arm.base_orientation)), robot=arm.robot)
        s = ap.samples
        paths[name] = (model, HandPath(tl.dt, tl.D, s.position, quat.to_matrix(s.orientation),
                                       s.velocity, s.angular_velocity, tl.order))
        seeds[name] = np.asarray(starts.get(name, READY_Q), float)
    return paths, seeds


def _moved_for(rows: list[HandRow], dt: float) -> list[str]:
    """The clearances the hands' path was moved for (their items' labels, which name the two
    bodies), each with the span of time of its rows."""
    spans: dict[str, list[float]] = {}
    for row in rows:
        t = row.s * dt
        lo_hi = spans.setdefault(row.item.label, [t, t])
        lo_hi[0], lo_hi[1] = min(lo_hi[0], t), max(lo_hi[1], t)
    return [f"{label}, {lo:.2f}-{hi:.2f} s" for label, (lo, hi) in spans.items()]


def joint_diagnostics(task: m.Task, err: JointPlanError, then: JointPlanError | None = None,
                      moved: list[str] | None = None) -> list[Diagnostic]:
    """Why the arm cannot follow the planned path, at the task item nearest in time (the
    goal, a via, an approach ... that puts the hand where the arm cannot follow); ``then``:
    what went wrong with the hands' path moved away from it, when that is something else;
    ``moved``: the clearances (the two bodies) the hands' path had been moved for, which is
    then what brought the path there."""
    near = _nearest_item(task, err.arm, err.t)
    hint = _JOINT_HINTS.get(err.kind)
    if then is not None and then is not err:
        hint = (f"moving the hands' path to keep clear was tried: then {then.message}"
                + (f"; {hint}" if hint else ""))
    message = err.message
    if moved:
        message += f", on the hands' path moved to keep {'; '.join(moved)}"
        hint = ("the bodies named cannot pass each other on the way asked: move the object, the "
                "targets or the base, or give the pair a smaller clearance"
                + (f"; {_JOINT_HINTS[err.kind]}" if err.kind in _JOINT_HINTS and err.kind != "clearance" else ""))
    out = [Diagnostic(message, None, hint, task.file)]
    if near is not None:
        label, mark = near
        out.append(Diagnostic(f"nearest target in time: {label}", mark, None, task.file))
    return out


_JOINT_HINTS = {
    "clearance": "move the object or the targets apart, or give the pair a smaller clearance "
                 "(planner.clearance, or the object's own clearance:)",
    "unreachable": "move the targets closer to the arm's base, or the base closer",
    "limits": "change the orientation asked of the hand there, or move the target",
    "speed": "make the task's duration longer",
    "acceleration": "make the task's duration longer",
    "jerk": "make the task's duration longer",
    "singular": "move the targets away from the arm's base axis and from full stretch",
}


def _nearest_item(task: m.Task, arm: str, t: float) -> tuple[str, m.Mark | None] | None:
    """The start, goal or timed constraint of ``arm`` nearest in time to ``t``."""
    a = task.arms.get(arm)
    if a is None:
        return None
    candidates: list[tuple[float, str, m.Mark | None]] = []
    if a.start is not None:
        candidates.append((0.0, f"the start of arm '{arm}'", a.start.mark))
    candidates.append((task.duration, f"the goal of arm '{arm}'", a.goal.mark))
    for c in task.constraints:
        if arm not in c.arms:
            continue
        ct = getattr(c, "t", None)
        w = getattr(c, "window", None)
        if w is not None:
            ct = min(max(t, w.t0), w.t1)
        if ct is not None:
            candidates.append((float(ct), c.describe(), c.mark))
    _, label, mark = min(candidates, key=lambda x: abs(x[0] - t))
    return label, mark


def _hand_rotations(task: m.Task, orientations: dict[str, ori.ArmOrientation]) -> dict[str, np.ndarray]:
    """R_s (N, 3, 3) at the control samples of the arms that a keep_out on a hand point
    needs (the orientation is planned first: it does not depend on the position)."""
    need = {c.arm for c in task.constraints if isinstance(c, m.KeepOut) and c.on_hand}
    if not need:
        return {}
    tl = timeline(task)
    return {name: quat.to_matrix(orientations[name].samples(tl)[0]) for name in need}


def _reports(task: m.Task, groups: list[GroupPlan], arms: dict[str, ArmPlan],
             orientations: dict[str, ori.ArmOrientation],
             rotations: dict[str, np.ndarray] | None = None) -> list[ItemReport]:
    by_key: dict[tuple, ItemReport] = {}
    for g in groups:
        for item, e in evaluate_blocks(g.blocks, g.z).items():
            c = item.constraint
            extra = None
            if isinstance(c, m.KeepOut):
                s = arms[c.arm].samples
                extra = keep_out_details(c, s.t, s.position, g.keep_out_steps, (rotations or {}).get(c.arm))
            elif isinstance(c, m.Separation):
                sa, sb = arms[c.arm_a].samples, arms[c.arm_b].samples
                extra = separation_details(c, sa.t, sa.position, sb.position, g.keep_out_steps)
            elif isinstance(c, m.Approach):
                s = arms[c.arm].samples
                extra = approach_details(c, task.arms[c.arm].goal.position, s.t, s.position)
            if item.key[0] in ("start", "goal"):
                extra = _boundary_orientation(task, item.key, orientations[item.key[1]])
            by_key[item.key] = item_report(item, e, task, extra)
    for c in task.constraints:
        if isinstance(c, m.OrientationVia):
            err = ori.via_error(orientations[c.arm].q, c.k, c.orientation)
            by_key[("constraint", c.index)] = ItemReport(
                key=("constraint", c.index), label=c.describe(), type=c.type, arms=(c.arm,), t=c.t,
                window=None, residual=err, satisfied=err <= ORIENTATION_TOLERANCE,
                line=c.mark.line if c.mark else None,
                details={"name": c.name} if c.name else {})
    order = [("start", a) for a in task.arms] + [("goal", a) for a in task.arms] + \
        [("constraint", c.index) for c in task.constraints]
    return [by_key[k] for k in order if k in by_key]


ORIENTATION_TOLERANCE = 1e-6  # rad: an orientation target holds within this


def _boundary_orientation(task: m.Task, key: tuple, o: ori.ArmOrientation) -> dict:
    """Orientation errors (rad) of a start or goal, folded into its residual."""
    kind, name = key
    arm = task.arms[name]
    if kind == "start":
        q_target, k = arm.planned_start.orientation, 0
    else:
        q_target = arm.goal.orientation if arm.goal.orientation is not None else arm.planned_start.orientation
        k = task.K - 1
    assert q_target is not None  # a start has an orientation (the given one, or home's)
    return {"orientation_error_rad": ori.via_error(o.q, k, q_target)}


def infeasible_diagnostics(task: m.Task, err: PlanInfeasible) -> list[Diagnostic]:
    """The solver's verdict and the minimal conflicting set, each item at its YAML line."""
    arms = ", ".join(f"'{a}'" for a in err.arms)
    n = len(err.conflict)
    out = [Diagnostic(
        f"no plan of arm{'s' if len(err.arms) > 1 else ''} {arms} satisfies every constraint "
        + ("(Clarabel: infeasible)" if err.status == "infeasible" else
           f"(Clarabel stopped with '{err.status}'; a feasibility check proves no plan exists)")
        + f"; these {n} conflict — drop or change any one of them "
        "and the rest can be met:", None,
        "the set is minimal: each one listed below is needed for the conflict"
        + (f"; the closest plan misses them by {err.miss:.3g} in total (m, m/s)"
           if np.isfinite(err.miss) else ""), task.file)]
    for item in err.conflict:
        out.append(Diagnostic(f"conflicts: {item.label}", item.mark, None, task.file))
    return out
