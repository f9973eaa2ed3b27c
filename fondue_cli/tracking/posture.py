"""The posture task: pull the arm towards a stable configuration in the nullspace (4.2.4).

The thesis adds ``N (q_stable − q_t)/dt`` to the joint velocity command. 1/dt is a gain of
1000 s⁻¹ (the nullspace would jump to q_stable in one step), so here the same term has a
finite gain k = ``bandwidth``, is bounded, and keeps away from the joint limits. It is the
descent of the posture potential (rad²)::

    V(q) = ½ ‖q_s − q‖² + ½ γ Σᵢ [(lᵢ − qᵢ)₊² + (qᵢ − uᵢ)₊²],   l = q_min + ρ,  u = q_max − ρ

an attraction to q_s plus a repulsion that starts ρ (``margin``, 0.25 rad) inside each joint
limit and grows linearly into it, γ (``barrier``, 10) times as stiff as the attraction (q_s
itself is clipped to [l, u], so that the two never pull against each other at rest). Its
descent direction is continuous::

    e(q) = −∇V = (q_s − q) + γ (clip(q, l, u) − q)

(at a limit the repulsion alone is γρ = 2.5 rad of "posture error"). Per control mode
(:class:`~.priority.Resolver` does the projection and the bound):

* velocity:      ``q̇_N = sat(N_λ k e)``,
* acceleration:  ``q̈_N = 2k (sat(N_λ k e/2) − N_λ q̇)``  (``= N_λ (k² e − 2k q̇)`` unbounded:
  the critically damped spring of bandwidth k, in the nullspace),

with N_λ the damped *orthogonal* projector onto the tasks' nullspace (J⁺ with W = I):
``N k e`` is Liégeois' projected gradient, ``∇Vᵀ N ∇V ≥ 0``, so the self-motion always
descends V (see :mod:`.priority` for why the M-weighted projector must not be used here).
``sat`` scales a nullspace velocity down to at most ``max_speed`` v_max (rad/s, 2-norm),
``sat(v) = v min(1, v_max/‖v‖)``, keeping its direction, hence the descent. The bound comes
*after* the projection: in a chain of motions ‖q_s − q‖ is often 1–3 rad, almost all of it
along the task's own joint motion, which the projection removes (k e was 7 rad/s where
N k e was 0.4 rad/s, ``tests/test_tracking_chains.py``); bounding k e before it would
weaken the self-motion exactly when it matters.

v_max = 1 rad/s. With ``ik`` the task's J⁺v lies in the row space of J and the posture in
its nullspace, so ``‖q̇‖² = ‖J⁺v‖² + ‖q̇_N‖²``: a plan asking ‖J⁺v‖ ≤ 1.2 rad/s of the
joints gets ‖q̇‖ ≤ 1.6 rad/s in all, below every joint's limit (2.175 rad/s). With torque
control the bound is also the posture's strength: its pull back towards q_s is at most
k_d v_max = 10 rad/s² of self-motion acceleration against what drives the self-motion
(a model error's gravity, the M-weighted task's own coupling into it); 0.5 rad/s let the
arm sag into joint 2's limit on tasks/orientation-point-down.yaml with
``--model-error 0.1``.
"""

from __future__ import annotations

import numpy as np

from fondue_cli.robot.model import PANDA_LIMITS, JointLimits

#: Default band (rad) inside each joint limit where the repulsion acts.
MARGIN = 0.25
#: Default stiffness of the repulsion relative to the attraction.
BARRIER = 10.0
#: Default bound (rad/s, 2-norm) of the nullspace velocity the posture asks for.
MAX_SPEED = 1.0
#: The repulsion's band (rad) when following a planned joint trajectory (:meth:`Posture.follow`).
FOLLOW_MARGIN = 0.02


