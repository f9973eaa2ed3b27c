"""S^d geometry (thesis §2.3.2): Exp, Log, distance, parallel transport, for d = 1, 2, 3, 5.

Oracles that are not the code under test: points built by hand as
y = cos(theta) x + sin(theta) t with a known angle theta and unit tangent t (Gram-Schmidt
in the test), the circle S^1 in angle coordinates, and parallel transport integrated as
an ODE along the geodesic with scipy's DOP853.

Tolerances (absolute unless said otherwise), on inputs that are unit to rounding:
  TOL = 1e-14   ~ 50 ulps of 1: Exp/Log/distance/transport identities;
  ULP2 = 4.4e-16 where Exp is compared with the direct formula at small angles;
  near the antipode (pi - theta = delta) the *direction* of Log and the transport are
  ill-conditioned with condition number ~1/delta; there the bound is EPS_COND / delta
  with EPS_COND = 1e-15 (stated per test). Exp o Log stays at TOL everywhere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from fondue_cli.geometry import sphere

TOL = 1e-14
ULP2 = 2 * np.finfo(float).eps  # 4.4e-16, two ulps of numbers near 1
EPS_COND = 1e-15
DIMS = [1, 2, 3, 5]

# theta = pi - NEAR_PI_DELTA gives x^T y = -cos(delta) = -1 + 1e-12 (to rounding)
NEAR_PI_DELTA = math.sqrt(2e-12)
SPECIAL_ANGLES = [0.0, 1e-15, 1e-9, 1e-6, 1e-4, 0.5, math.pi / 2, 2.0, math.pi - 1e-3,
                  math.pi - NEAR_PI_DELTA]

dims = st.sampled_from(DIMS)
seeds = st.integers(0, 2**32 - 1)
angles = st.one_of(st.sampled_from(SPECIAL_ANGLES), st.floats(0.0, math.pi - 1e-3))
settings_fast = settings(max_examples=150, deadline=None)


def unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def tangent_unit(rng: np.random.Generator, x: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to x (two Gram-Schmidt passes)."""
    t = rng.normal(size=x.shape)
    for _ in range(2):
        t = t - (x @ t) * x
    return t / np.linalg.norm(t)


def pair(d: int, theta: float, seed: int):
    """x, t, y with y = cos(theta) x + sin(theta) t at angle theta from x."""
    rng = np.random.default_rng(seed)
    x = unit(rng, d + 1)
    t = tangent_unit(rng, x)
    y = math.cos(theta) * x + math.sin(theta) * t
    return x, t, y / np.linalg.norm(y)


# ----------------------------------------------------------------------------- distance


@settings_fast
@given(d=dims, theta=angles, seed=seeds)
def test_distance_is_the_construction_angle(d, theta, seed):
    x, _, y = pair(d, theta, seed)
    assert abs(sphere.distance(x, y) - theta) <= TOL
    assert sphere.distance(x, y) == sphere.distance(y, x)
    assert sphere.distance(x, x) == 0.0
    assert sphere.distance(x, -x) == math.pi


@settings_fast
@given(d=dims, seed=seeds)
def test_distance_triangle_inequality(d, seed):
    rng = np.random.default_rng(seed)
    a, b, c = (unit(rng, d + 1) for _ in range(3))
    assert sphere.distance(a, c) <= sphere.distance(a, b) + sphere.distance(b, c) + TOL
    assert 0.0 <= sphere.distance(a, b) <= math.pi


def test_distance_broadcasts():
    rng = np.random.default_rng(0)
    x = unit(rng, 4)
    ys = np.array([unit(rng, 4) for _ in range(7)])
    got = sphere.distance(x, ys)
    assert got.shape == (7,)
    assert np.abs(got - [sphere.distance(x, y) for y in ys]).max() <= 1e-15


def test_distance_near_identical_has_full_absolute_accuracy():
    """arccos(x^T y) would give 0 or ~1.5e-8 here; Kahan's formula gives 1e-9."""
    x, _, y = pair(3, 1e-9, 1)
    assert abs(sphere.distance(x, y) - 1e-9) <= 1e-16
    assert math.acos(min(1.0, float(x @ y))) != pytest.approx(1e-9, rel=1e-3)


# ----------------------------------------------------------------------------- exp / log


@settings_fast
@given(d=dims, theta=angles, seed=seeds)
def test_log_is_the_construction_tangent(d, theta, seed):
    x, t, y = pair(d, theta, seed)
    u = sphere.log(x, y)
    assert abs(x @ u) <= TOL  # tangent
    assert abs(np.linalg.norm(u) - sphere.distance(x, y)) <= TOL  # ||Log|| = geodesic length
    # direction: conditioning ~ 1/sin(theta) near pi
    bound = TOL + EPS_COND / max(math.pi - theta, 1e-300) * theta
    assert np.abs(u - theta * t).max() <= max(TOL, bound)


