r"""The unit sphere S^d = {x in R^{d+1} : x^T x = 1}, d >= 1 (thesis §2.3.2).

Pure sphere geometry: exponential and logarithmic maps, geodesic distance, parallel
transport and the projection onto a tangent space T_x S^d = {u : x^T u = 0}. Points are
1-D arrays of length d + 1 (d >= 1), assumed unit to within rounding; tangent vectors are
1-D arrays of the same length. Nothing here knows about quaternions.

Double cover: deliberately *not* handled here
---------------------------------------------
S^3 is a sphere and x, -x are two different points of it, at distance pi. That unit
quaternions q and -q are the same orientation is a property of the map S^3 -> SO(3), and
is handled by the orientation layer (:func:`fondue_cli.geometry.quaternion.hemisphere_align`,
:func:`~fondue_cli.geometry.quaternion.log_orientation`,
:func:`~fondue_cli.geometry.quaternion.make_continuous`), which picks the representative
of y closer to x *before* calling :func:`log` and flips the derivatives with it.

The thesis (§2.3.2) instead folds the double cover into the sphere distance::

    d(x, y) = arccos(x^T y) - pi   if x^T y < 0,   arccos(x^T y) otherwise,

and uses it in Log_x(y) = d(x, y) (y - x^T y x) / ||y - x^T y x||. We do not, because:

* that d is negative for x^T y < 0, so it is not a distance, and it jumps from +pi/2 to
  -pi/2 where x^T y crosses 0;
* the resulting "Log" returns -(pi - theta) u_hat = Log_x(-y), so Exp_x(Log_x(y)) = -y,
  not y: it is not the inverse of Exp on S^d (for S^1, S^2, S^5 it is simply wrong, for
  S^3 it silently swaps the point for its antipode);
* it is discontinuous on the great sphere x^T y = 0 (the tangent vector jumps by pi);
* it swaps a point for its antipode without touching the tangent vectors that go with it.
  The thesis's transport formula does not see the rule at all (Log_x(y) and Log_y(x) enter
  as u u^T / d^2, the sign of d cancels), so it transports eps_dot along the geodesic to y
  while Log went to -y: the velocity in mu belongs to y, the point to -y. The consistent
  pair for -y is -eps_dot, transported from -y; the two differ (e.g. a velocity orthogonal
  to span(x, y) comes out with the opposite sign), and a flipped eps with an unflipped
  eps_dot gives the opposite angular velocity (w = 2 H(eps) eps_dot is odd in eps).

The thesis's intent (the orientation error never takes the long way round) is kept, in the
orientation layer: ``quaternion.log_orientation(x, y) = log(x, hemisphere_align(x, y))``
equals the thesis's Log wherever the thesis's Log is defined, and its norm is theta/2 <= pi/2
where theta is the rotation angle between the two orientations.

Numerics
--------
All maps are evaluated without 0/0: Exp uses the series sin(t)/t = 1 - t^2/6 + t^4/120 for
t < 1e-4; the angle is Kahan's theta = 2 atan2(||y - x||, ||y + x||), which is accurate to an
ulp at both ends (theta -> 0 and theta -> pi), unlike arccos(x^T y); transport uses the
reflection form, which has no trigonometric function and no division by theta. At exactly
antipodal points (||x + y|| <= ANTIPODAL_TOL) every direction is a minimising geodesic; we
pick one deterministically (see :func:`antipodal_direction`) and :func:`log` and
:func:`transport` both use it, so they stay consistent.

Single points only (1-D arrays) for :func:`exp`, :func:`log`, :func:`transport`: they are
written with scalar ``math`` for a 1 kHz loop. :func:`distance` and :func:`project_tangent`
broadcast over leading axes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

SMALL_ANGLE = 1e-4
"""Below this ||u|| (rad), :func:`exp` uses the series of sin(t)/t (error < t^6/5040)."""

ANTIPODAL_TOL = 1e-14
"""x and y count as antipodal when ||x + y|| <= this (about 50 ulps of 1)."""


def _point(x: ArrayLike, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.shape[0] < 2:
        raise ValueError(f"{name} must be a 1-D array of length d + 1 >= 2, got shape {x.shape}")
    return x


def _pair(x: ArrayLike, y: ArrayLike, xname: str = "x", yname: str = "y") -> tuple[np.ndarray, np.ndarray]:
    x = _point(x, xname)
    y = _point(y, yname)
    if x.shape != y.shape:
        raise ValueError(f"{xname}, {yname} must have the same shape, not {x.shape}, {y.shape}")
    return x, y


def project_tangent(x: ArrayLike, v: ArrayLike) -> np.ndarray:
    r"""Orthogonal projection of v onto T_x S^d: P_x v = v - (x^T v) x.

    Args:
        x: Unit vector(s), shape (..., d+1).
        v: Vector(s) of R^{d+1}, shape (..., d+1), broadcast against x.

    Returns:
        The tangent part of v at x, shape of the broadcast.
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    return v - np.sum(x * v, axis=-1, keepdims=True) * x


