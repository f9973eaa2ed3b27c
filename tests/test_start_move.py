"""The move to the plan's start (issue 14, item 7): ruckig's time-optimal jerk-limited path
within 0.3 of the robot's joint velocity, acceleration and jerk limits, from the arm's
current state (moving or not) to the plan's start at rest."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.robot.model import FR3_LIMITS, PANDA_LIMITS
from fondue_cli.tracking.joint_path import JointPath, minimum_jerk_duration

F = 0.3


def _moves(lim, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(lim.q_min + 0.1, lim.q_max - 0.1), rng.uniform(lim.q_min + 0.1, lim.q_max - 0.1)


def _within(path, lim, slack=1e-9):
    q, dq, ddq = path.table
    dddq = np.diff(ddq, axis=0) / path.dt  # the jerk over each control period
    return (np.abs(dq) <= F * lim.dq_max * (1 + slack) + 1e-12).all() and \
        (np.abs(ddq) <= F * lim.ddq_max * (1 + slack) + 1e-12).all() and \
        (np.abs(dddq) <= F * lim.dddq_max * (1 + 1e-6)).all()


@pytest.mark.parametrize("lim", [PANDA_LIMITS, FR3_LIMITS], ids=["panda", "fr3"])
def test_limits_hold_at_every_sample_and_the_move_ends_on_the_start_at_rest(lim):
    for q0, q1 in _moves(lim, 20):
        path = JointPath(q0, q1, lim, F)
        q, dq, ddq = path.table
        assert _within(path, lim)
        np.testing.assert_allclose(q[0], q0, atol=1e-12)
        assert np.abs(q[-1] - q1).max() == 0.0 and not dq[-1].any() and not ddq[-1].any()
        # time-optimal: some joint uses a limit (velocity or acceleration) to within 1 %
        use = max(np.max(np.abs(dq) / (F * lim.dq_max)), np.max(np.abs(ddq) / (F * lim.ddq_max)))
        assert use > 0.99
        out = np.zeros((3, 7))
        path.sample(path.duration + 1.0, *out)
        np.testing.assert_array_equal(out[0], q1)


@pytest.mark.parametrize("lim", [PANDA_LIMITS, FR3_LIMITS], ids=["panda", "fr3"])
def test_shorter_than_the_minimum_jerk_move_within_the_same_limits(lim):
    ratios = [JointPath(q0, q1, lim, F).duration / minimum_jerk_duration(q0, q1, lim, F)
              for q0, q1 in _moves(lim, 50, seed=1)]
    assert max(ratios) < 1.0
    assert np.median(ratios) < 0.75  # benchmarks/start_move.py: the ratio's distribution


def test_a_start_from_a_moving_arm_continues_its_motion():
    lim = PANDA_LIMITS
    q0, q1 = np.zeros(7) + np.array([0, 0, 0, -1.5, 0, 1.5, 0]), np.array([0.5, -0.3, 0.2, -2.0, 0.1, 1.8, 0.4])
    dq0 = np.array([0.4, -0.2, 0.0, 0.3, 0.0, 0.0, -0.5])  # within 0.3 of the limits
    path = JointPath(q0, q1, lim, F, dq0=dq0)
    q, dq, _ = path.table
    np.testing.assert_allclose(dq[0], dq0, atol=1e-12)  # no jump in velocity
    np.testing.assert_allclose(q[1], q0 + dq0 * path.dt, atol=1e-5)
    assert _within(path, lim)
    assert np.abs(q[-1] - q1).max() == 0.0 and not dq[-1].any()
    # faster than the move's limits: ruckig brakes within the acceleration and jerk limits first
    fast = JointPath(q0, q1, lim, F, dq0=np.full(7, 1.0))
    q, dq, ddq = fast.table
    np.testing.assert_allclose(dq[0], 1.0, atol=1e-12)
    assert (np.abs(ddq) <= F * lim.ddq_max + 1e-9).all()
    assert (np.abs(dq[-1]) == 0).all() and np.abs(q[-1] - q1).max() == 0.0


def test_sampling_between_control_periods_interpolates_the_table():
    lim = PANDA_LIMITS
    path = JointPath(np.zeros(7), np.full(7, 0.2), lim, F, dt=0.001)
    a, b, mid = np.zeros((3, 7)), np.zeros((3, 7)), np.zeros((3, 7))
    path.sample(0.100, *a)
    path.sample(0.101, *b)
    path.sample(0.1005, *mid)
    np.testing.assert_allclose(mid, 0.5 * (a + b), atol=1e-12)
    np.testing.assert_array_equal(a[0], path.table[0][100])
    assert JointPath(np.ones(7), np.ones(7), lim).duration == 0.0


def test_a_move_of_rounding_noise_or_next_to_nothing_does_not_fail():
    """A settled arm is 1e-14 rad from a reused plan's start (the perturbed fondue kitchen):
    ruckig's time synchronisation raised on it ("error in step 2"); such a move is none, and
    tiny ones fall back to unsynchronised joints, still within the limits."""
    lim = PANDA_LIMITS
    q0 = np.array([-0.1261793139622644, 0.4364525107750317, -0.3216445844157665, -2.083236887688615,
                   0.2215760240909689, 2.487982233766709, 1.759776058676872])
    q1 = np.array([-0.1261793139622713, 0.4364525107750306, -0.3216445844157597, -2.083236887688615,
                   0.2215760240909638, 2.487982233766708, 1.759776058676877])
    dq0 = np.array([-7.4e-15, -9.0e-15, 1.6e-14, 2.4e-14, 1.0e-14, -1.9e-14, 5.8e-14])
    assert JointPath(q0, q1, lim, F, dq0=dq0).duration == 0.0
    rng = np.random.default_rng(3)
    for _ in range(300):
        s = 10.0 ** rng.uniform(-12, -2)
        q1 = q0 + rng.normal(size=7) * s
        path = JointPath(q0, q1, lim, F, dq0=rng.normal(size=7) * s * rng.uniform(0, 3))
        assert np.abs(path.table[0][-1] - q1).max() < 1e-12 and (np.abs(path.table[1]) <= F * lim.dq_max + 1e-9).all()
