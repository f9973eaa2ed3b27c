"""Is a perturbed kitchen physically sensible? Everything on the table, nothing overlapping.

Seen from above, every object with a shape covers a convex polygon per shape (its main
shape and each of its ``parts``): the convex hull of the shape's corners (a box's 8, a
cylinder's two rims of 24 points, a sphere's equator) placed at the object's pose and
projected on the table. A kitchen is sensible when

* every footprint lies on the table (when the scene has one);
* no two footprints of different groups (:func:`~fondue_cli.task.scene_edit.group`: the pot
  with its burner and probe is one) come closer than :data:`CLEARANCE` — by the separating
  axis theorem: two convex polygons are apart by at least ``s`` when their projections on
  one of their edges' normals are ``s`` apart — except pairs that already overlapped as the
  scene was written;
* no footprint comes within :data:`BASE_RADIUS` of an arm's base (where the Panda stands).
"""

from __future__ import annotations

import math

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.task.scene import ObjectSpec, Scene
from fondue_cli.task.scene_edit import group

CLEARANCE = 0.01  # m, between the footprints of two groups
BASE_RADIUS = 0.15  # m, the disc around an arm's base that nothing may cover
_RIM = 24  # points on a cylinder's rim


def _corners(shape: dict) -> np.ndarray:
    """Points whose convex hull covers the shape, in its own frame (n, 3)."""
    kind = shape["type"]
    if kind == "box":
        hx, hy, hz = (0.5 * float(v) for v in shape["size"])
        return np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    r = float(shape["radius"])
    # the circumscribed polygon (vertices at r / cos(pi/n)) covers the circle
    a = np.linspace(0.0, 2.0 * math.pi, _RIM, endpoint=False)
    rr = r / math.cos(math.pi / _RIM)
    rim = np.stack([rr * np.cos(a), rr * np.sin(a), np.zeros_like(a)], axis=1)
    if kind == "sphere":
        return rim
    h = 0.5 * float(shape["height"])
    return np.concatenate([rim + [0.0, 0.0, -h], rim + [0.0, 0.0, h]])


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(map(tuple, np.round(points, 9))))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def footprints(obj: ObjectSpec) -> list[np.ndarray]:
    """The object's footprint polygons on the table (world xy), one per shape."""
    if not obj.shape:
        return []
    R = quat.to_matrix(obj.orientation)
    out = []
    for shape, p, q in [(obj.shape, np.zeros(3), np.array([1.0, 0, 0, 0]))] + list(obj.parts):
        pts = _corners(shape) @ quat.to_matrix(q).T + p  # in the object's frame
        world = pts @ R.T + obj.position
        out.append(_hull(world[:, :2]))
    return out


def gap(a: np.ndarray, b: np.ndarray) -> float:
    """A lower bound of the distance between two convex polygons (m); ≤ 0 when they overlap.

    The largest separation of their projections over the normals of both polygons' edges
    (exact when they overlap or when the closest features are an edge and a vertex)."""
    best = -math.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        norms = np.linalg.norm(normals, axis=1)
        normals = normals[norms > 1e-12] / norms[norms > 1e-12, None]
        pa, pb = a @ normals.T, b @ normals.T
        sep = np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))
        best = max(best, float(sep.max()))
    return best


def _groups(scene: Scene) -> dict[str, str]:
    """object name -> the name of its group (a movable object, or itself)."""
    out = {n: n for n in scene.objects}
    for name, o in scene.objects.items():
        if o.mass > 0:
            for member in group(scene, name):
                out[member] = name
    return out


def problems(scene: Scene, nominal: Scene, bases: dict | None = None) -> list[str]:
    """What makes ``scene`` (a perturbation of ``nominal``) physically impossible; [] if nothing.

    ``bases`` are where the arms really stand (default: the scene's)."""
    out: list[str] = []
    prints = {n: footprints(o) for n, o in scene.objects.items()}
    prints = {n: p for n, p in prints.items() if p}
    table = scene.table
    if table is not None:
        lo, hi = table.center - 0.5 * table.size, table.center + 0.5 * table.size
        for name, polys in prints.items():
            pts = np.concatenate(polys)
            if np.any(pts < lo - 1e-9) or np.any(pts > hi + 1e-9):
                out.append(f"'{name}' is not on the table")
    groups = _groups(nominal)
    nominal_prints = {n: footprints(o) for n, o in nominal.objects.items() if n in prints}
    names = sorted(prints)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if groups.get(a) == groups.get(b):
                continue
            g = min(gap(p, q) for p in prints[a] for q in prints[b])
            if g < CLEARANCE:
                if min(gap(p, q) for p in nominal_prints[a] for q in nominal_prints[b]) <= 0.0:
                    continue  # the scene was written so (an object on another)
                out.append(f"'{a}' and '{b}' " + ("overlap" if g <= 0 else f"are {g * 100:.1f} cm apart "
                                                  f"(at least {CLEARANCE * 100:.0f} cm)"))
    for arm, (p, _) in (bases or scene.bases).items():
        c = np.asarray(p, float)[:2]
        for name, polys in prints.items():
            d = min(_distance_to_polygon(c, poly) for poly in polys)
            if d < BASE_RADIUS:
                out.append(f"'{name}' stands {d * 100:.0f} cm from arm '{arm}''s base "
                           f"(at least {BASE_RADIUS * 100:.0f} cm)")
    return out


def _distance_to_polygon(c: np.ndarray, poly: np.ndarray) -> float:
    """Distance from the point ``c`` to the convex polygon (0 inside)."""
    edges = np.roll(poly, -1, axis=0) - poly
    rel = c - poly
    inside = np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0)
    if inside:
        return 0.0
    t = np.clip(np.einsum("ij,ij->i", rel, edges) / np.maximum(np.einsum("ij,ij->i", edges, edges), 1e-18), 0, 1)
    closest = poly + t[:, None] * edges
    return float(np.min(np.linalg.norm(c - closest, axis=1)))
