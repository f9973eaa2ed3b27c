"""The FondueBot, end to end in the simulated kitchen, judged by the simulation's own state."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from fondue_cli.geometry import quaternion as quat
from fondue_cli.recipe.report import build_recipe_report
from fondue_cli.recipe.runner import RecipeRunner
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.sweep.narrow import far_away, perturb
from fondue_cli.task.recipe import load_recipe

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "tasks" / "fondue.yaml"
BURN_LIMIT_C = 90.0


@pytest.fixture(scope="module")
def recipe():
    return load_recipe(RECIPE)


#: The kitchen of the module's one rollout: the sweep's perturbation of this seed (every movable
#: object moved up to 3 cm; other seeds also swap the pot for one 5-20 % wider and the bottle
#: for one 10-30 % taller). `fondue sweep` draws the same kitchens from seed 1 on.
SEED = 1


@pytest.fixture(scope="module")
def fondue(recipe):
    """The whole recipe, once for the module's assertions, on a perturbed kitchen hidden
    from it (`fondue sweep --hidden`): the simulator's world is perturbed, the recipe runs
    with its scene as written, and only its first step (locate) finds where the pot, the
    bottle, the cheese and the spatula are: (result, report, world state after it, the
    perturbation). One rollout, not one on the kitchen as written, one told and one hidden:
    each takes a few minutes of the suite's budget (README, Development); the steps of the
    kitchen as written are run by the tests below, told rollouts by tests/test_locate.py."""
    scene, what = perturb(recipe.scene, SEED)
    with RecipeWorld(scene, recipe.env()) as world:
        nominal = {n: (o.position.copy(), o.orientation.copy()) for n, o in recipe.scene.objects.items()
                   if n in world.poses}
        result = RecipeRunner(recipe, world, known=nominal).run()
        report = build_recipe_report(result, world, "osc", hidden=True)
        state = dict(contents={k: dict(v) for k, v in world.state.contents.items()},
                     spilled=dict(world.state.spilled),
                     temperature=world.state.pots["pot_temperature"].temperature,
                     max_temperature=world.state.max_temperature["pot_temperature"],
                     pot=world.poses["caquelon"][0].copy(), serving=world.poses["serving_place"][0].copy(),
                     held=dict(world.held))
    return result, report, state, what


def test_the_fondue_is_made(fondue, recipe):
    result, report, state, _ = fondue
    assert result.ok, result.reason
    persons = recipe.parameters["persons"]
    pot = state["contents"]["caquelon"]
    assert pot["wine_ml"] >= 0.95 * 70 * persons  # 0.7 dl per person
    assert pot["cheese_g"] >= 0.95 * 200 * persons  # 200 g per person
    assert sum(state["spilled"].values()) < 0.05 * (70 + 200) * persons
    assert state["temperature"] >= 73.0
    assert state["max_temperature"] <= BURN_LIMIT_C
    # served: the pot stands at the serving place, and nobody holds it any more
    assert np.linalg.norm(state["pot"][:2] - state["serving"][:2]) < 0.02
    assert state["held"] == {}


def test_no_collision_and_no_command_beyond_the_limits(fondue):
    result, report, _, _ = fondue
    assert not any(e.kind == "collision" for e in result.events)
    for arm, a in report["arms"].items():
        assert a["peak_torque_fraction"] <= 1.0 + 1e-9, arm
        assert a["peak_joint_velocity_fraction"] <= 1.0, arm
        assert a["position_error_m"]["max"] < 0.01, arm


def test_the_simulator_never_comes_closer_than_planned(fondue):
    """Every motion: PyBullet's closest distance (meshes, every 10 ms; an arm's bodies against
    the other arm, the objects and the table, leaving out what its hand holds or reaches for)
    never below the planned clearance minus the bound between samples (and 1 mm of tracking)."""
    result, _, _, _ = fondue
    checked = 0
    for s in result.steps:
        if s.run is None or s.run.plan.collision is None or s.run.clearance_seen is None:
            continue
        c = s.run.plan.collision
        planned = min((v[0] for v in c.per_arm.values()), default=np.inf)
        seen, a, b, t = s.run.clearance_seen
        assert seen >= min(planned, 0.02) - c.between_samples - 1e-3, (s.path, s.name, seen, a, b, t, planned)
        checked += 1
    assert checked >= 10  # most motions come within the watch's 10 cm of something


def test_the_report_follows_the_run_report_spec(fondue):
    _, report, _, _ = fondue
    for key in ("fondue", "task", "backend", "controller", "model_error", "ok", "stopped", "reason",
                "duration_s", "wall_s", "real_time_factor", "control_step_us", "arms", "log", "steps"):
        assert key in report
    assert all({"name", "ok", "duration_s", "reason"} <= set(s) for s in report["steps"])
    json.dumps(report)  # JSON-able
    # the waits were fast-forwarded: minutes of heating without one physics step (the world
    # counts its steps and the skipped seconds, so the claim does not depend on the machine)
    assert report["duration_s"] > 180.0
    assert report["physics_s"] + report["fast_forwarded_s"] == pytest.approx(report["duration_s"], abs=1e-6)
    waits = sum(s["duration_s"] for s in report["steps"] if s["kind"] == "wait")
    assert waits > 120.0  # the wine warming to 73 °C takes minutes of kitchen time...
    assert report["fast_forwarded_s"] == pytest.approx(waits, abs=1e-6)  # ...all of them skipped
    assert report["physics_s"] >= report["tracked_motion_s"]  # every tracked cycle was simulated


def test_a_missed_grasp_stops_safely(recipe):
    with RecipeWorld(recipe.scene, recipe.env()) as world:
        runner = RecipeRunner(recipe, world)
        assert runner._run_with_retries(recipe.steps[1])  # the hand is at the bottle's grasp frame
        body = world.bodies["wine_bottle"]
        p, q = world.poses["wine_bottle"]
        world.poses["wine_bottle"] = (p + np.array([0.05, 0.0, 0.0]), q)  # someone moved it
        pb.resetBasePositionAndOrientation(body, (p + [0.05, 0, 0]).tolist(), quat.to_xyzw(q).tolist(),
                                           physicsClientId=world.cid)
        result = runner.run(from_step=2)
        assert not result.ok and result.stopped
        assert "grasp the bottle" in result.reason and "not where the grasp expects it" in result.reason
        assert 1 not in world.held


def test_a_sensor_timeout_fails_the_wait(recipe, tmp_path):
    f = tmp_path / "impatient.yaml"
    f.write_text(f"""fondue: 1
