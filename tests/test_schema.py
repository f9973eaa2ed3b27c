"""The JSON Schemas of task files, recipes and scenes (issue 14, item 2).

They are made from the loader's key tables (fondue_cli/task/schema.py) and shipped beside
the examples; every example validates against them (read by fondue's own YAML reader, as
the loader reads it), the malformed files whose mistake is a schema-level one are rejected
by them (with ``jsonschema``), the others accepted (the schema must not refuse what only
the loader can judge), and a key added to a table changes the loader and the schema alike.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from fondue_cli.errors import FondueError
from fondue_cli.task import load as ld
from fondue_cli.task import schema as sch
from fondue_cli.task.load import load_task_text
from fondue_cli.task.reader import Keys
from fondue_cli.task.recipe import is_recipe, load_recipe
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, YSeq, parse_yaml

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "tasks"
MALFORMED = ROOT / "tests" / "malformed"
EXAMPLES = sorted(TASKS.glob("*.yaml")) + sorted((TASKS / "scenes").glob("*.yaml"))

#: tests/malformed/: the mistakes a schema can see (a key, a type, a choice, a fixed bound) ...
SCHEMA_LEVEL = {"keep-out-around", "meet-one-arm", "missing-arm", "missing-duration", "mixed-orientation",
                "time-outside", "unknown-top-key", "wrong-type", "wrong-version"}
#: ... those that need the rest of the file, the robot or the planner (the schema accepts them) ...
LOADER_LEVEL = {"box-min-above-max", "contradiction", "keep-out-start-inside", "keep-out-wrist-inside",
                "knot-dt-not-dividing", "knot-dt-not-multiple-of-dt", "linear-rows", "non-unit-quaternion",
                "out-of-reach", "time-outside-seconds", "unknown-arm", "unknown-object", "zero-quaternion"}
#: ... and those that are not YAML data at all (the editor's YAML parser reports them).
YAML_LEVEL = {"bad-yaml", "duplicate-key"}


def plain(node: YNode) -> Any:
    """A node of fondue's YAML reader as JSON data (what yaml-language-server validates)."""
    if isinstance(node, YMap):
        return {k: plain(v) for k, v in node.entries.items()}
    if isinstance(node, YSeq):
        return [plain(v) for v in node.items]
    assert isinstance(node, YScalar)
    return node.value


def kind_of(path: Path) -> str:
    return "scene" if path.parent.name == "scenes" else "recipe" if is_recipe(path) else "task"


def data(path: Path) -> Any:
    return plain(parse_yaml(path.read_text(encoding="utf-8"), str(path)))


def errors(kind: str, value: Any) -> list[str]:
    validator = jsonschema.Draft7Validator(sch.schema(kind))
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message[:160]}" for e in validator.iter_errors(value)]


@pytest.mark.parametrize("kind", sch.KINDS)
def test_the_shipped_schema_is_the_generated_one(kind):
    shipped = sch.shipped_path(kind).read_text(encoding="utf-8")
    assert shipped == sch.schema_text(kind), \
        f"{sch.shipped_path(kind)} is stale: run `python -m fondue_cli.task.schema`"
    jsonschema.Draft7Validator.check_schema(json.loads(shipped))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_validates_and_names_its_schema(path):
    kind = kind_of(path)
    assert errors(kind, data(path)) == []
    first = path.read_text(encoding="utf-8").splitlines()[0]
    m = re.fullmatch(r"# yaml-language-server: \$schema=(\S+)", first)
    assert m, f"{path.name}: the first line must name its schema for editors"
    assert (path.parent / m.group(1)).resolve() == sch.shipped_path(kind).resolve()


def test_the_malformed_files_are_sorted_by_who_sees_the_mistake():
    names = {p.stem for p in MALFORMED.glob("*.yaml")}
    assert SCHEMA_LEVEL | LOADER_LEVEL | YAML_LEVEL == names
    assert len(SCHEMA_LEVEL) + len(LOADER_LEVEL) + len(YAML_LEVEL) == len(names)


@pytest.mark.parametrize("name", sorted(SCHEMA_LEVEL))
def test_the_schema_rejects_the_schema_level_mistakes(name):
    assert errors("task", data(MALFORMED / f"{name}.yaml"))


@pytest.mark.parametrize("name", sorted(LOADER_LEVEL))
def test_the_schema_accepts_what_only_the_loader_can_judge(name):
    assert errors("task", data(MALFORMED / f"{name}.yaml")) == []


@pytest.mark.parametrize("name", sorted(YAML_LEVEL))
def test_yaml_level_mistakes_are_no_data(name):
    with pytest.raises(FondueError):
        data(MALFORMED / f"{name}.yaml")


# -- an unknown key is an error in both, at every level --------------------------------------

