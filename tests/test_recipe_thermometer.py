"""The whole thermometer chain in a recipe: the pot's heat model -> the simulated PT1000 ->
the real firmware on a simulated Nano -> the serial driver -> the recipe's wait."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fondue_cli.recipe.runner import RecipeRunner
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.sensors.simprobe import ToolchainMissing, build
from fondue_cli.task.recipe import load_recipe

SCENE = Path(__file__).resolve().parents[1] / "tasks" / "scenes" / "fonduebot.yaml"


@pytest.fixture(scope="module")
def firmware_built():
    try:
        build()
    except ToolchainMissing as err:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must have the probe toolchain: {err}")
        pytest.skip(f"probe toolchain missing: {err}")


def test_a_wait_reads_the_pot_through_the_firmware(tmp_path, firmware_built):
    recipe_file = tmp_path / "warm.yaml"
    recipe_file.write_text(f"""fondue: 1
recipe: warm
parameters: {{persons: 2}}
scene: {SCENE}
steps:
  - {{name: warm the empty pot, wait: {{until: "pot_temperature >= 35", timeout: 600}}}}
  - check: "pot_temperature >= 35 and pot_temperature < 40"
""")
    recipe = load_recipe(recipe_file)
    with RecipeWorld(recipe.scene, recipe.env()) as world:
        world.use_thermometers("firmware")
        therm = world.thermometers["pot_temperature"]
        assert therm.name == "firmware"
        result = RecipeRunner(recipe, world).run()
        assert result.ok, result.reason
        assert therm.reads >= 10  # every fast-forwarded second was read over the serial line
        model = world.state.pots["pot_temperature"].temperature
        assert therm.read() == pytest.approx(model, abs=0.05)  # IEC 60751 through the ADC
        assert result.sim_s > 30.0  # it really waited for the heat
