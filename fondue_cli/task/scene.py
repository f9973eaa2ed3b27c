"""Scene files: the table, the arms' bases, the objects on the table and the sensors.

A scene is what a recipe's goals are written relative to (docs/recipe-format.md)::

    fondue: 1
    scene: fonduebot
    table: {center: [0.55, 0.0], size: [0.9, 1.6], height: 0.0}   # top surface at z = height
    arms:
      left:  {base: {position: [0.0, 0.45, 0.0]}}
      right: {base: {position: [0.0, -0.45, 0.0]}}
    objects:
      wine_bottle:
        position: [0.50, -0.40, 0.11]          # the centre of the shape
        shape: {cylinder: {radius: 0.035, height: 0.22}}
        mass: 0.45                             # kg (default 0: fixed in place)
        frames:                                # named frames in the object's frame
          grasp: {position: [0, 0, 0.02], orientation: {rpy_deg: [-90, 0, 0]}}
        contents: {wine_ml: 70 * persons}      # numbers or expressions of the parameters
    sensors:
      pot_temperature: {model: caquelon, burner: burner}   # or {port: /dev/ttyUSB0}
    cameras:                                   # fondue_cli.task.cameras
      scene: {mount: world, position: [0.2, 0, 1.5], look_at: [0.55, 0, 0], width: 320, height: 240,
              fov_deg: 60, rate_hz: 2}

Poses may be written ``relative_to`` an object or one of its frames (``wine_bottle.grasp``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fondue_cli.errors import Diagnostics, Mark
from fondue_cli.geometry import quaternion as quat
from fondue_cli.task import expressions as ex
from fondue_cli.task import model as m
from fondue_cli.task.cameras import CameraSpec, read_cameras
from fondue_cli.task.load import BASE_KEYS, FORMAT_VERSION, ROBOTS
from fondue_cli.task.poses import read_orientation, read_shape
from fondue_cli.task.reader import Keys, Reader
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, parse_yaml, read_source

CONTENTS = ("wine_ml", "cheese_g")  # what pours from one object into another
SENSOR_PARAMETERS = ("power_w", "efficiency", "loss_w_per_k", "ambient_c")  # of the thermal model, all positive

# The keys of each mapping (docs/recipe-format.md); the JSON Schemas are made from them.
SCENE_KEYS = Keys(("arms",), ("fondue", "scene", "table", "objects", "sensors", "cameras"))
TABLE_KEYS = Keys(("center", "size"), ("height",))
SCENE_ARM_KEYS = Keys(("base",), ("robot",))
SCENE_OBJECT_KEYS = Keys(("position",), ("orientation", "shape", "mass", "frames", "contents", "parts"))
FRAME_KEYS = Keys(("position",), ("orientation", "candidates"))
CANDIDATE_KEYS = Keys((), ("every_deg", "within_deg", "extra"))
EXTRA_POSE_KEYS = Keys(("position",), ("orientation",))
CONTENTS_KEYS = Keys((), CONTENTS)
PART_KEYS = Keys(("shape", "position"), ("orientation",))
SENSOR_KEYS = Keys((), ("model", "burner", "port") + SENSOR_PARAMETERS)  # exactly one of model, port


@dataclass(frozen=True)
class ObjectSpec:
    """An object of the scene as the file gives it (world frame, at the start)."""

    name: str
    position: np.ndarray  # (3,) m, the centre of the shape
    orientation: np.ndarray  # (4,) [w, x, y, z]
    shape: dict | None
    mass: float  # kg; 0 = fixed to the table
    frames: dict[str, tuple[np.ndarray, np.ndarray]]  # name -> (position, [w,x,y,z]) in the object frame
    contents: dict[str, ex.Expression]  # e.g. wine_ml -> 70 * persons
    mark: Mark | None = None
    parts: tuple = ()  # extra shapes (shape, position (3,), [w,x,y,z]) in the object frame
    #: frame name -> its candidate poses (position, [w,x,y,z]) in the object frame, the frame
    #: as written first (``candidates:`` of a frame; frames without them are not listed)
    candidates: dict[str, tuple[tuple[np.ndarray, np.ndarray], ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class SensorSpec:
    """A sensor: the simulated thermal model of ``model`` (heated by ``burner``) or a serial port."""

    name: str
    model: str | None = None
    burner: str | None = None
    port: str | None = None
    params: dict[str, float] = field(default_factory=dict)
    mark: Mark | None = None


@dataclass(frozen=True)
class Table:
    center: np.ndarray  # (2,) m
    size: np.ndarray  # (2,) m
    height: float  # m, z of the top surface


@dataclass(frozen=True)
class Scene:
    file: str
    name: str
    table: Table | None
    bases: dict[str, tuple[np.ndarray, np.ndarray]]  # arm -> (position, [w,x,y,z])
    objects: dict[str, ObjectSpec]
    sensors: dict[str, SensorSpec]
    cameras: dict[str, CameraSpec] = field(default_factory=dict)  # fondue_cli.task.cameras

    def names(self) -> set[str]:
        """Names an expression of a recipe may read from the world."""
        out = set(self.sensors)
        for obj in self.objects.values():
            out |= {f"{obj.name}.{c}" for c in CONTENTS}
        return out


def world_objects(scene: Scene, poses: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                  frames: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None
                  ) -> dict[str, m.SceneObject]:
    """Objects and their frames (``name.frame``) where they are: the scene's poses, or ``poses``;
    ``frames`` replaces frames (``name.frame`` -> pose in the object frame: a chosen candidate)."""
    out: dict[str, m.SceneObject] = {}
    for obj in scene.objects.values():
        p, q = (poses or {}).get(obj.name, (obj.position, obj.orientation))
        out[obj.name] = m.SceneObject(obj.name, np.asarray(p, float), np.asarray(q, float), obj.shape, obj.mark)
        R = quat.to_matrix(q)
        for fname, (fp, fq) in obj.frames.items():
            fp, fq = (frames or {}).get(f"{obj.name}.{fname}", (fp, fq))
            out[f"{obj.name}.{fname}"] = m.SceneObject(
                f"{obj.name}.{fname}", p + R @ fp, quat.multiply(q, fq), None, obj.mark)
    return out


def load_scene(path: str | Path) -> Scene:
    path = Path(path)
    text = read_source(path, "the scene")
    diags = Diagnostics(str(path))
    scene = read_scene(parse_yaml(text, str(path)), str(path), Reader(diags))
    diags.raise_if_any()
    assert scene is not None  # read_scene returns None only after reporting an error
    return scene


def read_scene(node: YNode | None, file: str, r: Reader, what: str = "the scene") -> Scene | None:
    """A scene from its YAML mapping (a file's root, or a recipe's inline ``scene:``)."""
    sm = r.mapping(node, what, *SCENE_KEYS)
    if sm is None:
        return None
    if "fondue" in sm:
        version = sm.get("fondue")
        v = version.value if isinstance(version, YScalar) else None
        if v != FORMAT_VERSION:
            r.error(f"unsupported format version {v!r}", version,
                    f"this fondue reads `fondue: {FORMAT_VERSION}`")
    name = r.string(sm.get("scene"), "scene") if "scene" in sm else Path(file).stem
    table = _table(r, sm.get("table")) if "table" in sm else None
    bases = _bases(r, sm.get("arms"))
    objects = _objects(r, sm.get("objects"))
    sensors = _sensors(r, sm.get("sensors"), objects)
    arms = sm.get("arms")
    cameras = read_cameras(r, sm.get("cameras"), arms.keys() if isinstance(arms, YMap) else ()) \
        if "cameras" in sm else {}
    if name is None or bases is None:
        return None
    return Scene(file, name, table, bases, objects, sensors, cameras)


def _table(r: Reader, node: YNode | None) -> Table | None:
    tm = r.mapping(node, "table", *TABLE_KEYS)
    if tm is None:
        return None
    c = r.vector(tm.get("center"), "table.center", 2, unit="m")
    s = r.vector(tm.get("size"), "table.size", 2, unit="m")
    h = r.number(tm.get("height"), "table.height", unit="m") if "height" in tm else 0.0
    if s is not None and np.any(s <= 0):
        r.error("table.size must be positive", tm.get("size"))
        s = None
    return None if c is None or s is None or h is None else Table(c, s, h)


def _bases(r: Reader, node: YNode | None) -> dict | None:
    am = r.mapping(node, "arms", optional=node.keys() if isinstance(node, YMap) else ())
    if am is None:
        return None
    out = {}
    for name in am.keys():
        bm = r.mapping(am.get(name), f"arms.{name}", *SCENE_ARM_KEYS)
        if bm is None:
            continue
        if "robot" in bm:
            r.string(bm.get("robot"), f"arms.{name}.robot", ROBOTS)
        base = r.mapping(bm.get("base"), f"arms.{name}.base", *BASE_KEYS)
        if base is None:
            continue
        p = r.vector(base.get("position"), f"arms.{name}.base.position", unit="m")
        q = read_orientation(r, base.get("orientation"), f"arms.{name}.base.orientation") \
            if "orientation" in base else np.array([1.0, 0, 0, 0])
        if p is not None and q is not None:
            out[name] = (p, q)
    if not am.keys():
        r.error("the scene has no arms", am)
    return out


def _expression(r: Reader, node: YNode, what: str, want: str = "number") -> ex.Expression | None:
    if not isinstance(node, YScalar) or node.value is None or isinstance(node.value, bool):
        r.error(f"{what} must be a number or an expression such as `70 * persons`", node)
        return None
    try:
        return dataclasses.replace(ex.parse(node.value, want), mark=node.mark)
    except ex.ExpressionError as err:
        mark = node.mark
        r.error(f"{what}: {err}", Mark(mark.file, mark.line, mark.column + err.column - 1))
        return None


def _objects(r: Reader, node: YNode | None) -> dict[str, ObjectSpec]:
    out: dict[str, ObjectSpec] = {}
    om = r.mapping(node, "objects", optional=node.keys() if isinstance(node, YMap) else ())
    if om is None:
        return out
    for name in om.keys():
        what = f"objects.{name}"
        if "." in name:
            r.error(f"object name '{name}' has a dot, which separates an object from its frames",
                    om.key_mark(name), "use letters, digits and _")
            continue
        item = r.mapping(om.get(name), what, *SCENE_OBJECT_KEYS)
        if item is None:
            continue
        p = r.vector(item.get("position"), f"{what}.position", unit="m")
        q = read_orientation(r, item.get("orientation"), f"{what}.orientation") \
            if "orientation" in item else np.array([1.0, 0, 0, 0])
        shape = read_shape(r, item.get("shape"), name) if "shape" in item else None
        mass = r.number(item.get("mass"), f"{what}.mass", nonnegative=True, unit="kg") if "mass" in item else 0.0
        frames: dict = {}
        candidates: dict = {}
        if "frames" in item:
            fnode = item.get("frames")
            fm = r.mapping(fnode, f"{what}.frames", optional=fnode.keys() if isinstance(fnode, YMap) else ())
            for fname, fval in (fm.entries.items() if fm is not None else ()):
                fw = f"{what}.frames.{fname}"
                f = r.mapping(fval, fw, *FRAME_KEYS)
                if f is None:
                    continue
                fp = r.vector(f.get("position"), f"{fw}.position", unit="m")
                fq = read_orientation(r, f.get("orientation"), f"{fw}.orientation") \
                    if "orientation" in f else np.array([1.0, 0, 0, 0])
                if fp is not None and fq is not None:
                    frames[fname] = (fp, fq)
                    if "candidates" in f:
                        cands = _candidates(r, f.get("candidates"), f"{fw}.candidates", fp, fq)
                        if cands is not None:
                            candidates[fname] = cands
        contents: dict = {}
        if "contents" in item:
            cm = r.mapping(item.get("contents"), f"{what}.contents", *CONTENTS_KEYS)
            for cname, cval in (cm.entries.items() if cm is not None else ()):
                e = _expression(r, cval, f"{what}.contents.{cname}")
                if e is not None:
                    contents[cname] = e
        parts = []
        if "parts" in item:
            seq = r.sequence(item.get("parts"), f"{what}.parts")
            if seq is not None and shape is None:
                r.error(f"{what}.parts needs a main `shape` too", item.get("parts"))
            for i, part in enumerate(seq or []):
                pw = f"{what}.parts[{i}]"
                pm = r.mapping(part, pw, *PART_KEYS)
                if pm is None:
                    continue
                ps = read_shape(r, pm.get("shape"), f"{name}.parts[{i}]")
                pp = r.vector(pm.get("position"), f"{pw}.position", unit="m")
                pq = read_orientation(r, pm.get("orientation"), f"{pw}.orientation") \
                    if "orientation" in pm else np.array([1.0, 0, 0, 0])
                if ps is not None and pp is not None and pq is not None:
                    parts.append((ps, pp, pq))
        if p is not None and q is not None and mass is not None and ("shape" not in item or shape):
            out[name] = ObjectSpec(name, p, q, shape, mass, frames, contents, item.mark, tuple(parts),
                                   candidates)
    return out


#: The most candidates a frame may offer (each is scored when a motion reaches for it).
MAX_CANDIDATES = 36


def turned_frame(fp: np.ndarray, fq: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """A frame ``(fp, fq)`` of an object turned by ``angle`` (rad) about the object's z axis
    (through its origin): ``p' = R_z(θ) p``, ``q' = q_z(θ) ⊗ q``. For an object symmetric about
    that axis (a cylinder) every turn grasps it the same way, seen from the object."""
    qz = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), angle)
    return quat.to_matrix(qz) @ np.asarray(fp, float), quat.multiply(qz, fq)


def _candidates(r: Reader, node: YNode | None, what: str, fp: np.ndarray, fq: np.ndarray
                ) -> tuple[tuple[np.ndarray, np.ndarray], ...] | None:
    """A frame's candidate poses: the frame as written, then the frame turned about the
    object's z axis every ``every_deg`` degrees up to ``within_deg`` on either side (nearest
    turns first, + before -), then the ``extra`` poses as listed."""
    cm = r.mapping(node, what, *CANDIDATE_KEYS)
    if cm is None:
        return None
    out: list[tuple[np.ndarray, np.ndarray]] = [(np.asarray(fp, float), np.asarray(fq, float))]
    if "every_deg" in cm:
        step = r.number(cm.get("every_deg"), f"{what}.every_deg", positive=True, unit="degrees")
        within = r.number(cm.get("within_deg"), f"{what}.within_deg", nonnegative=True, unit="degrees") \
            if "within_deg" in cm else 180.0
        if step is None or within is None:
            return None
        if within > 180.0:
            r.error(f"{what}.within_deg is {within:g}, more than a half turn", cm.get("within_deg"),
                    "give at most 180 (every turn of a full circle)")
            return None
        n = int(np.floor(within / step + 1e-9))
        for k in range(1, n + 1):
            for sign in (1.0, -1.0):
                angle = sign * k * step
                if sign < 0 and abs(k * step - 180.0) < 1e-9:
                    continue  # +180 and -180 are one turn
                out.append(turned_frame(fp, fq, np.radians(angle)))
    elif "within_deg" in cm:
        r.error(f"{what}.within_deg needs `every_deg`", cm.get("within_deg"), "e.g. {every_deg: 30, within_deg: 90}")
        return None
    if "extra" in cm:
        seq = r.sequence(cm.get("extra"), f"{what}.extra")
        for i, item in enumerate(seq or []):
            ew = f"{what}.extra[{i}]"
            em = r.mapping(item, ew, *EXTRA_POSE_KEYS)
            if em is None:
                return None
            ep = r.vector(em.get("position"), f"{ew}.position", unit="m")
            eq = read_orientation(r, em.get("orientation"), f"{ew}.orientation") \
                if "orientation" in em else np.array([1.0, 0, 0, 0])
            if ep is None or eq is None:
                return None
            out.append((ep, eq))
    if len(out) == 1:
        r.error(f"{what} offers no other pose than the frame itself", node,
                "give `every_deg` (turns about the object's z axis) and/or `extra` poses")
        return None
    if len(out) > MAX_CANDIDATES:
        r.error(f"{what} offers {len(out)} poses, more than {MAX_CANDIDATES}", node,
                "turn in larger steps (a larger `every_deg`) or over a smaller `within_deg`")
        return None
    return tuple(out)


def _sensors(r: Reader, node: YNode | None, objects: dict[str, ObjectSpec]) -> dict[str, SensorSpec]:
    out: dict[str, SensorSpec] = {}
    sm = r.mapping(node, "sensors", optional=node.keys() if isinstance(node, YMap) else ())
    if sm is None:
        return out
    params = SENSOR_PARAMETERS
    for name in sm.keys():
        what = f"sensors.{name}"
        s = r.mapping(sm.get(name), what, *SENSOR_KEYS)
        if s is None:
            continue
        if ("model" in s) == ("port" in s):
            r.error(f"{what} needs exactly one of `model: OBJECT` (the simulated thermal model of "
                    "that pot) or `port: /dev/tty...` (a serial probe)", s)
            continue
        spec = {}
        for key in ("model", "burner"):
            if key in s:
                obj = r.string(s.get(key), f"{what}.{key}")
                if obj is not None and obj not in objects:
                    r.error(f"{what}.{key} names the unknown object '{obj}'", s.get(key),
                            f"the scene's objects are: {', '.join(objects) or 'none'}")
                    obj = None
                spec[key] = obj
        port = r.string(s.get("port"), f"{what}.port") if "port" in s else None
        values = {k: r.number(s.get(k), f"{what}.{k}", positive=True) for k in params if k in s}
        out[name] = SensorSpec(name, spec.get("model"), spec.get("burner"), port,
                               {k: v for k, v in values.items() if v is not None}, s.mark)
    return out
