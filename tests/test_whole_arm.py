"""Whole-arm plans, clear of the scene, the other arm and itself — found at plan time, not
by the simulator: the issue's cases, each planned and then run in PyBullet."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.errors import FondueError
from fondue_cli.planning.clearance import SceneClearance, scene_model
from fondue_cli.planning.plan import plan_task
from fondue_cli.robot.collision_shapes import Piece
from fondue_cli.run.loop import run_task
from fondue_cli.run.report import build_report
from fondue_cli.task.load import load_task_text

MEET_12 = """fondue: 1
name: meet-12cm
duration: 4.0
planner: {knot_dt: 0.01}
arms:
  left:
    base: {position: [0.0, 0.45, 0.0]}
    start: home
    goal: {position: [0.45, 0.60, 0.30]}
  right:
    base: {position: [0.0, -0.45, 0.0]}
    start: home
    goal: {position: [0.45, -0.60, 0.30]}
constraints:
  - type: meet
    arms: [left, right]
    at: 0.5
    offset: [0.0, 0.12, 0.0]
    velocity: match
"""

BLOCK = """fondue: 1
name: block
duration: 3.0
planner: {knot_dt: 0.02}
objects:
  block: {position: [0.45, 0.0, 0.30], shape: {box: {size: [0.08, 0.08, 0.08]}}}
arms:
  right:
    start: {position: [0.45, -0.30, 0.30]}
    goal: {position: [0.45, 0.30, 0.30]}
"""

# Two arms facing each other across the table swap sides at one height: their hands cross
SWAP = """fondue: 1
name: swap
duration: 6.0
planner: {knot_dt: 0.02}
arms:
  left:
    base: {position: [0.0, 0.0, 0.0]}
    start: {position: [0.45, 0.18, 0.30]}
    goal: {position: [0.45, -0.18, 0.30]}
  right:
    base: {position: [0.9, 0.0, 0.0], orientation: {rpy_deg: [0, 0, 180]}}
    start: {position: [0.45, -0.18, 0.30]}
    goal: {position: [0.45, 0.18, 0.30]}
"""

# A wall across the way with an 18 cm gap under it: the hand fits through, the wrist does not
WALL = """fondue: 1
name: low-wall
duration: 4.0
planner: {knot_dt: 0.02}
objects:
  wall: {position: [0.45, 0.0, 0.40], shape: {box: {size: [0.40, 0.04, 0.44]}}}
arms:
  right:
    start: {position: [0.45, -0.30, 0.10], orientation: {rpy_deg: [-90, -90, 0]}}
    goal: {position: [0.45, 0.25, 0.10], orientation: {rpy_deg: [-90, -90, 0]}}
"""


def _sim(task, controller="osc"):
    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    with SimBackend(specs, dt=task.dt, objects=task.objects.values()) as sim:
        result = run_task(task, sim, controller)
    return result, build_report(result)


def _clearance(plan) -> float:
    """The smallest distance of the plan's pairs with the scene or the other arm."""
    return min(d for d, _, _ in plan.collision.per_arm.values())


def test_a_meet_with_the_hands_12_cm_apart_is_refused_naming_both_hands():
    with pytest.raises(FondueError) as err:
        plan_task(load_task_text(MEET_12, "meet.yaml"))
    assert err.value.exit_code == 3
    text = "\n".join(str(d) for d in err.value.diagnostics)
    assert "meet.yaml:15:5: error: conflicts: constraints[0] (meet at 2.000 s, line 15)" in text
    assert "arm 'left' panda_hand" in text and "arm 'right' panda_hand" in text
    # without the automatic clearance (the Cartesian plan alone) it "plans", as it did before
    assert plan_task(load_task_text(MEET_12, "meet.yaml"), joints=False).satisfied


@pytest.fixture(scope="module")
def planned():
    """``planned(name)``: the task and its whole-arm plan of ``block`` or ``swap``, planned once
    for the module (the tests only read them)."""
    done: dict[str, tuple] = {}

    def get(name: str) -> tuple:
        if name not in done:
            task = load_task_text({"block": BLOCK, "swap": SWAP}[name], f"{name}.yaml")
            done[name] = task, plan_task(task)
        return done[name]

    return get


def test_an_object_in_the_straight_path_is_planned_around_and_not_touched(planned):
    task, plan = planned("block")
    straight = plan_task(task, joints=False).arms["right"].samples.position
    assert np.ptp(straight[:, 2]) < 1e-9  # the Cartesian plan goes straight through the box
    assert plan.collision.hand_rounds >= 1
    assert _clearance(plan) >= 0.02 - 1e-6
    p = plan.arms["right"].samples.position
    assert p[:, 2].max() > 0.34  # over the box (its top at 0.34 m)
    result, report = _sim(task)
    assert report["ok"], report["reason"]
    assert not any(e.kind == "collision" for e in result.record.events)
    _simulator_keeps_the_planned_clearance(report)


def test_two_arms_swapping_sides_pass_one_over_the_other_without_contact(planned):
    task, plan = planned("swap")
    assert _clearance(plan) >= 0.02 - 1e-6
    z = {arm: ap.samples.position[:, 2] for arm, ap in plan.arms.items()}
    mid = len(z["left"]) // 2
    assert abs(z["left"][mid] - z["right"][mid]) > 0.15  # one over the other where they cross
    result, report = _sim(task)
    assert report["ok"], report["reason"]
    _simulator_keeps_the_planned_clearance(report)


def _simulator_keeps_the_planned_clearance(report) -> None:
    """PyBullet's closest points (on the meshes, inside the capsules) never below the planned
    clearance minus the stated bound between samples (and 1 mm of tracking)."""
    c = report["clearance"]
    assert c["simulated_min_m"] >= min(c["planned_min_m"], 0.02) - c["between_samples_m"] - 1e-3, c


