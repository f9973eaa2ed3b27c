"""Orientations as a task file, a scene or a recipe writes them (docs/task-format.md,
"Orientation"): a quaternion, roll-pitch-yaw or an axis and an angle, read into [w, x, y, z]."""

from __future__ import annotations

import math

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.yamlnodes import YNode

QUATERNION_NORM_TOLERANCE = 1e-2  # written quaternions this close to unit are normalised
#: the forms of an orientation: its keys are exactly one of these sets
ORIENTATION_FORMS = {
    "quaternion": ("w", "x", "y", "z"),
    "rpy_deg": ("rpy_deg",),
    "rpy": ("rpy",),
    "axis_angle_deg": ("axis", "angle_deg"),
    "axis_angle": ("axis", "angle"),
}
ORIENTATION_KEYS = Keys((), ("w", "x", "y", "z", "rpy_deg", "rpy", "axis", "angle_deg", "angle"))


def read_orientation(r: Reader, node: YNode | None, what: str) -> np.ndarray | None:
    """One of {w,x,y,z}, {rpy_deg}, {rpy}, {axis, angle_deg}, {axis, angle} -> [w,x,y,z]
    (or None, recorded)."""
    om = r.mapping(node, what, *ORIENTATION_KEYS)
    if om is None:
        return None
    keys = set(om.keys())
    matches = [f for f, ks in ORIENTATION_FORMS.items() if keys == set(ks)]
    hint = ("write one of {w: 1, x: 0, y: 0, z: 0}, {rpy_deg: [180, 0, 0]} or "
            "{axis: [0, 0, 1], angle_deg: 90}")
    if not matches:
        if keys & {"w", "x", "y", "z"} and keys <= {"w", "x", "y", "z"}:
            missing = sorted({"w", "x", "y", "z"} - keys)
            r.error(f"{what} is a quaternion missing {', '.join(missing)}", om, hint)
        else:
            r.error(f"{what} mixes or lacks orientation forms (has {', '.join(sorted(keys)) or 'nothing'})",
                    om, hint)
        return None
    form = matches[0]
    if form == "quaternion":
        vals = [r.number(om.get(k), f"{what}.{k}") for k in "wxyz"]
        if any(v is None for v in vals):
            return None
        q = np.array(vals, float)
        norm = float(np.linalg.norm(q))
        if norm < 1e-9:
            r.error(f"{what} has zero norm and is no rotation", om,
                    "the identity is {w: 1, x: 0, y: 0, z: 0}")
            return None
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            r.error(f"{what} has norm {norm:.4g}, not 1: a rotation quaternion is a unit vector",
                    om, f"divide by the norm: {{w: {q[0] / norm:.6g}, x: {q[1] / norm:.6g}, "
                        f"y: {q[2] / norm:.6g}, z: {q[3] / norm:.6g}}}")
            return None
        return q / norm
    if form in ("rpy_deg", "rpy"):
        v = r.vector(om.get(form), f"{what}.{form}", unit="degrees" if form == "rpy_deg" else "rad")
        if v is None:
            return None
        if form == "rpy_deg":
            v = np.radians(v)
        return quat.from_rpy(*v)
    axis = r.vector(om.get("axis"), f"{what}.axis")
    key = "angle_deg" if form == "axis_angle_deg" else "angle"
    angle = r.number(om.get(key), f"{what}.{key}")
    if axis is None or angle is None:
        return None
    if np.linalg.norm(axis) < 1e-9:
        r.error(f"{what}.axis has zero length", om.get("axis"), "give a direction such as [0, 0, 1]")
        return None
    if form == "axis_angle_deg":
        angle = math.radians(angle)
    return quat.from_axis_angle(axis / np.linalg.norm(axis), angle)
