"""Cameras of a scene or a task file: where each is mounted, what it sees and how often.

The format (docs/recipe-format.md, "Cameras"; the same in a task file)::

    cameras:
      scene:                                  # a name: letters, digits, _ and -
        mount: world                          # or {arm: left, link: panda_hand}
        position: [0.55, 0.0, 1.40]           # m, the optical frame's origin in the mount's frame
        look_at: [0.55, 0.0, 0.0]             # a point in the mount's frame ...
        # orientation: {rpy_deg: [...]}       # ... or the optical frame's orientation
        width: 320                            # pixels
        height: 240
        fov_deg: 60                           # vertical field of view; or all of fx, fy, cx, cy
        near: 0.05                            # m (default 0.05)
        far: 3.0                              # m (default 5)
        images: [rgb, depth, segmentation]    # default all three
        rate_hz: 2                            # images per second of simulated time (default 2)

The optical frame is x right, y down, z forward (:mod:`fondue_cli.geometry.pinhole`).
``look_at`` puts the mount frame's +z at the top of the image (its +x when looking along z);
without ``look_at`` or ``orientation`` the optical frame is the mount's frame (a camera on a
hand looks along the hand's z axis, towards the fingers).

A camera's optical pose in the world, from its mount's pose ``(p_m, q_m)``::

    p = p_m + R(q_m) position,    q = q_m ⊗ orientation
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from fondue_cli.errors import Mark
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import IMAGES, Intrinsics, look_at
from fondue_cli.robot import panda
from fondue_cli.task.orientation import read_orientation
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar

# The keys of each mapping (docs/recipe-format.md, "Cameras"); the JSON Schemas are made from them.
INTRINSIC_KEYS = ("fx", "fy", "cx", "cy")  # all four, or fov_deg
CAMERA_KEYS = Keys(("mount", "position", "width", "height"),
                   ("look_at", "orientation", "fov_deg") + INTRINSIC_KEYS + ("near", "far", "images", "rate_hz"))
MOUNT_KEYS = Keys(("arm",), ("link",))
WORLD = "world"  # `mount: world`: fixed in the world
DEFAULT_LINK = "panda_hand"  # the link of `mount: {arm: ...}` without one
LINKS = panda.LINK_NAMES  # what `link:` may name (the same for the Panda and the FR3)
DEFAULT_NEAR = 0.05  # m
DEFAULT_FAR = 5.0  # m
DEFAULT_RATE_HZ = 2.0  # images per second of simulated time
MAX_SIDE = 4096  # pixels: the largest width or height
MAX_RATE_HZ = 1000.0  # one image per control step at most
NAME = re.compile(r"^[A-Za-z0-9_-]+$")  # a camera's name is part of log topics: /cameras/{name}/rgb


@dataclass(frozen=True)
class CameraSpec:
    """A camera as the file gives it: the optical frame's pose in its mount's frame (the
    world, or ``link`` of ``arm``), the intrinsics (with near and far), the images it takes and
    how many per second of simulated time."""

    name: str
    arm: str | None  # None: fixed in the world
    link: str | None  # a link of that arm (URDF link name, e.g. panda_hand)
    position: np.ndarray  # (3,) optical origin in the mount frame (world, or the link's frame)
    orientation: np.ndarray  # (4,) [w, x, y, z] optical frame in the mount frame
    intrinsics: Intrinsics  # fondue_cli.geometry.pinhole
    images: tuple[str, ...]  # subset of ("rgb", "depth", "segmentation")
    rate_hz: float
    mark: Mark | None = None

    @property
    def period(self) -> float:
        """Seconds of simulated time between two images: 1 / rate_hz."""
        return 1.0 / self.rate_hz

    def world_pose(self, mount_p: np.ndarray | None = None, mount_q: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The optical frame's pose in the world given the mount's (the world's identity when
        fixed): ``p = p_m + R(q_m) position``, ``q = q_m ⊗ orientation``."""
        if mount_p is None or mount_q is None:
            return self.position.copy(), self.orientation.copy()
        p = np.asarray(mount_p, float) + quat.to_matrix(np.asarray(mount_q, float)) @ self.position
        return p, quat.multiply(np.asarray(mount_q, float), self.orientation)


def read_cameras(r: Reader, node: YNode | None, arms: Iterable[str]) -> dict[str, CameraSpec]:
    """The ``cameras:`` section: name -> :class:`CameraSpec`; ``arms`` are the arms a camera
    may be mounted on (the scene's or the task's)."""
    out: dict[str, CameraSpec] = {}
    cm = r.mapping(node, "cameras", optional=node.keys() if isinstance(node, YMap) else ())
    if cm is None:
        return out
    arms = list(arms)
    for name in cm.keys():
        if not NAME.match(name):
            r.error(f"camera name '{name}' has characters other than letters, digits, _ and -",
                    cm.key_mark(name), "the name is part of the log's topics (/cameras/NAME/rgb): "
                                       "use letters, digits, _ and -")
            continue
        spec = _camera(r, cm.get(name), name, arms)
        if spec is not None:
            out[name] = spec
    return out


def _camera(r: Reader, node: YNode | None, name: str, arms: list[str]) -> CameraSpec | None:
    what = f"cameras.{name}"
    c = r.mapping(node, what, *CAMERA_KEYS)
    if c is None:
        return None
    mount = _mount(r, c.get("mount"), what, arms)
    p = r.vector(c.get("position"), f"{what}.position", unit="m")
    q = _orientation(r, c, what, p)
    k = _intrinsics(r, c, what)
    images = _images(r, c.get("images"), what) if "images" in c else IMAGES
    rate = r.number(c.get("rate_hz"), f"{what}.rate_hz", positive=True, hi=MAX_RATE_HZ, unit="Hz") \
        if "rate_hz" in c else DEFAULT_RATE_HZ
    if mount is None or p is None or q is None or k is None or images is None or rate is None:
        return None
    return CameraSpec(name, mount[0], mount[1], p, q, k, images, rate, c.mark)


