"""The position planner: exact constraints, exact upsampling, sparse = condensed, conflicts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fondue_cli.planning.plan import plan_task
from fondue_cli.task import model as m
from fondue_cli.task.load import load_task, load_task_text
from fondue_cli.task.recipe import is_recipe

ROOT = Path(__file__).resolve().parents[1]
TASKS = sorted(p for p in (ROOT / "tasks").glob("*.yaml") if not is_recipe(p))


@pytest.fixture(scope="module")
def plans():
    return {p.stem: plan_task(load_task(p)) for p in TASKS}


@pytest.mark.parametrize("name", [p.stem for p in TASKS])
def test_every_example_meets_every_constraint(plans, name):
    """Equality residuals <= 1e-6 and inequality violations <= 1e-6, start and goal included."""
    plan = plans[name]
    assert plan.solver.status == "solved"
    for r in plan.items:
        assert r.residual <= 1e-6, (r.label, r.residual)
        assert r.satisfied


@pytest.mark.parametrize("name", [p.stem for p in TASKS])
def test_upsampling_is_exact(plans, name):
    """The dt samples obey the integrator with step dt exactly and pass through every knot."""
    plan = plans[name]
    tl = plan.timeline
    for ap in plan.arms.values():
        s, k = ap.samples, ap.knots
        assert len(s.t) == tl.N and len(k.t) == tl.K
        np.testing.assert_array_equal(s.position[:: tl.D], k.position)  # the knots themselves
        np.testing.assert_array_equal(s.velocity[:: tl.D], k.velocity)
        dt = plan.task.dt
        p, v, a = s.position, s.velocity, s.acceleration
        # p_{s+1} = p_s + dt v_s + dt^2/2 a_s,  v_{s+1} = v_s + dt a_s  (double integrator)
        np.testing.assert_allclose(p[1:], p[:-1] + dt * v[:-1] + 0.5 * dt * dt * a[:-1], atol=1e-12, rtol=0)
        np.testing.assert_allclose(v[1:], v[:-1] + dt * a[:-1], atol=1e-12, rtol=0)
        # the executed motion at rest at both ends
        np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)


def test_halfspace_holds_at_every_sample_not_only_knots(plans):
    plan = plans["via-table"]
    z = plan.arms["right"].samples.position[:, 2]
    assert z.min() >= 0.07 - 1e-9
    # and the table is touched: the constraint is active, so the guarantee matters
    assert z.min() <= 0.07 + 1e-6
    (hs,) = [r for r in plan.constraints if r.type == "halfspace"]
    assert hs.margin is not None and hs.margin > -1e-9


def test_knot_only_rows_would_cut_the_corner():
    """With the same task planned with knots only (dt = knot_dt) the executed 1 kHz motion
    would dip below the table between knots; fondue's sample rows prevent that."""
    text = (ROOT / "tasks" / "via-table.yaml").read_text()
    coarse = plan_task(load_task_text(text.replace("knot_dt: 0.02", "knot_dt: 0.02\n  # coarse")
                                      .replace("duration: 3.0", "duration: 3.0\ndt: 0.02"), "coarse.yaml"))
    p, v, u = (coarse.arms["right"].knots.position, coarse.arms["right"].knots.velocity,
               coarse.arms["right"].controls)
    tau = np.linspace(0, 0.02, 21)[1:-1]
    between = p[:-1, None, 2] + tau[None] * v[:-1, None, 2] + 0.5 * tau[None] ** 2 * u[:, None, 2]
    assert between.min() < 0.07 - 1e-6  # a knot-only plan executes below the bound (by ~5 µm)


def test_approach_keeps_the_last_stretch_on_the_axis_line(plans):
    plan = plans["insert-peg"]
    task = plan.task
    (c,) = [c for c in task.constraints if isinstance(c, m.Approach)]
    goal = task.arms["right"].goal.position
    for traj, tol in ((plan.arms["right"].knots, 1e-9), (plan.arms["right"].samples, 1e-9)):
        sel = traj.t >= c.t - 1e-12
        d = traj.position[sel] - goal
        off = np.linalg.norm(d - np.outer(d @ c.axis, c.axis), axis=1)
        assert off.max() <= tol
        # and it arrives along +axis from the approach point: distance to the goal shrinks
        along = d @ c.axis
        assert along[0] == pytest.approx(c.distance, abs=1e-9)
        assert np.all(np.diff(along) <= 1e-12)


