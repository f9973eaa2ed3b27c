r"""Fitting an object's known shape to the points a depth camera saw of it (plain numpy).

The points ``p_i`` (N, 3) are in the world (z up), back-projected from one depth image and
its segmentation (:func:`fondue_cli.geometry.pinhole.back_project`); ``w_i`` are the areas
each pixel covers on the surface it hit (:func:`pixel_areas`), so that sums over pixels are
integrals over surfaces whatever the camera's angle. The shapes stand upright on a known
support at height ``z_b`` (the table, a burner): their bottom is where the scene says.

**Top face.** The highest level of the points: ``z_top = median{z_i : z_i ≥ max z − δ}``
(``δ`` = :data:`TOP_BAND`), the top points ``T = {i : |z_i − z_top| ≤ δ}``. The height is
``h = z_top − z_b`` and the centre's z is ``z_b + h / 2``.

**Vertical cylinder** (:func:`fit_cylinder`). Its top is a disc of radius ``r`` about the
axis ``c = (c_x, c_y)``: the area-weighted centroid of ``T`` is ``c``,
``c = Σ_T w_i p_i,xy / Σ_T w_i``, and its area gives the radius, ``r = √(Σ_T w_i / π)``
(radius free: the sweep resizes the pot by ±20 %; a known radius is only used for the
residual when asked). Points of the side (below the top, at ``ρ_i = ‖p_i,xy − c‖ ≈ r``)
add a least-squares circle where there are enough of them (a slanted view): the centre
minimising ``Σ_S (ρ_i − r)²`` (Gauss–Newton from ``c``, radius as found from the top) is
averaged with ``c`` by the number of points. A yaw is observable only through parts off the
axis (a pot's handle): with ``P = {i : ρ_i > r + m}`` (``m`` = :data:`PART_MARGIN`) the parts' points, their centroid's
bearing ``β = atan2(ȳ − c_y, x̄ − c_x)`` less the parts' bearing in the object's frame
``β₀`` is the yaw, ``ψ = β − β₀``. Without parts the yaw is not observable (:data:`None`).

**Box** (:func:`fit_box`), of footprint ``a × b`` along its x and y axes. The top face's
area-weighted centroid is the centre; its second moment
``M = Σ_T w_i (p_i − c)(p_i − c)ᵀ / Σ_T w_i`` (2 × 2) has the eigenvalues ``a²/12`` and
``b²/12`` of a uniform rectangle, so the eigenvector ``e₁`` of the larger one is the long
side: ``ψ = atan2(e₁,y, e₁,x)`` for ``a ≥ b`` (``− π/2`` otherwise), modulo the box's
symmetry (π; π/2 for a square top, whose moments do not tell the axes: then the angle of the
minimum-area rectangle round the top's points). The top's outline is quantised by the pixels
(a 10 cm side is 16 pixels of the FondueBot's camera: up to ~3° off; the spatula's 1.5 × 3 cm
top is 4 × 8 pixels: tens of degrees); the side faces the camera sees are not, since their
points lie on the faces' planes: each refines the yaw and the centre (:func:`_refine_sides`).
Which face a side point belongs to depends on the yaw, so a start far off (a thin box, one
face seen) can settle on a wrong turn: the yaw is therefore first searched over the box's
period, ``ψ_k = ψ + k Δ`` (``Δ`` = :data:`YAW_STEP`), each with the centre that its faces give
at that yaw (:func:`_refine_sides` without turning), and the one with the smallest residual
``ρ(ψ_k)`` (below) is refined by the faces, twice. The footprint measured is
``(√(12 λ₁), √(12 λ₂))``.

**Residual**: the RMS distance of every point to the fitted surface,
``√(Σ d_i² / N)``, ``d_i`` the distance from ``p_i`` to the nearest face of the fitted solid
(inside or out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: m: points within this of the highest level are the top face (the renderer's depth is
#: exact to ~0.1 mm; a pot's handle is 1 cm below its rim)
TOP_BAND = 0.0015
#: m: points this far outside a cylinder's radius are its parts' (a handle)
PART_MARGIN = 0.01
#: fewer side points than this: the side adds nothing to the top's centre
MIN_SIDE_POINTS = 40
#: a box's side face with fewer points than this adds nothing to the top's yaw and centre
MIN_FACE_POINTS = 8
#: rad: the step of a box's yaw search over its period (module docstring)
YAW_STEP = math.radians(1.0)


@dataclass(frozen=True)
class Fit:
    """A shape fitted to points: its centre (world), yaw about the vertical (rad, None when
    the shape does not show it), the sizes measured (m), the RMS residual (m), how many
    points, and the yaw's period (rad; 0 when the yaw is not observable)."""

    position: np.ndarray
    yaw: float | None
    size: dict[str, float] = field(default_factory=dict)
    residual: float = 0.0
    points: int = 0
    symmetry: float = 2.0 * math.pi