def distance(x: ArrayLike, y: ArrayLike) -> float | np.ndarray:
    r"""Geodesic (great-circle) distance on S^d, theta = arccos(x^T y) in [0, pi].

    Evaluated as Kahan's theta = 2 atan2(||x - y||, ||x + y||), which has full absolute
    accuracy near 0 and near pi, where arccos loses half the digits. This is the sphere
    distance: distance(q, -q) = pi. For the distance between two *orientations* use
    :func:`fondue_cli.geometry.quaternion.angle_between` (the rotation angle, = 2 times
    the S^3 distance after hemisphere alignment).

    Args:
        x: Unit vector(s), shape (..., d+1).
        y: Unit vector(s), shape (..., d+1), broadcast against x.

    Returns:
        theta, a float for single points, otherwise an array of the broadcast shape.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim == 1 and y.ndim == 1:
        d = x - y
        s = x + y
        return 2.0 * math.atan2(math.sqrt(d @ d), math.sqrt(s @ s))
    return 2.0 * np.arctan2(np.linalg.norm(x - y, axis=-1), np.linalg.norm(x + y, axis=-1))


def antipodal_direction(x: ArrayLike) -> np.ndarray:
    r"""The tangent direction used for geodesics from x to -x (where none is preferred).

    t = P_x e_k / ||P_x e_k|| with e_k the canonical basis vector of the smallest |x_k|
    (first such k on ties), so ||P_x e_k||^2 = 1 - x_k^2 >= d / (d+1) is well conditioned.
    Deterministic in x (but not continuous in x: there is no continuous choice on S^2).
    """
    x = _point(x, "x")
    k = int(np.argmin(np.abs(x)))
    t = -x[k] * x
    t[k] += 1.0
    return t / math.sqrt(t @ t)


def exp(x: ArrayLike, u: ArrayLike) -> np.ndarray:
    r"""Exponential map Exp_x(u) = x cos||u|| + (u / ||u||) sin||u|| (thesis §2.3.2).

    The point reached after following the geodesic from x with initial velocity u for
    unit time; ||u|| is the geodesic length travelled. Evaluated as x cos t + sinc(t) u with
    t = ||u|| and sinc(t) = sin(t)/t (series below :data:`SMALL_ANGLE`), so Exp_x(0) = x.
    The result is renormalised, which removes rounding drift when Exp is iterated.

    Args:
        x: Unit vector, shape (d+1,).
        u: Tangent vector at x (x^T u = 0; use :func:`project_tangent` if unsure),
            shape (d+1,).

    Returns:
        y = Exp_x(u), a unit vector of shape (d+1,).
    """
    x, u = _pair(x, u, "x", "u")
    t2 = float(u @ u)
    t = math.sqrt(t2)
    if t < SMALL_ANGLE:
        sinc = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
    else:
        sinc = math.sin(t) / t
    y = math.cos(t) * x + sinc * u
    return y / math.sqrt(y @ y)


def log(x: ArrayLike, y: ArrayLike) -> np.ndarray:
    r"""Logarithmic map Log_x(y) in T_x S^d (thesis §2.3.2), the inverse of :func:`exp`.

    Log_x(y) = theta (y - x^T y x) / ||y - x^T y x||, theta = distance(x, y) in [0, pi],

    the initial velocity of the shortest geodesic from x to y, so that
    Exp_x(Log_x(y)) = y and ||Log_x(y)|| = theta. The projection y - (x^T y) x is done twice
    (Gram-Schmidt re-orthogonalisation), so the result is tangent to rounding even near the
    antipode, where the direction itself is ill-conditioned (relative error ~ eps/(pi-theta),
    inherent to the problem; Exp_x of it still returns y to an ulp). The ratio theta / ||.||
    tends to 1 as theta -> 0 and is evaluated directly (both factors have full relative
    accuracy), so there is no 0/0; Log_x(x) = 0.

    Antipodal points (||x + y|| <= :data:`ANTIPODAL_TOL`): every direction is a shortest
    geodesic. We return theta * :func:`antipodal_direction` (x), a deterministic choice,
    rather than raise (this runs inside control loops). Orientation code never gets here:
    :func:`~fondue_cli.geometry.quaternion.log_orientation` aligns y first, so theta <= pi/2.

    No double-cover identification happens here: log(x, -x) has norm pi, see the module
    docstring for why the thesis's "arccos(x^T y) - pi" rule is not used.

    Args:
        x: Unit vector, shape (d+1,).
        y: Unit vector, shape (d+1,).

    Returns:
        u = Log_x(y), shape (d+1,), with x^T u = 0 and ||u|| = distance(x, y).
    """
    x, y = _pair(x, y)
    s = x + y
    m = y - x
    ns = math.sqrt(s @ s)
    theta = 2.0 * math.atan2(math.sqrt(m @ m), ns)
    if ns <= ANTIPODAL_TOL:
        return theta * antipodal_direction(x)
    v = y - float(x @ y) * x
    v -= float(x @ v) * x
    nv = math.sqrt(v @ v)
    if nv == 0.0:
        return np.zeros_like(x)
    return (theta / nv) * v


def transport(x: ArrayLike, y: ArrayLike, v: ArrayLike) -> np.ndarray:
    r"""Parallel transport Gamma_{x->y}(v) of v in T_x S^d to T_y S^d along the geodesic.

    The thesis (§2.3.2) writes it with the Log maps,

        Gamma_{x->y}(v) = v - (Log_x(y)^T v / d(x,y)^2) (Log_x(y) + Log_y(x)),

    which is 0/0 at x = y. With u_hat = Log_x(y)/theta it equals the rotation by theta in
    the plane (x, u_hat), v + (u_hat^T v)((cos theta - 1) u_hat - sin theta x), and, for v in
    T_x, the reflection about the bisector s = x + y,

        Gamma_{x->y}(v) = v - 2 (s^T v / s^T s) s,

    which is what we evaluate: no trigonometry, exact identity at x = y, singular only at
    the antipode. At the antipode (||s|| <= :data:`ANTIPODAL_TOL`) we transport along the
    geodesic that :func:`log` picks, i.e. reflect about :func:`antipodal_direction` (x).
    The result is finally projected onto T_y (removes rounding near the antipode, where
    the problem's condition number is ~1/||x + y||, and any component of v along x).

    Isometry: norms and inner products of tangent vectors are preserved;
    Gamma_{x->y}(Log_x(y)) = -Log_y(x); Gamma_{y->x} o Gamma_{x->y} = identity on T_x.

    Args:
        x: Unit vector, shape (d+1,).
        y: Unit vector, shape (d+1,).
        v: Tangent vector at x, shape (d+1,).

    Returns:
        Gamma_{x->y}(v), shape (d+1,), tangent at y.
    """
    x, y = _pair(x, y)
    v = _point(v, "v")
    if v.shape != x.shape:
        raise ValueError(f"v must have the shape of x {x.shape}, got {v.shape}")
    s = x + y
    ss = float(s @ s)
    if math.sqrt(ss) <= ANTIPODAL_TOL:
        t = antipodal_direction(x)
        w = v - (2.0 * float(t @ v)) * t
    else:
        w = v - (2.0 * float(s @ v) / ss) * s
    w -= float(y @ w) * y
    return w