def test_keep_out_ends_outside_the_sphere(plans):
    plan = plans["vase"]
    (c,) = [c for c in plan.task.constraints if isinstance(c, m.KeepOut)]
    s = plan.arms["right"].samples
    sel = (s.t >= c.window.t0) & (s.t <= c.window.t1)
    dist = np.linalg.norm(s.position[sel] - c.center, axis=1)
    assert dist.min() >= c.radius - 1e-9
    (r,) = [r for r in plan.constraints if r.type == "keep_out"]
    assert r.details["steps"] >= 1 and r.details["min_distance"] == pytest.approx(dist.min())
    # the straight route would have gone through the vase: the constraint did something
    free = plan_task(load_task_text((ROOT / "tasks" / "vase.yaml").read_text()
                                    .replace("type: keep_out",
                                             "type: halfspace\n    normal: [0, 0, 1]\n    offset: -10\n    #")
                                    .replace("center: [0.0, 0.0, 0.0]", "").replace("radius: 0.15", "")
                                    .replace("relative_to: vase\n", ""), "free.yaml"), joints=False)
    fs = free.arms["right"].samples  # the Cartesian plan (the whole arm's would avoid the vase too)
    assert np.linalg.norm(fs.position[sel] - c.center, axis=1).min() < c.radius - 0.01


def test_meet_offset_and_velocity_match(plans):
    plan = plans["two-arms-meet"]
    (c,) = [c for c in plan.task.constraints if isinstance(c, m.Meet)]
    a, b = plan.arms["left"].knots, plan.arms["right"].knots
    np.testing.assert_allclose(a.position[c.k] - b.position[c.k], c.offset, atol=1e-9)
    np.testing.assert_allclose(a.velocity[c.k], b.velocity[c.k], atol=1e-9)
    assert plan.solver.groups == [["left", "right"]]


def test_speed_limit_binds_and_holds(plans):
    plan = plans["speed-limit"]
    v = plan.arms["right"].samples.velocity
    assert np.abs(v).max() <= 0.10 + 1e-9
    assert np.abs(v).max() >= 0.10 - 1e-6  # active: without it the plan would be faster
    p = plan.arms["right"].samples.position
    assert p[:, 0].min() >= 0.2 - 1e-9 and p[:, 1].max() <= 0.7 + 1e-9


def test_linear_general_form(plans):
    plan = plans["linear-general"]
    k = plan.arms["right"].knots
    K = plan.timeline.K
    i75, i25 = round(0.75 * (K - 1)), round(0.25 * (K - 1))
    np.testing.assert_allclose(k.position[i75] - k.position[i25], [0.0, 0.2, 0.0], atol=1e-9)


@pytest.mark.parametrize("name", ["reach", "insert-peg", "linear-general", "two-arms-meet"])
def test_sparse_and_condensed_qp_agree(plans, name):
    sparse = plans[name]
    dense = plan_task(sparse.task, form="condensed")
    for arm in sparse.arms:
        np.testing.assert_allclose(dense.arms[arm].knots.position, sparse.arms[arm].knots.position, atol=1e-9, rtol=0)
        np.testing.assert_allclose(dense.arms[arm].knots.velocity, sparse.arms[arm].knots.velocity, atol=1e-9, rtol=0)
    assert dense.cost == pytest.approx(sparse.cost, rel=1e-9)


def test_sparse_and_condensed_qp_agree_with_inequalities():
    text = (ROOT / "tasks" / "via-table.yaml").read_text().replace("duration: 3.0", "duration: 1.0")
    task = load_task_text(text, "short.yaml")
    # the position QP's two forms (this shortened motion is too fast for the joints: Cartesian only)
    a, b = plan_task(task, joints=False), plan_task(task, form="condensed", joints=False)
    np.testing.assert_allclose(a.arms["right"].knots.position, b.arms["right"].knots.position, atol=1e-9, rtol=0)
    assert any(r.margin is not None and abs(r.margin) < 1e-9 for r in a.constraints)  # active