recipe: impatient
parameters: {{persons: 2}}
scene: {ROOT / 'tasks' / 'scenes' / 'fonduebot.yaml'}
steps:
  - {{name: wait for nothing, wait: {{until: "pot_temperature >= 73", timeout: 20}}}}
""")
    r = load_recipe(f)
    with RecipeWorld(r.scene, r.env()) as world:
        result = RecipeRunner(r, world).run()
    assert not result.ok
    assert "'pot_temperature >= 73' did not hold within 20 s" in result.reason


def test_an_object_out_of_reach_fails_with_a_reason(recipe):
    scene = far_away(recipe.scene, "wine_bottle", 1.5)
    variant = dataclasses.replace(recipe, scene=scene)
    with RecipeWorld(scene, variant.env()) as world:
        result = RecipeRunner(variant, world).run(from_step=1)  # past the look (the bottle is out of view)
    assert not result.ok
    assert result.steps[-1].name == "reach the bottle"
    assert "cannot reach" in result.reason


def test_the_same_recipe_works_on_a_perturbed_kitchen(fondue):
    """The module's rollout ran the unedited recipe in a kitchen other than the one written."""
    result, _, _, what = fondue
    assert result.ok, (what.describe(), result.reason)
    assert len(what.shifts) >= 3, what.describe()  # (this seed swaps neither the pot nor the bottle)
    assert max(np.hypot(*d) for d in what.shifts.values()) > 0.005, what.describe()


def test_the_hidden_kitchen_was_found_by_the_locate_step(fondue, recipe):
    """Not told: the pot and the spatula stood further from where the recipe's scene has them
    than a grasp forgives (2 cm), and the locate step found each object within 5 mm and 3
    degrees (the bottle's yaw is not observable)."""
    result, report, _, what = fondue
    assert report["hidden"] is True and report["steps"][0]["kind"] == "locate"
    far = [n for n, d in what.shifts.items() if np.hypot(*d) > 0.02]
    assert {"caquelon", "spatula"} <= set(far), what.describe()
    assert set(report["locate"]) == {"caquelon", "wine_bottle", "cheese_pack", "spatula"}
    for name, e in report["locate"].items():
        assert e["position_error_m"] < 0.005, (name, e)
        assert name == "wine_bottle" or abs(e["yaw_error_deg"]) < 3.0, (name, e)
    assert recipe.scene.objects["caquelon"].position[0] == pytest.approx(0.55)  # the recipe itself unchanged