def test_a_wall_too_low_for_the_wrist_is_refused_naming_the_wall_and_the_link():
    with pytest.raises(FondueError) as err:
        plan_task(load_task_text(WALL, "wall.yaml"))
    assert err.value.exit_code == 3
    text = "\n".join(str(d) for d in err.value.diagnostics)
    assert "object 'wall'" in text
    assert any(f"panda_link{i}" in text for i in (4, 5, 6))
    assert "goal of arm 'right'" in text and "wall.yaml:" in text


def test_support_functions_are_the_largest_projection_of_the_shape():
    rng = np.random.default_rng(7)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    p = rng.normal(size=3)
    for kind, radius, half in (("box", 0.0, np.array([0.1, 0.2, 0.05])),
                               ("capsule", 0.04, np.array([0.0, 0.0, 0.12])),
                               ("cylinder", 0.07, np.array([0.07, 0.07, 0.09]))):
        piece = Piece(kind, None, 0, R, p, radius, half)
        # points of the shape, sampled densely on its surface
        if kind == "box":  # its corners: a box's extreme points
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        elif kind == "capsule":
            t = rng.uniform(-half[2], half[2], 20000)
            d = rng.normal(size=(20000, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            local = np.column_stack([np.zeros(20000), np.zeros(20000), t]) + radius * d
        else:
            a = rng.uniform(0, 2 * np.pi, 20000)
            local = np.column_stack([radius * np.cos(a), radius * np.sin(a),
                                     rng.choice([-half[2], half[2]], 20000)])
        world = local @ R.T + p
        for u in rng.normal(size=(25, 3)):
            u /= np.linalg.norm(u)
            h = float(piece.support(u))
            assert h >= float(np.max(world @ u)) - 1e-12  # no point beyond it
            assert h - float(np.max(world @ u)) < (1e-12 if kind == "box" else 3e-3)  # and reaches it


@pytest.mark.parametrize("name", ["block", "swap"])
def test_the_planned_clearance_holds_at_every_sample_by_the_collision_model(planned, name):
    task, plan = planned(name)
    scene = SceneClearance(scene_model(task))
    margins, _ = scene.sample_distances({a: jt.q for a, jt in plan.joints.items()})
    assert margins.min() >= -1e-6  # every pair at its clearance (own links: not overlapping)
    assert plan.collision.between_samples < 2e-3


# A box standing in the reach's straight path from home (tests/test_run_cli.py's old stopped
# run): the hand's path moved around it leaves the arm's reach
BLOCKED_REACH = """fondue: 1
name: blocked-reach
duration: 2.0
planner: {knot_dt: 0.01}
objects:
  wall: {position: [0.45, 0.12, 0.35], shape: {box: {size: [0.05, 0.3, 0.3]}}}
arms:
  right:
    start: home
    goal: {position: [0.55, 0.20, 0.25]}
"""


def test_a_path_moved_around_a_box_out_of_reach_names_the_box_and_the_body():
    with pytest.raises(FondueError) as err:
        plan_task(load_task_text(BLOCKED_REACH, "blocked.yaml"))
    assert err.value.exit_code == 3
    first = str(err.value.diagnostics[0])
    assert "out of the arm's reach" in first
    assert "object 'wall'" in first and "arm 'right' panda_" in first  # the two bodies, and when
    assert " s" in first.split("object 'wall'")[1]
    second = str(err.value.diagnostics[1])
    assert "nearest target in time" in second and "blocked.yaml:" in second


def test_the_simulators_watch_leaves_out_only_pairs_beyond_its_reach():
    """SimBackend._watch asks PyBullet's closest points only for bodies whose boxes come
    within the reach: at 40 random configurations of two arms among objects, it sees the same
    closest pair and distance as asking every pair (the boxes made infinite)."""
    import math

    from fondue_cli.robot import panda
    from fondue_cli.task.model import SceneObject

    objects = [SceneObject("block", np.array([0.45, 0.0, 0.15]), np.array([1.0, 0, 0, 0]),
                           {"type": "box", "size": np.array([0.1, 0.3, 0.3])}),
               SceneObject("post", np.array([0.3, 0.35, 0.2]), np.array([1.0, 0, 0, 0]),
                           {"type": "cylinder", "radius": 0.03, "height": 0.4}),
               SceneObject("far", np.array([2.0, 2.0, 0.1]), np.array([1.0, 0, 0, 0]),
                           {"type": "sphere", "radius": 0.05})]
    arms = [ArmSpec("left", np.array([0.0, 0.3, 0.0]), np.array([1.0, 0, 0, 0])),
            ArmSpec("right", np.array([0.0, -0.3, 0.0]), np.array([1.0, 0, 0, 0]))]
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(panda.Q_MIN), np.asarray(panda.Q_MAX)
    seen = []
    with SimBackend(arms, objects=objects) as sim:
        sim.watch_clearance(reach=0.1)
        for _ in range(40):
            for i in range(2):
                sim.reset(i, lo + (hi - lo) * rng.uniform(0.15, 0.85, 7))
            sim._seen = None
            sim._watch()
            fast = sim._seen
            sim._seen = None
            sim._aabb = lambda body: (-math.inf,) * 3 + (math.inf,) * 3  # type: ignore[method-assign]
            sim._watch()
            del sim._aabb
            assert fast == sim._seen
            seen.append(fast)
    near = [s for s in seen if s is not None]
    assert 5 <= len(near) < len(seen)  # some configurations come within the reach, some do not