def test_independent_arms_plan_separately_and_equal_one_arm_plans():
    two = """
fondue: 1
duration: 2.0
arms:
  a: {base: {position: [0, 0.4, 0]}, start: home, goal: {position: [0.5, 0.5, 0.3]}}
  b: {base: {position: [0, -0.4, 0]}, start: home, goal: {position: [0.5, -0.3, 0.3]}}
constraints:
  - {type: halfspace, arm: a, normal: [0, 0, 1], offset: 0.29}
"""
    plan = plan_task(load_task_text(two, "two.yaml"))
    assert plan.solver.groups == [["a"], ["b"]]
    one = two.replace("  b: {base: {position: [0, -0.4, 0]}, start: home, goal: {position: [0.5, -0.3, 0.3]}}\n", "")
    alone = plan_task(load_task_text(one, "one.yaml"))
    np.testing.assert_array_equal(plan.arms["a"].knots.position, alone.arms["a"].knots.position)


def test_single_integrator_plans_velocities():
    text = (ROOT / "tasks" / "via-table.yaml").read_text().replace("fondue: 1", "fondue: 1\nsystem: single_integrator")
    plan = plan_task(load_task_text(text, "single.yaml"))
    s = plan.arms["right"].samples
    dt = plan.task.dt
    np.testing.assert_allclose(s.position[1:], s.position[:-1] + dt * s.velocity[:-1], atol=1e-12, rtol=0)
    assert plan.satisfied and s.position[:, 2].min() >= 0.07 - 1e-9


def test_full_resolution_plan_is_the_exact_optimum():
    """knot_dt = dt = 1 ms, K = 5001: matches the closed-form minimum-effort solution."""
    from fondue_cli.lqt.systems import integrator

    text = (ROOT / "tasks" / "reach.yaml").read_text().replace("knot_dt: 0.01", "knot_dt: 0.001") \
        .replace("duration: 2.0", "duration: 5.0")
    task = load_task_text(text, "full.yaml")
    plan = plan_task(task)
    K = task.K
    assert K == 5001
    s = integrator(2, task.knot_dt)
    arm = task.arms["right"]
    x0 = np.r_[arm.home.position, np.zeros(3)]
    xg = np.r_[arm.goal.position, np.zeros(3)]
    # x_{K-1} = A^{K-1} x0 + sum_j A^{K-2-j} B u_j; least-norm u by the 6x6 Gramian
    powers = [np.eye(6)]
    for _ in range(K - 1):
        powers.append(s.A @ powers[-1])
    M = np.hstack([powers[K - 2 - j] @ s.B for j in range(K - 1)])
    u = M.T @ np.linalg.solve(M @ M.T, xg - powers[K - 1] @ x0)
    np.testing.assert_allclose(plan.arms["right"].controls.reshape(-1), u, atol=1e-8, rtol=0)


def test_conflict_is_explained_by_a_minimal_set(run_cli, tmp_path):
    task = tmp_path / "conflict.yaml"
    task.write_text("""fondue: 1
duration: 2.0
arms:
  right: {start: home, goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - {type: via, arm: right, at: 0.4, position: [0.5, 0.1, 0.1]}
  - {type: box, arm: right, speed_max: 3.0}
  - {type: halfspace, arm: right, normal: [0, 0, 1], offset: 0.2}
  - {type: via, arm: right, at: 0.9, position: [0.5, 0.0, 0.35]}
""")
    res = run_cli("plan", str(task))
    assert res.code == 3
    conflicts = [ln for ln in res.err.splitlines() if "conflicts:" in ln]
    assert len(conflicts) == 2
    assert f"{task}:6:5: error: conflicts: constraints[0] (via at 0.800 s, line 6)" in conflicts
    assert f"{task}:8:5: error: conflicts: constraints[2] (halfspace during 0.000-2.000 s, line 8)" in conflicts


