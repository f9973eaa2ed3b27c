"""The first guess of an arm's knots: roll-outs along the hand path from start configurations.

A roll-out is Newton from knot to knot, ``q ← q + J⁺ e``, ``e = [p_k − p(q); log(R_k R(q)ᵀ)]``,
from a start configuration on the path's first pose (:func:`rollout`). An arm whose start is
free may begin anywhere on the start pose's self-motion: :func:`rollouts` tries several
start configurations (:func:`start_candidates`), one roll-out each.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from fondue_cli.exceptions import JointPlanError
from fondue_cli.planning.joint_samples import Arm, newton

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _limit_push(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, band: float = 0.25, gain: float = 0.5
                ) -> np.ndarray:
    """A self-motion step away from the joint limits: ``γ (clip(q, l, u) − q)`` with l, u
    ``band`` inside the limits (the posture task's repulsion, without its attraction)."""
    return gain * (np.clip(q, lo + band, hi - band) - q)


def project_one(arm: Arm, q: np.ndarray, k: int, push: bool) -> tuple[np.ndarray, float]:
    """Newton from q to knot k's pose, ``q ← q + J⁺ e`` (steps at most 0.5 rad), with one
    self-motion step away from the joint limits first (``push``); returns (q, pose error)."""
    model = arm.model
    m, d, fid = model.model, model.query_data, model.tool_frame_id
    p_t, R_t = arm.p_k[k], arm.R_k[k]
    e = np.zeros(6)
    err = np.inf
    for it in range(40):
        pin.forwardKinematics(m, d, q)
        oMf = pin.updateFramePlacement(m, d, fid)
        e[:3] = p_t - oMf.translation
        e[3:] = pin.log3(R_t @ oMf.rotation.T)
        err = float(np.abs(e).max())
        if err < 1e-12 and not (push and it == 0):
            break
        pin.computeJointJacobians(m, d, q)
        J = pin.getFrameJacobian(m, d, fid, _LWA)
        JJt = J @ J.T
        JJt[np.diag_indices(6)] += 1e-12
        Jp = J.T @ np.linalg.inv(JJt)
        step = Jp @ e
        big = float(np.abs(step).max())
        q = q + (step if big < 0.5 else step * (0.5 / big))
        if push and it == 0:
            z = _limit_push(q, model.limits.q_min, model.limits.q_max)
            q = q + z - Jp @ (J @ z)
    return q, err


#: Time between the roll-out's sequential steps (s); the knots between them are filled by
#: batched Newton projections of the interpolation.
ROLLOUT_STEP = 0.04


#: Largest joint change (rad) between two knots the roll-out accepts as one continuous
#: motion; a larger one is a jump between inverse-kinematics branches, and the interval is
#: rolled out again knot by knot.
MAX_KNOT_JUMP = 0.2


def rollout(arm: Arm, q0: np.ndarray) -> None:
    """arm.q_k from q0 (on the start pose): sequential Newton steps every ROLLOUT_STEP —
    a continuation along the path, which keeps one inverse-kinematics branch — then every
    knot projected from the linear interpolation of those, all at once; wherever two
    consecutive knots are further apart than MAX_KNOT_JUMP, that stretch again knot by knot."""
    K, h = arm.path.K, arm.path.knot_dt
    stride = max(1, int(round(ROLLOUT_STEP / h)))
    coarse = list(range(0, K, stride))
    if coarse[-1] != K - 1:
        coarse.append(K - 1)
    qc = np.zeros((len(coarse), 7))
    qc[0] = q = q0
    for i, k in enumerate(coarse[1:], 1):
        q = _step_to(arm, q, k)
        qc[i] = q
    ks = np.arange(K)
    guess = np.stack([np.interp(ks, coarse, qc[:, j]) for j in range(7)], axis=1)
    arm.q_k, err = newton(arm.kin, guess, arm.p_k, arm.R_k)
    arm.q_k[coarse] = qc
    jumps = np.abs(np.diff(arm.q_k, axis=0)).max(1) if K > 1 else np.zeros(0)
    if not err < 1e-9 or np.any(jumps > MAX_KNOT_JUMP):  # knot by knot, from the start
        q = q0
        for k in range(1, K):
            q = _step_to(arm, q, k)
            arm.q_k[k] = q
        jumps = np.abs(np.diff(arm.q_k, axis=0)).max(1) if K > 1 else np.zeros(0)
        if np.any(jumps > MAX_KNOT_JUMP):
            k = int(np.argmax(jumps)) + 1
            raise JointPlanError("singular", arm.name, k * h,
                                 f"arm '{arm.name}': at t = {k * h:.3f} s the planned path asks the joints to "
                                 f"jump by {jumps[k - 1]:.2f} rad in {h * 1000:.0f} ms (through or near a "
                                 "singular configuration, or a turn the joints cannot follow)")


def _step_to(arm: Arm, q: np.ndarray, k: int) -> np.ndarray:
    """Newton from q to knot k's pose; JointPlanError if that pose cannot be reached."""
    q, err = project_one(arm, q, k, push=True)
    if err > 1e-9:
        t = k * arm.path.knot_dt
        raise JointPlanError("unreachable", arm.name, t,
                             f"arm '{arm.name}': the planned tool pose at t = {t:.3f} s is out of the "
                             f"arm's reach along the path (closest {err * 1000:.2f} mm / rad)")
    return q


#: IK seeds tried for the start configurations of a free start, and how many of those
#: configurations are planned before the stage gives up.
START_SEEDS = 16
MAX_STARTS = 6


def start_candidates(a: Arm, seed: np.ndarray):
    """Distinct configurations on the start pose, lazily: Newton from the seed first, then
    damped least squares from READY_Q and the reach check's seeds
    (:func:`fondue_cli.robot.reach.ik_seeds`); each inside the limits."""
    from fondue_cli.robot.panda import READY_Q
    from fondue_cli.robot.reach import ik_seeds, solve_ik

    seen: list[np.ndarray] = []

    def fresh(q: np.ndarray, err: float) -> bool:
        if err > 1e-9 or np.any(q < a.model.limits.q_min) or np.any(q > a.model.limits.q_max):
            return False
        if any(float(np.abs(q - x).max()) < 0.05 for x in seen):
            return False
        seen.append(q)
        return True

    Q_MIN, Q_MAX = a.model.limits.q_min, a.model.limits.q_max  # the arm's robot's (panda or fr3)
    q, err = project_one(a, np.clip(seed, Q_MIN, Q_MAX), 0, push=False)
    if fresh(q, err):
        yield q
    for s0 in [np.array(READY_Q)] + ik_seeds(a.model, a.p_k[0], START_SEEDS)[2:]:
        q, _, _, ok = solve_ik(a.model, a.p_k[0], a.R_k[0], seed=np.clip(s0, Q_MIN, Q_MAX))
        if not ok:
            continue
        q, err = project_one(a, q, 0, push=False)
        if fresh(q, err):
            yield q


def rollouts(a: Arm, seed: np.ndarray, fixed: bool):
    """Roll-outs (arm.q_k set) from the start configurations to try, in order: ``seed``
    itself when fixed (the arm is there), else :func:`start_candidates`."""
    if fixed:
        q0, err = project_one(a, seed, 0, push=False)
        if err > 1e-9:
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': its configuration does not put the tool on the start pose "
                                 f"({err * 1000:.3f} mm / rad off)")
        rollout(a, q0)
        yield
        return
    tried = 0
    failure: JointPlanError | None = None
    for q0 in start_candidates(a, seed):
        try:
            rollout(a, q0)
        except JointPlanError as err:
            failure = failure or err
            continue
        tried += 1
        yield
        if tried >= MAX_STARTS:
            return
    if not tried and failure is not None:
        raise failure  # every start's roll-out failed: where the first one did

