"""Each arm's joint trajectory for the whole motion: the hand's path, the redundancy resolved.

The Panda has seven joints for a six-dimensional tool pose: at every instant the poses
leave a one-dimensional self-motion, the elbow's. This stage chooses it for the whole
motion at once, at the knots of the plan, then fills in every control sample exactly:

1. **At the knots** (t_k = k h, h = knot_dt): configurations q_k with FK(q_k) = (p_k, R_k),
   the planned tool poses. A roll-out gives the first guess — Newton from knot to knot,
   ``q ← q + J⁺ e``, ``e = [p_k − p(q); log(R_k R(q)ᵀ)]``, from the start configuration
   (:mod:`.joint_rollout`). Sequential QPs then move each knot along its self-motion,
   ``q_k ← q_k + n_k α_k`` (n_k the unit null vector of J(q_k)), for smooth joints within
   their limits and clear of the scene, the other arms and themselves
   (:mod:`.joint_sqp`, with the clearance rows of :mod:`.joint_clearance`).
2. **At the samples** (every dt): cubic Hermite interpolation of the knots, then Newton
   projections of all samples at once onto their planned poses, so that FK(q_s) = (p_s, R_s)
   to ~1e-12 m and rad and J q̇_s = ν_s exactly (:mod:`.joint_samples`).
3. **The figures and the checks** (:mod:`.joint_figures`): what is refused, by name.

Arms that hold still where they are (a fixed start, a hand path that does not move) are not
planned: they are only in the way of the others.
"""

from __future__ import annotations

import time

import numpy as np

from fondue_cli.exceptions import JointPlanError
from fondue_cli.planning.joint_clearance import ClearanceModel, clearance_rows_at
from fondue_cli.planning.joint_figures import POSE_TOLERANCE, JointTrajectory, check, figures
from fondue_cli.planning.joint_rollout import rollouts
from fondue_cli.planning.joint_samples import Arm, HandPath
from fondue_cli.planning.joint_sqp import JointPlanStats, optimise, violation
from fondue_cli.robot.model import PandaModel

#: ω² (s⁻²) of the posture term ω⁴ ∫‖q − q_post‖² dt against ∫‖q̈‖² dt: a pull as soft as a
#: critically damped spring of 1 rad/s.
POSTURE_WEIGHT = 1.0


def plan_joints(paths: dict[str, tuple[PandaModel, HandPath]], starts: dict[str, np.ndarray], *,
                fixed_start: set[str] | frozenset[str] = frozenset(), clearance: ClearanceModel | None = None,
                d_min: float = 0.02, posture: dict[str, np.ndarray] | None = None,
                posture_weight: float = POSTURE_WEIGHT) -> tuple[dict[str, JointTrajectory], JointPlanStats]:
    """The joint trajectories of arms following their planned hand paths (module docstring).

    Args:
        paths: per arm its model (base placement) and its :class:`HandPath`; all arms share
            the timeline.
        starts: per arm a start configuration (7,) on or near the path's first pose (an
            arm in ``fixed_start`` keeps it: it is where the arm is; the others may move
            along the start pose's self-motion).
        clearance: the collision model of the arms and the scene (None: limits only).
        d_min: the clearance every checked pair keeps at every sample (m).
        posture: per arm q_post (7,) of the posture term (default: its start configuration).
        posture_weight: ω² (s⁻²) of the posture term.

    The SQP is a trust-region method on the merit ``cost + PENALTY · violation`` (the QP's
    own objective, evaluated at the projected knots): a step is kept when the merit falls
    by at least a tenth of what the QP predicted, and the trust radius grows or shrinks
    with that ratio.

    Raises:
        JointPlanError: a pose out of reach along the path, or limits, speeds or clearances
            that no self-motion meets (the figures in its message and ``detail``).
    """
    t0 = time.perf_counter()
    stats = JointPlanStats()
    fixed = set(fixed_start)
    still = {name: np.asarray(starts[name], float) for name, (_, path) in paths.items()
             if name in fixed and _stationary(path)}
    if still:  # arms that hold still where they are: not planned, only in the way of the others
        out_still = {name: _still(paths[name][0], paths[name][1], q) for name, q in still.items()}
        for name, jt in out_still.items():
            if jt.pose_error > POSE_TOLERANCE or jt.rotation_error > POSE_TOLERANCE:
                raise JointPlanError("unreachable", name, 0.0,
                                     f"arm '{name}': its configuration does not put the tool on its pose")
        moving = {n: v for n, v in paths.items() if n not in still}
        if clearance is not None:
            clearance = _WithStill(clearance, still)
        if not moving:
            if clearance is not None:
                _still_check(clearance, out_still, paths, d_min)
            stats.seconds = time.perf_counter() - t0
            return out_still, stats
        try:
            out, stats = plan_joints(moving, starts, fixed_start=fixed, clearance=clearance, d_min=d_min,
                                     posture=posture, posture_weight=posture_weight)
        except JointPlanError as err:  # what it says of the moving arms, with the still ones in place
            if "q" in err.detail:
                n = next(iter(err.detail["q"].values())).shape[0]
                err.detail["q"] = {**err.detail["q"], **{a: np.repeat(q[None], n, 0) for a, q in still.items()}}
            raise
        stats.seconds = time.perf_counter() - t0
        return {name: (out[name] if name in out else out_still[name]) for name in paths}, stats
    arms = [Arm(name, model, path) for name, (model, path) in paths.items()]
    options = {a.name: rollouts(a, np.asarray(starts[a.name], float), a.name in fixed) for a in arms}
    for a in arms:
        if next(options[a.name], "none") == "none":
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': no configuration within the joint limits reaches the start "
                                 "pose and follows the path from it")
    options = _ranked(arms, options, fixed, clearance, d_min)
    first: JointPlanError | None = None
    while True:
        try:
            out = _solve(arms, fixed, clearance, d_min, posture, posture_weight, stats)
            break
        except JointPlanError as err:
            first = first or err
            arm = next((a for a in arms if a.name == err.arm), None)
            if err.kind in ("clearance", "solver") or arm is None or arm.name in fixed \
                    or next(options[arm.name], "none") == "none":
                raise first from None
    stats.seconds = time.perf_counter() - t0
    return out, stats


