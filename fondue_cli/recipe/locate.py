r"""A recipe's ``locate`` step: where the objects are, from what a camera sees.

The camera of the scene (``cameras:``, :mod:`fondue_cli.task.cameras`) is rendered once,
synchronously, in the recipe world's own PyBullet client (:func:`capture`: world-fixed, or
at the pose of an arm's link now), with a stable segmentation label per object body (its
parts are one body with it: the pot's handle is in the pot's mask). For each object:

1. its pixels ``Ω = {(u, v) : label(u, v) = object}``; fewer than :data:`MIN_PIXELS` and the
   step fails: *not seen*;
2. their points in the world, ``p = R c + t`` with ``c = back_project(depth, K)`` and the
   camera's optical pose ``(t, R)``; each pixel's area on a horizontal face
   (:func:`~fondue_cli.geometry.shape_fit.pixel_areas`, the normal ``Rᵀ e_z``);
3. the object's known shape fitted to them (:mod:`fondue_cli.geometry.shape_fit`): a
   cylinder's axis, radius and top (its yaw from its parts, if any), a box's centre, yaw
   (mod its symmetry) and height; the bottom stays where the recipe believes it stands;
4. the recipe's object updated (:func:`updated_scene`): the estimate is written as the edits
   a sweep makes (:mod:`fondue_cli.task.scene_edit`) — resized (diameter ``k = r̂ / r``,
   height ``k = ĥ / h``), turned by ``ψ̂ − ψ``, shifted by ``ĉ − c`` — so its frames, parts,
   place marker and the fixed objects it stands on or carries move with it, and every later
   goal ``relative_to`` it uses the estimate.

A body symmetric about its axis (a cylinder without parts: the bottle) shows no yaw: its
estimate keeps the yaw the recipe had, and its ``yaw_error_deg`` is null. In simulation each
estimate is compared with the simulator's truth (``position_error_m``, ``yaw_error_deg``
modulo the shape's symmetry: π for a box, π/2 for a square one).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fondue_cli.backends import camera as cam
from fondue_cli.geometry import pinhole
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry import shape_fit as sf
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.task import scene_edit as se
from fondue_cli.task.cameras import CameraSpec
from fondue_cli.task.scene import ObjectSpec, Scene

#: an object with fewer pixels than this is not seen
MIN_PIXELS = 30
Pose = tuple[np.ndarray, np.ndarray]


@dataclass
class Estimate:
    """What a locate step found of one object (module docstring)."""

    name: str
    position: np.ndarray  # (3,) the shape's centre, world
    yaw: float  # rad about the vertical: the recipe's own where not observable
    yaw_observed: bool
    size: dict[str, float]  # radius / height, or size_x / size_y / height (m), as measured
    residual_m: float  # RMS distance of the points to the fitted shape
    pixels: int
    symmetry: float  # rad: the yaw's period (0: not observable)
    points: np.ndarray = field(repr=False)  # (N, 3) world, for the log
    position_error_m: float | None = None  # against the simulator's truth
    yaw_error_deg: float | None = None

    def entry(self) -> dict[str, Any]:
        """The run report's ``locate.OBJECT`` (docs/run-report.md)."""
        return {"position": [float(x) for x in self.position], "yaw_deg": math.degrees(self.yaw),
                "yaw_observed": self.yaw_observed, "size": {k: float(v) for k, v in self.size.items()},
                "residual_m": float(self.residual_m), "pixels": int(self.pixels),
                "position_error_m": self.position_error_m, "yaw_error_deg": self.yaw_error_deg}


def yaw_of(q: np.ndarray) -> float:
    """The yaw of an upright orientation [w, x, y, z] (``atan2(R₁₀, R₀₀)``): its fixed-axis
    yaw, :func:`~fondue_cli.geometry.quaternion.to_rpy`."""
    return float(quat.to_rpy(np.asarray(q, float))[2])


def labels(world: RecipeWorld) -> tuple[pinhole.Labels, dict[tuple[int, int], int]]:
    """The segmentation's names and PyBullet's (body, link) -> label: every object (all its
    parts, one body), the table, each arm's links as ``ARM/LINK``."""
    names = pinhole.Labels()
    table: dict[tuple[int, int], int] = {}
    for body, name in sorted(world.objects.items()):
        table[(body, -1)] = names.add(name)
    for body, name in world.body_names.items():
        if name == "the table":
            table[(body, -1)] = names.add(name)
    for a in world.arms:
        for link, lname in a.link_names.items():
            table[(a.body, link)] = names.add(f"{a.name}/{lname}")
    return names, table


def camera_pose(world: RecipeWorld, spec: CameraSpec) -> Pose:
    """The optical frame's pose in the world now: fixed, or on ``spec.link`` of ``spec.arm``
    (that link's URDF frame as PyBullet has it now)."""
    if spec.arm is None:
        return spec.world_pose()
    a = world.arms[world.arm_names.index(spec.arm)]
    link = next(i for i, n in a.link_names.items() if n == spec.link)
    return spec.world_pose(*cam.link_pose(world.cid, a.body, link))