class Posture:
    """Posture term towards ``q_stable`` (7,) rad with gain ``bandwidth`` (s⁻¹).

    Args:
        q_stable: the stable configuration (clipped ``margin`` inside the limits).
        bandwidth: k (s⁻¹).
        limits: the joint limits of the repulsion.
        margin: ρ (rad), the band inside each limit where the repulsion acts.
        barrier: γ, the repulsion's stiffness relative to the attraction.
        max_speed: the bound (rad/s, 2-norm) of the projected posture velocity.
    """

    def __init__(self, q_stable: np.ndarray, bandwidth: float = 5.0, limits: JointLimits = PANDA_LIMITS,
                 margin: float = MARGIN, barrier: float = BARRIER, max_speed: float = MAX_SPEED) -> None:
        q_stable = np.array(q_stable, float)
        if q_stable.shape != (7,):
            raise ValueError("q_stable must have 7 joint angles")
        self.k = float(bandwidth)
        self.margin = float(margin)
        self.barrier = float(barrier)
        self.max_speed = float(max_speed)
        self.lo = np.asarray(limits.q_min, float) + self.margin
        self.hi = np.asarray(limits.q_max, float) - self.margin
        self.q_stable = np.minimum(np.maximum(q_stable, self.lo), self.hi)
        self.out = np.zeros(7)
        self._t = np.zeros(7)
        self._set_scale(self.k)
        self._q_ref: np.ndarray | None = None
        self._dq_ref: np.ndarray | None = None
        self._k_ref = -1
        #: q̇_ref(t) of a followed joint trajectory (0 otherwise): the posture's feedforward
        self.feedforward = np.zeros(7)

    def follow(self, q_ref: np.ndarray, dq_ref: np.ndarray, margin: float = FOLLOW_MARGIN) -> None:
        """Pull towards a planned joint trajectory instead of one configuration: at
        reference sample k (:meth:`at`), ``q_s = q_ref[k]`` and the target velocities gain
        the plan's self-motion rate, ``q̇₀ = q̇_ref[k] + k e(q)`` (``ν₀ = q̇_ref[k] + k e(q)/2``)
        with ``dq_ref`` the elbow's part of the planned q̇ (n nᵀ q̇, which the nullspace
        projection passes whole; the task's part would leak through its damping), so that
        the self-motion moves with the plan instead of lagging behind it. The plan
        already keeps its margin from the limits; the repulsion then starts ``margin``
        (rad) inside them only, so as not to push the arm off a plan that passes nearer."""
        self._q_ref = np.asarray(q_ref, float)
        self._dq_ref = np.asarray(dq_ref, float)
        self._k_ref = -1
        self.lo = self.lo - self.margin + margin
        self.hi = self.hi + self.margin - margin
        self.margin = float(margin)
        self.at(0)

    def at(self, k: int) -> None:
        """Follow the planned trajectory's sample k (clipped to its last; no-op without one)."""
        if self._q_ref is None or self._dq_ref is None:
            return
        n = len(self._q_ref)
        k = k if k < n else n - 1
        if k == self._k_ref:
            return
        self._k_ref = k
        np.copyto(self.q_stable, self._q_ref[k])
        np.multiply(self.q_stable, self._c, out=self._cqs)
        np.copyto(self.feedforward, self._dq_ref[k] if k < n - 1 else 0.0)

    def _set_scale(self, c: float) -> None:
        """Precompute ``c e(q) = c q_s − c(1 + γ) q + cγ clip(q, l, u)``."""
        self._c = c
        self._cqs = c * self.q_stable
        self._c1 = c * (1.0 + self.barrier)
        self._cg = c * self.barrier

    def error(self, q: np.ndarray) -> np.ndarray:
        """e(q) = −∇V (a preallocated array, overwritten at the next call)."""
        return self.scaled(q, 1.0)

    def scaled(self, q: np.ndarray, c: float, out: np.ndarray | None = None) -> np.ndarray:
        """``c e(q)`` into ``out`` (default: a preallocated array, overwritten at the next
        call)."""
        if c != self._c:
            self._set_scale(c)
        t = self._t
        np.minimum(q, self.hi, out=t)
        np.maximum(t, self.lo, out=t)
        t *= self._cg
        t += self._cqs
        if out is None:
            out = self.out
        np.multiply(q, self._c1, out=out)
        np.subtract(t, out, out=out)
        return out

    def velocity(self, q: np.ndarray) -> np.ndarray:
        """The velocity target ``k e(q)`` (+ q̇_ref when following a plan) of
        :meth:`~.priority.Resolver.velocity` (before its projection and bound; a
        preallocated array, overwritten at the next call)."""
        out = self.scaled(q, self.k)
        out += self.feedforward
        return out

    def spring(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The damper's velocity target ``ν₀ = k e(q)/2`` (+ q̇_ref when following a plan)
        of :meth:`~.priority.Resolver.nullspace_acceleration` (into ``out``, default a
        preallocated array overwritten at the next call)."""
        out = self.scaled(q, 0.5 * self.k, out)
        out += self.feedforward
        return out

    def acceleration(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q̈₀ = k² e(q) + 2k (q̇_ref − q̇)`` in joint space (q̇_ref = 0 without a plan),
        before any projection or bound (a preallocated array, overwritten at the next call)."""
        out = self.scaled(q, self.k * self.k)
        out -= (2.0 * self.k) * dq
        out += (2.0 * self.k) * self.feedforward
        return out
