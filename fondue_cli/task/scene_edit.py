"""Moving, turning and resizing an object of a scene with what belongs to it.

An object's *group* is the object, its place marker (:func:`place_of`) and the fixed objects
within its footprint (the burner under the pot, the probe on its rim, the spatula's support): what a
person moving the object would move with it. Every edit returns a new :class:`Scene`.

With ``c`` the object's centre (the nominal one), an edit maps a member's pose (p, q):

* shift by d = (dx, dy):          p' = p + [dx, dy, 0]
* turn by θ about the vertical:   p' = c + R_z(θ)(p − c),  q' = q_z(θ) ⊗ q (its frames and
  parts are in its own frame, so they turn with it: the pot's handle, the bottle's grasp side)
* diameter × k (a cylinder):      radius' = k radius; the object's frames and parts at
  [k x, k y, z]; the group's other members at c + [k (p − c)_x, k (p − c)_y, (p − c)_z]
* height × k (bottom kept):       height' = k height; frames and parts at [x, y, k z];
  the object and its place marker rise by h (k − 1)/2, members above its centre (clipped on
  it) by h (k − 1), those below stay.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.task.scene import ObjectSpec, Scene


def footprint_radius(obj: ObjectSpec) -> float:
    """The radius of the disc that covers the object's main shape seen from above (m)."""
    s = obj.shape or {}
    if s.get("type") == "box":
        return 0.5 * float(np.hypot(*s["size"][:2]))
    return float(s.get("radius", 0.0))


def place_of(scene: Scene, name: str) -> str | None:
    """The marker where ``name`` is put back: ``NAME_place``, else a shapeless ``*_place``
    marker standing where the object stands (within 1 cm: ``bottle_place`` of ``wine_bottle``)."""
    if f"{name}_place" in scene.objects:
        return f"{name}_place"
    p = scene.objects[name].position
    for other in scene.objects.values():
        if other.name.endswith("_place") and other.shape is None and other.mass <= 0 \
                and float(np.linalg.norm(other.position - p)) <= 0.01:
            return other.name
    return None


def group(scene: Scene, name: str) -> list[str]:
    """The object, its place marker and the fixed objects within its footprint (+2 cm)."""
    obj = scene.objects[name]
    out = [name]
    place = place_of(scene, name)
    if place is not None:
        out.append(place)
    r = footprint_radius(obj) + 0.02
    for other in scene.objects.values():
        if other.name in out or other.mass > 0 or other.name.endswith("_place"):
            continue
        if float(np.hypot(*(other.position[:2] - obj.position[:2]))) <= r:
            out.append(other.name)
    return out


#: The vertical: turns on the table are about it.
Z = (0.0, 0.0, 1.0)


def _replace(scene: Scene, objects: dict[str, ObjectSpec]) -> Scene:
    return dataclasses.replace(scene, objects=objects)


def shift(scene: Scene, name: str, d: tuple[float, float], members: list[str] | None = None) -> Scene:
    """The scene with ``name``'s group (or ``members``, ``name`` first) moved by ``d`` (m) on the table."""
    objects = dict(scene.objects)
    delta = np.array([d[0], d[1], 0.0])
    for member in members or group(scene, name):
        o = objects[member]
        objects[member] = dataclasses.replace(o, position=o.position + delta)
    return _replace(scene, objects)


def turn(scene: Scene, name: str, theta: float, members: list[str] | None = None) -> Scene:
    """The scene with ``name``'s group turned by ``theta`` (rad) about the vertical through its centre."""
    objects = dict(scene.objects)
    c = scene.objects[name].position
    qz = quat.from_axis_angle(Z, theta)
    Rz = quat.to_matrix(qz)
    for member in members or group(scene, name):
        o = objects[member]
        objects[member] = dataclasses.replace(o, position=c + Rz @ (o.position - c),
                                              orientation=quat.multiply(qz, o.orientation))
    return _replace(scene, objects)


def widen(scene: Scene, name: str, k: float, members: list[str] | None = None) -> Scene:
    """The scene with the cylinder ``name`` ``k`` times as wide (its group moved out with its rim)."""
    objects = dict(scene.objects)
    obj = scene.objects[name]
    s = dict(obj.shape or {})
    s["radius"] = float(s["radius"]) * k
    scale = np.array([k, k, 1.0])
    objects[name] = dataclasses.replace(
        obj, shape=s, frames={n: (p * scale, q) for n, (p, q) in obj.frames.items()},
        parts=tuple((shape, p * scale, q) for shape, p, q in obj.parts))
    c = obj.position
    for member in (members or group(scene, name))[1:]:
        o = objects[member]
        objects[member] = dataclasses.replace(o, position=c + (o.position - c) * scale)
    return _replace(scene, objects)


def heighten(scene: Scene, name: str, k: float, members: list[str] | None = None) -> Scene:
    """The scene with ``name`` ``k`` times as tall, its bottom where it was."""
    objects = dict(scene.objects)
    obj = scene.objects[name]
    s = dict(obj.shape or {})
    if s["type"] == "box":
        h0 = float(s["size"][2])
        s["size"] = np.array([s["size"][0], s["size"][1], h0 * k])
    else:
        h0 = float(s["height"])
        s["height"] = h0 * k
    lift = np.array([0.0, 0.0, 0.5 * h0 * (k - 1.0)])
    members = members or group(scene, name)
    scale = np.array([1.0, 1.0, k])
    objects[name] = dataclasses.replace(
        obj, shape=s, position=obj.position + lift,
        frames={n: (p * scale, q) for n, (p, q) in obj.frames.items()},
        parts=tuple((shape, p * scale, q) for shape, p, q in obj.parts))
    for member in members[1:]:
        o = objects[member]
        if member.endswith("_place"):
            objects[member] = dataclasses.replace(o, position=o.position + lift)
        elif o.position[2] > obj.position[2]:
            objects[member] = dataclasses.replace(o, position=o.position + 2.0 * lift)
    return _replace(scene, objects)


def reweigh(scene: Scene, name: str, k: float) -> Scene:
    """The scene with ``name``'s mass times ``k``."""
    objects = dict(scene.objects)
    objects[name] = dataclasses.replace(objects[name], mass=objects[name].mass * k)
    return _replace(scene, objects)


def move_base(scene: Scene, arm: str, d: tuple[float, float], theta: float) -> Scene:
    """The scene with ``arm``'s base moved by ``d`` (m) and turned by ``theta`` (rad) about the vertical."""
    bases = dict(scene.bases)
    p, q = bases[arm]
    bases[arm] = (np.asarray(p, float) + np.array([d[0], d[1], 0.0]), quat.multiply(quat.from_axis_angle(Z, theta), q))
    return dataclasses.replace(scene, bases=bases)


def far_away(scene: Scene, name: str = "cheese_pack", distance: float = 1.5) -> Scene:
    """The scene with ``name`` (and its group) moved ``distance`` along x: out of every arm's reach."""
    return shift(scene, name, (distance, 0.0))
