"""Recipes are checked like task files: every mistake at its place, motions where the arms will be."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from fondue_cli.task import expressions as ex
from fondue_cli.task.recipe import GripperStep, MoveStep, RepeatStep, WaitStep, load_recipe

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "tasks" / "scenes" / "fonduebot.yaml"

HEAD = """fondue: 1
recipe: test
parameters: {persons: 2}
scene: fonduebot.yaml
steps:
"""


@pytest.fixture
def recipe_dir(tmp_path):
    shutil.copy(SCENE, tmp_path / "fonduebot.yaml")
    return tmp_path


def write(d: Path, steps: str) -> Path:
    f = d / "recipe.yaml"
    f.write_text(HEAD + steps)
    return f


def test_the_fondue_recipe_validates(run_cli):
    res = run_cli("validate", str(ROOT / "tasks" / "fondue.yaml"))
    assert res.code == 0, res.err
    assert "recipe 'fondue'" in res.out and "motions planned" in res.out


def test_recipe_structure_is_typed():
    r = load_recipe(ROOT / "tasks" / "fondue.yaml")
    kinds = [type(s) for s in r.steps]
    assert MoveStep in kinds and GripperStep in kinds and WaitStep in kinds and RepeatStep in kinds
    (stir,) = [s for s in r.steps if isinstance(s, RepeatStep)]
    assert stir.until.evaluate({"pot_temperature": 74.0}) is True
    assert len(stir.steps) == 4 and stir.steps[0].path.startswith(stir.path + ".")
    both = [s for s in r.steps if isinstance(s, MoveStep) and len(s.arms) == 2]
    assert both, "a step moves both arms at once"
    assert r.parameters == {"persons": 2.0}
    bottle = r.scene.objects["wine_bottle"]
    assert bottle.contents["wine_ml"].evaluate(r.env()) == 140


CASES = [
    ("  - {move: {duration: 1.0, arms: {right: {goal: {position: [0.5, -0.3, 0.3]}}}}, "
     "wait: {until: 'pot_temperature > 1', timeout: 5}}\n",
     "6:5", "must have exactly one of move, task, gripper, wait, repeat, check, locate, not move and wait"),
    ("  - wait: {until: 'pot_temprature >= 73', timeout: 60}\n",
     "6:19", "reads 'pot_temprature', which neither the parameters nor the scene define"),
    ("  - wait: {until: 'pot_temperature >= ', timeout: 60}\n", "6:", "cannot read 'pot_temperature >= '"),
    ("  - wait: {until: '70 * persons', timeout: 60}\n", "6:19", "is a number where a condition"),
    ("  - wait: {until: 'open(\"x\") > 1', timeout: 60}\n", "6:", "is not allowed"),
    ("  - gripper: {arm: right, grasp: burner}\n", "6:34", "'burner' is fixed in place"),
    ("  - gripper: {arm: middle, open: true}\n", "6:20", "names the unknown arm 'middle'"),
    ("  - gripper: {arm: right, grasp: wine_botle.grasp}\n", "6:34", "did you mean 'wine_bottle.grasp'?"),
    ("  - gripper: {arm: right, close: {width: 0.2}}\n", "6:", "wider than the Panda hand opens"),
    ("  - repeat: {steps: [{check: 'persons > 0'}]}\n", "6:13", "repeats forever"),
    ("  - move: {duration: 1.0, arms: {right: {start: home, goal: {position: [0.5, -0.3, 0.3]}}}}\n",
     "6:42", "each arm starts where the previous step left it"),
    ("  - move: {duration: 1.0, arms: {right: {goal: {relative_to: vase, position: [0, 0, 0.1]}}}}\n",
     "6:", "relative to the unknown object 'vase'"),
    ("  - move: {duration: 1.0, arms: {right: {goal: {position: [1.6, -0.3, 0.3]}}}}\n",
     "6:", "arm 'right' cannot reach its goal pose"),
    ("  - {name: x, on_failure: {retry: -1}, check: 'persons > 1'}\n", "6:", "must be at least 0"),
]


@pytest.mark.parametrize("steps,where,message", CASES, ids=[c[2][:30] for c in CASES])
def test_malformed_recipe_gets_its_message(recipe_dir, run_cli, steps, where, message):
    f = write(recipe_dir, steps)
    res = run_cli("validate", str(f))
    assert res.code != 0
    assert "Traceback" not in res.err
    lines = [ln for ln in res.err.splitlines()
             if ln.startswith(f"{f}:{where}") or (where.endswith(":") and ln.startswith(f"{f}:{where}"))]
    assert any(message in ln for ln in res.err.splitlines()), res.err
    assert lines, f"no error at {where}:\n{res.err}"


def test_a_motion_is_checked_where_the_previous_step_left_the_arm(recipe_dir, run_cli):
    f = write(recipe_dir, """  - move:
      duration: 2.0
      arms: {right: {goal: {position: [0.45, -0.32, 0.05]}}}
  - move:
      duration: 2.0
      arms: {right: {goal: {position: [0.45, -0.10, 0.30]}}}
      constraints:
        - {type: halfspace, arm: right, normal: [0, 0, 1], offset: 0.1}
""")
    res = run_cli("validate", str(f))
    assert res.code == 3, res.err  # infeasible, as `fondue plan` and the docs say (was 2: issue 15)
    assert "step 1 ('test: move 1') cannot be planned" in res.err
    assert f"{f}:8:28: error: conflicts: start of arm 'right'" in res.err  # the previous goal
    assert "conflicts: constraints[0] (halfspace" in res.err


def test_scene_quantities_must_use_parameters(recipe_dir, run_cli):
    scene = (recipe_dir / "fonduebot.yaml").read_text().replace("70 * persons", "70 * guests")
    (recipe_dir / "fonduebot.yaml").write_text(scene)
    f = write(recipe_dir, "  - check: 'persons > 0'\n")
    res = run_cli("validate", str(f))
    assert res.code == 2
    assert "contents.wine_ml = '70 * guests' reads 'guests', which is not a parameter" in res.err


def test_missing_scene_file(recipe_dir, run_cli):
    f = recipe_dir / "r.yaml"
    f.write_text(HEAD.replace("fonduebot.yaml", "nope.yaml") + "  - check: 'persons > 0'\n")
    res = run_cli("validate", str(f))
    assert res.code == 2 and "the scene file nope.yaml does not exist" in res.err


def test_expressions_evaluate_and_refuse_what_is_not_arithmetic():
    e = ex.parse("caquelon.wine_ml >= 0.9 * 70 * persons and not pot_temperature > 90", "condition")
    assert e.names == {"caquelon.wine_ml", "persons", "pot_temperature"}
    assert e.evaluate({"caquelon.wine_ml": 130, "persons": 2, "pot_temperature": 74}) is True
    assert e.evaluate({"caquelon.wine_ml": 120, "persons": 2, "pot_temperature": 74}) is False
    assert ex.parse("2 ** 3 - -1", "number").evaluate({}) == 9
    for bad in ("__import__('os')", "x.__class__", "[1, 2]", "'text'", "lambda: 1", "a if b else c"):
        with pytest.raises(ex.ExpressionError):
            ex.parse(bad)
