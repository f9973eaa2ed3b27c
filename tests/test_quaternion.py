"""Quaternion algebra, conversions and kinematics against outside oracles.

Oracles: ``scipy.spatial.transform.Rotation`` (matrices, extrinsic "xyz" Euler = URDF rpy,
rotation vectors, composition, apply, magnitude), rotations by pi built by hand
(R = 2 a a^T - I), and, for the H(eps) maps, an analytic world-frame motion
R(t) = Ra(alpha(t)) Rb(beta(t)) whose angular velocity w = alpha' a + beta' Ra b and
acceleration are known in closed form, with quaternion derivatives by finite differences.

Tolerances (absolute, on unit quaternions and vectors of norm ~1):
  TOL = 1e-14 for conversions and algebra (measured worst cases over 20 000 samples:
      1.3e-15, i.e. a few ulps; TOL leaves a margin of ~10);
  Euler angles vs scipy: 1e-15 / cos(pitch), the conditioning of roll and yaw;
  finite differences: FD1 = 1e-10 for first derivatives (5-point stencil, h = 1e-3,
      measured 3e-12), FD2 = 1e-8 for second derivatives (h = 5e-3, measured 3e-9).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fondue_cli.geometry import quaternion as Q
from fondue_cli.geometry import sphere

TOL = 1e-14
FD1 = 1e-10
FD2 = 1e-8

KINDS = ["random", "random", "w_zero", "axis_pi", "near_identity", "near_pi", "negative_w"]
seeds = st.integers(0, 2**32 - 1)
kinds = st.sampled_from(KINDS)
settings_fast = settings(max_examples=200, deadline=None)


def unit(rng, n):
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def make_quat(kind: str, seed: int) -> np.ndarray:
    """Unit quaternions [w, x, y, z], including the cases that break naive formulas."""
    rng = np.random.default_rng(seed)
    if kind == "random":
        return unit(rng, 4)
    if kind == "w_zero":  # rotation by pi about a random axis
        return np.concatenate([[0.0], unit(rng, 3)])
    if kind == "axis_pi":  # rotation by pi about +-x, +-y, +-z
        q = np.zeros(4)
        q[1 + rng.integers(3)] = rng.choice([-1.0, 1.0])
        return q
    if kind == "near_identity":
        h = 0.5e-9 * rng.uniform(-1, 1)
        return np.concatenate([[math.cos(h)], math.sin(h) * unit(rng, 3)])
    if kind == "near_pi":
        h = 1e-9 * rng.uniform(-1, 1)
        return np.concatenate([[math.sin(h)], math.cos(h) * unit(rng, 3)])
    q = unit(rng, 4)
    return -q if q[0] > 0 else q


def scipy_rot(q) -> Rotation:
    return Rotation.from_quat(Q.to_xyzw(q))


def sign_free(p, q) -> float:
    """Distance between two quaternions as orientations (q ~ -q)."""
    p, q = np.asarray(p), np.asarray(q)
    return min(np.abs(p - q).max(), np.abs(p + q).max())


# ----------------------------------------------------------------------------- order


def test_xyzw_order_at_the_boundary():
    assert np.array_equal(Q.from_xyzw([0.0, 0.0, 0.0, 1.0]), Q.IDENTITY)
    assert np.array_equal(Q.to_xyzw([1.0, 2.0, 3.0, 4.0]), [2.0, 3.0, 4.0, 1.0])
    assert np.array_equal(Q.from_xyzw(Rotation.identity().as_quat()), [1, 0, 0, 0])
    qs = np.random.default_rng(0).normal(size=(2, 5, 4))
    assert np.array_equal(Q.from_xyzw(Q.to_xyzw(qs)), qs)
    # scipy's 90 deg about z is [0, 0, sin 45, cos 45] in xyzw
    q = Q.from_xyzw(Rotation.from_euler("z", 90, degrees=True).as_quat())
    assert np.abs(q - [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]).max() <= TOL
    with pytest.raises(ValueError):
        Q.from_xyzw([1.0, 2.0, 3.0])


# ----------------------------------------------------------------------------- algebra


def test_hamilton_units():
    one, i, j, k = np.eye(4)
    assert np.array_equal(Q.multiply(i, i), -one)
    assert np.array_equal(Q.multiply(j, j), -one)
    assert np.array_equal(Q.multiply(k, k), -one)
    assert np.array_equal(Q.multiply(i, j), k)
    assert np.array_equal(Q.multiply(j, k), i)
    assert np.array_equal(Q.multiply(k, i), j)
    assert np.array_equal(Q.multiply(j, i), -k)
    assert np.array_equal(Q.multiply(Q.multiply(i, j), k), -one)  # ijk = -1


@settings_fast
@given(ka=kinds, sa=seeds, kb=kinds, sb=seeds)
def test_multiply_is_scipy_composition(ka, sa, kb, sb):
    a, b = make_quat(ka, sa), make_quat(kb, sb)
    ab = Q.multiply(a, b)
    assert sign_free(ab, Q.from_xyzw((scipy_rot(a) * scipy_rot(b)).as_quat())) <= TOL
    assert np.abs(Q.E(a) @ b - ab).max() <= TOL
    v = np.array([0.3, -1.2, 2.0])
    assert np.abs(Q.rotate(ab, v) - Q.rotate(a, Q.rotate(b, v))).max() <= TOL


@settings_fast
@given(seed=seeds)
def test_conjugate_and_inverse(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=4) * rng.uniform(0.1, 10.0)  # not unit
    assert np.abs(Q.multiply(p, Q.inverse(p)) - Q.IDENTITY).max() <= TOL
    assert np.abs(Q.multiply(Q.inverse(p), p) - Q.IDENTITY).max() <= TOL
    q = Q.normalize(p)
    assert abs(np.linalg.norm(q) - 1.0) <= 1e-15
    assert np.abs(Q.inverse(q) - Q.conjugate(q)).max() <= 1e-15
    assert np.array_equal(Q.conjugate(q), q * [1, -1, -1, -1])


def test_zero_quaternion_raises():
    for f in (Q.normalize, Q.inverse, Q.to_matrix):
        with pytest.raises(ValueError):
            f(np.zeros(4))
        with pytest.raises(ValueError):
            f(np.zeros((3, 4)))
    with pytest.raises(ValueError):
        Q.from_axis_angle(np.zeros(3), 1.0)


# ----------------------------------------------------------------------------- matrices


@settings_fast
@given(kind=kinds, seed=seeds)
def test_to_matrix_matches_scipy(kind, seed):
    q = make_quat(kind, seed)
    R = Q.to_matrix(q)
    assert np.abs(R - scipy_rot(q).as_matrix()).max() <= TOL
    assert np.abs(Q.to_matrix(-q) - R).max() == 0.0
    assert np.abs(R @ R.T - np.eye(3)).max() <= TOL
    v = np.array([1.0, -2.0, 0.5])
    assert np.abs(R @ v - Q.rotate(q, v)).max() <= TOL


@settings_fast
@given(kind=kinds, seed=seeds)
def test_from_matrix_matches_scipy_with_w_nonnegative(kind, seed):
    R = scipy_rot(make_quat(kind, seed)).as_matrix()  # matrix from the oracle
    q = Q.from_matrix(R)
    assert q[0] >= 0.0
    assert abs(np.linalg.norm(q) - 1.0) <= 1e-15
    assert sign_free(q, Q.from_xyzw(Rotation.from_matrix(R).as_quat())) <= TOL
    assert np.abs(Q.to_matrix(q) - R).max() <= TOL


@settings(max_examples=100, deadline=None)
@given(seed=seeds)
def test_from_matrix_rotations_by_pi(seed):
    """Real part 0: the thesis's A.6 formula divides by 4 eps_0 = 0 here."""
    a = unit(np.random.default_rng(seed), 3)
    R = 2.0 * np.outer(a, a) - np.eye(3)  # rotation by pi about a, built by hand
    q = Q.from_matrix(R)
    assert abs(q[0]) <= TOL
    assert sign_free(q, np.concatenate([[0.0], a])) <= TOL
    assert sign_free(q, Q.from_xyzw(Rotation.from_matrix(R).as_quat())) <= TOL


