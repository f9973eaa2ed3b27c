"""Every example task in tasks/ runs in the simulator with every controller; pushes are
rejected; each stop (saturation, tracking error, collision) triggers and holds the arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fondue_cli.backends.sim import WATCH_REACH, ArmSpec, SimBackend
from fondue_cli.errors import FondueError
from fondue_cli.logs.record import HOLD, TRACK
from fondue_cli.run.loop import run_task
from fondue_cli.run.report import build_report
from fondue_cli.task.load import load_task, load_task_text

ROOT = Path(__file__).resolve().parents[1]
MOTION_TASKS = sorted(p for p in (ROOT / "tasks").glob("*.yaml")
                      if "recipe" not in (yaml.safe_load(p.read_text()) or {}))

# Example tasks the simulated Pandas cannot carry out as written: the run must then stop
# safely, for this reason, and hold the arms. (None today: every example is feasible.)
INFEASIBLE: dict[str, set[str]] = {}
IK_INFEASIBLE: dict[str, set[str]] = {}  # ik-only failures (none today)


def run(task, controller=None, model_error=0.0, **kw):
    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    with SimBackend(specs, dt=task.dt, objects=task.objects.values(), model_error=model_error) as sim:
        result = run_task(task, sim, controller, model_error=model_error, **kw)
    return result, build_report(result)


def held_still(result) -> bool:
    for rec in result.record.arms.values():
        a = rec.arrays()
        hold = a["phase"] == HOLD
        if hold.sum() < 100:
            return False
        dq_end = np.abs(a["dq"][hold][-20:]).max()
        dq_moved = np.abs(a["q"][hold][-1] - a["q"][hold][-50]).max()
        if dq_end > 1e-3 or dq_moved > 1e-4:
            return False
    return True


@pytest.fixture(scope="module", params=["ik", "osc", "mpc"])
def example_runs(request):
    out = {}
    for path in MOTION_TASKS:
        task = load_task(str(path))
        out[task.name] = run(task, request.param)
    return request.param, out


def test_every_example_task_runs_with_every_controller(example_runs):
    controller, runs = example_runs
    assert len(runs) >= 7
    for name, (result, report) in runs.items():
        expected = INFEASIBLE.get(name) or (IK_INFEASIBLE.get(name) if controller == "ik" else None)
        if expected:
            assert result.stopped and result.stop_kind in expected, (name, controller, report["reason"])
            assert held_still(result), (name, controller)
            continue
        assert report["ok"], (name, controller, report["reason"])
        for arm, a in report["arms"].items():
            # the targets with the exact model: 10 µm, 5e-5 rad
            assert a["position_error_m"]["max"] < 10e-6, (name, controller, arm, a)
            assert a["orientation_error_rad"]["max"] < 5e-5, (name, controller, arm, a)
            assert a["peak_torque_fraction"] <= 1.0 and a["peak_joint_velocity_fraction"] < 0.95
        rec = next(iter(result.record.arms.values()))
        assert (rec.arrays()["phase"] == TRACK).sum() == result.plan.arms[arm].samples.t.size
        # the simulator's closest points (meshes) never below the planned clearance (capsules,
        # which contain them) minus the stated bound between samples and 1 mm of tracking
        # (absent: nothing came within the watch's reach, WATCH_REACH; docs/run-report.md)
        c = report["clearance"]
        seen = c.get("simulated_min_m", WATCH_REACH)
        assert seen >= min(c["planned_min_m"], 0.02) - c["between_samples_m"] - 1e-3, (name, c)
    # vase: joints 1 and 3 line up as joint 2 crosses 0; ik's posture no longer drives them
    # to their velocity limit (it did, with the M-weighted nullspace: 655 µm)
    vase = runs["vase"][1]["arms"]["right"]
    assert vase["peak_joint_velocity_fraction"] < 0.7, vase
    assert vase["position_error_m"]["max"] < (0.1e-6 if controller == "ik" else 3e-6), vase


TWO_ARMS_APART = (ROOT / "tasks" / "two-arms-meet.yaml").read_text().replace(
    "offset: [0.0, 0.10, 0.0]", "offset: [0.0, 0.30, 0.0]")


@pytest.mark.parametrize("controller", ["osc", "ik"])
def test_two_arms_track_together_when_their_hands_do_not_collide(controller):
    task = load_task_text(TWO_ARMS_APART, "two-arms-apart.yaml")
    result, report = run(task, controller)
    assert report["ok"], report["reason"]
    assert set(report["arms"]) == {"left", "right"}
    for a in report["arms"].values():
        assert a["position_error_m"]["max"] < 10e-6


SHORT = """fondue: 1
name: short
duration: {duration}
planner: {{knot_dt: 0.01}}
arms:
  right:
    start: home
    goal: {{position: {goal}}}
{extra}"""


def short_task(duration=1.5, goal="[0.45, 0.15, 0.35]", extra=""):
    return load_task_text(SHORT.format(duration=duration, goal=goal, extra=extra), "short.yaml")


POINT_DOWN = (ROOT / "tasks" / "orientation-point-down.yaml").read_text()


@pytest.mark.parametrize("controller", ["osc", "mpc", "ik"])
def test_model_error_keeps_tracking_within_a_millimetre(controller):
    """--model-error 0.1 on the example that was worst without integral action (osc: 1.2 mm,
    1.8e-2 rad): every controller stays well below 1 mm, and the integral is what does it."""
    task = load_task_text(POINT_DOWN, "orientation-point-down.yaml")
    result, report = run(task, controller, model_error=0.1)
    assert report["ok"], report["reason"]
    a = report["arms"]["right"]
    pe, oe = a["position_error_m"]["max"], a["orientation_error_rad"]["max"]
    assert 1e-6 < pe < 0.5e-3, a  # clearly worse than the exact model, well below 1 mm
    assert oe < 1e-2, a
    if controller == "osc":
        text = POINT_DOWN.replace("tracking:", "tracking:\n  integral: 0") if "tracking:" in POINT_DOWN \
            else POINT_DOWN + "tracking: {integral: 0}\n"
        _, without = run(load_task_text(text, "no-integral.yaml"), controller, model_error=0.1)
        b = without["arms"]["right"]
        assert b["position_error_m"]["max"] > 2.5 * pe and b["position_error_m"]["median"] > 5 * \
            a["position_error_m"]["median"], (a, b)
        assert b["orientation_error_rad"]["max"] > 2.0 * oe, (a, b)


@pytest.mark.parametrize("controller", ["osc", "mpc", "ik"])
def test_a_push_is_rejected_and_the_arm_returns_to_the_plan(controller):
    task = short_task(duration=2.0)
    t_push = {}

    def on_cycle(k, backend):
        if k == 500:
            t_push["t"] = backend.time
            backend.push(0, np.array([0.0, 15.0, -10.0]), backend.time, 0.2)

    result, report = run(task, controller, on_cycle=on_cycle)
    assert report["ok"], report["reason"]
    a = result.record.arms["right"].arrays()
    track = a["phase"] == TRACK
    t, err = a["t"][track], a["position_error"][track]
    during = (t > t_push["t"]) & (t < t_push["t"] + 0.2)
    # the push moved the arm (ik, the stiffest, by 0.18 mm; osc by 3.5 mm), far beyond the
    # tracking error before it
    assert err[during].max() > 1e-4 and err[during].max() > 1e4 * err[t < t_push["t"]].max()
    assert err[-1] < 1e-7  # and it came back to the plan
    assert err[t > t_push["t"] + 0.8].max() < 1e-4 * err[during].max()


def test_saturation_stop_triggers_and_holds_the_arm():
    task = short_task(duration=0.3, goal="[0.45, 0.30, 0.25]",
                      extra="tracking: {max_position_error: 0.5, max_orientation_error: 3.0}")
    # the whole-arm plan refuses this motion (too fast for the joints); the guard is the safety
    # net for what a plan cannot foresee, so it is tested on the Cartesian plan alone
    result, report = run(task, "osc", whole_arm=False)
    assert result.stopped and result.stop_kind in {"saturation", "joint_velocity_limit"}, report["reason"]
    assert not report["ok"] and report["reason"]
    assert held_still(result)
    assert result.record.arms["right"].n > 0


def test_tracking_error_stop_triggers_and_holds_the_arm():
    task = short_task(duration=2.0, extra="tracking: {max_position_error: 0.001}")

    def on_cycle(k, backend):
        if k == 300:
            backend.push(0, np.array([60.0, 0.0, 0.0]), backend.time, 0.2)

    result, report = run(task, "osc", on_cycle=on_cycle)
    assert result.stop_kind == "position_error", report["reason"]
    assert "max_position_error" in report["reason"]
    assert held_still(result)


def test_collision_stop_triggers_and_holds_the_arm():
    extra = "objects:\n  block: {position: [0.40, 0.08, 0.40], shape: {box: {size: [0.06, 0.06, 0.06]}}}\n"
    text = SHORT.format(duration=1.5, goal="[0.45, 0.15, 0.35]", extra="").replace(
        "planner:", extra + "planner:")
    task = load_task_text(text, "blocked.yaml")
    # the whole-arm plan refuses this task, naming the block (its goal is beside it) ...
    with pytest.raises(FondueError, match="object 'block'"):
        run(task, "osc")
    # ... the simulator's collision stop is the safety net for what a plan cannot foresee
    result, report = run(task, "osc", whole_arm=False)
    assert result.stop_kind == "collision", report["reason"]
    assert "block" in report["reason"]
    assert held_still(result)
    # the record is kept up to the stop and through the hold
    phases = set(result.record.arms["right"].arrays()["phase"].tolist())
    assert {TRACK, HOLD} <= phases