def _mount(r: Reader, node: YNode | None, what: str, arms: list[str]) -> tuple[str | None, str | None] | None:
    """(arm, link) of ``mount:``; (None, None) for ``world``."""
    hint = "write `mount: world` (fixed) or `mount: {arm: ARM, link: panda_hand}`"
    if isinstance(node, YScalar):
        if node.value == WORLD:
            return None, None
        r.error(f"{what}.mount must be `world` or {{arm: ..., link: ...}}, not {node.describe()}", node, hint)
        return None
    mm = r.mapping(node, f"{what}.mount", *MOUNT_KEYS)
    if mm is None:
        return None
    arm = r.string(mm.get("arm"), f"{what}.mount.arm")
    if arm is not None and arm not in arms:
        r.error(f"{what}.mount.arm names the unknown arm '{arm}'", mm.get("arm"),
                f"the arms are: {', '.join(arms) or 'none'}")
        arm = None
    link = r.string(mm.get("link"), f"{what}.mount.link", LINKS) if "link" in mm else DEFAULT_LINK
    if arm is None or link is None:
        return None
    return arm, link


def _orientation(r: Reader, c: YMap, what: str, p: np.ndarray | None) -> np.ndarray | None:
    """The optical frame in the mount frame: from ``look_at`` (the mount's +z up in the
    image), ``orientation``, or the mount frame's own."""
    if "look_at" in c and "orientation" in c:
        r.error(f"{what} has both `look_at` and `orientation`", c.get("orientation"),
                "give one: a point to look at, or the optical frame's orientation (x right, y down, z forward)")
        return None
    if "orientation" in c:
        return read_orientation(r, c.get("orientation"), f"{what}.orientation")
    if "look_at" not in c:
        return np.array([1.0, 0.0, 0.0, 0.0])
    target = r.vector(c.get("look_at"), f"{what}.look_at", unit="m")
    if target is None or p is None:
        return None
    if np.linalg.norm(target - p) < 1e-6:
        r.error(f"{what}.look_at is the camera's own position", c.get("look_at"),
                "give a point the camera looks at, away from its position")
        return None
    return look_at(p, target)


def _intrinsics(r: Reader, c: YMap, what: str) -> Intrinsics | None:
    w = r.integer(c.get("width"), f"{what}.width", lo=1, hi=MAX_SIDE)
    h = r.integer(c.get("height"), f"{what}.height", lo=1, hi=MAX_SIDE)
    near = r.number(c.get("near"), f"{what}.near", positive=True, unit="m") if "near" in c else DEFAULT_NEAR
    far = r.number(c.get("far"), f"{what}.far", positive=True, unit="m") if "far" in c else DEFAULT_FAR
    if near is not None and far is not None and not far > near:
        r.error(f"{what}: far = {far:g} m is not beyond near = {near:g} m", c.get("far") or c.get("near"),
                "the far plane must be farther than the near plane, e.g. near: 0.05, far: 3")
        return None
    given = [k for k in INTRINSIC_KEYS if k in c]
    if "fov_deg" in c and given:
        r.error(f"{what} has both `fov_deg` and {', '.join(given)}", c.get(given[0]),
                "give the vertical field of view `fov_deg`, or all of fx, fy, cx, cy (pixels)")
        return None
    if "fov_deg" not in c and len(given) < len(INTRINSIC_KEYS):
        missing = [k for k in INTRINSIC_KEYS if k not in c]
        r.error(f"{what} has no field of view: " + (f"it lacks {', '.join(missing)}" if given else
                                                    "neither `fov_deg` nor fx, fy, cx, cy"),
                c, "give `fov_deg: 60` (vertical, degrees), or all of fx, fy, cx, cy (pixels)")
        return None
    if "fov_deg" in c:
        fov = r.number(c.get("fov_deg"), f"{what}.fov_deg", unit="degrees")
        if fov is not None and not 0.0 < fov < 180.0:
            r.error(f"{what}.fov_deg must be between 0 and 180 degrees (both excluded), not {fov:g}",
                    c.get("fov_deg"), "a camera's vertical field of view, e.g. 60")
            fov = None
        if w is None or h is None or near is None or far is None or fov is None:
            return None
        return Intrinsics.from_fov(w, h, fov, near, far)
    fx = r.number(c.get("fx"), f"{what}.fx", positive=True, unit="pixels")
    fy = r.number(c.get("fy"), f"{what}.fy", positive=True, unit="pixels")
    cx = r.number(c.get("cx"), f"{what}.cx", unit="pixels")
    cy = r.number(c.get("cy"), f"{what}.cy", unit="pixels")
    if w is None or h is None or near is None or far is None or None in (fx, fy, cx, cy):
        return None
    assert fx is not None and fy is not None and cx is not None and cy is not None
    return Intrinsics(w, h, fx, fy, cx, cy, near, far)


def _images(r: Reader, node: YNode | None, what: str) -> tuple[str, ...] | None:
    seq = r.sequence(node, f"{what}.images")
    if seq is None:
        return None
    out: list[str] = []
    ok = True
    for item in seq:
        kind = r.string(item, f"{what}.images", IMAGES)
        if kind is None:
            ok = False
        elif kind in out:
            r.error(f"{what}.images names {kind} twice", item, "name each image once")
            ok = False
        else:
            out.append(kind)
    if ok and not out:
        r.error(f"{what}.images is empty", node, f"name at least one of {', '.join(IMAGES)}, or leave it "
                                                  "out for all three")
        return None
    return tuple(out) if ok else None

