"""Objects, poses and orientations as a task file, a scene or a recipe writes them.

Each reader returns the value, or None after recording in the :class:`Reader` what is wrong
and what would be right (docs/task-format.md, "Poses and orientations").
"""

from __future__ import annotations

import difflib
from typing import Literal

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.task import model as m
from fondue_cli.task.orientation import (  # noqa: F401 - read here by the loaders and the schema
    ORIENTATION_FORMS,
    ORIENTATION_KEYS,
    QUATERNION_NORM_TOLERANCE,
    read_orientation,
)
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar

MAX_CLEARANCE = 0.5  # m: an object's (or the planner's) clearance

# The keys of each mapping (docs/task-format.md); the JSON Schemas are made from them.
OBJECT_KEYS = Keys(("position",), ("orientation", "shape", "clearance"))
SHAPES = {"sphere": Keys(("radius",)), "box": Keys(("size",)), "cylinder": Keys(("radius", "height"))}
SHAPE_KEYS = Keys((), tuple(SHAPES))  # exactly one of them
POSE_KEYS = Keys(("position",), ("orientation", "velocity", "angular_velocity", "relative_to"))


def read_objects(r: Reader, node: YNode | None) -> dict[str, m.SceneObject]:
    """The ``objects:`` section: name -> object (position, orientation, optional shape)."""
    out: dict[str, m.SceneObject] = {}
    om = r.mapping(node, "objects", optional=node.keys() if isinstance(node, YMap) else ())
    if om is None:
        return out
    for name in om.keys():
        item = r.mapping(om.get(name), f"object '{name}'", *OBJECT_KEYS)
        if item is None:
            continue
        p = r.vector(item.get("position"), f"objects.{name}.position", unit="m")
        q = read_orientation(r, item.get("orientation"), f"objects.{name}.orientation") \
            if "orientation" in item else np.array([1.0, 0, 0, 0])
        shape = read_shape(r, item.get("shape"), name) if "shape" in item else None
        clearance = (r.number(item.get("clearance"), f"objects.{name}.clearance", lo=0.0, hi=MAX_CLEARANCE,
                              unit="m")
                     if "clearance" in item else None)
        if "clearance" in item and "shape" not in item:
            r.error(f"objects.{name}.clearance: the object has no shape to keep clear of",
                    item.get("clearance"), "give it a shape, or drop its clearance")
        if p is not None and q is not None:
            out[name] = m.SceneObject(name, p, q, shape, item.mark, clearance)
    return out


def read_shape(r: Reader, node: YNode | None, name: str) -> dict | None:
    """A shape mapping ({sphere|box|cylinder: {...}}) -> dict (or None, recorded)."""
    sm = r.mapping(node, f"objects.{name}.shape", *SHAPE_KEYS)
    if sm is None:
        return None
    if len(sm.keys()) != 1:
        r.error(f"objects.{name}.shape must be exactly one of sphere, box, cylinder", sm)
        return None
    kind = sm.keys()[0]
    spec = SHAPES[kind].required
    dm = r.mapping(sm.get(kind), f"objects.{name}.shape.{kind}", *SHAPES[kind])
    if dm is None:
        return None
    out: dict = {"type": kind}
    for key in spec:
        if key == "size":
            v = r.vector(dm.get(key), f"objects.{name}.shape.box.size", unit="m")
            if v is not None and np.any(v <= 0):
                r.error("box sizes must be positive", dm.get(key))
                v = None
        else:
            v = r.number(dm.get(key), f"objects.{name}.shape.{kind}.{key}", positive=True, unit="m")
        if v is None:
            return None
        out[key] = v
    return out


def relative_object(r: Reader, node: YMap, what: str, objects: dict[str, m.SceneObject]
                    ) -> m.SceneObject | Literal[False] | None:
    """The object named by ``relative_to`` (None when absent, False when unknown)."""
    if "relative_to" not in node:
        return None
    name = r.string(node.get("relative_to"), f"{what}.relative_to")
    if name is None:
        return False
    if name not in objects:
        known = ", ".join(objects) or "none are defined (add an `objects:` section)"
        r.error(f"{what} is relative to the unknown object '{name}'", node.get("relative_to"),
                f"known objects: {known}")
        return False
    return objects[name]