def capture(world: RecipeWorld, spec: CameraSpec) -> tuple[pinhole.Frame, pinhole.Labels]:
    """The camera's depth and segmentation now, rendered in the world's PyBullet client."""
    names, table = labels(world)
    p, q = camera_pose(world, spec)
    frame = cam.render(world.cid, spec.name, world.time, p, q, spec.intrinsics,
                       tuple(i for i in spec.images if i in (pinhole.DEPTH, pinhole.SEGMENTATION)),
                       labels=table)
    return frame, names


def estimate(frame: pinhole.Frame, label: int, obj: ObjectSpec, pose: Pose) -> Estimate | int:
    """The fit of ``obj`` (its shape as the recipe knows it, believed at ``pose``) to its
    pixels in ``frame``, or how many pixels it has when too few to fit."""
    assert frame.depth is not None and frame.segmentation is not None
    k = frame.intrinsics
    mask = (frame.segmentation == label) & np.isfinite(frame.depth)
    n = int(mask.sum())
    if n < MIN_PIXELS:
        return n
    c = pinhole.back_project(frame.depth, k, mask)
    R = quat.to_matrix(frame.orientation)
    points = pinhole.to_world(c, frame.position, frame.orientation)
    areas = sf.pixel_areas(c, k.fx, k.fy, R.T @ np.array([0.0, 0.0, 1.0]))
    shape = obj.shape or {}
    yaw0 = yaw_of(pose[1])
    if shape["type"] == "cylinder":
        z_bottom = float(pose[0][2]) - 0.5 * float(shape["height"])
        parts = tuple(np.asarray(p, float)[:2] for _, p, _ in obj.parts)
        fit = sf.fit_cylinder(points, z_bottom, areas, parts)
    else:
        size = np.asarray(shape["size"], float)
        z_bottom = float(pose[0][2]) - 0.5 * float(size[2])
        fit = sf.fit_box(points, size, z_bottom, areas, yaw_hint=yaw0)
    observed = fit.yaw is not None
    return Estimate(obj.name, fit.position, fit.yaw if fit.yaw is not None else yaw0, observed, dict(fit.size),
                    fit.residual, n, fit.symmetry, points)


def compare(est: Estimate, truth: Pose) -> None:
    """Fill the estimate's errors against the simulator's pose ``truth``."""
    est.position_error_m = float(np.linalg.norm(est.position - truth[0]))
    if est.yaw_observed:
        est.yaw_error_deg = math.degrees(sf.wrap(est.yaw - yaw_of(truth[1]), est.symmetry or 2.0 * math.pi))


def updated_scene(scene: Scene, est: Estimate, pose: Pose) -> Scene:
    """The recipe's scene with ``est.name`` where the estimate says (module docstring, 4);
    ``pose``: where the recipe believed it was."""
    obj = dataclasses.replace(scene.objects[est.name], position=np.asarray(pose[0], float).copy(),
                              orientation=np.asarray(pose[1], float).copy())
    scene = dataclasses.replace(scene, objects={**scene.objects, est.name: obj})
    members = se.group(scene, est.name)
    shape = obj.shape or {}
    if shape["type"] == "cylinder":
        scene = se.widen(scene, est.name, est.size["radius"] / float(shape["radius"]), members)
        height = float(shape["height"])
    else:
        height = float(shape["size"][2])
    scene = se.heighten(scene, est.name, est.size["height"] / height, members)
    if est.yaw_observed:
        scene = se.turn(scene, est.name, sf.wrap(est.yaw - yaw_of(pose[1])), members)
    d = est.position[:2] - scene.objects[est.name].position[:2]
    return se.shift(scene, est.name, (float(d[0]), float(d[1])), members)


def locate(world: RecipeWorld, scene: Scene, spec: CameraSpec, names: tuple[str, ...],
           known: dict[str, Pose]) -> tuple[list[Estimate], Scene, pinhole.Frame, str | None]:
    """Estimate ``names`` from ``spec``'s images now: the estimates, the recipe's scene with
    them (members' poses in it), the frame, and why the step fails (None: it did not)."""
    frame, table = capture(world, spec)
    out: list[Estimate] = []
    unseen = []
    for name in names:
        obj = scene.objects[name]
        pose = known.get(name, (obj.position, obj.orientation))
        est = estimate(frame, table.of(name), obj, pose)
        if isinstance(est, int):
            unseen.append(f"{name} not seen by camera '{spec.name}' ({est} pixels)")
            continue
        compare(est, world.poses[name])
        out.append(est)
        scene = updated_scene(scene, est, pose)
    return out, scene, frame, ("; ".join(unseen) or None)
