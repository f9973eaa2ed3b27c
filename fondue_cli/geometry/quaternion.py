r"""Unit quaternions for orientations (thesis §2.1.1, §2.3.3, appendix A).

Conventions (the only ones inside fondue)
-----------------------------------------
* Order ``q = [w, x, y, z]`` (scalar first), the thesis's eps = [eps_0, eps_1, eps_2, eps_3].
  This module is the one place that knows other orders: PyBullet, Pinocchio, scipy and
  Rerun use ``[x, y, z, w]``; convert at the boundary with :func:`from_xyzw` / :func:`to_xyzw`.
* Hamilton product (appendix A.4): i^2 = j^2 = k^2 = ijk = -1, ij = k.
* A unit quaternion q is the orientation of a body frame in the world frame: its rotation
  matrix R = :func:`to_matrix` (q) has the body axes as columns (thesis fig. 2.2) and
  :func:`rotate` (q, v) = q [0, v] q^* = R v maps body coordinates to world coordinates.
  q and -q are the same orientation (see :func:`hemisphere_align`).
* Angular velocity w is expressed in the **world frame** (spatial angular velocity):

      q_dot = 1/2 [0, w] (x) q,         R_dot = [w]_x R,

  and H(q) of the thesis (§2.3.3) is consistent with it: 1/2 H(q)^T w = 1/2 [0, w] (x) q.
  (A body-frame omega_b = R^T w would give q_dot = 1/2 q (x) [0, omega_b] instead.)

Shapes: functions take arrays with the component axis last, ``(..., 4)`` for quaternions,
``(..., 3)`` for vectors, ``(..., 3, 3)`` for matrices, and broadcast over leading axes.
A single quaternion (1-D array) takes a scalar path (Python floats) that is cheap enough
for a 1 kHz loop. Unit-norm inputs are assumed unless a docstring says otherwise.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from . import sphere

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
"""The identity quaternion eps_I = 1 (appendix A.2), read-only."""
IDENTITY.flags.writeable = False

GIMBAL_TOL = 1e-14
""":func:`to_rpy` treats |pitch| as exactly pi/2 when the indeterminate half of the
quaternion has relative norm below this (the rotation error it costs is < 1e-13 rad)."""

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])
_CONJ.flags.writeable = False
_WXYZ_FROM_XYZW = [3, 0, 1, 2]
_XYZW_FROM_WXYZ = [1, 2, 3, 0]


# --------------------------------------------------------------------------- helpers


def _array(a: ArrayLike, n: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape[-1:] != (n,):
        raise ValueError(f"{name} must have shape (..., {n}), got {a.shape}")
    return a


def _split(a: np.ndarray) -> list:
    """Components along the last axis: Python floats for 1-D input, else views."""
    if a.ndim == 1:
        return a.tolist()
    return [a[..., i] for i in range(a.shape[-1])]


def _stack(*c) -> np.ndarray:
    """Inverse of :func:`_split`: components -> array with the component axis last."""
    if all(isinstance(v, float) for v in c):
        return np.array(c)
    return np.stack(np.broadcast_arrays(*c), axis=-1)


def _matrix(rows: list[list]) -> np.ndarray:
    """Entries (rows of components) -> array (..., n_rows, n_cols)."""
    flat = [v for r in rows for v in r]
    if all(isinstance(v, float) for v in flat):
        return np.array(rows)
    flat = np.broadcast_arrays(*flat)
    return np.stack(flat, axis=-1).reshape(flat[0].shape + (len(rows), len(rows[0])))


def _wrap(a):
    """Angle(s) in (-2 pi, 2 pi] -> (-pi, pi], without touching values already inside."""
    if isinstance(a, float):
        if a > math.pi:
            return a - 2.0 * math.pi
        if a <= -math.pi:
            return a + 2.0 * math.pi
        return a
    return np.where(a > np.pi, a - 2.0 * np.pi, np.where(a <= -np.pi, a + 2.0 * np.pi, a))


# --------------------------------------------------------------------------- order


def from_xyzw(v: ArrayLike) -> np.ndarray:
    """``[x, y, z, w]`` (PyBullet, Pinocchio, scipy, Rerun) -> fondue's ``[w, x, y, z]``."""
    return _array(v, 4, "v")[..., _WXYZ_FROM_XYZW]


