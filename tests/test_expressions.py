"""Recipe expressions with a budget (issue 15, item 5): what passes `validate` evaluates in
bounded time at run time, and what cannot be evaluated is a clean step failure naming the
expression and its line — never a hang, a ZeroDivisionError or a complex number."""

from __future__ import annotations

import pytest

from fondue_cli.exceptions import ExpressionError
from fondue_cli.recipe.runner import RecipeRunner
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.task import expressions as ex
from fondue_cli.task.recipe import load_recipe
from tests.conftest import TASKS

SCENE = TASKS / "scenes" / "fonduebot.yaml"


def _recipe(tmp_path, condition: str, contents: str = "") -> object:
    path = tmp_path / "r.yaml"
    path.write_text(f"""fondue: 1
recipe: budget
parameters: {{persons: 2}}
scene: {SCENE}
steps:
  - {{name: look, check: "{condition}"}}
""")
    return path


@pytest.mark.parametrize("text,message", [
    ("10 ** 10 ** 8 >= 73", "overflow: 10 ** 1e+08"),  # did not end
    ("pot_temperature / 0 > 1", "division by zero ('pot_temperature / 0')"),  # ZeroDivisionError at run time
    ("(0 - 1) ** 0.5 > 0", "a negative number to a fractional power"),  # TypeError (complex) at run time
    ("-" * 5000 + "1 > pot_temperature", "characters long"),  # RecursionError at load
    ("-" * 900 + "1 > pot_temperature", "nests deeper than fondue reads"),
    ("1e999 > pot_temperature", "larger than any quantity"),
])
def test_what_can_be_known_statically_is_refused_at_load(text, message):
    with pytest.raises(ExpressionError) as err:
        ex.parse(text, "condition")
    assert message in str(err.value)


def test_validate_reports_a_bad_condition_at_its_line(tmp_path, run_cli):
    path = _recipe(tmp_path, "pot_temperature / 0 > 1")
    res = run_cli("validate", "--no-plan", str(path))
    assert res.code == 2, res.err
    assert f"{path}:6:" in res.err and "division by zero" in res.err
    assert "internal error" not in res.err


@pytest.mark.parametrize("text,env,message", [
    ("x / y > 1", {"x": 1.0, "y": 0.0}, "division by zero (1 / 0)"),
    ("x * y > 1", {"x": 1e300, "y": 1e300}, "overflow: 1e+300 * 1e+300"),
    ("x ** y > 1", {"x": 10.0, "y": 1e8}, "overflow"),
    ("(x - 1) ** 0.5 > 0", {"x": 0.0}, "((-1) ** 0.5)"),
])
def test_evaluation_errors_name_the_expression(text, env, message):
    e = ex.parse(text, "condition")
    with pytest.raises(ExpressionError) as err:
        e.evaluate(env)
    assert f"'{text}' cannot be evaluated: " in str(err.value) and message in str(err.value)


def test_a_condition_without_a_value_fails_its_step_cleanly(tmp_path):
    """elapsed_s is 0 at the start: 1 / elapsed_s has no value, and the step fails (no crash)."""
    recipe = load_recipe(_recipe(tmp_path, "1 / elapsed_s > 0"))
    with RecipeWorld(recipe.scene, recipe.env()) as world:
        result = RecipeRunner(recipe, world).run()
    assert not result.ok and result.stopped
    assert result.reason == ("step 0 'look' failed: '1 / elapsed_s > 0' (line 6) cannot be "
                             "evaluated: division by zero (1 / 0)")


def test_scene_contents_are_evaluated_with_the_parameters_at_load(tmp_path, run_cli):
    scene = tmp_path / "scene.yaml"
    scene.write_text(SCENE.read_text().replace("70 * persons", "70 * persons / (persons - 2)"))
    assert "70 * persons / (persons - 2)" in scene.read_text()
    path = tmp_path / "r.yaml"
    path.write_text(f"""fondue: 1
recipe: budget
parameters: {{persons: 2}}
scene: {scene}
steps:
  - {{name: look, check: "elapsed_s >= 0"}}
""")
    res = run_cli("validate", "--no-plan", str(path))
    assert res.code == 2
    assert "cannot be evaluated: division by zero" in res.err and f"{scene}:" in res.err