def test_from_matrix_axis_flips_exactly():
    assert np.array_equal(Q.from_matrix(np.diag([1.0, -1.0, -1.0])), [0, 1, 0, 0])
    assert np.array_equal(Q.from_matrix(np.diag([-1.0, 1.0, -1.0])), [0, 0, 1, 0])
    assert np.array_equal(Q.from_matrix(np.diag([-1.0, -1.0, 1.0])), [0, 0, 0, 1])
    assert np.array_equal(Q.from_matrix(np.eye(3)), [1, 0, 0, 0])
    with pytest.raises(ValueError):
        Q.from_matrix(np.full((3, 3), np.nan))
    with pytest.raises(ValueError):
        Q.from_matrix(np.full((2, 3, 3), np.nan))


# ----------------------------------------------------------------------------- rpy


angles = st.floats(-math.pi, math.pi)
pitches = st.one_of(
    st.floats(-math.pi / 2, math.pi / 2),
    st.sampled_from([math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-9, -math.pi / 2 + 1e-12]),
)


@settings_fast
@given(r=angles, p=pitches, y=angles)
def test_from_rpy_is_urdf_and_scipy_extrinsic_xyz(r, p, y):
    q = Q.from_rpy(r, p, y)
    assert sign_free(q, Q.from_xyzw(Rotation.from_euler("xyz", [r, p, y]).as_quat())) <= TOL
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    assert np.abs(Q.to_matrix(q) - Rz @ Ry @ Rx).max() <= TOL


