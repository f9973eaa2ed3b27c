"""Can the Panda's tool frame reach a pose? Used to reject task files before planning.

Two stages, both with the :class:`~fondue_cli.robot.model.PandaModel` of the run (so the
base placement is applied, and positions and rotations are in the world frame):

1. a sphere test: the tool point can be at most ``r_max`` from the shoulder (the joint-2
   axis, 0.333 m above the base), with ``r_max`` the largest shoulder-to-tool distance over
   the joint ranges, the length of the stretched shoulder-elbow-wrist-tool chain
   (:func:`reach_radius`, 0.947 m for ``panda_hand_tcp``; Franka's 0.855 m is the flange's);
2. damped least-squares inverse kinematics (thesis 2.1.2, inverse kinematics) from
   deterministic seeds tried in turn (READY_Q first, up to 48, see :func:`ik_seeds`), with
   the joints clamped to their limits at every step (a joint at a limit that the step
   pushes outwards is frozen for that step). The error is ``e = [p* − p; ω]`` with ω the
   rotation vector ``log(R* Rᵀ)`` (world axes), i.e. the log map of the pose error on
   SO(3) × R³, and the step is
   ``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` with ``λ² = λ₀² + |e|²/100`` (a Levenberg–Marquardt-like
   damping that vanishes as the error does). Position-only targets use the 3 linear rows.

Converged means ``|p* − p| < 1e-4 m`` and ``|log(R*ᵀ R)| < 1e-3 rad``. Self-collisions and
obstacles are not checked: every point of the sphere is reachable by the position alone
(the tool can even fold back onto the shoulder), so only orientations are ever refused
inside it. Typical cost: ~1 ms for a reachable pose, 10 µs for a sphere rejection, up to
~0.1 s to refuse an orientation (all seeds are tried, then the closest orientation is sought).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from . import panda
from .model import PandaModel

#: Convergence thresholds.
POSITION_TOLERANCE = 1e-4  # m
ROTATION_TOLERANCE = 1e-3  # rad

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_radius_cache: weakref.WeakKeyDictionary[PandaModel, float] = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class Reach:
    """The answer of :func:`check_pose`.

    ``q`` is a joint configuration reaching the pose (or the best one found, None when the
    sphere test already rejects the pose); ``position_error`` (m) and ``rotation_error``
    (rad) are those of ``q``; ``reason`` is a sentence for a user.
    """

    ok: bool
    q: np.ndarray | None
    position_error: float
    rotation_error: float
    reason: str


def reach_radius(model: PandaModel) -> float:
    """Largest distance from the shoulder to the tool point over all configurations (m).

    The segments shoulder (joint 2) -> elbow (joint 4) -> wrist (joint 6) -> tool point have
    lengths that no joint changes (each next point turns about an axis through the
    previous one), so by the triangle inequality the tool is never further than their sum,
    and the stretched arm attains it: r = |j2 j4| + |j4 j6| + |j6 tool| (0.947 m for
    ``panda_hand_tcp``). Cached per model.
    """
    if model in _radius_cache:
        return _radius_cache[model]
    m = model.model
    d = m.createData()
    pin.framesForwardKinematics(m, d, np.asarray(panda.READY_Q, float))
    points = [d.oMi[m.getJointId(n)].translation for n in ("panda_joint2", "panda_joint4", "panda_joint6")]
    points.append(d.oMf[model.tool_frame_id].translation)
    r = float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:])))
    _radius_cache[model] = r
    return r


def _rotation_error(R: np.ndarray, R_target: np.ndarray) -> np.ndarray:
    """ω = log(R* Rᵀ) (world axes): the rotation that takes R to R*."""
    return pin.log3(R_target @ R.T)


def solve_ik(
    model: PandaModel,
    position: np.ndarray,
    rotation: np.ndarray | None = None,
    seed: np.ndarray = panda.READY_Q,
    max_iterations: int = 100,
    damping: float = 1e-3,
    stall_iterations: int = 15,
    position_first: bool = False,
) -> tuple[np.ndarray, float, float, bool]:
    """Damped least-squares IK from one seed, joints clamped to their limits.

    Returns ``(q, position_error, rotation_error, converged)``; ``rotation_error`` is 0
    when ``rotation`` is None. See the module docstring for the iteration. A seed is
    abandoned when ``|e_p| + 0.1 |ω|`` has not dropped by 1 % in ``stall_iterations``.
    ``position_first`` solves the rotation only in the nullspace of the position task
    (``Δq = Δq₁ + N_p (J_R N_p)⁺ (ω − J_R Δq₁)``, ``Δq₁ = J_T⁺ e_p``, ``N_p = I − J_T⁺ J_T``):
    the iteration then ends at the position with the least rotation error it can find
    (used to tell a user how far an orientation is out of reach).
    """
    m, d, fid = model.model, model.query_data, model.tool_frame_id
    q_min, q_max = model.limits.q_min, model.limits.q_max
    p_target = np.asarray(position, float)
    full = rotation is not None
    R_target = np.asarray(rotation, float) if full else None
    k = 6 if full else 3
    e = np.zeros(k)
    eye = np.eye(k)
    q = np.clip(np.array(seed, float), q_min, q_max)
    pos_err = rot_err = np.inf
    best, since_best = np.inf, 0
    for _ in range(max_iterations + 1):
        pin.forwardKinematics(m, d, q)
        oMf = pin.updateFramePlacement(m, d, fid)
        e[:3] = p_target - oMf.translation
        pos_err = float(np.linalg.norm(e[:3]))
        if R_target is not None:
            e[3:] = _rotation_error(oMf.rotation, R_target)
            rot_err = float(np.linalg.norm(e[3:]))
        else:
            rot_err = 0.0
        if pos_err < POSITION_TOLERANCE and rot_err < ROTATION_TOLERANCE:
            return q, pos_err, rot_err, True
        # stuck in a local minimum (typically against joint limits): give up this seed
        score = pos_err + 0.1 * rot_err
        if score < 0.99 * best:
            best, since_best = score, 0
        else:
            since_best += 1
            if since_best >= stall_iterations:
                break
        pin.computeJointJacobians(m, d, q)
        J = pin.getFrameJacobian(m, d, fid, _LWA)[:k]
        lam2 = damping**2 + 0.01 * float(e @ e)
        lam2_p = damping**2 + 0.01 * float(e[:3] @ e[:3])
        dq = _damped_step(J, e, lam2, lam2_p, eye, position_first)
        # joints at a limit that the step pushes further out are frozen for this step
        blocked = ((q <= q_min) & (dq < 0)) | ((q >= q_max) & (dq > 0))
        if blocked.any():
            J = J.copy()
            J[:, blocked] = 0.0
            dq = _damped_step(J, e, lam2, lam2_p, eye, position_first)
        step = np.max(np.abs(dq))
        if step > 0.5:  # rad: keep the linearisation meaningful
            dq *= 0.5 / step
        q = np.clip(q + dq, q_min, q_max)
    return q, pos_err, rot_err, False


def _damped_step(J: np.ndarray, e: np.ndarray, lam2: float, lam2_p: float, eye: np.ndarray,
                 position_first: bool) -> np.ndarray:
    """The damped least-squares step dq = J' (J J' + lam2 I)^-1 e (``eye`` = I), or the
    position-first one (:func:`_position_first_step`)."""
    if position_first:
        return _position_first_step(J, e, lam2_p, lam2)
    return J.T @ np.linalg.solve(J @ J.T + lam2 * eye, e)


def _position_first_step(J: np.ndarray, e: np.ndarray, lam2_p: float, lam2_r: float) -> np.ndarray:
    """Two-level damped least squares: position, then rotation in its nullspace."""
    Jp, Jr = J[:3], J[3:]
    Jp_pinv = Jp.T @ np.linalg.inv(Jp @ Jp.T + lam2_p * np.eye(3))
    dq1 = Jp_pinv @ e[:3]
    N = np.eye(J.shape[1]) - Jp_pinv @ Jp
    JrN = Jr @ N
    dq2 = N @ (JrN.T @ np.linalg.solve(JrN @ JrN.T + lam2_r * np.eye(3), e[3:] - Jr @ dq1))
    step = np.max(np.abs(dq2))
    if step > 0.1:  # rad: small secondary steps, so that the position task keeps up
        dq2 *= 0.1 / step
    return dq1 + dq2


def ik_seeds(model: PandaModel, position: np.ndarray, count: int = 48) -> list[np.ndarray]:
    """Deterministic IK seeds, tried in order until one converges.

    READY_Q; READY_Q turned towards the target (q1 = atan2(y, x) in the base frame);
    then 14 pseudo-random configurations 10 % inside the joint ranges
    (``default_rng(0)``) and, up to ``count``, configurations anywhere in the ranges
    (``default_rng(1)``), which is what poses taken near the joint limits need (over 3000
    poses from uniformly random configurations, none is missed with 48 seeds).
    """
    lim = model.limits
    seeds = [np.array(panda.READY_Q)]
    local = model.base.actInv(np.asarray(position, float))
    turned = np.array(panda.READY_Q)
    turned[0] = np.clip(np.arctan2(local[1], local[0]), lim.q_min[0], lim.q_max[0])
    seeds.append(turned)
    inner = np.random.default_rng(0)
    margin = 0.1 * (lim.q_max - lim.q_min)
    while len(seeds) < min(count, 16):
        seeds.append(inner.uniform(lim.q_min + margin, lim.q_max - margin))
    anywhere = np.random.default_rng(1)
    while len(seeds) < count:
        seeds.append(anywhere.uniform(lim.q_min, lim.q_max))
    return seeds[:count]


def _validate(position, rotation) -> tuple[np.ndarray, np.ndarray | None]:
    p = np.asarray(position, float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"position must be 3 finite numbers, got {position!r}")
    if rotation is None:
        return p, None
    R = np.asarray(rotation, float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ValueError("rotation must be a 3x3 rotation matrix")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError("rotation is not a rotation matrix (RᵀR ≠ I or det R < 0)")
    return p, R


def _best_of(model, position, rotation, seeds, max_iterations):
    """First converged IK over the seeds, else the closest (1 mm weighs like 0.01 rad)."""
    best = None
    for seed in seeds:
        q, pe, re, ok = solve_ik(model, position, rotation, seed, max_iterations)
        if ok:
            return q, pe, re, True
        if best is None or pe + 0.1 * re < best[1] + 0.1 * best[2]:
            best = (q, pe, re, False)
    return best


def check_pose(
    model: PandaModel,
    position: np.ndarray,
    rotation: np.ndarray | None = None,
    *,
    seeds: int = 48,
    max_iterations: int = 100,
) -> Reach:
    """Is the tool pose ``(position, rotation)`` (world frame) reachable within the joint
    limits? ``rotation`` None checks the position only. See the module docstring.

    When the sphere test rejects the position, ``q`` is None, ``position_error`` is the
    distance beyond the reach radius (a lower bound) and ``rotation_error`` is NaN when a
    rotation was asked (not computed). When the position is reachable but the orientation
    is not, ``q`` reaches the position with the least rotation error found.
    """
    p, R = _validate(position, rotation)
    r_max = reach_radius(model)
    distance = float(np.linalg.norm(p - model.shoulder_position()))
    if distance > r_max + POSITION_TOLERANCE:
        return Reach(
            False,
            None,
            distance - r_max,
            float("nan") if R is not None else 0.0,
            f"{distance:.2f} m from the shoulder, the Panda reaches at most {r_max:.2f} m",
        )
    starts = ik_seeds(model, p, seeds)
    q, pe, re, ok = _best_of(model, p, R, starts, max_iterations)
    if ok:
        return Reach(True, q, pe, re, "reachable")
    if R is not None:
        # reachable position? then how close can the orientation get there?
        qp, pe_p, _, ok_p = _best_of(model, p, None, starts, max_iterations)
        if ok_p:
            best = None
            for seed in [qp] + starts[:3]:
                qw, pw, rw, _ = solve_ik(model, p, R, seed, max_iterations, position_first=True)
                if pw < 50 * POSITION_TOLERANCE and (best is None or rw < best[2]):
                    best = (qw, pw, rw)
            if best is not None:
                q, pe, re = best
            return Reach(
                False, q, pe, re,
                "the position is reachable but not with this orientation (within the joint "
                f"limits the closest the tool gets there is about {np.degrees(re):.0f}° off)",
            )
        pe = pe_p
    return Reach(
        False, q, pe, re,
        "no joint configuration within the joint limits reaches this position "
        f"(the closest found is {pe * 1000:.1f} mm away)",
    )