def test_conflict_of_start_goal_and_speed_limit(run_cli, tmp_path):
    """No two of them conflict; the three together do — all three are named."""
    task = tmp_path / "slow.yaml"
    task.write_text("""fondue: 1
duration: 1.0
arms:
  right: {start: home, goal: {position: [0.5, 0.4, 0.3]}}
constraints:
  - {type: box, arm: right, speed_max: 0.1}
""")
    res = run_cli("plan", str(task))
    assert res.code == 3
    conflicts = [ln for ln in res.err.splitlines() if "conflicts:" in ln]
    assert len(conflicts) == 3
    assert any("start of arm 'right' (home)" in ln for ln in conflicts)
    assert any(ln.startswith(f"{task}:4:") and "goal of arm 'right'" in ln for ln in conflicts)
    assert any(ln.startswith(f"{task}:6:") and "constraints[0] (box" in ln for ln in conflicts)


def test_a_goal_orientation_that_differs_is_planned(run_cli, tmp_path):
    task = tmp_path / "turn.yaml"
    task.write_text("""fondue: 1
duration: 2.0
arms:
  right:
    start: home
    goal: {position: [0.5, 0.0, 0.3], orientation: {rpy_deg: [90, 0, 0]}}
""")
    res = run_cli("plan", str(task))
    assert res.code == 0, res.err
    assert "rotation 90.0 deg" in res.out
    assert "goal orientation error 0.0e+00 rad" in res.out or "e-1" in res.out


def test_goal_orientation_equal_to_home_is_planned(tmp_path):
    text = """fondue: 1
duration: 2.0
arms:
  right:
    start: home
    goal: {position: [0.5, 0.0, 0.3], orientation: {rpy_deg: [180, 0, 0]}}
"""
    plan = plan_task(load_task_text(text, "same.yaml"))
    q = plan.arms["right"].samples.orientation
    np.testing.assert_allclose(np.abs(q[:, 1]), 1.0, atol=1e-12)  # Rx(180 deg): [0, 1, 0, 0]


def test_orientation_via_is_planned_and_reported():
    text = """fondue: 1
duration: 2.0
arms:
  right: {start: home, goal: {position: [0.5, 0.0, 0.3]}}
constraints:
  - {type: orientation_via, arm: right, at: 0.5, orientation: {rpy_deg: [150, 0, 0]}}
"""
    plan = plan_task(load_task_text(text, "ov.yaml"))
    (r,) = plan.constraints
    assert r.type == "orientation_via" and r.t == 1.0 and r.satisfied and r.residual < 1e-9


def test_separation_keeps_two_arms_apart():
    """Two tools whose straight paths cross keep 0.2 m apart with a separation constraint."""
    text = """fondue: 1
duration: 3.0
arms:
  a: {base: {position: [0, 0.35, 0]}, start: {position: [0.45, 0.10, 0.30]}, goal: {position: [0.45, -0.10, 0.30]}}
  b: {base: {position: [0, -0.35, 0]}, start: {position: [0.55, -0.10, 0.30]}, goal: {position: [0.55, 0.10, 0.30]}}
constraints:
  - {type: separation, arms: [a, b], distance: 0.2}
"""
    plan = plan_task(load_task_text(text, "sep.yaml"), joints=False)  # the constraint itself
    pa, pb = plan.arms["a"].samples.position, plan.arms["b"].samples.position
    assert np.linalg.norm(pa - pb, axis=1).min() >= 0.2 - 1e-9
    (r,) = plan.constraints
    assert r.type == "separation" and r.satisfied and r.details["min_distance"] >= 0.2 - 1e-9
    free = plan_task(load_task_text(text.replace("type: separation", "type: meet, at: 0.0, offset: [-0.1, 0.2, 0.0]")
                                    .replace(", distance: 0.2", ""), "free.yaml"), joints=False)
    fa, fb = free.arms["a"].samples.position, free.arms["b"].samples.position
    assert np.linalg.norm(fa - fb, axis=1).min() < 0.15  # without it the tools pass within 0.1 m


