"""Candidate grasps: a frame's candidates, constraints relative to a frame, and a recipe that
takes the candidate with the largest margin where the nominal grasp cannot be planned."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.recipe import grasps
from fondue_cli.recipe.report import build_recipe_report
from fondue_cli.recipe.runner import RecipeRunner
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.task import model as m
from fondue_cli.task.load import load_task_text
from fondue_cli.task.recipe import load_recipe
from fondue_cli.task.scene import load_scene, turned_frame

ROOT = Path(__file__).resolve().parents[1]
Z = np.array([0.0, 0.0, 1.0])


def _scene(tmp_path: Path, frame: str) -> Path:
    f = tmp_path / "scene.yaml"
    f.write_text(f"""fondue: 1
scene: s
table: {{center: [0.5, 0.0], size: [0.8, 1.0], height: 0.0}}
arms: {{right: {{base: {{position: [0.0, 0.0, 0.0]}}}}}}
objects:
  jar:
    position: [0.5, 0.0, 0.05]
    shape: {{cylinder: {{radius: 0.03, height: 0.10}}}}
    frames:
      grasp: {frame}
""")
    return f


def test_candidates_turn_the_frame_about_the_object_axis(tmp_path):
    spec = load_scene(_scene(tmp_path, "{position: [0.03, 0.0, 0.02], orientation: {rpy_deg: [0, 90, 0]}, "
                                       "candidates: {every_deg: 45, within_deg: 180}}")).objects["jar"]
    cands = spec.candidates["grasp"]
    assert len(cands) == 8  # 0, ±45, ±90, ±135, 180 once
    p0, q0 = spec.frames["grasp"]
    assert np.array_equal(cands[0][0], p0) and np.array_equal(cands[0][1], q0)
    turns = sorted(grasps.turn_of(cands[0], c) for c in cands)
    assert np.allclose(turns, [-135, -90, -45, 0, 45, 90, 135, 180], atol=1e-9)
    for p, q in cands:  # a turn about z: the same height and distance from the axis, the axis
        assert p[2] == pytest.approx(0.02, abs=1e-15) and np.hypot(p[0], p[1]) == pytest.approx(0.03, abs=1e-15)
        R, R0 = quat.to_matrix(q), quat.to_matrix(q0)
        assert R[2] @ Z == pytest.approx(R0[2] @ Z, abs=1e-12)  # the tool's tilt is kept
        theta = np.arctan2(p[1], p[0])
        assert np.allclose(R, quat.to_matrix(quat.from_axis_angle(Z, theta)) @ R0, atol=1e-12)
    p, q = turned_frame(p0, q0, np.pi / 2)
    assert np.allclose(p, [0.0, 0.03, 0.02], atol=1e-15)


@pytest.mark.parametrize(("text", "message"), [
    ("{every_deg: 30, within_deg: 200}", "more than a half turn"),
    ("{within_deg: 90}", "needs `every_deg`"),
    ("{every_deg: 5}", "more than 36"),
    ("{}", "no other pose"),
    ("{every_deg: 30, turns: 3}", "turns"),
])
def test_bad_candidates_are_refused_at_their_line(tmp_path, text, message):
    f = _scene(tmp_path, "{position: [0, 0, 0.02], candidates: " + text + "}")
    with pytest.raises(FondueError) as err:
        load_scene(f)
    shown = "\n".join(str(d) for d in err.value.diagnostics)
    assert message in shown and "scene.yaml:10:" in shown, shown


def test_approach_and_orientation_via_relative_to_a_frame():
    text = """fondue: 1
name: rel
duration: 3.0
objects:
  jar:
    position: [0.5, -0.1, 0.1]
    orientation: {rpy_deg: [0, 0, 30]}
arms:
  right:
    start: home
    goal: {relative_to: jar, position: [0, 0, 0.1], orientation: {rpy_deg: [180, 0, 0]}}
constraints:
  - {type: approach, arm: right, at: 0.7, axis: [1, 0, 0], distance: 0.1, relative_to: jar}
  - {type: orientation_via, arm: right, at: 0.5, orientation: {rpy_deg: [180, 0, 0]}, relative_to: jar}
"""
    task = load_task_text(text, "rel.yaml", check_reach=False)
    approach, via = task.constraints
    assert isinstance(approach, m.Approach) and isinstance(via, m.OrientationVia)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    assert np.allclose(approach.axis, [c, s, 0.0], atol=1e-12)  # the jar's x axis in the world
    assert quat.angle_between(via.orientation, task.arms["right"].goal.orientation) < 1e-12


def _turned_bottle(recipe, degrees: float, candidates: bool = True):
    objects = dict(recipe.scene.objects)
    b = objects["wine_bottle"]
    qz = quat.from_axis_angle(Z, np.radians(degrees))
    objects["wine_bottle"] = dataclasses.replace(b, orientation=quat.multiply(qz, b.orientation),
                                                 candidates=b.candidates if candidates else {})
    scene = dataclasses.replace(recipe.scene, objects=objects)
    return dataclasses.replace(recipe, scene=scene)


@pytest.fixture(scope="module")
def recipe():
    return load_recipe(ROOT / "tasks" / "fondue.yaml")


def test_a_turned_bottle_is_taken_at_the_candidate_with_the_largest_margin(recipe):
    """The bottle turned 90 degrees: its grasp frame as written faces away from the arm and no
    plan reaches it (the next test); a candidate does, and the fingers close on the bottle there."""
    variant = _turned_bottle(recipe, 90.0)
    with RecipeWorld(variant.scene, variant.env()) as world:
        runner = RecipeRunner(variant, world)
        for step in variant.steps[1:3]:  # reach and grasp the bottle
            assert runner._run_with_retries(step), runner.result.reason
        assert world.held[world.arm_names.index("right")].name == "wine_bottle"
        report = build_recipe_report(runner.result, world, "osc")
    (path, arm, scored), = runner.candidates
    assert (path, arm) == ("1", "right") and len(scored) == 12
    chosen = report["steps"][0]["grasps"]
    assert len(chosen) == 1 and chosen[0]["arm"] == "right" and chosen[0]["frame"] == "wine_bottle.grasp"
    best = grasps.ranked(scored)[0]
    assert chosen[0]["candidate"] == best.index != 0 and chosen[0]["margin"] == best.margin
    assert all(best.margin >= c.margin - grasps.TIE for c in scored)  # the largest margin, within a tie
    assert world.frames["wine_bottle.grasp"][1] is best.pose[1]  # the grasp checked the chosen frame


def test_without_candidates_the_turned_bottle_cannot_be_reached(recipe):
    variant = _turned_bottle(recipe, 90.0, candidates=False)
    with RecipeWorld(variant.scene, variant.env()) as world:
        ok, why, _ = RecipeRunner(variant, world)._move(variant.steps[1])
    assert not ok and "cannot plan" in why