@settings_fast
@given(d=dims, theta=angles, seed=seeds)
def test_exp_of_log_returns_y(d, theta, seed):
    x, _, y = pair(d, theta, seed)
    assert np.abs(sphere.exp(x, sphere.log(x, y)) - y).max() <= TOL


@settings_fast
@given(d=dims, theta=angles, seed=seeds)
def test_exp_is_the_construction_point_and_log_inverts_it(d, theta, seed):
    x, t, y = pair(d, theta, seed)
    u = theta * t
    z = sphere.exp(x, u)
    assert np.abs(z - y).max() <= TOL
    assert abs(np.linalg.norm(z) - 1.0) <= 1e-15
    if theta <= math.pi - 1e-3:
        assert np.abs(sphere.log(x, z) - u).max() <= TOL * (1 + 1 / math.sin(max(theta, 1e-3)))


@pytest.mark.parametrize("d", DIMS)
def test_exp_log_at_zero_and_tiny(d):
    rng = np.random.default_rng(d)
    x = unit(rng, d + 1)
    assert np.array_equal(sphere.log(x, x), np.zeros(d + 1))
    assert np.abs(sphere.exp(x, np.zeros(d + 1)) - x).max() <= ULP2
    t = tangent_unit(rng, x)
    for eps in (1e-300, 1e-20, 1e-12, 1e-9, 0.9e-4, 1.1e-4):
        y = sphere.exp(x, eps * t)
        direct = math.cos(eps) * x + math.sin(eps) * t  # accurate for eps > 0
        assert np.all(np.isfinite(y))
        assert np.abs(y - direct).max() <= ULP2
        assert np.all(np.isfinite(sphere.log(x, y)))


@settings_fast
@given(d=dims, seed=seeds)
def test_near_antipodal_pairs(d, seed):
    """x^T y = -1 + 1e-12: Log takes the long way (it is a sphere), Exp o Log is exact."""
    x, t, y = pair(d, math.pi - NEAR_PI_DELTA, seed)
    assert abs(x @ y - (-1.0 + 1e-12)) <= 1e-15
    u = sphere.log(x, y)
    assert abs(np.linalg.norm(u) - (math.pi - NEAR_PI_DELTA)) <= TOL
    assert abs(x @ u) <= TOL
    assert np.abs(sphere.exp(x, u) - y).max() <= TOL
    # direction error bounded by the condition number 1/delta
    assert np.abs(u / np.linalg.norm(u) - t).max() <= EPS_COND / NEAR_PI_DELTA


@pytest.mark.parametrize("d", DIMS)
def test_exact_antipode_is_deterministic_and_valid(d):
    rng = np.random.default_rng(10 + d)
    x = unit(rng, d + 1)
    u = sphere.log(x, -x)
    assert np.array_equal(u, sphere.log(x, -x))
    assert abs(np.linalg.norm(u) - math.pi) <= TOL
    assert abs(x @ u) <= TOL
    assert np.allclose(u / math.pi, sphere.antipodal_direction(x), atol=TOL, rtol=0)
    assert np.abs(sphere.exp(x, u) + x).max() <= TOL


@settings(max_examples=100, deadline=None)
@given(a=st.floats(-math.pi, math.pi), b=st.floats(-math.pi, math.pi))
def test_circle_S1_against_angle_coordinates(a, b):
    """On S^1 Log_x(y) = wrap(b - a) (-sin a, cos a) with x = (cos a, sin a)."""
    x = np.array([math.cos(a), math.sin(a)])
    y = np.array([math.cos(b), math.sin(b)])
    delta = math.remainder(b - a, 2 * math.pi)
    if abs(abs(delta) - math.pi) < 1e-6:
        return  # near the antipode the sign of the log is a choice
    expected = delta * np.array([-math.sin(a), math.cos(a)])
    assert np.abs(sphere.log(x, y) - expected).max() <= TOL
    assert abs(sphere.distance(x, y) - abs(delta)) <= TOL


def test_sphere_is_not_folded_by_the_double_cover():
    """sphere.log is a sphere log: -x is at distance pi, not 0 (no "arccos - pi" rule)."""
    x = np.array([1.0, 0.0, 0.0, 0.0])
    y = np.array([-0.6, 0.8, 0.0, 0.0])  # x^T y < 0
    u = sphere.log(x, y)
    assert np.linalg.norm(u) == pytest.approx(math.acos(-0.6), abs=TOL)
    assert np.abs(sphere.exp(x, u) - y).max() <= TOL


