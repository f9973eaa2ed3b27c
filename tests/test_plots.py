"""The figures' panels: the data drawn are the plan's (clearance, joints, jerk), and quantities
constant to round-off are drawn as constant. The figures are inspected through their Axes."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.robot.panda import Q_MAX, Q_MIN

from test_log_helpers import ROOT


@pytest.fixture(scope="module")
def vase():
    from fondue_cli.output.plot import plan_figure
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.task.load import load_task

    plan = plan_task(load_task(ROOT / "tasks" / "vase.yaml"))
    fig = plan_figure(plan)
    yield plan, fig, {ax.get_label(): ax for ax in fig.axes}
    import matplotlib.pyplot as plt

    plt.close(fig)


def _line(ax, label_start: str):
    lines = [ln for ln in ax.get_lines() if str(ln.get_label()).startswith(label_start)]
    assert len(lines) == 1, [ln.get_label() for ln in ax.get_lines()]
    return np.asarray(lines[0].get_xdata(), float), np.asarray(lines[0].get_ydata(), float)


def test_the_panels_are_there(vase):
    from fondue_cli.output.plot import PANELS

    _, _, axes = vase
    assert set(PANELS) | {"path"} <= set(axes)


def test_the_clearance_panel_draws_the_plans_distances(vase):
    """Its line is the arm's closest distance: its minimum the plan's closest pair (the plan
    file's ``collision``) at its time, and at any sample the collision model's exact distance."""
    from fondue_cli.output.plot_panels import arm_pairs
    from fondue_cli.planning.clearance import scene_model

    plan, _, axes = vase
    t, d = _line(axes["clearance"], "right: closest")
    want, pair, t_min = plan.collision.per_arm["right"]
    assert d.min() == pytest.approx(want, abs=1e-12)
    assert t[np.argmin(d)] == pytest.approx(t_min, abs=1e-9)
    model = scene_model(plan.task)
    cols = arm_pairs(model.pairs, "right")
    q = plan.joints["right"].q
    cap = float(np.max(d))
    for s in (0, 700, 1500, 2000, 2600, len(q) - 1):
        exact = float(model.distances({"right": q[s]})[cols].min())
        assert d[s] == pytest.approx(min(exact, cap), abs=1e-9), s
    _, c = _line(axes["clearance"], "right: its clearance")
    assert np.all(c == 0.02)  # the default clearance: vase.yaml sets none


def test_the_joints_panel_draws_q_against_the_limits(vase):
    plan, _, axes = vase
    ax = axes["joints"]
    q = plan.joints["right"].q
    arm_lines = [ln for ln in ax.get_lines() if len(ln.get_ydata()) == len(q)]
    assert len(arm_lines) == 7
    for j, ln in enumerate(arm_lines):
        assert np.allclose(ln.get_ydata(), (q[:, j] - Q_MIN[j]) / (Q_MAX[j] - Q_MIN[j]), atol=1e-15)
    limits = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines()
                    if len(ln.get_ydata()) == 2 and ln.get_ydata()[0] == ln.get_ydata()[1])  # not the via's axvline
    assert limits == [0.0, 1.0]


def test_the_jerk_panel_is_the_finite_difference_zero_between_knots(vase):
    plan, _, axes = vase
    s = plan.arms["right"].samples
    dt, D = plan.timeline.dt, plan.timeline.D
    for c, axis in enumerate("xyz"):
        t, j = _line(axes["jerk"], f"right {axis}")
        assert np.allclose(j, (s.acceleration[1:, c] - s.acceleration[:-1, c]) / dt, rtol=0, atol=1e-9)
        assert np.allclose(t, s.t[:-1])
        steps = np.flatnonzero(j)
        assert len(steps) > 10 and np.all((steps + 1) % D == 0)  # only where a knot's control starts


def test_a_constant_orientation_is_drawn_constant_not_on_a_1e_29_axis(vase):
    """vase.yaml keeps the gripper's orientation: its angle from the start is ~1e-29 deg of
    round-off; the panel is flat with a sensible height and no offset or ×1e-N scale."""
    from fondue_cli.geometry import quaternion as quat

    plan, fig, axes = vase
    s = plan.arms["right"].samples
    raw = np.degrees(quat.angle_between(np.broadcast_to(s.orientation[0], s.orientation.shape), s.orientation))
    assert 0.0 < np.ptp(raw) < 1e-20  # round-off there was
    ax = axes["rotation"]
    _, angle = _line(ax, "right angle from start")
    assert np.ptp(angle) == 0.0
    lo, hi = ax.get_ylim()
    assert hi - lo >= 1.0  # degrees, not 1e-29
    fig.canvas.draw()
    assert ax.yaxis.get_offset_text().get_text() == ""
    for name in ("position", "velocity"):  # these move: left as they are
        assert axes[name].get_ylim()[1] - axes[name].get_ylim()[0] > 0.1


def test_settle_constant_flattens_round_off_and_leaves_motion_alone():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fondue_cli.output.plot_panels import settle_constant

    fig, (a, b) = plt.subplots(2)
    t = np.linspace(0.0, 1.0, 200)
    a.plot(t, 0.3 + 1e-16 * np.sin(40 * t))
    a.plot(t, 1e-29 * np.cos(40 * t))
    b.plot(t, 0.3 + 1e-16 * np.sin(40 * t))
    b.plot(t, 1e-6 * np.cos(40 * t))  # a micrometre is motion
    assert settle_constant(a, 1e-9, 0.01)
    assert not settle_constant(b, 1e-9, 0.01)
    lo, hi = a.get_ylim()
    assert lo < 0.0 < 0.3 < hi and hi - lo > 0.3
    assert np.ptp(b.get_lines()[1].get_ydata()) == pytest.approx(2e-6, rel=1e-3)
    fig.canvas.draw()
    assert a.yaxis.get_offset_text().get_text() == ""
    plt.close(fig)


@pytest.fixture(scope="module")
def vase_run():
    from fondue_cli.logs.plot import data_from_record, run_clearance, run_figure
    from fondue_cli.run.session import run_in_sim
    from fondue_cli.task.load import load_task

    done = run_in_sim(load_task(ROOT / "tasks" / "vase.yaml"))
    r = done.result
    cl = run_clearance(r.record, r.plan, r.clearance_seen)
    fig = run_figure(data_from_record(r.record, r.plan), cl)
    yield r, cl, {ax.get_label(): ax for ax in fig.axes}
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_runs_clearance_panel_is_the_plans_on_the_runs_clock_with_the_simulators(vase_run):
    from fondue_cli.logs.record import TRACK

    r, cl, axes = vase_run
    assert r.ok
    a = r.record.arms["right"].arrays()
    first = np.flatnonzero(a["phase"] == TRACK)[0]
    assert a["k"][first] == 0 and cl.t_offset == a["t"][first] > 0.5  # after the approach and settle
    t, d = _line(axes["clearance"], "right: closest")
    want, _, t_min = r.plan.collision.per_arm["right"]
    assert d.min() == pytest.approx(want, abs=1e-12)
    assert t[np.argmin(d)] == pytest.approx(cl.t_offset + t_min, abs=1e-9)
    seen = [c for c in axes["clearance"].collections if str(c.get_label()).startswith("simulator's closest")]
    assert len(seen) == 1 and r.clearance_seen is not None
    assert list(seen[0].get_offsets()[0]) == pytest.approx([r.clearance_seen[3], r.clearance_seen[0]])


def test_a_runs_joints_panel_draws_the_measured_q_against_the_limits(vase_run):
    r, _, axes = vase_run
    a = r.record.arms["right"].arrays()
    lines = [ln for ln in axes["joints"].get_lines() if len(ln.get_ydata()) == len(a["t"])]
    assert len(lines) == 7
    for j, ln in enumerate(lines):
        assert np.allclose(ln.get_xdata(), a["t"])
        assert np.allclose(ln.get_ydata(), (a["q"][:, j] - Q_MIN[j]) / (Q_MAX[j] - Q_MIN[j]), atol=1e-15)


def test_a_logs_figure_says_it_has_no_clearance(tmp_path):
    from fondue_cli.logs.load import load_log
    from fondue_cli.logs.plot import run_figure

    from test_log_helpers import write_run

    fig = run_figure(load_log(write_run(tmp_path / "run.mcap"), pose_every=10))
    axes = {ax.get_label(): ax for ax in fig.axes}
    assert any("no clearance in a log" in t.get_text() for t in axes["clearance"].texts)
    assert len([ln for ln in axes["joints"].get_lines() if len(ln.get_ydata()) > 2]) == 14  # 2 arms x 7 joints
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_recipes_figure_marks_each_motions_clearance_and_draws_its_joints(vase_run):
    """The recipe's figure from a real simulated motion as its step (a recipe's motions are
    runs like this one): the planned closest pair and the simulator's on the kitchen's clock."""
    from fondue_cli.recipe.plot import recipe_figure
    from fondue_cli.recipe.runner import RecipeResult, StepResult

    r, cl, _ = vase_run
    steps = [StepResult("0", "wait", "wait", True, 1.0), StepResult("1", "move", "move", True, r.duration_s, run=r)]
    result = RecipeResult(recipe=None, steps=steps, temperatures=[(0.0, 20.0), (5.0, 21.0)])  # type: ignore[arg-type]
    fig = recipe_figure(result, {"task": "vase", "ok": True, "steps": [{}, {}], "duration_s": 6.0})
    axes = {ax.get_label(): ax for ax in fig.axes}
    planned = [c for c in axes["clearance"].collections if c.get_label() == "planned: right"]
    want, _, t_min = r.plan.collision.per_arm["right"]
    assert len(planned) == 1
    assert list(planned[0].get_offsets()[0]) == pytest.approx([cl.t_offset + t_min, want], abs=1e-12)
    dashes = [c for c in axes["clearance"].collections if c.get_paths() and c.get_offsets()[0][1] == 0.02]
    assert len(dashes) == 1 and dashes[0].get_offsets()[0][0] == pytest.approx(cl.t_offset + t_min)  # the default
    crosses = [c for c in axes["clearance"].collections if c.get_label() == "simulator"]
    assert list(crosses[0].get_offsets()[0]) == pytest.approx([r.clearance_seen[3], r.clearance_seen[0]])
    a = r.record.arms["right"].arrays()
    lines = [ln for ln in axes["joints"].get_lines() if len(ln.get_ydata()) == len(a["t"])]
    assert len(lines) == 7
    assert np.allclose(lines[3].get_ydata(), (a["q"][:, 3] - Q_MIN[3]) / (Q_MAX[3] - Q_MIN[3]), atol=1e-15)
    import matplotlib.pyplot as plt

    plt.close(fig)
