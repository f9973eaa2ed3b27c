"""Reachability: the sphere test, the IK, and the sentences users read."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.reach import (
    POSITION_TOLERANCE,
    ROTATION_TOLERANCE,
    check_pose,
    reach_radius,
)


@pytest.fixture(scope="module")
def model() -> PandaModel:
    return PandaModel()


def assert_reaches(model, reach, position, rotation=None):
    assert reach.ok, reach.reason
    p, R = model.tool_pose(reach.q)
    assert np.linalg.norm(p - position) < POSITION_TOLERANCE
    if rotation is not None:
        assert np.linalg.norm(pin.log3(R.T @ rotation)) < ROTATION_TOLERANCE
    assert np.all(reach.q >= panda.Q_MIN) and np.all(reach.q <= panda.Q_MAX)


def test_reach_radius_is_computed_from_the_model(model):
    r = reach_radius(model)
    c = model.shoulder_position()
    np.testing.assert_allclose(c, [0, 0, 0.333], atol=1e-12)
    # no configuration goes further than r ...
    rng = np.random.default_rng(0)
    samples = rng.uniform(panda.Q_MIN, panda.Q_MAX, (500, 7))
    far = max(np.linalg.norm(model.tool_pose(q)[0] - c) for q in samples)
    assert far <= r + 1e-9
    # ... and r is the chain shoulder -> elbow (joint 4) -> wrist (joint 6) -> tool, stretched
    d = model.model.createData()
    pin.framesForwardKinematics(model.model, d, panda.READY_Q)
    joints = ("panda_joint2", "panda_joint4", "panda_joint6")
    points = [d.oMi[model.model.getJointId(n)].translation for n in joints]
    points.append(d.oMf[model.tool_frame_id].translation)
    chain = sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:]))
    assert r == pytest.approx(chain, abs=1e-6)
    assert 0.94 < r < 0.95  # 0.855 m (Franka's figure, to the flange) + the hand


def test_ready_pose_is_reachable(model):
    p, R = model.tool_pose(panda.READY_Q)
    reach = check_pose(model, p, R)
    assert_reaches(model, reach, p, R)
    np.testing.assert_allclose(reach.q, panda.READY_Q, atol=1e-12)  # READY_Q is the first seed
    assert reach.reason == "reachable"


def test_far_point_is_rejected_with_a_reason(model):
    c = model.shoulder_position()
    target = c + np.array([1.2, 0.0, 0.0])
    reach = check_pose(model, target)
    assert not reach.ok and reach.q is None
    r = reach_radius(model)
    assert reach.reason == f"1.20 m from the shoulder, the Panda reaches at most {r:.2f} m"
    assert reach.position_error == pytest.approx(1.2 - reach_radius(model))
    assert np.isnan(check_pose(model, target, np.eye(3)).rotation_error)


def test_impossible_orientation_near_the_edge_is_rejected(model):
    c = model.shoulder_position()
    target = c + np.array([0.85, 0.0, 0.0])  # 0.85 m in front: the arm is nearly stretched
    assert check_pose(model, target).ok  # the position alone is reachable
    facing_back = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # tool z = -x
    reach = check_pose(model, target, facing_back)
    assert not reach.ok
    assert reach.reason.startswith("the position is reachable but not with this orientation")
    assert reach.rotation_error > 1.0  # rad: not a near miss
    assert "°" in reach.reason


def test_the_sphere_is_sharp(model):
    """Just inside the reach radius is reachable, just outside is not (no collisions
    are checked: every point of the sphere is reachable by the position alone)."""
    c, r = model.shoulder_position(), reach_radius(model)
    for u in (np.array([1.0, 0.0, 0.0]), np.array([0.0, -0.6, 0.8])):
        inside = c + (r - 2e-3) * u
        assert_reaches(model, check_pose(model, inside), inside)
        outside = check_pose(model, c + (r + 2e-3) * u)
        assert not outside.ok and "reaches at most" in outside.reason


@pytest.mark.parametrize("with_rotation", [False, True])
def test_random_reachable_poses_are_found(model, with_rotation, monkeypatch):
    rng = np.random.default_rng(11 + with_rotation)
    solves = []  # IK runs per pose (one seed each): the work, whatever the machine's speed
    counted = _counting(monkeypatch)
    for q in rng.uniform(panda.Q_MIN, panda.Q_MAX, (30, 7)):
        p, R = model.tool_pose(q)
        counted[0] = 0
        reach = check_pose(model, p, R if with_rotation else None)
        solves.append(counted[0])
        assert_reaches(model, reach, p, R if with_rotation else None)
    assert np.median(solves) == 1  # a typical pose: the first seed converges
    assert np.mean(solves) <= 3


def _counting(monkeypatch) -> list[int]:
    """Count the calls of the reach check's IK (``[n]``, reset by the caller)."""
    from fondue_cli.robot import reach as reach_module

    calls = [0]
    solve = reach_module.solve_ik

    def counted(*args, **kw):
        calls[0] += 1
        return solve(*args, **kw)

    monkeypatch.setattr(reach_module, "solve_ik", counted)
    return calls


def test_base_placement_is_applied(model):
    B = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2), np.array([1.0, 2.0, 0.5]))
    placed = PandaModel(base=B)
    q = np.array([0.3, 0.2, -0.4, -1.8, 0.5, 1.9, 0.2])
    p, R = placed.tool_pose(q)
    assert_reaches(placed, check_pose(placed, p, R), p, R)
    # the same world point is out of reach of an arm at the origin
    assert not check_pose(model, p).ok
    assert not check_pose(placed, model.tool_pose(q)[0]).ok


def test_is_deterministic_and_validates_input(model):
    q = np.array([-0.5, 0.4, 0.3, -2.0, -0.2, 2.2, -0.6])
    p, R = model.tool_pose(q)
    a, b = check_pose(model, p, R), check_pose(model, p, R)
    np.testing.assert_array_equal(a.q, b.q)
    with pytest.raises(ValueError):
        check_pose(model, [0.3, 0.0])
    with pytest.raises(ValueError):
        check_pose(model, p, 2 * np.eye(3))
    with pytest.raises(ValueError):
        check_pose(model, p, np.diag([1.0, 1.0, -1.0]))  # a reflection