def _ranked(arms: list[Arm], options: dict, fixed: set[str], clearance: ClearanceModel | None,
            d_min: float) -> dict:
    """The start each free arm's SQP begins from. The seeds' roll-outs (each arm's first
    option, set) are kept when they meet every row (:func:`~.joint_sqp.violation` 0);
    otherwise each free arm takes, of its candidate roll-outs (at most MAX_STARTS), the one
    whose smallest joint margin ``f = min_kj margin(q_k)_j`` is largest, and tries the others
    in that order after it. A clearance or a speed the roll-out breaks the self-motion
    mends in a few QPs; a path that runs along a joint limit it mends slowly or not at all
    (measured on tasks/bottle-tilt.yaml: the seed's roll-out, 2.3 cm into the pot, took 20
    QPs to a plan of margin f = 0.106; the roll-out of largest margin, f = 0.101 and 2.2 cm
    in, took 10 to f = 0.123)."""
    free = [a for a in arms if a.name not in fixed]
    if not free or violation(arms, clearance_rows_at(arms, clearance, d_min, set()), d_min) <= 0.0:
        return options
    out = dict(options)
    for a in free:
        found = [a.q_k.copy()] + [a.q_k.copy() for _ in options[a.name]]
        found.sort(key=lambda q: -float(a.model.limits.margin(q).min()))  # stable: ties keep their order
        a.q_k = found[0]
        out[a.name] = _replay(a, found[1:])
    return out


def _replay(a: Arm, found: list[np.ndarray]):
    """Options (arm.q_k set) from roll-outs already made."""
    for q in found:
        a.q_k = q.copy()
        yield


def roll_out(paths: dict[str, tuple[PandaModel, HandPath]], starts: dict[str, np.ndarray], *,
             fixed_start: set[str] | frozenset[str] = frozenset()) -> dict[str, np.ndarray]:
    """Joints (N, 7) per arm that follow the hand paths exactly, by the roll-out alone (no
    SQP): enough to measure what the elbow cannot change — the distances between bodies
    that the hands carry, which depend on the hands' poses only."""
    out = {}
    for name, (model, path) in paths.items():
        a = Arm(name, model, path)
        if next(rollouts(a, np.asarray(starts[name], float), name in fixed_start), "none") == "none":
            raise JointPlanError("unreachable", name, 0.0,
                                 f"arm '{name}': no configuration within the joint limits reaches the start "
                                 "pose and follows the path from it")
        a.null_vectors()
        out[name] = a.samples()[0]
    return out


def _stationary(path: HandPath) -> bool:
    """Whether the hand path stays at its first pose (within round-off)."""
    return bool(np.abs(path.position - path.position[0]).max() < 1e-12
                and np.abs(path.rotation - path.rotation[0]).max() < 1e-12)


def _still(model: PandaModel, path: HandPath, q: np.ndarray) -> JointTrajectory:
    """The joint trajectory of an arm holding still at q."""
    a = Arm("still", model, path)
    a.q_k = np.repeat(q[None], path.K, axis=0)
    a.null_vectors()
    return figures(a, np.repeat(q[None], path.N, axis=0), np.zeros((path.N, 7)))


class _WithStill:
    """A clearance model seen with some arms held still at fixed configurations (they are
    no variables: their gradients are dropped)."""

    def __init__(self, inner, still: dict[str, np.ndarray]) -> None:
        self.inner = inner
        self.still = still

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def _full(self, q: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        n = next(iter(q.values())).shape[0] if q and next(iter(q.values())).ndim == 2 else None
        out = dict(q)
        for name, qs in self.still.items():
            out[name] = np.broadcast_to(qs, (n, 7)) if n is not None else qs
        return out

    def sample_distances(self, q):
        return self.inner.sample_distances(self._full(q))

    def linearise(self, q, threshold):
        out = []
        for pair, margin, grads in self.inner.linearise(self._full(q), threshold):
            grads = {a: g for a, g in grads.items() if a not in self.still}
            if grads:
                out.append((pair, margin, grads))
        return out


def _still_check(clearance, out: dict[str, JointTrajectory], paths, d_min: float) -> None:
    """Arms that all hold still: their pairs at the start (they stay so)."""
    q = {name: jt.q[:1] for name, jt in out.items()}
    d, pairs = clearance.sample_distances(q)
    if d[0] < d_min - 1e-6:
        a, b = pairs[0]
        raise JointPlanError("clearance", next(iter(out)), 0.0,
                             f"{a} and {b} stand {-d[0] * 100:.1f} cm closer than their clearance where they are")


def _solve(arms: list[Arm], fixed: set[str], clearance: ClearanceModel | None, d_min: float,
           posture: dict[str, np.ndarray] | None, posture_weight: float,
           stats: JointPlanStats) -> dict[str, JointTrajectory]:
    """The SQP from the arms' current roll-outs, then the checks (see :func:`plan_joints`)."""
    rows = optimise(arms, fixed, clearance, d_min, posture, posture_weight, stats)
    samples = {a.name: a.samples()[:2] for a in arms}
    stats.clearance_rows = len(rows)
    out = {a.name: figures(a, *samples[a.name]) for a in arms}
    check(arms, out, samples, clearance, d_min)
    return out