def pixel_areas(c: np.ndarray, fx: float, fy: float, normal: np.ndarray) -> np.ndarray:
    r"""The area (m²) each pixel's ray covers on a plane of unit ``normal`` (optical frame)
    at the optical-frame points ``c`` (N, 3): ``A_i = z_i² / (f_x f_y |n · d_i|)`` with
    ``d_i = (x_i / z_i, y_i / z_i, 1)`` (a pixel subtends ``cos³α / (f_x f_y)`` sr, its range
    is ``z / cos α`` and the plane is met at ``cos β = |n · d| / ‖d‖``)."""
    z = c[:, 2]
    d = c / z[:, None]
    cos = np.abs(d @ np.asarray(normal, float))
    return z * z / (fx * fy * np.maximum(cos, 1e-3))


def top_face(points: np.ndarray, band: float = TOP_BAND) -> tuple[float, np.ndarray]:
    """``z_top`` and the mask of the top face's points (module docstring)."""
    z = points[:, 2]
    zt = float(np.median(z[z >= z.max() - band]))
    return zt, np.abs(z - zt) <= band


def _weights(points: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
    return np.ones(len(points)) if weights is None else np.asarray(weights, float)


def _circle_centre(xy: np.ndarray, c0: np.ndarray, r: float, iterations: int = 10) -> np.ndarray:
    """The centre minimising ``Σ (‖xy_i − c‖ − r)²`` (radius fixed), Gauss–Newton from ``c0``:
    residual ``e_i = ρ_i − r``, Jacobian ``∂e_i/∂c = −(xy_i − c)ᵀ / ρ_i``."""
    c = np.asarray(c0, float).copy()
    for _ in range(iterations):
        d = xy - c
        rho = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        J = -d / rho[:, None]
        e = rho - r
        step, *_ = np.linalg.lstsq(J, -e, rcond=None)
        c += step
        if float(np.linalg.norm(step)) < 1e-7:
            break
    return c


def cylinder_distance(points: np.ndarray, centre: np.ndarray, radius: float, height: float) -> np.ndarray:
    """The distance of each point to the surface of the upright cylinder (centre, radius, height)."""
    d = points - np.asarray(centre, float)
    rho = np.hypot(d[:, 0], d[:, 1])
    er = rho - radius  # > 0 outside the side
    ez = np.abs(d[:, 2]) - 0.5 * height  # > 0 above the top or below the bottom
    outside = np.hypot(np.maximum(er, 0.0), np.maximum(ez, 0.0))
    inside = np.minimum(-er, -ez)
    return np.where((er > 0) | (ez > 0), outside, inside)


def box_distance(points: np.ndarray, centre: np.ndarray, yaw: float, size: np.ndarray) -> np.ndarray:
    """The distance of each point to the surface of the box (centre, yaw about z, full sizes)."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = points - np.asarray(centre, float)
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    e = np.abs(local) - 0.5 * np.asarray(size, float)
    outside = np.linalg.norm(np.maximum(e, 0.0), axis=1)
    inside = -e.max(axis=1)
    return np.where((e > 0).any(axis=1), outside, inside)


def _rms(d: np.ndarray) -> float:
    return float(np.sqrt(np.mean(d * d))) if len(d) else 0.0


def wrap(angle: float, period: float = 2.0 * math.pi) -> float:
    """``angle`` in [−period/2, period/2)."""
    return float((angle + 0.5 * period) % period - 0.5 * period)


def fit_cylinder(points: np.ndarray, z_bottom: float, weights: np.ndarray | None = None,
                 parts: tuple[np.ndarray, ...] = ()) -> Fit:
    """An upright cylinder standing at ``z_bottom`` fitted to ``points`` (module docstring);
    ``parts``: the xy positions in the object's frame of its parts off the axis (a handle),
    whose points give the yaw."""
    points = np.asarray(points, float)
    w = _weights(points, weights)
    zt, top = top_face(points)
    wt = w[top]
    c = (wt[:, None] * points[top, :2]).sum(0) / wt.sum()
    r = math.sqrt(float(wt.sum()) / math.pi)
    rho = np.hypot(*(points[:, :2] - c).T)
    side = ~top & (points[:, 2] < zt - TOP_BAND) & (np.abs(rho - r) < 0.25 * r)
    if side.sum() >= MIN_SIDE_POINTS:
        cs = _circle_centre(points[side, :2], c, r)
        n_t, n_s = int(top.sum()), int(side.sum())
        c = (n_t * c + n_s * cs) / (n_t + n_s)
        rho = np.hypot(*(points[:, :2] - c).T)
    h = zt - z_bottom
    centre = np.array([c[0], c[1], z_bottom + 0.5 * h])
    yaw: float | None = None
    symmetry = 0.0
    outer = rho > r + PART_MARGIN
    if parts and outer.sum() >= 3:
        m = points[outer, :2].mean(0) - c
        p0 = np.mean(np.asarray(parts, float)[:, :2], axis=0)
        yaw = wrap(math.atan2(m[1], m[0]) - math.atan2(p0[1], p0[0]))
        symmetry = 2.0 * math.pi
    main = ~outer if parts else np.ones(len(points), bool)
    res = _rms(cylinder_distance(points[main], centre, r, h))
    return Fit(centre, yaw, {"radius": r, "height": h}, res, len(points), symmetry)


def _min_area_yaw(xy: np.ndarray) -> float:
    """The yaw (mod π/2) of the minimum-area rectangle round ``xy``: the hull's edge
    directions tried in turn (rotating calipers' candidates)."""
    hull = _convex_hull(xy)
    best, best_yaw = math.inf, 0.0
    for i in range(len(hull)):
        e = hull[(i + 1) % len(hull)] - hull[i]
        a = math.atan2(e[1], e[0])
        c, s = math.cos(a), math.sin(a)
        u = hull @ np.array([c, s])
        v = hull @ np.array([-s, c])
        area = float((u.max() - u.min()) * (v.max() - v.min()))
        if area < best:
            best, best_yaw = area, a
    return wrap(best_yaw, 0.5 * math.pi)


def _convex_hull(xy: np.ndarray) -> np.ndarray:
    """The hull's vertices counter-clockwise (scipy's Qhull); fewer than three points, or all
    on a line, as they are."""
    from scipy.spatial import ConvexHull, QhullError  # lazy: scipy.spatial, for a box's fit only

    pts = np.unique(np.round(xy, 9), axis=0)
    if len(pts) < 3:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]
    except QhullError:  # collinear: no area
        return pts


def _refine_sides(points: np.ndarray, c: np.ndarray, yaw: float, size: np.ndarray, zt: float,
                  z_bottom: float, turn: bool = True) -> tuple[float, np.ndarray, int]:
    r"""The yaw and centre from the box's side faces, where the camera sees them: a side
    point's xy lies exactly on its face's vertical plane (not quantised by the pixels as the
    top's outline is). In the box's frame ``(u, v) = R(−ψ)(p − c)`` a point below the top
    belongs to the face it is nearest to, ``argmax(|u| − a/2, |v| − b/2)``; a face with at
    least :data:`MIN_FACE_POINTS` points gives its direction (the principal axis of its
    points' xy; the box's turn is that direction's angle less the face's, mod π) and its
    offset (with ``n`` its outward normal, ``n · (p − c) = s/2``: the centre's component
    along ``n`` is ``mean(n · p) − s/2``). The turns are averaged weighted by the points
    (``turn=False``: the yaw kept, only the centre from the faces)."""
    below = (points[:, 2] < zt - TOP_BAND) & (points[:, 2] > z_bottom + TOP_BAND)
    xy = points[below, :2]
    if len(xy) < MIN_FACE_POINTS:
        return yaw, c, 0
    cs, sn = math.cos(yaw), math.sin(yaw)
    d = xy - c
    u = cs * d[:, 0] + sn * d[:, 1]
    v = -sn * d[:, 0] + cs * d[:, 1]
    a, b = 0.5 * float(size[0]), 0.5 * float(size[1])
    on_u = np.abs(u) - a > np.abs(v) - b  # a face of constant u (normal ±x of the box)
    turns, counts = [], []
    faces: list[tuple[int, float, float, np.ndarray]] = []  # axis, sign, half size, mean xy
    for axis, half in ((0, a), (1, b)):
        for sign in (1.0, -1.0):
            coord = u if axis == 0 else v
            sel = (on_u if axis == 0 else ~on_u) & (np.sign(coord) == sign)
            if sel.sum() < MIN_FACE_POINTS:
                continue
            f = xy[sel]
            m = f.mean(0)
            _, _, vt = np.linalg.svd(f - m, full_matrices=False)
            seen = math.atan2(vt[0, 1], vt[0, 0])  # the face's direction in the world
            face = yaw + (0.5 * math.pi if axis == 0 else 0.0)  # its direction in the box's guess
            turns.append(wrap(seen - face, math.pi))
            counts.append(int(sel.sum()))
            faces.append((axis, sign, half, m))
    if not counts:
        return yaw, c, 0
    if turn:
        yaw = yaw + float(np.average(turns, weights=counts))
    cs, sn = math.cos(yaw), math.sin(yaw)
    ex, ey = np.array([cs, sn]), np.array([-sn, cs])
    along: dict[int, list[float]] = {0: [], 1: []}  # e · c = e · m − sign · s/2 of each face
    for axis, sign, half, m in faces:
        along[axis].append(float((ex if axis == 0 else ey) @ m) - sign * half)
    cu = float(np.mean(along[0])) if along[0] else float(ex @ c)
    cv = float(np.mean(along[1])) if along[1] else float(ey @ c)
    return yaw, cu * ex + cv * ey, int(sum(counts))


def fit_box(points: np.ndarray, size: np.ndarray, z_bottom: float, weights: np.ndarray | None = None,
            yaw_hint: float = 0.0) -> Fit:
    """An upright box of nominal full ``size`` (its footprint's axes x, y) standing at
    ``z_bottom`` fitted to ``points`` (module docstring); the yaw is returned in the period
    of the box's symmetry nearest ``yaw_hint``."""
    points = np.asarray(points, float)
    size = np.asarray(size, float)
    w = _weights(points, weights)
    zt, top = top_face(points)
    wt = w[top]
    xy = points[top, :2]
    c = (wt[:, None] * xy).sum(0) / wt.sum()
    d = xy - c
    M = (wt[:, None, None] * (d[:, :, None] * d[:, None, :])).sum(0) / wt.sum()
    lam, vec = np.linalg.eigh(M)  # ascending
    e1 = vec[:, 1]
    a, b = float(size[0]), float(size[1])
    square = abs(a - b) < 0.15 * max(a, b)
    if square:
        yaw, period = _min_area_yaw(xy), 0.5 * math.pi
    else:
        yaw, period = math.atan2(e1[1], e1[0]) - (0.0 if a >= b else 0.5 * math.pi), math.pi
    h = zt - z_bottom
    full = np.array([a, b, h])
    best = (math.inf, yaw, c)
    for k in range(int(round(period / YAW_STEP))):  # the search over the period
        yk = yaw + k * YAW_STEP
        _, ck, _n = _refine_sides(points, c, yk, size, zt, z_bottom, turn=False)
        rk = _rms(box_distance(points, np.array([ck[0], ck[1], z_bottom + 0.5 * h]), yk, full))
        if rk < best[0]:
            best = (rk, yk, ck)
    _, yaw, c = best
    for _ in range(2):
        yaw, c, _n = _refine_sides(points, c, yaw, size, zt, z_bottom)
    yaw = yaw_hint + wrap(yaw - yaw_hint, period)
    centre = np.array([c[0], c[1], z_bottom + 0.5 * h])
    long_, short = math.sqrt(12.0 * max(lam[1], 0.0)), math.sqrt(12.0 * max(lam[0], 0.0))
    sx, sy = (long_, short) if a >= b else (short, long_)
    res = _rms(box_distance(points, centre, yaw, full))
    return Fit(centre, float(yaw), {"size_x": sx, "size_y": sy, "height": h}, res, len(points), period)