def to_xyzw(q: ArrayLike) -> np.ndarray:
    """fondue's ``[w, x, y, z]`` -> ``[x, y, z, w]`` (PyBullet, Pinocchio, scipy, Rerun)."""
    return _array(q, 4, "q")[..., _XYZW_FROM_WXYZ]


# --------------------------------------------------------------------------- algebra


def normalize(q: ArrayLike) -> np.ndarray:
    r"""q / ||q||, the unit quaternion of the same orientation. Raises on a zero norm."""
    q = _array(q, 4, "q")
    if q.ndim == 1:
        n = math.hypot(*q.tolist())  # no underflow for tiny q
        if not 0.0 < n < math.inf:
            raise ValueError(f"cannot normalize quaternion {q}")
        return q / n
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    if not np.all((n > 0.0) & np.isfinite(n)):
        raise ValueError("cannot normalize a zero or non-finite quaternion")
    return q / n


def conjugate(q: ArrayLike) -> np.ndarray:
    r"""Conjugate q^* = [w, -x, -y, -z] (appendix A.3)."""
    return _array(q, 4, "q") * _CONJ


def inverse(q: ArrayLike) -> np.ndarray:
    r"""Inverse q^{-1} = q^* / ||q||^2 (appendix A.5); equals q^* for a unit quaternion."""
    q = _array(q, 4, "q")
    n2 = np.sum(q * q, axis=-1, keepdims=True)
    if not np.all(n2 > 0.0):
        raise ValueError("a zero quaternion has no inverse")
    return q * _CONJ / n2