def read_pose(r: Reader, node: YNode | None, what: str, home: m.Pose | None, goal: bool,
              objects: dict[str, m.SceneObject]) -> m.Pose | None:
    """``home`` or {position, orientation, velocity, angular_velocity, relative_to}; a goal's
    velocities may be ``free``."""
    if node is None:
        return None
    if isinstance(node, YScalar) and node.value == "home":
        if home is None:
            return None
        return m.Pose(home.position, home.orientation, np.zeros(3), np.zeros(3), node.mark,
                      node.mark, "home")
    if isinstance(node, YScalar) and isinstance(node.value, str):
        r.error(f"{what} must be `home` or a pose, not the text '{node.value}'", node,
                "write `home` or {position: [x, y, z], orientation: {rpy_deg: [180, 0, 0]}}")
        return None
    pm = r.mapping(node, what, *POSE_KEYS)
    if pm is None:
        return None
    p = r.vector(pm.get("position"), f"{what}.position", unit="m")
    onode = pm.get("orientation")
    q = read_orientation(r, onode, f"{what}.orientation") if "orientation" in pm else None
    v = _rate(r, pm.get("velocity"), f"{what}.velocity", goal, "m/s")
    w = _rate(r, pm.get("angular_velocity"), f"{what}.angular_velocity", goal, "rad/s")
    rel = relative_object(r, pm, what, objects)
    if p is None or ("orientation" in pm and q is None) or v is False or w is False or rel is False:
        return None
    if rel is not None:
        Rm = quat.to_matrix(rel.orientation)
        p = rel.position + Rm @ p
        q = quat.multiply(rel.orientation, q) if q is not None else None
        v = Rm @ v if v is not None else None
        w = Rm @ w if w is not None else None
    return m.Pose(p, q, v, w, pm.mark, onode.mark if onode is not None and q is not None else None)


def _rate(r: Reader, node: YNode | None, what: str, allow_free: bool, unit: str
          ) -> np.ndarray | Literal[False] | None:
    """A velocity vector, zero when absent, None when `free` (goals only); False if bad."""
    if node is None:
        return np.zeros(3)
    if isinstance(node, YScalar) and node.value == "free":
        if allow_free:
            return None
        r.error(f"{what} cannot be `free` here: the start state is known", node,
                "give a vector or leave it out (zero)")
        return False
    v = r.vector(node, what, unit=unit)
    return False if v is None else v


#: What a contact may name besides objects and arms: the table, and parts of an arm.
ARM_PARTS = ("hand", "fingers") + tuple(f"panda_link{i}" for i in range(8)) + (
    "panda_hand", "panda_leftfinger", "panda_rightfinger")


def read_contacts(r: Reader, node: YNode | None, objects: dict[str, m.SceneObject],
                  arms: list[str]) -> tuple[tuple[str, str], ...]:
    """``allow_contact``: pairs of names that may touch — a list of pairs, or one pair as a
    flat list of two names (``allow_contact: [spatula, caquelon]``). A name is an object, an
    arm (all its links), ``table``, or ``ARM:PART`` with PART one of :data:`ARM_PARTS`
    (``right:hand`` is the hand and both fingers)."""
    seq = r.sequence(node, "allow_contact")
    if seq is None:
        return ()
    items = list(seq.items)
    if items and all(isinstance(x, YScalar) for x in items):  # one pair, flat
        pairs = [seq]
    else:
        pairs = items
    out = []
    known = sorted(objects) + list(arms) + ["table"] + [f"{a}:{p}" for a in arms for p in ("hand", "fingers")]
    for i, pair in enumerate(pairs):
        ps = r.sequence(pair, f"allow_contact[{i}]")
        if ps is None:
            continue
        if len(ps.items) != 2:
            r.error(f"allow_contact[{i}] must name two things that may touch, not {len(ps.items)}", ps,
                    "e.g. allow_contact: [spatula, caquelon], or a list of such pairs")
            continue
        names = []
        for node_name in ps.items:
            name = r.string(node_name, f"allow_contact[{i}]")
            if name is None:
                continue
            arm, sep, part = name.partition(":")
            ok = name in objects or name in arms or name == "table" or \
                (sep and arm in arms and part in ARM_PARTS)
            if not ok:
                close = difflib.get_close_matches(name, known, n=1)
                r.error(f"allow_contact[{i}]: '{name}' is neither an object, an arm, the table nor an "
                        "arm's part", node_name,
                        f"did you mean '{close[0]}'?" if close else
                        f"name one of: {', '.join(known)} (or ARM:panda_linkN)")
                continue
            names.append(name)
        if len(names) == 2:
            out.append((names[0], names[1]))
    return tuple(out)