@settings_fast
@given(r=angles, p=pitches, y=angles)
def test_to_rpy_matches_scipy_and_recomposes(r, p, y):
    q = Q.from_rpy(r, p, y)
    rpy = Q.to_rpy(q)
    assert -math.pi < rpy[0] <= math.pi and -math.pi < rpy[2] <= math.pi
    assert -math.pi / 2 <= rpy[1] <= math.pi / 2
    diff_sign = np.array([math.remainder(d, 2 * math.pi) for d in Q.to_rpy(-q) - rpy])
    assert np.abs(diff_sign).max() <= TOL  # q and -q: same angles
    assert Q.angle_between(Q.from_rpy(*rpy), q) <= TOL  # always, gimbal lock included
    if abs(p) < math.pi / 2 - 1e-3:
        ref = Rotation.from_euler("xyz", [r, p, y]).as_euler("xyz")
        diff = np.array([math.remainder(d, 2 * math.pi) for d in rpy - ref])
        assert np.abs(diff).max() <= TOL + 1e-15 / math.cos(p)  # conditioning 1/cos(pitch)


@pytest.mark.parametrize("p", [math.pi / 2, -math.pi / 2])
@pytest.mark.filterwarnings("ignore:Gimbal lock detected")
def test_to_rpy_gimbal_lock_sets_yaw_to_zero_like_scipy(p):
    q = Q.from_rpy(0.3, p, -1.1)
    rpy = Q.to_rpy(q)
    assert rpy[2] == 0.0 and abs(rpy[1] - p) <= TOL
    assert Q.angle_between(Q.from_rpy(*rpy), q) <= TOL
    ref = Rotation.from_euler("xyz", [0.3, p, -1.1]).as_euler("xyz")
    assert np.abs([math.remainder(d, 2 * math.pi) for d in rpy - ref]).max() <= TOL


# ----------------------------------------------------------------------------- axis-angle


@settings_fast
@given(seed=seeds, angle=st.one_of(st.floats(-2 * math.pi, 2 * math.pi, allow_subnormal=False),
                                    st.sampled_from([0.0, 1e-300, 1e-9, math.pi, -math.pi])))
