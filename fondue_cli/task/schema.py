"""JSON Schemas (draft-07) of task files, recipes and scenes, made from the loader's own tables.

The keys of every mapping come from the :class:`~fondue_cli.task.reader.Keys` tables the
loader reads with (``TASK_KEYS``, ``CONSTRAINT_KEYS``, ``SCENE_OBJECT_KEYS``, ...), the
choices from its tuples (``SYSTEMS``, ``CONTROLLERS``, ``SENSES``, ``HAND_POINTS``, ...), the
bounds from its constants: a mapping's schema is ``additionalProperties: false`` with
exactly the table's keys, ``required`` its required ones. What this module adds is the
type of each key's value (:data:`_VALUES` per mapping); :func:`_mapping` refuses a table
whose keys and value types differ (:class:`SchemaDrift`), so a key added to the loader
without its type here fails the generation, and tests/test_schema.py fails until the
shipped files (``fondue_cli/examples/schemas/*.schema.json``, ``fondue schema``) are
regenerated: ``python -m fondue_cli.task.schema``.

The schema says what an editor can check while one types: keys, types, choices, fixed
bounds, "exactly one of". What needs the rest of the file — an arm or object that is not
defined, a time outside the motion's duration, the norm of a quaternion, the reach — is left
to ``fondue validate``; the schema accepts every file the loader accepts.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from fondue_cli.exceptions import FondueException
from fondue_cli.geometry.pinhole import IMAGES
from fondue_cli.robot import panda
from fondue_cli.task import cameras as cm
from fondue_cli.task import constraints as c
from fondue_cli.task import load as ld
from fondue_cli.task import model as m
from fondue_cli.task import poses as ps
from fondue_cli.task import recipe as rc
from fondue_cli.task import scene as sc
from fondue_cli.task.reader import Keys

DRAFT = "http://json-schema.org/draft-07/schema#"
KINDS = ("task", "recipe", "scene")
#: The shipped schemas: beside the examples, so that their `$schema=schemas/...` lines resolve
#: in the checkout (tasks/ is a symlink to fondue_cli/examples) and in a `fondue examples` copy.
SCHEMA_DIR = Path(__file__).resolve().parents[1] / "examples" / "schemas"

Schema = dict[str, Any]


class SchemaDrift(FondueException):
    """A table of the loader and the value types of the schema name different keys."""


def _ref(name: str) -> Schema:
    return {"$ref": f"#/definitions/{name}"}


def _number(description: str = "", *, minimum: float | None = None, maximum: float | None = None,
            positive: bool = False) -> Schema:
    s: Schema = {"type": "number"}
    if positive:
        s["exclusiveMinimum"] = 0
    if minimum is not None:
        s["minimum"] = minimum
    if maximum is not None:
        s["maximum"] = maximum
    if description:
        s["description"] = description
    return s


def _integer(minimum: int, maximum: int | None = None, description: str = "") -> Schema:
    s: Schema = {"type": "integer", "minimum": minimum}
    if maximum is not None:
        s["maximum"] = maximum
    if description:
        s["description"] = description
    return s


def _vector(n: int = 3, description: str = "", item: Schema | None = None) -> Schema:
    s: Schema = {"type": "array", "items": item or {"type": "number"}, "minItems": n, "maxItems": n}
    if description:
        s["description"] = description
    return s


def _word(description: str = "") -> Schema:
    s: Schema = {"type": "string", "minLength": 1}
    if description:
        s["description"] = description
    return s


def _choice(choices, description: str = "") -> Schema:
    s: Schema = {"type": "string", "enum": list(choices)}
    if description:
        s["description"] = description
    return s


def _one_of_keys(keys, description: str) -> Schema:
    """Exactly one of ``keys`` present (the others' absence is the point)."""
    return {"oneOf": [{"required": [k]} for k in keys], "description": description}


def _mapping(keys: Keys, values: dict[str, Schema], description: str = "", **extra: Any) -> Schema:
    """The schema of a mapping the loader reads with ``keys``: exactly those keys."""
    if set(keys.all) != set(values):
        raise SchemaDrift(f"the loader's keys {sorted(keys.all)} and the schema's {sorted(values)} differ: "
                          f"missing types for {sorted(set(keys.all) - set(values))}, types of unknown keys "
                          f"{sorted(set(values) - set(keys.all))}")
    s: Schema = {"type": "object"}
    if description:
        s["description"] = description
    s["properties"] = {k: values[k] for k in keys.all}
    if keys.required:
        s["required"] = list(keys.required)
    s["additionalProperties"] = False
    s.update(extra)
    return s


def _named(item: Schema, description: str, **extra: Any) -> Schema:
    """A mapping of names the file chooses (arms, objects, frames, sensors) to ``item``."""
    return {"type": "object", "description": description, "additionalProperties": item, **extra}


_VERSION = {"const": ld.FORMAT_VERSION, "description": f"the format's version: {ld.FORMAT_VERSION}"}
_SECONDS = _number("seconds", positive=True)
_LENGTH = _number("metres", minimum=0)
_AT = _number("a fraction of the motion, 0 (start) to 1 (end)", minimum=0, maximum=1)
_AT_S = _number("seconds from the motion's start", minimum=0)
_DURING = _vector(2, "[from, to] as fractions of the motion", _AT)
_DURING_S = _vector(2, "[from, to] in seconds from the motion's start", _AT_S)
_TIME = _one_of_keys(c.TIME_KEYS, "exactly one of `at` (fraction) or `at_s` (seconds)")
_WINDOW = {"not": {"required": list(c.WINDOW_KEYS)}, "description": "at most one of `during`, `during_s`"}
_ARM_NAME = _word("an arm of the task (or of the scene)")
_TWO_ARMS = {"type": "array", "items": _ARM_NAME, "minItems": 2, "maxItems": 2, "uniqueItems": True,
             "description": "two different arms"}
_NULLABLE_VECTOR = _vector(3, "per axis; null leaves an axis free", {"type": ["number", "null"]})
_EXPRESSION = {"type": ["number", "string"], "description": "a number or an expression of the parameters"}
_CONDITION = {"type": "string", "minLength": 1, "description": "a condition such as `pot_temperature >= 73`"}

_TIME_VALUES = {"at": _AT, "at_s": _AT_S}
_WINDOW_VALUES = {"during": _DURING, "during_s": _DURING_S}

#: The value type of every key of every constraint type (besides `type`, and `arm`/`arms`, `name`).
_CONSTRAINT_VALUES: dict[str, dict[str, Schema]] = {
    "via": {**_TIME_VALUES, "position": _vector(3, "m"), "velocity": _vector(3, "m/s"),
            "axes": {"type": "array", "items": _choice(c.AXES), "minItems": 1, "uniqueItems": True,
                     "description": "the world axes constrained (default all three)"},
            "sense": _choice(c.SENSES, "eq (default), le or ge"), "relative_to": _word("an object")},
    "approach": {**_TIME_VALUES, "axis": _vector(3, "the direction the arm arrives along"),
                 "distance": _LENGTH, "straight": {"type": "boolean"},
                 "relative_to": _word("an object or OBJECT.FRAME: the axis in its axes")},
    "halfspace": {**_WINDOW_VALUES, "normal": _vector(3, "points into the allowed side"),
                  "offset": _number("m: n·p >= offset")},
    "box": {**_WINDOW_VALUES, "position_min": _NULLABLE_VECTOR, "position_max": _NULLABLE_VECTOR,
            "speed_max": {"oneOf": [_number("m/s, every axis", positive=True), _NULLABLE_VECTOR]}},
    "meet": {**_TIME_VALUES, "arms": _TWO_ARMS, "offset": _vector(3, "m, from the first arm to the second"),
             "velocity": {"const": "match", "description": "equal velocities"}},
    "keep_out": {**_WINDOW_VALUES, "center": _vector(3, "m"), "radius": _number("m", positive=True),
                 "relative_to": _word("an object"), "around": _word("an object with a shape"),
                 "clearance": _LENGTH,
                 "point": {"oneOf": [_choice(panda.HAND_POINTS), _vector(3, "m in the tool frame")],
                           "description": "the point of the hand kept out (default: the tool)"}},
    "separation": {**_WINDOW_VALUES, "arms": _TWO_ARMS, "distance": _number("m", positive=True)},
    "orientation_via": {**_TIME_VALUES, "orientation": _ref("orientation"),
                        "relative_to": _word("an object or OBJECT.FRAME: the orientation in its frame")},
    "linear": {"terms": {"type": "array", "items": _ref("linear_term"), "minItems": 1},
               "sense": _choice(c.SENSES),
               "rhs": {"oneOf": [{"type": "number"}, {"type": "array", "items": {"type": "number"}, "minItems": 1}]}},
}
#: What else a constraint of a type must satisfy: "exactly one of" and "goes with".
_CONSTRAINT_RULES: dict[str, list[Schema]] = {
    "via": [_TIME, {"anyOf": [{"required": ["position"]}, {"required": ["velocity"]}],
                    "description": "position and/or velocity"}],
    "approach": [_TIME], "meet": [_TIME], "orientation_via": [_TIME],
    "halfspace": [_WINDOW], "separation": [_WINDOW],
    "box": [_WINDOW, {"anyOf": [{"required": ["position_min"]}, {"required": ["position_max"]},
                                {"required": ["speed_max"]}], "description": "bounds something"}],
    "keep_out": [_WINDOW, {"oneOf": [
        {"required": ["around"], "not": {"anyOf": [{"required": [k]} for k in ("center", "radius", "relative_to")]}},
        {"required": ["center", "radius"], "not": {"anyOf": [{"required": [k]} for k in ("around", "clearance")]}},
    ], "description": "`around: OBJECT` (with a `clearance`), or `center` and `radius`"}],
}


def _constraint(ctype: str) -> Schema:
    keys = c.constraint_keys(ctype)
    values: dict[str, Schema] = {"type": {"const": ctype}, "name": _word("a label for messages"),
                                 **_CONSTRAINT_VALUES[ctype]}
    if "arm" in keys.required:
        values["arm"] = _ARM_NAME
    elif "arms" in keys.required:
        values["arms"] = _TWO_ARMS
    rules = _CONSTRAINT_RULES.get(ctype, [])
    return _mapping(keys, values, f"a `{ctype}` constraint", **({"allOf": rules} if rules else {}))


def _pose(goal: bool) -> Schema:
    rate = (lambda unit: {"oneOf": [_vector(3, unit), {"const": "free"}]}) if goal else \
        (lambda unit: _vector(3, unit))
    values = {"position": _vector(3, "m"), "orientation": _ref("orientation"), "velocity": rate("m/s"),
              "angular_velocity": rate("rad/s"), "relative_to": _word("an object (or OBJECT.FRAME)")}
    pose = _mapping(ps.POSE_KEYS, values, "a pose (position and optionally orientation, velocities)")
    return {"oneOf": [{"const": "home", "description": "the arm's home pose"}, pose]}


def _orientation() -> Schema:
    values = {"w": {"type": "number"}, "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
              "rpy_deg": _vector(3, "roll, pitch, yaw in degrees"), "rpy": _vector(3, "roll, pitch, yaw in rad"),
              "axis": _vector(3, "the rotation axis"), "angle_deg": {"type": "number"}, "angle": {"type": "number"}}
    forms = [{"required": list(keys), "maxProperties": len(keys)} for keys in ps.ORIENTATION_FORMS.values()]
    return _mapping(ps.ORIENTATION_KEYS, values,
                    "{w, x, y, z}, {rpy_deg}, {rpy}, {axis, angle_deg} or {axis, angle}", oneOf=forms)


def _shape() -> Schema:
    dims = {"radius": _number("m", positive=True), "height": _number("m", positive=True),
            "size": _vector(3, "m", _number(positive=True))}
    kinds = {kind: _mapping(keys, {k: dims[k] for k in keys.all}, f"a {kind}") for kind, keys in ps.SHAPES.items()}
    return _mapping(ps.SHAPE_KEYS, kinds, "exactly one of sphere, box, cylinder", minProperties=1,
                    maxProperties=1)


_CAMERAS = _named(_ref("camera"), "the cameras, by name (docs/recipe-format.md, Cameras)",
                  propertyNames={"pattern": cm.NAME.pattern})


def _camera() -> Schema:
    pixels = _integer(1, cm.MAX_SIDE, "pixels")
    mount = {"oneOf": [{"const": cm.WORLD, "description": "fixed in the world"}, _mapping(cm.MOUNT_KEYS, {
        "arm": _ARM_NAME, "link": _choice(cm.LINKS, f"a link of the arm (default {cm.DEFAULT_LINK})")})]}
    values = {
        "mount": mount, "position": _vector(3, "m, the optical origin in the mount's frame"),
        "look_at": _vector(3, "m, a point in the mount's frame"), "orientation": _ref("orientation"),
        "width": pixels, "height": pixels,
        "fov_deg": {"type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": 180,
                    "description": "the vertical field of view, degrees"},
        **{k: _number("pixels", positive=k in ("fx", "fy")) for k in cm.INTRINSIC_KEYS},
        "near": _number(f"m (default {cm.DEFAULT_NEAR:g})", positive=True),
        "far": _number(f"m (default {cm.DEFAULT_FAR:g})", positive=True),
        "images": {"type": "array", "items": _choice(IMAGES), "minItems": 1, "uniqueItems": True,
                   "description": "the images taken (default all three)"},
        "rate_hz": _number(f"images per second of simulated time (default {cm.DEFAULT_RATE_HZ:g})",
                           positive=True, maximum=cm.MAX_RATE_HZ)}
    focal = list(cm.INTRINSIC_KEYS)
    rules = [{"oneOf": [{"required": ["fov_deg"], "not": {"anyOf": [{"required": [k]} for k in focal]}},
                        {"required": focal, "not": {"required": ["fov_deg"]}}],
              "description": "`fov_deg`, or all of fx, fy, cx, cy"},
             {"not": {"required": ["look_at", "orientation"]}, "description": "at most one of look_at, orientation"}]
    return _mapping(cm.CAMERA_KEYS, values, "a camera (docs/recipe-format.md, Cameras)", allOf=rules)


def _pair() -> Schema:
    return {"type": "array", "items": _word(), "minItems": 2, "maxItems": 2}


def _definitions() -> dict[str, Schema]:
    tracking = {
        "controller": _choice(m.CONTROLLERS), "priority": _choice(ld.PRIORITIES),
        "horizon": _integer(2, ld.MAX_HORIZON, "control steps of the mpc horizon"),
        "max_position_error": _number("m", positive=True), "max_orientation_error": _number("rad", positive=True),
        "bandwidth": _number("rad/s (default 50)", positive=True, maximum=ld.MAX_BANDWIDTH),
        "posture": _vector(7, "joint angles (rad) the nullspace pulls towards"),
        "integral": _number("rad/s (default 25; 0 = off)", minimum=0),
    }
    planner = {"knot_dt": _SECONDS, "control_weight": _number(positive=True),
               "clearance": _number("m", minimum=0, maximum=ps.MAX_CLEARANCE)}
    common: dict[str, Schema] = {  # a task file's keys that a recipe's motion and the recipe share
        "name": _word(), "dt": _SECONDS, "system": _choice(ld.SYSTEMS), "planner": _ref("planner"),
        "tracking": _ref("tracking"), "duration": _SECONDS,
        "constraints": {"type": "array", "items": _ref("constraint")},
        "allow_contact": {"oneOf": [_pair(), {"type": "array", "items": _pair()}],
                                        "description": "pairs of things that may touch"},
    }
    task = {**common, "fondue": _VERSION, "arms": _named(_ref("arm"), "the arms, by name", minProperties=1),
            "objects": _named(_ref("object"), "the objects, by name"), "cameras": _CAMERAS}
    motion = {**{k: v for k, v in common.items() if k in ld.MOTION_KEYS.all},
              "arms": _named(_ref("step_arm"), "the arms that move, by name (the scene's)", minProperties=1)}
    base = _mapping(ld.BASE_KEYS, {"position": _vector(3, "m"), "orientation": _ref("orientation")})
    step = {"name": _word(), "on_failure": {"oneOf": [{"const": "stop"}, _mapping(
        rc.ON_FAILURE_KEYS, {"retry": _integer(0, description="runs again before stopping")})]},
        "move": _ref("motion"), "task": _word("a task file, relative to the recipe"),
        "gripper": _ref("gripper"), "wait": _ref("wait"), "repeat": _ref("repeat"), "check": _CONDITION,
        "locate": _ref("locate")}
    step_keys = Keys(rc.STEP_KEYS.required, rc.STEP_KEYS.optional + rc.ACTIONS)
    gripper = {"arm": _ARM_NAME, "open": {"const": True}, "release": {"const": True},
               "grasp": _word("an object or OBJECT.FRAME of the scene"), "close": _mapping(rc.CLOSE_KEYS, {
                   "width": _number("m between the fingers", minimum=0, maximum=rc.GRIPPER_MAX_WIDTH),
                   "force": _number("N", positive=True, maximum=rc.GRIPPER_MAX_FORCE)})}
    scene_object = {
        "position": _vector(3, "m, the centre of the shape"), "orientation": _ref("orientation"),
        "shape": _ref("shape"), "mass": _number("kg (0: fixed in place)", minimum=0),
        "frames": _named(_mapping(sc.FRAME_KEYS, {
            "position": _vector(3, "m in the object's frame"), "orientation": _ref("orientation"),
            "candidates": _mapping(sc.CANDIDATE_KEYS, {
                "every_deg": _number("degrees between turns about the object's z axis", positive=True),
                "within_deg": _number("degrees on either side (default 180)", minimum=0, maximum=180),
                "extra": {"type": "array", "items": _mapping(sc.EXTRA_POSE_KEYS, {
                    "position": _vector(3, "m in the object's frame"), "orientation": _ref("orientation")})}},
                "other poses a gripper may take the object at (docs/recipe-format.md)")}), "named frames"),
        "contents": _mapping(sc.CONTENTS_KEYS, {k: _EXPRESSION for k in sc.CONTENTS}),
        "parts": {"type": "array", "items": _mapping(sc.PART_KEYS, {
            "shape": _ref("shape"), "position": _vector(3, "m in the object's frame"),
            "orientation": _ref("orientation")})}}
    sensor = {"model": _word("the pot whose heat model it reads"), "burner": _word("the pot's burner"),
              "port": _word("a serial port"), **{k: _number(positive=True) for k in sc.SENSOR_PARAMETERS}}
    return {
        "task": _mapping(ld.TASK_KEYS, task, "a fondue task file (docs/task-format.md)"),
        "motion": _mapping(ld.MOTION_KEYS, motion, "a motion step of a recipe: a task without objects"),
        "planner": _mapping(ld.PLANNER_KEYS, planner),
        "tracking": _mapping(ld.TRACKING_KEYS, tracking),
        "arm": _mapping(ld.ARM_KEYS, {"goal": _ref("goal"), "robot": _choice(ld.ROBOTS), "base": base,
                                      "start": _ref("start"), "address": _word("the robot's address")}),
        "step_arm": _mapping(ld.STEP_ARM_KEYS, {"goal": {"oneOf": [
            {"const": "here", "description": "hold still"}, _ref("goal")]}}),
        "object": _mapping(ps.OBJECT_KEYS, {"position": _vector(3, "m"), "orientation": _ref("orientation"),
                                            "shape": _ref("shape"), "clearance": planner["clearance"]}),
        "start": _pose(goal=False),
        "goal": _pose(goal=True),
        "orientation": _orientation(),
        "shape": _shape(),
        "constraint": {"type": "object", "required": ["type"],
                       "properties": {"type": _choice(c.CONSTRAINT_KEYS)},
                       "allOf": [{"if": {"properties": {"type": {"const": t}}, "required": ["type"]},
                                  "then": _ref(f"constraint_{t}")} for t in c.CONSTRAINT_KEYS]},
        **{f"constraint_{t}": _constraint(t) for t in c.CONSTRAINT_KEYS},
        "linear_term": _mapping(c.LINEAR_TERM_KEYS, {
            "arm": _ARM_NAME, "quantity": _choice(c.QUANTITIES), **_TIME_VALUES,
            "weights": {"oneOf": [{"type": "array", "items": {"type": "number"}, "minItems": 1},
                                  {"type": "array", "items": _vector(3), "minItems": 1}]}}, allOf=[_TIME]),
        "recipe": _mapping(rc.RECIPE_KEYS, {
            "fondue": _VERSION, "recipe": _word("the recipe's name"),
            "scene": {"oneOf": [_word("a scene file, relative to the recipe"), _ref("scene")]},
            "steps": {"type": "array", "items": _ref("step"), "minItems": 1},
            "parameters": _named({"type": "number"}, "numbers the expressions may read"),
            "sweep": _named({"oneOf": [
                {"type": "object", "properties": {"uniform": _vector(2)}, "required": ["uniform"],
                 "additionalProperties": False},
                {"type": "object", "properties": {"normal": _vector(2), "range": _vector(2)},
                 "required": ["normal", "range"], "additionalProperties": False},
                {"const": "off"}, {"const": False}]},
                "what `fondue sweep` perturbs: KIND or TARGET.KIND, each a distribution or off "
                "(docs/recipe-format.md, Sweeps)"),
            **{k: common[k] for k in rc.DEFAULT_KEYS}}, "a fondue recipe (docs/recipe-format.md)"),
        "step": _mapping(step_keys, step, "a step: exactly one of " + ", ".join(rc.ACTIONS),
                         oneOf=[{"required": [a]} for a in rc.ACTIONS]),
        "gripper": _mapping(rc.GRIPPER_KEYS, gripper, oneOf=[{"required": [a]} for a in rc.GRIPPER_ACTIONS]),
        "wait": _mapping(rc.WAIT_KEYS, {"until": _CONDITION, "timeout": _SECONDS}),
        "repeat": _mapping(rc.REPEAT_KEYS, {
            "steps": {"type": "array", "items": _ref("step"), "minItems": 1}, "until": _CONDITION,
            "times": _integer(1), "timeout": _SECONDS},
            anyOf=[{"required": ["until"]}, {"required": ["times"]}]),
        "locate": _mapping(rc.LOCATE_KEYS, {
            "objects": {"type": "array", "items": _word("an object of the scene with a cylinder or box shape"),
                        "minItems": 1, "uniqueItems": True},
            "camera": _word("a camera of the scene that takes depth and segmentation images")},
            "estimate the objects' poses from a camera's images (docs/recipe-format.md, Locating objects)"),
        "scene": _mapping(sc.SCENE_KEYS, {
            "fondue": _VERSION, "scene": _word("the scene's name"),
            "table": _mapping(sc.TABLE_KEYS, {"center": _vector(2, "m"),
                                              "size": _vector(2, "m", _number(positive=True)),
                                              "height": _number("m, z of the top")}),
            "arms": _named(_mapping(sc.SCENE_ARM_KEYS, {"base": base, "robot": _choice(ld.ROBOTS)}),
                           "the arms, by name", minProperties=1),
            "objects": _named(_ref("scene_object"), "the objects, by name (no dots: OBJECT.FRAME)",
                              propertyNames={"pattern": r"^[^.]+$"}),
            "sensors": _named(_ref("sensor"), "the sensors, by name"),
            "cameras": _CAMERAS}, "a fondue scene (docs/recipe-format.md)"),
        "scene_object": _mapping(sc.SCENE_OBJECT_KEYS, scene_object),
        "sensor": _mapping(sc.SENSOR_KEYS, sensor, oneOf=[{"required": ["model"]}, {"required": ["port"]}]),
        "camera": _camera(),
    }


def schema(kind: str) -> Schema:
    """The JSON Schema of a ``task``, ``recipe`` or ``scene`` file."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
    defs = _definitions()
    used = _references(defs[kind], defs)
    return {"$schema": DRAFT, "title": f"fondue {kind}", **defs[kind],
            "definitions": {name: defs[name] for name in defs if name in used}}


def _references(node: Any, defs: dict[str, Schema], seen: set[str] | None = None) -> set[str]:
    """The definitions ``node`` refers to, directly or through others."""
    seen = set() if seen is None else seen
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/definitions/"):
            name = ref.rsplit("/", 1)[1]
            if name not in seen:
                seen.add(name)
                _references(defs[name], defs, seen)
        for value in node.values():
            _references(value, defs, seen)
    elif isinstance(node, list):
        for value in node:
            _references(value, defs, seen)
    return seen


def schema_text(kind: str) -> str:
    """:func:`schema` as the shipped file's text."""
    return json.dumps(schema(kind), indent=1, ensure_ascii=False) + "\n"


def shipped_path(kind: str) -> Path:
    return SCHEMA_DIR / f"{kind}.schema.json"


def main() -> None:
    """Write the shipped schemas (``python -m fondue_cli.task.schema``)."""
    SCHEMA_DIR.mkdir(parents=True, exist_ok=True)
    for kind in KINDS:
        shipped_path(kind).write_text(schema_text(kind), encoding="utf-8")
        print(f"wrote {shipped_path(kind)}", file=sys.stderr)


if __name__ == "__main__":
    main()