HAND_TASK = """
fondue: 1
duration: 2.0
objects:
  vase: {position: [0.4, 0.0, 0.40], shape: {cylinder: {radius: 0.03, height: 0.2}}}
arms:
  right:
    base: {position: [0, 0, 0]}
    start: {position: [0.4, -0.2, 0.3], orientation: {rpy_deg: [180, 0, 0]}}
    goal: {position: [0.4, 0.2, 0.3], orientation: {rpy_deg: [180, 0, 0]}}
constraints:
  - {type: keep_out, arm: right, around: vase, clearance: 0.05, point: wrist}
"""


def test_hand_points_are_the_model_frames():
    """`point: wrist` / `flange` are panda_link7's and panda_link8's origins in the tool frame."""
    import pinocchio as pin

    from fondue_cli.robot import panda
    from fondue_cli.robot.model import PandaModel

    model = PandaModel()
    d = model.query_data
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1])
    pin.forwardKinematics(model.model, d, q)
    pin.updateFramePlacements(model.model, d)
    tool = d.oMf[model.tool_frame_id]
    for name, frame in (("wrist", "panda_link7"), ("flange", "panda_link8")):
        X = tool.inverse() * d.oMf[model.model.getFrameId(frame)]
        assert np.allclose(X.translation, panda.HAND_POINTS[name], atol=1e-4), name


def test_keep_out_on_the_wrist_around_a_cylinder():
    """The wrist (0.21 m behind the tool, above it when the tool points down) keeps the
    clearance from the vase's axis segment at every sample, measured from the plan's own
    position and orientation; without the constraint the wrist would go through the vase."""
    from fondue_cli.geometry import quaternion as quat
    from fondue_cli.robot.panda import HAND_POINTS

    def wrist_clearance(plan):
        s = plan.arms["right"].samples
        w = s.position + quat.to_matrix(s.orientation) @ np.array(HAND_POINTS["wrist"])
        a, b = np.array([0.4, 0.0, 0.30]), np.array([0.4, 0.0, 0.50])  # the vase's axis
        u = np.clip((w - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        return np.linalg.norm(w - (a + u[:, None] * (b - a)), axis=1).min() - 0.03

    plan = plan_task(load_task_text(HAND_TASK, "hand.yaml"), joints=False)  # the constraint itself
    (r,) = plan.constraints
    assert r.satisfied and r.details["steps"] >= 1
    assert wrist_clearance(plan) >= 0.05 - 1e-6
    assert r.details["min_distance"] == pytest.approx(wrist_clearance(plan) + 0.03, abs=1e-9)
    free = plan_task(load_task_text(HAND_TASK.replace("keep_out", "halfspace").replace(
        "around: vase, clearance: 0.05, point: wrist", "normal: [0, 0, 1], offset: -1"), "free.yaml"), joints=False)
    assert wrist_clearance(free) < 0.0  # the straight route: through the vase


def test_keep_out_straight_through_the_middle():
    """A straight route through the sphere's centre: the radial normals flip within a few
    samples, which no motion under a speed bound can follow (the first convex step would be
    infeasible); the samples inside share one normal and the plan goes round (over it)."""
    text = """
fondue: 1
duration: 2.0
arms:
  right:
    base: {position: [0, 0, 0]}
    start: {position: [0.5, -0.25, 0.3]}
    goal: {position: [0.5, 0.25, 0.3]}
constraints:
  - {type: keep_out, arm: right, center: [0.5, 0.0, 0.3], radius: 0.1}
  - {type: box, arm: right, speed_max: 1.0}
"""
    plan = plan_task(load_task_text(text, "middle.yaml"))
    s = plan.arms["right"].samples
    d = np.linalg.norm(s.position - [0.5, 0.0, 0.3], axis=1)
    assert d.min() >= 0.1 - 1e-7
    assert s.position[np.argmin(np.abs(s.position[:, 1])), 2] > 0.39  # over the top