def multiply(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    r"""Hamilton product a (x) b = E(a) b (appendix A.4), broadcast over leading axes.

    Composition of orientations: rotate(a (x) b, v) = rotate(a, rotate(b, v)).
    """
    aw, ax, ay, az = _split(_array(a, 4, "a"))
    bw, bx, by, bz = _split(_array(b, 4, "b"))
    return _stack(
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def E(q: ArrayLike) -> np.ndarray:
    r"""Left-multiplication matrix of appendix A.4: q (x) p = E(q) p, shape (..., 4, 4).

    E(q) = [[w, -x, -y, -z],
            [x,  w, -z,  y],
            [y,  z,  w, -x],
            [z, -y,  x,  w]]
    """
    w, x, y, z = _split(_array(q, 4, "q"))
    return _matrix([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def rotate(q: ArrayLike, v: ArrayLike) -> np.ndarray:
    r"""Rotate v by the unit quaternion q: vec(q [0, v] q^*) = R(q) v.

    Evaluated as t = 2 u x v, v' = v + w t + u x t with q = [w, u] (15 multiplications).
    """
    w, x, y, z = _split(_array(q, 4, "q"))
    a, b, c = _split(_array(v, 3, "v"))
    tx = 2.0 * (y * c - z * b)
    ty = 2.0 * (z * a - x * c)
    tz = 2.0 * (x * b - y * a)
    return _stack(
        a + w * tx + (y * tz - z * ty),
        b + w * ty + (z * tx - x * tz),
        c + w * tz + (x * ty - y * tx),
    )


def angle_between(a: ArrayLike, b: ArrayLike) -> float | np.ndarray:
    r"""Rotation angle theta in [0, pi] of a^{-1} (x) b, the angle between two orientations.

    With d = a^* (x) b = [d_w, d_v]: theta = 2 atan2(||d_v||, |d_w|), which is accurate near
    0 and pi and treats q and -q as the same orientation (|d_w|). It equals twice the S^3
    distance after alignment: theta = 2 sphere.distance(a, hemisphere_align(a, b)).
    Unit inputs are not required (atan2 is scale invariant).
    """
    w, x, y, z = _split(multiply(conjugate(a), b))
    if isinstance(w, float):
        return 2.0 * math.atan2(math.hypot(x, y, z), abs(w))
    return 2.0 * np.arctan2(np.hypot(np.hypot(x, y), z), np.abs(w))


# --------------------------------------------------------------------------- conversions


def to_matrix(q: ArrayLike) -> np.ndarray:
    r"""Rotation matrix R(q), shape (..., 3, 3): R v = rotate(q, v).

    With s = 2 / ||q||^2 (so that a slightly non-unit q still gives an orthogonal R):

        R = [[1 - s(y^2 + z^2),  s(xy - wz),        s(xz + wy)],
             [s(xy + wz),        1 - s(x^2 + z^2),  s(yz - wx)],
             [s(xz - wy),        s(yz + wx),        1 - s(x^2 + y^2)]]
    """
    q = _array(q, 4, "q")
    w, x, y, z = _split(q)
    n2 = w * w + x * x + y * y + z * z
    if not np.all(n2 > 0.0):
        raise ValueError("a zero quaternion is not a rotation")
    s = 2.0 / n2
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return _matrix(
        [
            [1.0 - (yy + zz), xy - wz, xz + wy],
            [xy + wz, 1.0 - (xx + zz), yz - wx],
            [xz - wy, yz + wx, 1.0 - (xx + yy)],
        ]
    )


def from_matrix(R: ArrayLike) -> np.ndarray:
    r"""Unit quaternion with w >= 0 of a rotation matrix, shape (..., 3, 3) -> (..., 4).

    Shepperd's method (the trace-branching method the thesis points to in appendix A.6;
    its own formula divides by 4 eps_0, which is 0 for every rotation by pi). For a
    rotation matrix, K = 4 q q^T is linear in R:

        K = [[1 + tr,     r21 - r12,          r02 - r20,          r10 - r01],
             [r21 - r12,  1 + r00 - r11 - r22, r01 + r10,          r02 + r20],
             [r02 - r20,  r01 + r10,          1 - r00 + r11 - r22, r12 + r21],
             [r10 - r01,  r02 + r20,          r12 + r21,          1 - r00 - r11 + r22]]

    (indices from 0). Take the row k with the largest diagonal K_kk = 4 q_k^2 (>= 1, the
    largest of tr, r00, r11, r22) and q = K_k / (2 sqrt(K_kk)): no small divisor ever.
    The result is normalised (absorbs float32 or rounding noise in R) and its sign chosen
    so that w >= 0; when w = 0 exactly, the largest-magnitude component is positive.
    R is not checked for orthogonality (this runs at 1 kHz); NaN entries raise ValueError.
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (..., 3, 3), got {R.shape}")
    if R.ndim == 2:
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        tr = r00 + r11 + r22
        if tr >= r00 and tr >= r11 and tr >= r22:
            t = 1.0 + tr
            row = (t, r21 - r12, r02 - r20, r10 - r01)
        elif r00 >= r11 and r00 >= r22:
            t = 1.0 + r00 - r11 - r22
            row = (r21 - r12, t, r01 + r10, r02 + r20)
        elif r11 >= r22:
            t = 1.0 - r00 + r11 - r22
            row = (r02 - r20, r01 + r10, t, r12 + r21)
        else:
            t = 1.0 - r00 - r11 + r22
            row = (r10 - r01, r02 + r20, r12 + r21, t)
        if not t > 0.0:
            raise ValueError(f"not a rotation matrix: {R.tolist()}")
        q = np.array(row)
        n = math.sqrt(float(q @ q))
        return q / (n if row[0] >= 0.0 else -n)
    r = [[R[..., i, j] for j in range(3)] for i in range(3)]
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    tr = r00 + r11 + r22
    K = _matrix(
        [
            [1.0 + tr, r21 - r12, r02 - r20, r10 - r01],
            [r21 - r12, 1.0 + r00 - r11 - r22, r01 + r10, r02 + r20],
            [r02 - r20, r01 + r10, 1.0 - r00 + r11 - r22, r12 + r21],
            [r10 - r01, r02 + r20, r12 + r21, 1.0 - r00 - r11 + r22],
        ]
    )
    k = np.argmax(np.stack([tr, r00, r11, r22], axis=-1), axis=-1)
    q = np.take_along_axis(K, k[..., None, None], axis=-2)[..., 0, :]
    if not np.all(np.take_along_axis(q, k[..., None], axis=-1) > 0.0):
        raise ValueError("not a rotation matrix")
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    return q / np.where(q[..., :1] >= 0.0, n, -n)


def from_rpy(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    r"""Quaternion of fixed-axis roll, pitch, yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll).

    This is URDF's ``rpy`` and scipy's extrinsic ``"xyz"``: rotate about world x by roll,
    then world y by pitch, then world z by yaw; q = q_z(yaw) (x) q_y(pitch) (x) q_x(roll).
    With c_a = cos(a/2), s_a = sin(a/2):

        w = c_y c_p c_r + s_y s_p s_r        x = c_y c_p s_r - s_y s_p c_r
        y = c_y s_p c_r + s_y c_p s_r        z = s_y c_p c_r - c_y s_p s_r
    """
    if isinstance(roll, (int, float)) and isinstance(pitch, (int, float)) and isinstance(yaw, (int, float)):
        cos, sin = math.cos, math.sin
        r, p, y = 0.5 * float(roll), 0.5 * float(pitch), 0.5 * float(yaw)
    else:
        cos, sin = np.cos, np.sin
        r, p, y = (0.5 * np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = cos(r), sin(r), cos(p), sin(p), cos(y), sin(y)
    return _stack(
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )


def to_rpy(q: ArrayLike) -> np.ndarray:
    r"""Fixed-axis [roll, pitch, yaw] (rad) of q, inverse of :func:`from_rpy`, shape (..., 3).

    Ranges: roll, yaw in (-pi, pi], pitch in [-pi/2, pi/2]. Computed from the quaternion
    directly (Bernardes & Viollet 2022), which stays accurate near the gimbal lock where
    the matrix formula pitch = asin(-r20) loses half the digits. From :func:`from_rpy`:

        w + y = (c_p + s_p) cos((yaw - roll)/2)     z - x = (c_p + s_p) sin((yaw - roll)/2)
        w - y = (c_p - s_p) cos((yaw + roll)/2)     z + x = (c_p - s_p) sin((yaw + roll)/2)

    so with a = atan2(z - x, w + y), b = atan2(z + x, w - y), A = ||(w + y, z - x)||,
    B = ||(w - y, z + x)||: yaw = a + b, roll = b - a, pitch = 2 atan2(A - B, A + B).
    Gimbal lock: at pitch = +pi/2 (B = 0) only yaw - roll is defined, at -pi/2 (A = 0) only
    yaw + roll; there we return yaw = 0, as scipy and ROS tf do (when the vanishing norm is
    below :data:`GIMBAL_TOL` relative). Sign invariant: to_rpy(-q) = to_rpy(q) (to rounding).
    """
    w, x, y, z = _split(_array(q, 4, "q"))
    if isinstance(w, float):
        a = math.atan2(z - x, w + y)
        b = math.atan2(z + x, w - y)
        A = math.hypot(w + y, z - x)
        B = math.hypot(w - y, z + x)
        pitch = 2.0 * math.atan2(A - B, A + B)
        tol = GIMBAL_TOL * (A + B)
        if B <= tol:
            roll, yaw = -2.0 * a, 0.0
        elif A <= tol:
            roll, yaw = 2.0 * b, 0.0
        else:
            roll, yaw = b - a, a + b
        return np.array([_wrap(roll), pitch, _wrap(yaw)])
    a = np.arctan2(z - x, w + y)
    b = np.arctan2(z + x, w - y)
    A = np.hypot(w + y, z - x)
    B = np.hypot(w - y, z + x)
    pitch = 2.0 * np.arctan2(A - B, A + B)
    tol = GIMBAL_TOL * (A + B)
    up, down = B <= tol, (A <= tol) & ~(B <= tol)
    roll = np.where(up, -2.0 * a, np.where(down, 2.0 * b, b - a))
    yaw = np.where(up | down, 0.0, a + b)
    return np.stack([_wrap(roll), pitch, _wrap(yaw)], axis=-1)


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    r"""q = [cos(angle/2), sin(angle/2) axis / ||axis||] (thesis §2.1.1), broadcast.

    Any real angle (rad) is accepted; |angle| > pi gives w < 0 (same orientation as the
    short rotation, and continuous in the angle). Raises on a zero axis.
    """
    axis = _array(axis, 3, "axis")
    if axis.ndim == 1 and isinstance(angle, (int, float)):
        ax, ay, az = axis.tolist()
        n = math.hypot(ax, ay, az)
        if not n > 0.0:
            raise ValueError("rotation axis must be non-zero")
        h = 0.5 * float(angle)
        sh = math.sin(h)
        return np.array([math.cos(h), sh * (ax / n), sh * (ay / n), sh * (az / n)])
    n = np.hypot(np.hypot(axis[..., :1], axis[..., 1:2]), axis[..., 2:])
    if not np.all(n > 0.0):
        raise ValueError("rotation axis must be non-zero")
    h = 0.5 * np.asarray(angle, dtype=float)[..., None]
    c, s = np.broadcast_arrays(np.cos(h), np.sin(h) * axis / n)
    return np.concatenate([c[..., :1], s], axis=-1)


def to_axis_angle(q: ArrayLike) -> tuple[np.ndarray, float | np.ndarray]:
    r"""Unit axis and angle in [0, pi] of the orientation q: (axis (..., 3), angle (...)).

    angle = 2 atan2(||v||, |w|) with q = [w, v], axis = sign(w) v / ||v|| (sign(0) = +1),
    so q and -q give the same result. For the identity (v = 0) the axis is [1, 0, 0].
    At angle = pi (w = 0) the axis and its opposite are the same rotation; we return
    v / ||v||.
    """
    w, x, y, z = _split(_array(q, 4, "q"))
    if isinstance(w, float):
        s = math.hypot(x, y, z)  # hypot: no underflow at angles ~1e-160
        angle = 2.0 * math.atan2(s, abs(w))
        if s == 0.0:
            return np.array([1.0, 0.0, 0.0]), angle
        if w < 0.0:
            s = -s
        return np.array([x / s, y / s, z / s]), angle  # x / s, not x * (1 / s): subnormals
    s = np.hypot(np.hypot(x, y), z)
    angle = 2.0 * np.arctan2(s, np.abs(w))
    f = np.where(w >= 0.0, 1.0, -1.0) * np.where(s > 0.0, s, 1.0)
    axis = np.stack([x / f, y / f, z / f], axis=-1)
    axis = np.where((s > 0.0)[..., None], axis, np.array([1.0, 0.0, 0.0]))
    return axis, angle


# --------------------------------------------------------------------------- kinematics


def H(q: ArrayLike) -> np.ndarray:
    r"""The 3x4 matrix H(eps) of thesis §2.3.3, shape (..., 3, 4).

    H(q) = [[-x,  w, -z,  y],
            [-y,  z,  w, -x],
            [-z, -y,  x,  w]]

    Linear in q; for unit q: H H^T = I_3 and H q = 0 (rows span T_q S^3), and
    H(q)^T w = [0, w] (x) q, the world-frame convention of this module. Also H(a) a = 0
    for every a (this is why the thesis's H(eps_dot) eps_dot term vanishes).
    """
    w, x, y, z = _split(_array(q, 4, "q"))
    return _matrix([[-x, w, -z, y], [-y, z, w, -x], [-z, -y, x, w]])


def _Ht_times(q: np.ndarray, v: np.ndarray, scale: float) -> np.ndarray:
    """scale * H(q)^T v, without building H."""
    w, x, y, z = _split(q)
    a, b, c = _split(v)
    return _stack(
        scale * (-x * a - y * b - z * c),
        scale * (w * a + z * b - y * c),
        scale * (-z * a + w * b + x * c),
        scale * (y * a - x * b + w * c),
    )


def _H_times(q: np.ndarray, v: np.ndarray, scale: float) -> np.ndarray:
    """scale * H(q) v, without building H."""
    w, x, y, z = _split(q)
    a, b, c, d = _split(v)
    return _stack(
        scale * (-x * a + w * b - z * c + y * d),
        scale * (-y * a + z * b + w * c - x * d),
        scale * (-z * a - y * b + x * c + w * d),
    )


def quat_rate(q: ArrayLike, w: ArrayLike) -> np.ndarray:
    r"""Quaternion derivative eps_dot = 1/2 H(eps)^T w (thesis §2.3.3), shape (..., 4).

    w is the angular velocity in the world frame; equivalently eps_dot = 1/2 [0, w] (x) eps.
    The result is tangent to S^3 at eps (eps^T eps_dot = 0).
    """
    return _Ht_times(_array(q, 4, "q"), _array(w, 3, "w"), 0.5)


def angular_velocity(q: ArrayLike, qdot: ArrayLike) -> np.ndarray:
    r"""World-frame angular velocity w = 2 H(eps) eps_dot (thesis §2.3.3), shape (..., 3).

    The inverse of :func:`quat_rate` for unit eps (H H^T = I); a component of eps_dot
    along eps (not a rotation) is ignored since H eps = 0. Note w(-eps, -eps_dot) = w.
    """
    return _H_times(_array(q, 4, "q"), _array(qdot, 4, "qdot"), 2.0)


def quat_accel(q: ArrayLike, w: ArrayLike, wdot: ArrayLike) -> np.ndarray:
    r"""Quaternion second derivative eps_ddot from w and w_dot (world frame), (..., 4).

    Differentiating eps_dot = 1/2 H(eps)^T w with H linear (H_dot(eps) = H(eps_dot), §2.3.3):

        eps_ddot = 1/2 (H(eps_dot)^T w + H(eps)^T w_dot)
                 = 1/2 H(eps)^T w_dot - 1/4 ||w||^2 eps,

    since H(eps_dot)^T w = [0, w] (x) eps_dot = 1/2 [0, w] (x) [0, w] (x) eps = -1/2 ||w||^2 eps.
    """
    o1, o2, o3 = _split(_array(w, 3, "w"))
    a, b, c = _split(_array(wdot, 3, "wdot"))
    qw, qx, qy, qz = _split(_array(q, 4, "q"))
    k = -0.25 * (o1 * o1 + o2 * o2 + o3 * o3)
    return _stack(
        0.5 * (-qx * a - qy * b - qz * c) + k * qw,
        0.5 * (qw * a + qz * b - qy * c) + k * qx,
        0.5 * (-qz * a + qw * b + qx * c) + k * qy,
        0.5 * (qy * a - qx * b + qw * c) + k * qz,
    )


def angular_accel(q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike) -> np.ndarray:
    r"""World-frame angular acceleration w_dot from eps, eps_dot, eps_ddot, shape (..., 3).

    The thesis (§2.3.3) differentiates w = 2 H(eps) eps_dot:

        w_dot = 2 (H(eps_dot) eps_dot + H(eps) eps_ddot) = 2 H(eps) eps_ddot,

    because H(a) a = 0 for every a, so the first term vanishes identically and ``qdot``
    does not enter the result (it is checked for shape only). As for
    :func:`angular_velocity`, the part of eps_ddot along eps (= -||eps_dot||^2 eps for a unit
    trajectory) is ignored.
    """
    _array(qdot, 4, "qdot")
    return _H_times(_array(q, 4, "q"), _array(qddot, 4, "qddot"), 2.0)


# --------------------------------------------------------------------------- double cover


def hemisphere_align(reference: ArrayLike, q: ArrayLike) -> np.ndarray:
    r"""Whichever of q and -q is closer to ``reference`` on S^3 (q if q^T reference >= 0).

    q and -q are the same orientation; picking the one in the reference's hemisphere makes
    the S^3 geodesic between them the shortest rotation (length theta/2 <= pi/2, theta the
    rotation angle). If you also carry derivatives of q, flip them with the same sign:
    (q, q_dot, q_ddot) -> (-q, -q_dot, -q_ddot) describes the same motion, whereas flipping q
    alone reverses the angular velocity (w = 2 H(q) q_dot is odd in q). Broadcasts.
    """
    reference = _array(reference, 4, "reference")
    q = _array(q, 4, "q")
    if reference.ndim == 1 and q.ndim == 1:
        return q.copy() if float(reference @ q) >= 0.0 else -q
    dot = np.sum(reference * q, axis=-1, keepdims=True)
    return np.where(dot < 0.0, -q, q)


def log_orientation(x: ArrayLike, y: ArrayLike) -> np.ndarray:
    r"""Orientation error of y seen from x, in T_x S^3: sphere.log(x, hemisphere_align(x, y)).

    The short-way Log: its norm is theta/2 in [0, pi/2], theta = :func:`angle_between` (x, y),
    and log_orientation(x, y) = log_orientation(x, -y). This is what the thesis's
    "arccos(x^T y) - pi when x^T y < 0" rule (§2.3.2) was after, done in the orientation layer
    so that :mod:`~fondue_cli.geometry.sphere` stays a valid sphere (see its docstring).
    Exp_x of it returns hemisphere_align(x, y), the representative of y next to x.
    Single quaternions only.
    """
    return sphere.log(x, hemisphere_align(x, y))


def make_continuous(qs: ArrayLike, reference: ArrayLike | None = None) -> np.ndarray:
    r"""Flip signs in a sequence (N, 4) so that consecutive quaternions have q_i^T q_{i+1} >= 0.

    out_i = c_i q_i with c_i = +-1, c_0 = 1 (or the sign aligning q_0 with ``reference``),
    c_i = c_{i-1} sign(q_{i-1}^T q_i). Each orientation is unchanged; the sequence no longer
    jumps across S^3, so differences, Logs and interpolation between neighbours take the
    short way. To flip derivatives with it, ``c = np.sign(np.sum(out * qs, axis=-1))`` is
    the +-1 used for each row: (q_i, q_dot_i) -> (c_i q_i, c_i q_dot_i).
    """
    qs = _array(qs, 4, "qs")
    if qs.ndim != 2:
        raise ValueError(f"qs must have shape (N, 4), got {qs.shape}")
    if qs.shape[0] == 0:
        return qs.copy()
    c0 = 1.0
    if reference is not None:
        c0 = 1.0 if float(_array(reference, 4, "reference") @ qs[0]) >= 0.0 else -1.0
    step = np.where(np.sum(qs[1:] * qs[:-1], axis=-1) < 0.0, -1.0, 1.0)
    c = c0 * np.concatenate([[1.0], np.cumprod(step)])
    return qs * c[:, None]


# --------------------------------------------------------------------------- rotation vectors


def from_rotvec(v: ArrayLike) -> np.ndarray:
    r"""q = Exp(v): the rotation by angle ||v|| about v/||v||, broadcast over (..., 3).

    On S^3 this is the exponential map at the identity of the tangent vector [0, v/2]:
    from_rotvec(v) (x) q = sphere.exp(q, 1/2 [0, v] (x) q), a geodesic of length ||v||/2
    (thesis 2.3.2). Series for small angles: no 0/0 at v = 0.
    """
    v = _array(v, 3, "rotation vector")
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    h = 0.5 * th
    small = th < 1e-6
    # sin(h)/th = 1/2 - th^2/48 + ... near 0
    s = np.where(small, 0.5 - th * th / 48.0, np.sin(h) / np.where(small, 1.0, th))
    return np.concatenate([np.cos(h), s * v], axis=-1)


def to_rotvec(q: ArrayLike) -> np.ndarray:
    r"""v = Log(q): the rotation vector of q with angle ||v|| in [0, pi], broadcast.

    q and -q give the same v (the hemisphere w >= 0 is used), so this is the Log of the
    *orientation*, the shortest rotation; at exactly pi the axis sign is that of q's
    vector part with w = +0.
    """
    q = _array(q, 4, "quaternion")
    q = np.where(q[..., :1] < 0.0, -q, q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    vec = q[..., 1:]
    sn = np.linalg.norm(vec, axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(sn, w)
    small = sn < 1e-9
    # angle/sin(angle/2) -> 2 (1 + sn^2/6 ...) near 0
    f = np.where(small, 2.0 / np.where(w > 0, w, 1.0) * (1.0 + sn * sn / 6.0),
                 ang / np.where(small, 1.0, sn))
    return f * vec