def test_input_validation():
    with pytest.raises(ValueError):
        sphere.log(np.ones(3), np.ones(4))
    with pytest.raises(ValueError):
        sphere.exp(np.array([1.0]), np.array([0.0]))
    with pytest.raises(ValueError):
        sphere.log(np.eye(4), np.eye(4))


# ----------------------------------------------------------------------------- transport


def transport_ode(x, y, v):
    """Oracle: integrate the parallel-transport ODE V' = -(gamma'^T V) gamma along the geodesic.

    gamma(s) = cos(s) x + sin(s) t, s in [0, theta]. A field V is parallel on S^d iff its
    derivative is normal: V' = lambda gamma, and d/ds (gamma^T V) = 0 gives lambda = -gamma'^T V.
    """
    theta = math.acos(np.clip(x @ y, -1, 1))
    t = y - (x @ y) * x
    t /= np.linalg.norm(t)

    def rhs(s, V):
        g = math.cos(s) * x + math.sin(s) * t
        dg = -math.sin(s) * x + math.cos(s) * t
        return -(dg @ V) * g

    sol = solve_ivp(rhs, (0.0, theta), v, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


@settings(max_examples=25, deadline=None)
@given(d=dims, theta=st.floats(1e-3, math.pi - 1e-2), seed=seeds)
def test_transport_against_ode_oracle(d, theta, seed):
    x, _, y = pair(d, theta, seed)
    rng = np.random.default_rng(seed + 1)
    v = tangent_unit(rng, x) * rng.uniform(0.1, 3.0)
    assert np.abs(sphere.transport(x, y, v) - transport_ode(x, y, v)).max() <= 1e-10


@settings_fast
@given(d=dims, theta=angles, seed=seeds)
def test_transport_is_an_isometry_onto_the_tangent_space(d, theta, seed):
    x, _, y = pair(d, theta, seed)
    rng = np.random.default_rng(seed + 2)
    a = tangent_unit(rng, x) * 2.0
    b = tangent_unit(rng, x) * 0.5
    ta, tb = sphere.transport(x, y, a), sphere.transport(x, y, b)
    assert abs(y @ ta) <= TOL and abs(y @ tb) <= TOL  # tangent at y
    assert abs(np.linalg.norm(ta) - 2.0) <= TOL  # norms
    assert abs(ta @ tb - a @ b) <= TOL  # inner products
    # round trip and geodesic velocity; ill-conditioned ~1/delta near the antipode
    bound = max(TOL, 4 * EPS_COND / (math.pi - theta))
    assert np.abs(sphere.transport(y, x, ta) - a).max() <= bound
    u, w = sphere.log(x, y), sphere.log(y, x)
    assert np.abs(sphere.transport(x, y, u) + w).max() <= bound


@settings_fast
@given(d=dims, theta=st.floats(1e-6, math.pi - 1e-3), seed=seeds)
def test_transport_equals_thesis_formula(d, theta, seed):
    """Thesis §2.3.2: v - Log_x(y)^T v / d^2 (Log_x(y) + Log_y(x)), away from 0/0."""
    x, _, y = pair(d, theta, seed)
    v = tangent_unit(np.random.default_rng(seed + 3), x)
    u, w = sphere.log(x, y), sphere.log(y, x)
    dist = sphere.distance(x, y)
    thesis = v - (u @ v) / dist**2 * (u + w)
    assert np.abs(sphere.transport(x, y, v) - thesis).max() <= TOL / math.sin(theta)


@pytest.mark.parametrize("d", DIMS)
def test_transport_identity_and_antipode(d):
    rng = np.random.default_rng(20 + d)
    x = unit(rng, d + 1)
    v = tangent_unit(rng, x)
    assert np.abs(sphere.transport(x, x, v) - v).max() <= TOL
    # antipode: along the geodesic log picks, consistently with log
    tv = sphere.transport(x, -x, v)
    assert abs(np.linalg.norm(tv) - 1.0) <= TOL and abs(x @ tv) <= TOL
    u = sphere.log(x, -x)
    assert np.abs(sphere.transport(x, -x, u) + sphere.log(-x, x)).max() <= TOL
    assert np.abs(sphere.transport(-x, x, tv) - v).max() <= TOL


def test_project_tangent():
    rng = np.random.default_rng(3)
    x = unit(rng, 6)
    v = rng.normal(size=6)
    p = sphere.project_tangent(x, v)
    assert abs(x @ p) <= TOL
    assert np.abs(sphere.project_tangent(x, p) - p).max() <= TOL
    xs = np.array([unit(rng, 6) for _ in range(4)])
    assert np.abs(np.sum(xs * sphere.project_tangent(xs, v), axis=-1)).max() <= TOL