def test_axis_angle_matches_scipy_rotvec(seed, angle):
    """Angles down to 1e-300 (hypot, not sqrt of squares); subnormal angles are excluded:
    the quaternion itself then holds only ~12 significant digits."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    q = Q.from_axis_angle(axis, angle)
    rotvec = axis / np.linalg.norm(axis) * angle
    assert sign_free(q, Q.from_xyzw(Rotation.from_rotvec(rotvec).as_quat())) <= TOL
    ax, th = Q.to_axis_angle(q)
    assert 0.0 <= th <= math.pi
    assert abs(np.linalg.norm(ax) - 1.0) <= TOL
    ref = Rotation.from_quat(Q.to_xyzw(q)).as_rotvec()
    assert abs(th - np.linalg.norm(ref)) <= TOL
    assert sign_free(Q.from_axis_angle(ax, th), q) <= TOL
    if 1e-6 < th < math.pi - 1e-6:  # at pi, +-axis are the same rotation
        assert np.abs(ax - ref / np.linalg.norm(ref)).max() <= 1e-9


def test_axis_angle_identity_and_pi():
    ax, th = Q.to_axis_angle(Q.IDENTITY)
    assert th == 0.0 and np.array_equal(ax, [1.0, 0.0, 0.0])
    ax, th = Q.to_axis_angle([0.0, 0.0, -1.0, 0.0])
    assert th == math.pi and np.array_equal(ax, [0.0, -1.0, 0.0])


# ----------------------------------------------------------------------------- rotate, angle


@settings_fast
@given(kind=kinds, seed=seeds)
def test_rotate_matches_scipy_apply(kind, seed):
    q = make_quat(kind, seed)
    vs = np.random.default_rng(seed + 1).normal(size=(6, 3))
    tol = TOL * max(1.0, np.abs(vs).max())  # relative to the size of v
    assert np.abs(Q.rotate(q, vs) - scipy_rot(q).apply(vs)).max() <= tol
    for v in vs:
        assert np.abs(Q.rotate(q, v) - scipy_rot(q).apply(v)).max() <= tol


@settings_fast
@given(ka=kinds, sa=seeds, kb=kinds, sb=seeds)
def test_angle_between_matches_scipy_and_is_twice_the_S3_distance(ka, sa, kb, sb):
    a, b = make_quat(ka, sa), make_quat(kb, sb)
    th = Q.angle_between(a, b)
    assert 0.0 <= th <= math.pi
    assert abs(th - (scipy_rot(a).inv() * scipy_rot(b)).magnitude()) <= 1e-12
    assert Q.angle_between(a, -b) == th and Q.angle_between(-a, b) == th  # double cover
    aligned = Q.hemisphere_align(a, b)
    assert a @ aligned >= 0.0
    assert abs(sphere.distance(a, aligned) - th / 2) <= TOL
    assert abs(np.linalg.norm(Q.log_orientation(a, b)) - th / 2) <= TOL


@settings(max_examples=100, deadline=None)
@given(kind=kinds, seed=seeds, exponent=st.integers(3, 12))
def test_rotation_of_angle_theta_is_at_S3_distance_theta_over_2(kind, seed, exponent):
    """Near-identical pairs included: theta down to 1e-12, b built by the oracle."""
    rng = np.random.default_rng(seed)
    a = make_quat(kind, seed)
    theta = 10.0 ** -exponent if rng.uniform() < 0.5 else rng.uniform(0, math.pi)
    rotvec = unit(rng, 3) * theta
    b = Q.from_xyzw((Rotation.from_rotvec(rotvec) * scipy_rot(a)).as_quat())
    assert abs(Q.angle_between(a, b) - theta) <= 1e-15 + 1e-12 * theta
    assert abs(sphere.distance(a, Q.hemisphere_align(a, b)) - theta / 2) <= 1e-15 + 1e-12 * theta
    u = Q.log_orientation(a, b)
    assert abs(a @ u) <= TOL
    assert sign_free(sphere.exp(a, u), b) <= TOL


@settings_fast
@given(kind=kinds, seed=seeds)
def test_near_antipodal_quaternions_are_near_identical_orientations(kind, seed):
    """x^T y = -1 + 1e-12 on S^3: far apart on the sphere, 2.8e-6 rad apart as rotations."""
    rng = np.random.default_rng(seed + 1)
    x = make_quat(kind, seed)
    t = rng.normal(size=4)
    for _ in range(2):
        t -= (x @ t) * x
    t /= np.linalg.norm(t)
    delta = math.sqrt(2e-12)
    y = -(math.cos(delta) * x + math.sin(delta) * t)
    assert abs(x @ y + 1.0 - 1e-12) <= 1e-15
    assert abs(Q.angle_between(x, y) - 2 * delta) <= 1e-15
    u = Q.log_orientation(x, y)
    assert np.abs(u - delta * t).max() <= 1e-15  # the short way, toward -y
    assert abs(np.linalg.norm(sphere.log(x, y)) - (math.pi - delta)) <= TOL  # sphere: long way
    assert np.abs(sphere.exp(x, u) + y).max() <= TOL


# ----------------------------------------------------------------------------- double cover


@settings_fast
@given(seed=seeds, n=st.integers(0, 30))
def test_make_continuous_never_flips(seed, n):
    rng = np.random.default_rng(seed)
    # a smooth path, then random sign flips
    base = np.array([Q.from_axis_angle([1.0, 2.0, 0.5], 0.3 * i) for i in range(n)]).reshape(n, 4)
    flips = rng.choice([-1.0, 1.0], size=n)
    qs = base * flips[:, None]
    out = Q.make_continuous(qs)
    assert out.shape == qs.shape
    if n:
        assert np.all(np.sum(out[1:] * out[:-1], axis=-1) >= 0.0)
        assert np.array_equal(out[0], qs[0])
        c = np.sum(out * qs, axis=-1)
        assert np.abs(np.abs(c) - 1.0).max() <= TOL  # each row is +-its input
        assert np.abs(out - base * flips[0]).max() <= TOL
        ref = -qs[0]
        assert np.array_equal(Q.make_continuous(qs, reference=ref)[0], -qs[0])


def test_log_orientation_is_the_short_way_for_both_signs():
    x = Q.from_rpy(0.1, 0.2, 0.3)
    y = Q.multiply(Q.from_axis_angle([0, 0, 1], 0.5), x)  # 0.5 rad away
    for yy in (y, -y):
        u = Q.log_orientation(x, yy)
        assert abs(np.linalg.norm(u) - 0.25) <= TOL
    assert np.abs(Q.log_orientation(x, y) - Q.log_orientation(x, -y)).max() <= TOL
    # pure sphere log of -y takes the long way: pi - 0.25
    assert abs(np.linalg.norm(sphere.log(x, -y)) - (math.pi - 0.25)) <= TOL


def thesis_log(x, y):
    """Thesis §2.3.2 Log with d = arccos(x^T y) - pi when x^T y < 0 (the rejected rule)."""
    c = float(x @ y)
    d = math.acos(c) - math.pi if c < 0 else math.acos(c)
    v = y - c * x
    return d * v / np.linalg.norm(v)


def thesis_transport(x, y, v):
    """Thesis §2.3.2 transport, fed with the thesis Log (and its signed distance)."""
    u, w = thesis_log(x, y), thesis_log(y, x)
    d = np.linalg.norm(u)
    return v - (u @ v) / d**2 * (u + w)


def test_thesis_double_cover_rule_is_not_a_sphere_log():
    """Why sphere.log does not use it, and where its intent lives instead."""
    x = np.array([1.0, 0.0, 0.0, 0.0])
    t = np.array([0.0, 0.6, 0.0, 0.8])

    def y_at(theta):
        return math.cos(theta) * x + math.sin(theta) * t

    y = y_at(2.0)  # x^T y < 0
    # 1. Exp o Log is not the identity: it lands on -y
    assert np.abs(sphere.exp(x, thesis_log(x, y)) + y).max() <= TOL
    assert np.abs(sphere.exp(x, sphere.log(x, y)) - y).max() <= TOL
    # 2. discontinuous across x^T y = 0 (theta = pi/2): a jump of ~pi in T_x
    lo, hi = y_at(math.pi / 2 - 1e-9), y_at(math.pi / 2 + 1e-9)
    assert np.linalg.norm(thesis_log(x, hi) - thesis_log(x, lo)) > 3.0
    assert np.linalg.norm(sphere.log(x, hi) - sphere.log(x, lo)) <= 3e-9
    # 3. its "distance" is negative
    assert math.acos(float(x @ y)) - math.pi < 0
    # 4. its intent (short way round for orientations) is log_orientation
    assert np.abs(Q.log_orientation(x, y) - thesis_log(x, y)).max() <= TOL
    # 5. flipping a quaternion without its derivative reverses the angular velocity
    w = np.array([0.3, -0.2, 0.9])
    qdot = Q.quat_rate(y, w)
    assert np.abs(Q.angular_velocity(-y, qdot) + w).max() <= TOL
    assert np.abs(Q.angular_velocity(-y, -qdot) - w).max() <= TOL
    # 6. the thesis's transport ignores the rule: it moves the velocity of y along the
    #    long geodesic y -> x, while its Log moved the point to -y; the consistent pair for
    #    -y is (-y, -qdot) transported from -y, and the two disagree
    assert np.abs(thesis_transport(y, x, qdot) - sphere.transport(y, x, qdot)).max() <= TOL
    consistent = sphere.transport(-y, x, -qdot)
    assert np.abs(thesis_transport(y, x, qdot) - consistent).max() > 0.1
    v = np.array([0.0, 0.0, 1.0, 0.0])  # tangent at y, orthogonal to span(x, y)
    assert np.abs(thesis_transport(y, x, v) + sphere.transport(-y, x, -v)).max() <= TOL


# ----------------------------------------------------------------------------- H(eps) maps


@settings_fast
@given(kind=kinds, seed=seeds)
def test_H_identities(kind, seed):
    q = make_quat(kind, seed)
    Hq = Q.H(q)
    assert Hq.shape == (3, 4)
    assert np.abs(Hq @ Hq.T - np.eye(3)).max() <= TOL
    assert np.abs(Hq @ q).max() <= TOL
    a = np.random.default_rng(seed).normal(size=4)
    # why the thesis's H(eps_dot) eps_dot term vanishes; a is not unit: tolerance ~ ||a||^2
    assert np.abs(Q.H(a) @ a).max() <= TOL * max(1.0, a @ a)
    w = np.random.default_rng(seed + 1).normal(size=3)
    pure = np.concatenate([[0.0], w])
    assert np.abs(Hq.T @ w - Q.multiply(pure, q)).max() <= TOL  # world frame
    assert np.abs(Q.quat_rate(q, w) - 0.5 * Hq.T @ w).max() <= TOL
    assert abs(q @ Q.quat_rate(q, w)) <= TOL
    assert np.abs(Q.angular_velocity(q, Q.quat_rate(q, w)) - w).max() <= TOL


class Motion:
    """R(t) = Ra(alpha(t)) Rb(beta(t)) about fixed world axes a, b (scipy evaluates it).

    World angular velocity w = alpha' a + beta' Ra(alpha) b and
    w' = alpha'' a + beta'' Ra b + alpha' beta' (a x Ra b), in closed form.
    """

    def __init__(self, seed: int):
        rng = np.random.default_rng(seed)
        self.a, self.b = unit(rng, 3), unit(rng, 3)
        self.c = rng.uniform(0.3, 1.5, size=4)

    def alpha(self, t, k=0):
        c0, c1 = self.c[0], self.c[1]
        return [c0 * math.sin(c1 * t) + 0.4 * t, c0 * c1 * math.cos(c1 * t) + 0.4,
                -c0 * c1**2 * math.sin(c1 * t)][k]

    def beta(self, t, k=0):
        c2, c3 = self.c[2], self.c[3]
        return [c2 * math.cos(c3 * t) - 0.3 * t**2, -c2 * c3 * math.sin(c3 * t) - 0.6 * t,
                -c2 * c3**2 * math.cos(c3 * t) - 0.6][k]

    def rotation(self, t):
        Ra = Rotation.from_rotvec(self.alpha(t) * self.a)
        return Ra * Rotation.from_rotvec(self.beta(t) * self.b)

    def q(self, t, ref=None):
        q = Q.from_xyzw(self.rotation(t).as_quat())
        return q if ref is None or q @ ref >= 0 else -q

    def w(self, t):
        Rab = Rotation.from_rotvec(self.alpha(t) * self.a).apply(self.b)
        return self.alpha(t, 1) * self.a + self.beta(t, 1) * Rab

    def wdot(self, t):
        Rab = Rotation.from_rotvec(self.alpha(t) * self.a).apply(self.b)
        return (self.alpha(t, 2) * self.a + self.beta(t, 2) * Rab
                + self.alpha(t, 1) * self.beta(t, 1) * np.cross(self.a, Rab))

    def qdot_fd(self, t, h=1e-3):
        r = self.q(t)
        f = [self.q(t + k * h, r) for k in (-2, -1, 1, 2)]
        return (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)

    def qddot_fd(self, t, h=5e-3):
        r = self.q(t)
        f = [self.q(t + k * h, r) for k in (-2, -1, 0, 1, 2)]
        return (-f[0] + 16 * f[1] - 30 * f[2] + 16 * f[3] - f[4]) / (12 * h * h)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, t=st.floats(-3.0, 3.0))
def test_H_maps_against_finite_differences_of_a_world_frame_motion(seed, t):
    m = Motion(seed)
    q, w, wdot = m.q(t), m.w(t), m.wdot(t)
    qdot, qddot = m.qdot_fd(t), m.qddot_fd(t)
    # the oracle is world frame: R' R^T = [w]x (finite differences of scipy matrices)
    h = 1e-4
    Rdot = (m.rotation(t + h).as_matrix() - m.rotation(t - h).as_matrix()) / (2 * h)
    W = Rdot @ m.rotation(t).as_matrix().T
    assert np.abs(np.array([W[2, 1], W[0, 2], W[1, 0]]) - w).max() <= 1e-7
    # eps_dot = 1/2 H^T w and w = 2 H eps_dot
    assert np.abs(Q.quat_rate(q, w) - qdot).max() <= FD1
    assert np.abs(Q.angular_velocity(q, qdot) - w).max() <= FD1
    # the body-frame formula would be wrong for this motion (the test can tell them apart)
    body = 0.5 * Q.multiply(q, np.concatenate([[0.0], w]))
    assert np.abs(body - qdot).max() > 1e-6 or np.linalg.norm(np.cross(w, Q.rotate(q, w))) < 1e-6
    # eps_ddot from (w, w_dot), and w_dot from (eps, eps_dot, eps_ddot)
    assert np.abs(Q.quat_accel(q, w, wdot) - qddot).max() <= FD2
    assert np.abs(Q.angular_accel(q, qdot, qddot) - wdot).max() <= FD2
    # the thesis's product-rule form, term by term
    qd = Q.quat_rate(q, w)
    product_rule = 0.5 * (Q.H(qd).T @ w + Q.H(q).T @ wdot)
    assert np.abs(Q.quat_accel(q, w, wdot) - product_rule).max() <= TOL
    thesis = 2 * (Q.H(qd) @ qd + Q.H(q) @ Q.quat_accel(q, w, wdot))
    assert np.abs(Q.angular_accel(q, qd, Q.quat_accel(q, w, wdot)) - thesis).max() <= TOL
    assert np.abs(thesis - wdot).max() <= TOL * 100


def test_body_frame_is_distinguished():
    """A fixed case where world- and body-frame formulas differ by O(1)."""
    q = Q.from_axis_angle([1.0, 0.0, 0.0], math.pi / 2)
    w = np.array([0.0, 0.0, 1.0])
    world = 0.5 * Q.multiply(np.concatenate([[0.0], w]), q)
    body = 0.5 * Q.multiply(q, np.concatenate([[0.0], w]))
    assert np.abs(Q.quat_rate(q, w) - world).max() <= TOL
    assert np.abs(world - body).max() > 0.1


# ----------------------------------------------------------------------------- batches


def test_batched_calls_equal_single_calls():
    rng = np.random.default_rng(7)
    qs = np.concatenate([rng.normal(size=(9, 4)), [[0, 1, 0, 0], [0, 0, 0, -1], [1, 0, 0, 0]]])
    qs = Q.normalize(qs)
    ps = Q.normalize(rng.normal(size=qs.shape))
    vs = rng.normal(size=(len(qs), 3))
    ws = rng.normal(size=(len(qs), 3))
    wds = rng.normal(size=(len(qs), 3))
    qds = rng.normal(size=qs.shape)
    Rs = Q.to_matrix(qs)
    lock = np.array([math.pi / 2, -math.pi / 2])
    rpy_lock = Q.from_rpy(np.array([0.3, 0.2]), lock, np.array([1.0, -2.0]))

    def close(batch, singles, tol=1e-15):
        singles = np.array(singles)
        assert batch.shape == singles.shape
        assert np.abs(batch - singles).max() <= tol

    close(Q.multiply(qs, ps), [Q.multiply(a, b) for a, b in zip(qs, ps)])
    close(Q.multiply(qs[0], ps), [Q.multiply(qs[0], b) for b in ps])
    close(Q.E(qs), [Q.E(q) for q in qs])
    close(Q.H(qs), [Q.H(q) for q in qs])
    close(Rs, [Q.to_matrix(q) for q in qs])
    close(Q.from_matrix(Rs), [Q.from_matrix(R) for R in Rs])
    close(Q.from_matrix(Rs.reshape(3, 4, 3, 3)).reshape(-1, 4), [Q.from_matrix(R) for R in Rs])
    close(Q.rotate(qs, vs), [Q.rotate(q, v) for q, v in zip(qs, vs)])
    close(Q.to_rpy(qs), [Q.to_rpy(q) for q in qs])
    close(Q.to_rpy(rpy_lock), [Q.to_rpy(q) for q in rpy_lock])
    rpy = Q.to_rpy(qs)
    close(Q.from_rpy(rpy[:, 0], rpy[:, 1], rpy[:, 2]), [Q.from_rpy(*r) for r in rpy])
    axes, angs = Q.to_axis_angle(qs)
    singles = [Q.to_axis_angle(q) for q in qs]
    close(axes, [s[0] for s in singles])
    close(angs, [s[1] for s in singles])
    close(Q.from_axis_angle(axes, angs), [Q.from_axis_angle(a, t) for a, t in zip(axes, angs)])
    close(Q.angle_between(qs, ps), [Q.angle_between(a, b) for a, b in zip(qs, ps)])
    close(Q.hemisphere_align(qs, ps), [Q.hemisphere_align(a, b) for a, b in zip(qs, ps)])
    close(Q.quat_rate(qs, ws), [Q.quat_rate(q, w) for q, w in zip(qs, ws)])
    close(Q.angular_velocity(qs, qds), [Q.angular_velocity(q, d) for q, d in zip(qs, qds)])
    close(Q.quat_accel(qs, ws, wds), [Q.quat_accel(q, w, d) for q, w, d in zip(qs, ws, wds)])
    close(Q.angular_accel(qs, qds, qds), [Q.angular_accel(q, d, d) for q, d in zip(qs, qds)])
    close(Q.normalize(qs * 3.0), [Q.normalize(q * 3.0) for q in qs])
    close(Q.inverse(qs * 3.0), [Q.inverse(q * 3.0) for q in qs])
