"""Closed-form signed distances between segments, points and boxes, vectorised over samples.

These are the exact narrow phase of :meth:`fondue_cli.robot.collision.CollisionModel.sweep`
(:mod:`.collision_sweep`): a capsule is a segment inflated by its radius and a sphere a
capsule of length zero, so

* capsule–capsule: ``d = dist([P₁, Q₁], [P₂, Q₂]) − r₁ − r₂``;
* capsule–box: ``d = sd([P, Q], box) − r``,

exact also in penetration: inflating a convex set by r lowers its signed distance to
another by exactly r. The signed distance ``sd`` is the distance when the shapes are
apart and minus the penetration depth (the length of the shortest translation that
separates them) when they overlap, as coal reports it.

**Layout.** Points are arrays of shape ``(3, ...)``: coordinates *first*, so that each
coordinate is one contiguous row and every operation runs on long 1-D rows (2-3x faster
in numpy than ``(..., 3)``, whose 3-element inner loops dominate). Any trailing shape
broadcasts.
"""

from __future__ import annotations

import numpy as np


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def segment_segment(
    P1: np.ndarray, Q1: np.ndarray, P2: np.ndarray, Q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance between the segments ``[P₁, Q₁]`` and ``[P₂, Q₂]`` (``(3, ...)`` arrays), and
    the closest points' parameters ``s, t ∈ [0, 1]`` (``X₁ = P₁ + s d₁``, ``X₂ = P₂ + t d₂``).

    With ``d₁ = Q₁ − P₁``, ``d₂ = Q₂ − P₂``, ``w = P₁ − P₂``, ``a = d₁·d₁``, ``b = d₁·d₂``,
    ``e = d₂·d₂``, ``c = d₁·w``, ``f = d₂·w``, the squared distance
    ``|w + s d₁ − t d₂|²`` is a convex quadratic on the unit square. Its minimiser in s over
    the lines is ``s = (b f − c e)/(a e − b²)``, clamped to [0, 1]; then ``t = (b s + f)/e``,
    and when t leaves [0, 1] it is clamped and s re-optimised for it: ``s = clamp(−c/a)`` at
    t = 0, ``clamp((b − c)/a)`` at t = 1 (Ericson, "Real-Time Collision Detection", 5.1.9).
    Parallel segments (``a e − b² = 0``) start from s = 0; a point as the second segment
    (e = 0) has t = 0 and ``s = clamp(−c/a)``; a point as the first (a = 0) has s = 0.
    """
    d1 = Q1 - P1
    d2 = Q2 - P2
    w = P1 - P2
    a, b, e = _dot(d1, d1), _dot(d1, d2), _dot(d2, d2)
    c, f = _dot(d1, w), _dot(d2, w)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 0.0, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > 0.0, (b * s + f) / e, 0.0)
        s_lo = np.where(a > 0.0, np.clip(-c / a, 0.0, 1.0), 0.0)
        s_hi = np.where(a > 0.0, np.clip((b - c) / a, 0.0, 1.0), 0.0)
    s = np.where((t < 0.0) | (e == 0.0), s_lo, np.where(t > 1.0, s_hi, s))
    t = np.clip(t, 0.0, 1.0)
    v = w + s * d1 - t * d2
    return np.sqrt(_dot(v, v)), s, t


def point_box(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance from points ``x`` (``(3, ...)``, box frame) to the box ``|x_k| ≤ h_k``.

    Outside: ``|max(|x| − h, 0)|``; inside: ``max_k (|x_k| − h_k)`` (minus the depth below
    the nearest face).
    """
    q = np.abs(x) - half
    g = np.maximum(q, 0.0)
    return np.where((q > 0.0).any(0), np.sqrt(_dot(g, g)), q.max(0))


def _excess(x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``x − clamp(x, −h, h)``: how far a coordinate is beyond the box's faces (signed)."""
    return np.maximum(x - h, 0.0) + np.minimum(x + h, 0.0)


def segment_box(P: np.ndarray, Q: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance between the segment ``[P, Q]`` and the box ``|x_k| ≤ h_k`` (box frame,
    ``(3, ...)`` arrays).

    **Apart.** ``f(s) = Σ_k g_k(P_k + s d_k)²`` with ``d = Q − P`` and ``g_k(x) = x − clamp(x,
    −h_k, h_k)`` is convex and piecewise quadratic in s, with breakpoints ``b`` where
    ``P_k + s d_k = ±h_k``; its derivative ``f′(s) = 2 Σ_k g_k d_k`` is piecewise linear and
    non-decreasing. Over the breakpoints in [0, 1] and the ends 0 and 1: ``s_lo`` is the
    largest with ``f′ ≤ 0`` and ``s_hi`` the smallest with ``f′ ≥ 0``; no breakpoint lies
    between them, so f′ is linear there and vanishes at
    ``s* = s_lo − f′(s_lo) (s_hi − s_lo)/(f′(s_hi) − f′(s_lo))`` (or f′ keeps one sign and s*
    is an end). The distance is ``√f(s*)``.

    **Overlapping.** The box minus the segment is a zonotope with generators ``e₁, e₂, e₃``
    (the box's edges) and d, so its facet normals are among ``±e_k`` and
    ``±(d × e_k)/|d × e_k|``; the origin is inside it iff every support
    ``h(n) = Σ_k h_k |n_k| − min(n·P, n·Q)`` over these twelve directions is positive, and
    then the penetration depth is the smallest (the origin's distance to the boundary):
    ``sd = −min h(n)``. It is computed where the distance above is below 1e-12 m.
    """
    P, Q, half = np.broadcast_arrays(P, Q, half)
    d = Q - P
    shape = P.shape[1:]
    s_lo, g_lo = np.zeros(shape), np.zeros(shape)
    s_hi, g_hi = np.ones(shape), np.zeros(shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        candidates = [np.zeros(shape), np.ones(shape)]
        for k in range(3):
            candidates += [(half[k] - P[k]) / d[k], (-half[k] - P[k]) / d[k]]
    for b in candidates:
        b = np.where(np.isfinite(b), np.clip(b, 0.0, 1.0), 0.0)
        g = (_excess(P[0] + b * d[0], half[0]) * d[0] + _excess(P[1] + b * d[1], half[1]) * d[1]
             + _excess(P[2] + b * d[2], half[2]) * d[2])
        low = (g <= 0.0) & (b >= s_lo)
        s_lo = np.where(low, b, s_lo)
        g_lo = np.where(low, g, g_lo)
        high = (g >= 0.0) & (b <= s_hi)
        s_hi = np.where(high, b, s_hi)
        g_hi = np.where(high, g, g_hi)
    slope = g_hi - g_lo
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(slope > 0.0, s_lo - g_lo * (s_hi - s_lo) / slope, s_lo)
    s = np.clip(s, s_lo, np.maximum(s_lo, s_hi))
    f = 0.0
    for k in range(3):
        g = _excess(P[k] + s * d[k], half[k])
        f = f + g * g
    sd = np.sqrt(f)
    touching = sd <= 1e-12
    if np.any(touching):
        sd = np.asarray(sd, float).copy()
        depth = _segment_box_depth(P[:, touching], Q[:, touching], half[:, touching])
        sd[touching] = np.where(depth > 0.0, -depth, sd[touching])
    return sd


def _segment_box_depth(P: np.ndarray, Q: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``min h(n)`` over the twelve candidate facet normals (see :func:`segment_box`):
    positive iff the segment meets the box's interior, and then its penetration depth."""
    depth = np.minimum(half - np.minimum(P, Q), half + np.maximum(P, Q)).min(0)  # n = ±e_k
    d = Q - P
    zero = np.zeros_like(d[0])
    scale = 1e-12 * (1.0 + _dot(d, d))
    for components in ((zero, d[2], -d[1]), (-d[2], zero, d[0]), (d[1], -d[0], zero)):  # d × e_k
        n = np.array(components)
        norm = np.sqrt(_dot(n, n))
        ok = norm > scale
        n = n / np.where(ok, norm, 1.0)
        support = half[0] * np.abs(n[0]) + half[1] * np.abs(n[1]) + half[2] * np.abs(n[2])
        nP, nQ = _dot(n, P), _dot(n, Q)
        both = np.minimum(support - np.minimum(nP, nQ), support + np.maximum(nP, nQ))
        depth = np.where(ok, np.minimum(depth, both), depth)
    return depth


def point_cylinder(x: np.ndarray, radius: np.ndarray, half_height: np.ndarray) -> np.ndarray:
    """Signed distance from points ``x`` (``(3, ...)``, cylinder frame: axis z, centred) to the
    cylinder ``ρ = √(x² + y²) ≤ r, |z| ≤ h``.

    With ``a = ρ − r`` and ``b = |z| − h``: outside ``√(max(a, 0)² + max(b, 0)²)``, inside
    ``max(a, b)``.
    """
    a = np.hypot(x[0], x[1]) - radius
    b = np.abs(x[2]) - half_height
    outside = np.hypot(np.maximum(a, 0.0), np.maximum(b, 0.0))
    return np.where((a > 0.0) | (b > 0.0), outside, np.maximum(a, b))


_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def segment_cylinder(P: np.ndarray, Q: np.ndarray, radius: np.ndarray, half_height: np.ndarray,
                     iterations: int = 64) -> np.ndarray:
    """``min_s sd(P + s (Q − P), cylinder)`` over s ∈ [0, 1] (cylinder frame, ``(3, ...)``).

    The signed distance to a convex set is convex, and so is its restriction to a segment:
    golden-section search finds the minimiser within ``0.618^64 ≈ 4e-14`` of [0, 1] (the
    distance then within about that times the segment's length). When the result is
    positive it is the distance between the segment and the cylinder; when it is not, they
    overlap and the penetration depth is not this number (the caller asks coal).
    """
    P, Q, radius, half_height = np.broadcast_arrays(P, Q, radius, half_height)
    radius, half_height = radius[0], half_height[0]
    d = Q - P

    def f(s: np.ndarray) -> np.ndarray:
        return point_cylinder(P + s * d, radius, half_height)

    lo = np.zeros(P.shape[1:])
    hi = np.ones(P.shape[1:])
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iterations):
        left = f1 < f2  # the minimum is in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x_new = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        f_new = f(x_new)
        x1, x2 = np.where(left, x_new, x2), np.where(left, x1, x_new)
        f1, f2 = np.where(left, f_new, f2), np.where(left, f1, f_new)
    return np.minimum(np.minimum(f1, f2), np.minimum(f(np.zeros_like(lo)), f(np.ones_like(lo))))
