"""A sweep's perturbations: the defaults, a recipe's `sweep:` section, `--vary`, and their mistakes."""

from __future__ import annotations

import re

import pytest
from sweep_recipes import SCENE, short_recipe

from fondue_cli.commands.sweep import perturbation_space
from fondue_cli.errors import FondueError
from fondue_cli.task.perturbations import DEFAULTS, Distribution, space
from fondue_cli.task.recipe import load_recipe
from fondue_cli.task.scene import load_scene

MOVABLE = ("caquelon", "cheese_pack", "spatula", "wine_bottle")


def test_the_defaults_are_the_issue_s_ranges_on_the_fonduebot():
    sp = space({}, load_scene(SCENE))
    for obj in MOVABLE:
        assert sp[f"{obj}.position_x"] == sp[f"{obj}.position_y"] == Distribution("uniform", -0.10, 0.10)
        assert sp[f"{obj}.yaw"] == Distribution("uniform", -30.0, 30.0)
        assert f"{obj}.mass" in sp and f"{obj}.friction" in sp
    assert sp["caquelon.diameter"] == Distribution("uniform", 0.8, 1.2)
    assert sp["wine_bottle.height"] == Distribution("uniform", 0.7, 1.3)
    assert "wine_bottle.diameter" not in sp and "caquelon.height" not in sp  # only the issue's two
    for arm in ("left", "right"):
        assert sp[f"{arm}.base_position_x"] == Distribution("uniform", -0.01, 0.01)
        assert sp[f"{arm}.base_yaw"] == Distribution("uniform", -1.0, 1.0)
    for kind in ("burner_power", "thermometer_noise", "thermometer_offset"):
        assert f"pot_temperature.{kind}" in sp
    assert "model_error" in sp
    # fixed objects and markers are never perturbed on their own
    assert not any(k.startswith(("burner.", "probe.", "serving_place.", "bottle_place.")) for k in sp)
    assert set(DEFAULTS) >= {"position", "yaw", "model_error", "base_position"}


def test_a_recipe_s_sweep_section_replaces_the_defaults_of_its_names(tmp_path):
    recipe = load_recipe(short_recipe(tmp_path, """sweep:
  position: {uniform: [-0.05, 0.05]}
  wine_bottle.position: {normal: [0.0, 0.02], range: [-0.04, 0.04]}
  yaw: off
  caquelon.yaw: {uniform: [-90, 90]}
  model_error: off
"""))
    sp = space(recipe.sweep, recipe.scene)
    assert sp["cheese_pack.position_x"] == Distribution("uniform", -0.05, 0.05)
    assert sp["wine_bottle.position_y"] == Distribution("normal", -0.04, 0.04, 0.0, 0.02)
    assert sp["caquelon.yaw"] == Distribution("uniform", -90.0, 90.0)
    assert "cheese_pack.yaw" not in sp and "model_error" not in sp
    assert sp["caquelon.diameter"] == DEFAULTS["caquelon.diameter"]  # not named: the default
    # --vary wins over the recipe
    sp = perturbation_space(recipe, ("position={uniform: [0.01, 0.02]}", "caquelon.yaw=off"))
    assert sp["cheese_pack.position_x"] == Distribution("uniform", 0.01, 0.02)
    assert "caquelon.yaw" not in sp


def test_mistakes_in_the_sweep_section_are_reported_at_their_place(tmp_path):
    path = short_recipe(tmp_path, """sweep:
  positon: {uniform: [-0.05, 0.05]}
  wine.position: {uniform: [-0.05, 0.05]}
  cheese_pack.diameter: {uniform: [0.9, 1.1]}
  burner.mass: {uniform: [0.9, 1.1]}
  yaw: {uniform: [30, -30]}
  mass: {uniform: [-1, 2]}
  height: {normal: [1.0, 0.1]}
  caquelon.model_error: {uniform: [0, 0.1]}
  friction: [0.4, 1.0]
""")
    with pytest.raises(FondueError) as err:
        load_recipe(path)
    text = str(err.value)
    lines = [int(m) for m in re.findall(r"short\.yaml:(\d+):\d+: error: ", text)]
    assert sorted(lines) == list(range(8, 17)), text  # one mistake per entry, each at its line
    assert "unknown perturbation 'positon'" in text and "did you mean 'position'?" in text
    assert "the scene has no object 'wine'" in text and "wine_bottle.position" in text
    assert "'cheese_pack' is a box, and diameter applies to a cylinder" in text
    assert "'burner' is fixed in place" in text
    assert "the range [30, -30] is upside down" in text and "write [-30, 30]" in text
    assert "leaves the values a mass may take" in text
    assert "sweep.height is missing the required key 'range'" in text
    assert "model_error applies to the whole scene, not to 'caquelon'" in text
    assert "sweep.friction must be a distribution" in text


def test_bad_vary_options_are_user_errors(tmp_path, run_cli):
    recipe = load_recipe(short_recipe(tmp_path))
    with pytest.raises(FondueError) as err:
        perturbation_space(recipe, ("position", "yawn=off", "yaw={uniform: [1]}"))
    text = str(err.value)
    assert "write NAME=DISTRIBUTION" in text and "did you mean 'yaw'?" in text and "list of 2 numbers" in text
    r = run_cli("sweep", str(tmp_path / "short.yaml"), "--vary", "mass={uniform: [2, 1]}", "--serial")
    assert r.code == 2 and "upside down" in r.err and "Traceback" not in r.err
