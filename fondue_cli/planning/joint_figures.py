"""The figures of a planned joint trajectory, and the checks that refuse a plan.

:func:`figures` measures an arm's joints at every sample (pose error against the planned
tool pose, peak speed, acceleration and jerk, limit margin, smallest singular value of J:
:class:`JointTrajectory`); :func:`check` refuses what the SQP could not make right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fondue_cli.exceptions import JointPlanError
from fondue_cli.planning.joint_samples import Arm, null_vectors
from fondue_cli.robot.batch import pose_error

#: Pose accuracy of the joint trajectory at every sample (m, rad).
POSE_TOLERANCE = 1e-9
#: Smallest singular value of J (m or rad per rad) under which a configuration counts as
#: near a singularity (reported; below SINGULAR a plan is refused).
SINGULAR = 1e-3


@dataclass(frozen=True)
class JointTrajectory:
    """One arm's planned joints, at the control samples and at the knots.

    ``q``, ``dq`` (N, 7) rad, rad/s at t = s dt; ``q_knots``, ``dq_knots`` (K, 7). The
    figures: ``pose_error`` (m) and ``rotation_error`` (rad), the largest FK error against
    the planned tool pose over the samples; ``peak_speed`` (fraction of q̇_max, its joint
    and time), ``peak_acceleration`` and ``peak_jerk`` (fractions of the datasheet's q̈_max,
    q⃛_max, from the samples' differences), ``limit_margin`` (the smallest distance to a
    position limit over samples and joints, as a fraction of the joint's range, with its
    joint and time), ``min_singular_value`` (the smallest singular value of J over the
    samples, and its time).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_knots: np.ndarray
    dq_knots: np.ndarray
    pose_error: float
    rotation_error: float
    peak_speed: tuple[float, int, float]
    peak_acceleration: tuple[float, int, float]
    peak_jerk: tuple[float, int, float]
    limit_margin: tuple[float, int, float]
    min_singular_value: tuple[float, float]
    self_motion: np.ndarray | None = None  # (N, 7): n nᵀ q̇, the elbow's part of q̇ (rad/s)


def figures(a: Arm, q: np.ndarray, dq: np.ndarray) -> JointTrajectory:
    """Arm ``a``'s joints q, q̇ (N, 7) at the samples with their figures (:class:`JointTrajectory`)."""
    path = a.path
    dt = path.dt
    t = np.arange(path.N) * dt
    pq, Rq = a.kin.frame_pose(q)
    e = pose_error(path.position, path.rotation, pq, Rq)
    pos_err = float(np.linalg.norm(e[:, :3], axis=1).max())
    rot_err = float(np.linalg.norm(e[:, 3:], axis=1).max())
    ddq = np.gradient(dq, dt, axis=0) if len(dq) > 2 else np.zeros_like(dq)
    dddq = np.gradient(ddq, dt, axis=0) if len(dq) > 2 else np.zeros_like(dq)

    def peak(x: np.ndarray, limit: np.ndarray) -> tuple[float, int, float]:
        f = np.abs(x) / limit
        s, j = np.unravel_index(int(np.argmax(f)), f.shape)
        return float(f[s, j]), int(j), float(t[s])

    lim = a.model.limits  # the arm's robot's (panda or fr3)
    margin = lim.margin(q)
    s, j = np.unravel_index(int(np.argmin(margin)), margin.shape)
    J = a.kin.jacobian(q)
    JJt = J @ np.swapaxes(J, 1, 2)
    sv = np.sqrt(np.maximum(np.linalg.eigvalsh(JJt)[:, 0], 0.0))  # σ_min(J)
    k = int(np.argmin(sv))
    n = null_vectors(J)
    self_motion = n * np.sum(n * dq, axis=1, keepdims=True)
    v_k = a.knot_velocities()
    return JointTrajectory(t, q, dq, a.q_k.copy(), v_k, pos_err, rot_err, peak(dq, lim.dq_max), peak(ddq, lim.ddq_max),
                           peak(dddq, lim.dddq_max), (float(margin[s, j]), int(j), float(t[s])),
                           (float(sv[k]), float(t[k])), self_motion)


def check(arms: list[Arm], out: dict[str, JointTrajectory], samples, clearance, d_min: float) -> None:
    """Refuse what the SQP could not make right (JointPlanError with the figures): the
    poses first, then the clearances (which the hands' path may still fix), then the
    joints' limits."""
    for a in arms:
        jt = out[a.name]
        if jt.pose_error > POSE_TOLERANCE or jt.rotation_error > POSE_TOLERANCE:
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': the joints miss the planned tool pose by "
                                 f"{jt.pose_error:.2e} m / {jt.rotation_error:.2e} rad")
    if clearance is not None:
        q = {name: s[0] for name, s in samples.items()}
        d, pairs = clearance.sample_distances(q)
        bad = np.flatnonzero(d < d_min - 1e-6)
        if len(bad):
            runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
            worst = [int(r[np.argmin(d[r])]) for r in runs]
            i = min(worst, key=lambda s: d[s])
            t = i * arms[0].path.dt
            a_name, b_name = pairs[i]
            per_pair = hasattr(clearance, "clearance_of")  # d is then the margin over each pair's clearance
            c = clearance.clearance_of(pairs[i]) if per_pair else d_min
            dist = d[i] + (c if per_pair else 0.0)
            arm = next((a.name for a in arms if f"'{a.name}'" in a_name or f"'{a.name}'" in b_name), arms[0].name)
            raise JointPlanError("clearance", arm, t,
                                 f"{a_name} and {b_name} would come within {dist * 100:.1f} cm at t = {t:.3f} s "
                                 f"(clearance {c * 100:.1f} cm) whatever the elbow does",
                                 {"pair": pairs[i], "distance": float(dist), "clearance": float(c),
                                  "violations": [(s, pairs[s]) for s in worst], "q": q})

    for a in arms:
        jt = out[a.name]
        frac, j, t = jt.limit_margin
        if frac < 0.0:
            raise JointPlanError("limits", a.name, t,
                                 f"arm '{a.name}': joint {j + 1} would pass its position limit at "
                                 f"t = {t:.3f} s whatever the elbow does", {"joint": j + 1})
        frac, j, t = jt.peak_speed
        if frac > 1.0:
            raise JointPlanError("speed", a.name, t,
                                 f"arm '{a.name}': joint {j + 1} would move at {frac * 100:.0f} % of its "
                                 f"speed limit at t = {t:.3f} s", {"joint": j + 1})
        for what, (frac, j, t) in (("accelerate", jt.peak_acceleration), ("jerk", jt.peak_jerk)):
            if frac > 1.0 and a.path.order == 2:
                kind = "acceleration" if what == "accelerate" else "jerk"
                raise JointPlanError(kind, a.name, t,
                                     f"arm '{a.name}': joint {j + 1} would {what} at {frac * 100:.0f} % of the "
                                     f"{'FR3' if a.model.robot == 'fr3' else 'Panda'}'s {kind} limit at t = {t:.3f} s",
                                     {"joint": j + 1})
        sv, t = jt.min_singular_value
        if sv < SINGULAR:
            raise JointPlanError("singular", a.name, t,
                                 f"arm '{a.name}': the path passes through a singular configuration at "
                                 f"t = {t:.3f} s (smallest singular value of J {sv:.1e})")