def _recipe_cases() -> list[tuple[str, str, Any]]:
    """(label, kind, a mutated example) of the recipe and the scene."""
    recipe = data(TASKS / "fondue.yaml")
    scene = data(TASKS / "scenes" / "fonduebot.yaml")
    out = []

    def mutate(label, kind, base, change):
        d = copy.deepcopy(base)
        change(d)
        out.append((label, kind, d))

    mutate("unknown top key", "recipe", recipe, lambda d: d.update(step=[]))
    mutate("two actions", "recipe", recipe, lambda d: d["steps"][2].update(check="persons > 0"))
    mutate("unknown step key", "recipe", recipe, lambda d: d["steps"][0].update(on_fail="stop"))
    mutate("unknown motion key", "recipe", recipe, lambda d: d["steps"][1]["move"].update(objects={}))
    mutate("gripper open and grasp", "recipe", recipe, lambda d: d["steps"][2]["gripper"].update(open=True))
    mutate("wait without timeout", "recipe", recipe,
           lambda d: next(s for s in d["steps"] if "wait" in s)["wait"].pop("timeout"))
    mutate("repeat forever", "recipe", recipe,
           lambda d: next(s for s in d["steps"] if "repeat" in s)["repeat"].pop("until"))
    mutate("unknown scene key", "scene", scene, lambda d: d.update(objets={}))
    mutate("unknown object key", "scene", scene, lambda d: d["objects"]["burner"].update(colour="red"))
    mutate("two shapes", "scene", scene,
           lambda d: d["objects"]["burner"]["shape"].update(sphere={"radius": 0.1}))
    mutate("sensor model and port", "scene", scene,
           lambda d: next(iter(d["sensors"].values())).update(port="/dev/ttyUSB0"))
    mutate("dot in an object's name", "scene", scene,
           lambda d: d["objects"].update({"a.b": {"position": [0.5, 0, 0.1]}}))
    return out


RECIPE_CASES = _recipe_cases()


@pytest.mark.parametrize("label,kind,value", RECIPE_CASES, ids=[c[0] for c in RECIPE_CASES])
def test_recipe_and_scene_mistakes_are_refused_by_both(tmp_path, label, kind, value):
    assert errors(kind, value), label
    recipe = tmp_path / "recipe.yaml"
    (tmp_path / "scenes").mkdir()
    scene = tmp_path / "scenes" / "fonduebot.yaml"
    recipe.write_text((TASKS / "fondue.yaml").read_text())
    scene.write_text((TASKS / "scenes" / "fonduebot.yaml").read_text())
    (recipe if kind == "recipe" else scene).write_text(json.dumps(value))  # JSON is YAML
    with pytest.raises(FondueError):
        load_recipe(recipe, check_reach=False)


TASK_MUTATIONS = [  # (label, path of the mapping in reach.yaml / vase.yaml, key added)
    ("planner", "vase", ["planner"], "knots"),
    ("arm", "reach", ["arms", "right"], "goals"),
    ("pose", "reach", ["arms", "right", "goal"], "positon"),
    ("orientation", "bottle-tilt", ["constraints", 1, "orientation"], "yaw"),
    ("object", "vase", ["objects", "vase"], "mass"),
    ("shape", "vase", ["objects", "vase", "shape", "cylinder"], "width"),
    ("constraint", "vase", ["constraints", 0], "during"),  # a window: a via binds at an instant
]


@pytest.mark.parametrize("label,example,where,key", TASK_MUTATIONS, ids=[m[0] for m in TASK_MUTATIONS])
def test_an_unknown_key_of_a_task_is_refused_by_both(label, example, where, key):
    value = data(TASKS / f"{example}.yaml")
    node = value
    for step in where:
        node = node[step]
    assert key not in node
    node[key] = 1
    assert errors("task", value), label
    with pytest.raises(FondueError) as err:
        load_task_text(json.dumps(value), "t.yaml", check_reach=False)
    assert f"unknown key '{key}'" in str(err.value) or "mixes or lacks" in str(err.value)


def test_the_loader_and_the_schema_read_the_same_table(monkeypatch):
    """A key added to a table is known to the loader at once, and the schema cannot be made
    without its type: the two cannot drift apart."""
    task = "fondue: 1\nduration: 1.0\narms: {right: {goal: {position: [0.5, 0, 0.3]}}}\nplanner: {horizon_s: 1}\n"
    with pytest.raises(FondueError, match="unknown key 'horizon_s' in planner"):
        load_task_text(task, check_reach=False)
    monkeypatch.setattr(ld, "PLANNER_KEYS", Keys((), ld.PLANNER_KEYS.optional + ("horizon_s",)))
    load_task_text(task, check_reach=False)  # the loader knows it now (and ignores its value)
    with pytest.raises(sch.SchemaDrift, match="missing types for \\['horizon_s'\\]"):
        sch.schema("task")


def test_a_schema_mapping_has_exactly_the_tables_keys():
    s = sch.schema("task")
    planner = s["definitions"]["planner"]
    assert planner["additionalProperties"] is False
    assert list(planner["properties"]) == list(ld.PLANNER_KEYS.all)
    assert s["required"] == list(ld.TASK_KEYS.required)
    assert list(s["properties"]) == list(ld.TASK_KEYS.all)


# -- the command -------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", sch.KINDS)
def test_fondue_schema_prints_the_shipped_schema(run_cli, kind):
    res = run_cli("schema", kind)
    assert res.code == 0, res.err
    assert res.out == sch.shipped_path(kind).read_text(encoding="utf-8")


def test_fondue_schema_writes_a_file_and_refuses_an_unknown_kind(run_cli, tmp_path):
    out = tmp_path / "fondue-task.schema.json"
    res = run_cli("schema", "-o", str(out))  # the default kind is task
    assert res.code == 0, res.err
    assert json.loads(out.read_text()) == sch.schema("task")
    res = run_cli("schema", "plan")
    assert res.code == 2 and "'plan' is not one of 'task', 'recipe', 'scene'" in res.err
