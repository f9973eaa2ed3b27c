"""The simulated kitchen's physics, one piece at a time: grasps, pouring, heat, waiting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from fondue_cli.geometry import quaternion as quat
from fondue_cli.recipe.world import RecipeWorld, restore, snapshot
from fondue_cli.robot.reach import check_pose
from fondue_cli.task.reach import arm_model
from fondue_cli.task.scene import load_scene

SCENE = Path(__file__).resolve().parents[1] / "tasks" / "scenes" / "fonduebot.yaml"
ENV = {"persons": 2.0}


@pytest.fixture
def world():
    scene = load_scene(SCENE)
    w = RecipeWorld(scene, ENV)
    yield w
    w.close()


def put_tool(world: RecipeWorld, arm: str, p: np.ndarray, R: np.ndarray) -> None:
    """Place arm's tool at (p, R) by inverse kinematics (and step the carried objects along)."""
    i = world.arm_names.index(arm)
    base_p, base_q = world.scene.bases[arm]
    reach = check_pose(arm_model(base_p, base_q), p, R)
    assert reach.ok, reach.reason
    world.reset(i, reach.q)
    world._after_step(0.0)


def move_object(world: RecipeWorld, name: str, d: np.ndarray) -> None:
    p, q = world.poses[name]
    world.poses[name] = (p + d, q)
    pb.resetBasePositionAndOrientation(world.bodies[name], (p + d).tolist(), quat.to_xyzw(q).tolist(),
                                       physicsClientId=world.cid)


def tilt(R: np.ndarray, degrees: float) -> np.ndarray:
    """R turned about the world x axis (the bottle's neck towards +y for negative angles)."""
    return quat.to_matrix(quat.from_axis_angle([1.0, 0.0, 0.0], np.radians(degrees))) @ R


def test_a_grasp_at_the_frame_holds_and_carries_the_object(world):
    p, R = world.frame_pose("wine_bottle.grasp")
    put_tool(world, "right", p, R)
    assert world.gripper(1, "grasp", target="wine_bottle.grasp") is None
    assert 1 in world.held
    before = world.poses["wine_bottle"][0].copy()
    put_tool(world, "right", p + np.array([0.0, 0.05, 0.10]), R)
    after = world.poses["wine_bottle"][0]
    np.testing.assert_allclose(after - before, [0.0, 0.05, 0.10], atol=1e-4)  # IK to 0.1 mm
    assert world.gripper(1, "release") is None and 1 not in world.held


def test_a_grasp_where_the_object_is_not_fails(world):
    p, R = world.frame_pose("wine_bottle.grasp")
    move_object(world, "wine_bottle", np.array([0.04, 0.0, 0.0]))  # someone moved it
    put_tool(world, "right", p, R)
    why = world.gripper(1, "grasp", target="wine_bottle.grasp")
    assert why is not None and "4.0 cm" in why and "not where the grasp expects it" in why
    assert 1 not in world.held


def turn_about_z(R: np.ndarray, degrees: float) -> np.ndarray:
    return quat.to_matrix(quat.from_axis_angle([0.0, 0.0, 1.0], np.radians(degrees))) @ R


def test_a_round_object_is_grasped_alike_from_any_side_a_box_is_not(world):
    """The bottle (a cylinder without parts) turned 25 degrees about its axis is the same
    bottle: its grasp frame taken as the recipe believes it (unturned) holds; the cheese pack
    (a box) turned 25 degrees is not grasped at its old frame (25 degrees off)."""
    p, R = world.frame_pose("wine_bottle.grasp")
    pb_p, q = world.poses["wine_bottle"]
    world.poses["wine_bottle"] = (pb_p, quat.from_matrix(turn_about_z(quat.to_matrix(q), 25.0)))
    pb.resetBasePositionAndOrientation(world.bodies["wine_bottle"], pb_p.tolist(),
                                       quat.to_xyzw(world.poses["wine_bottle"][1]).tolist(), physicsClientId=world.cid)
    _, R_turned = world.frame_pose("wine_bottle.grasp")
    assert np.degrees(quat.angle_between(quat.from_matrix(R), quat.from_matrix(R_turned))) == pytest.approx(25.0)
    fp, fR = world.grasp_frame_pose("wine_bottle.grasp", R)
    np.testing.assert_allclose(fp, p, atol=1e-9)
    np.testing.assert_allclose(fR, R, atol=1e-9)  # the turn about the axis nearest the tool: none
    put_tool(world, "right", p, R)
    assert world.gripper(1, "grasp", target="wine_bottle.grasp") is None and 1 in world.held
    p, R = world.frame_pose("cheese_pack.grasp")
    pc, qc = world.poses["cheese_pack"]
    world.poses["cheese_pack"] = (pc, quat.from_matrix(turn_about_z(quat.to_matrix(qc), 25.0)))
    pb.resetBasePositionAndOrientation(world.bodies["cheese_pack"], pc.tolist(),
                                       quat.to_xyzw(world.poses["cheese_pack"][1]).tolist(), physicsClientId=world.cid)
    put_tool(world, "left", p, R)
    why = world.gripper(0, "grasp", target="cheese_pack.grasp")
    assert why is not None and "25 degrees" in why and 0 not in world.held


def test_fingers_closing_on_nothing_is_a_missed_grasp(world):
    # the frame of the bottle, but the bottle is not under it any more: the hand is "at the
    # frame" by the world's bookkeeping, the fingers meet nothing
    p, R = world.frame_pose("wine_bottle.grasp")
    pb.resetBasePositionAndOrientation(world.bodies["wine_bottle"], [0.45, -0.32, -1.0], [0, 0, 0, 1],
                                       physicsClientId=world.cid)
    put_tool(world, "right", p, R)
    why = world.gripper(1, "grasp", target="wine_bottle.grasp")
    assert why is not None and "closed on nothing" in why and "0 of 2 fingers" in why


def test_pouring_over_the_pot_fills_it_and_warms_with_it(world):
    p, R = world.frame_pose("wine_bottle.grasp")
    put_tool(world, "right", p, R)
    assert world.gripper(1, "grasp", target="wine_bottle.grasp") is None
    opening = world.frame_pose("caquelon.opening")[0]
    put_tool(world, "right", opening + np.array([0.0, -0.09, 0.10]), tilt(R, -100.0))
    T_before = world.quantities()["pot_temperature"]
    world.fast_forward(10.0)
    q = world.quantities()
    assert q["caquelon.wine_ml"] == pytest.approx(140.0)
    assert q["wine_bottle.wine_ml"] == pytest.approx(0.0)
    assert world.state.spilled == {}
    # 0.14 kg of wine now shares the heat: the pot warms more slowly than it did empty
    assert world.state.pots["pot_temperature"].heat_capacity > 1.5 * 850 + 0.1 * 3900
    assert q["pot_temperature"] > T_before


def test_tilting_away_from_the_pot_spills(world):
    p, R = world.frame_pose("wine_bottle.grasp")
    put_tool(world, "right", p, R)
    assert world.gripper(1, "grasp", target="wine_bottle.grasp") is None
    put_tool(world, "right", p + np.array([0.0, 0.0, 0.15]), tilt(R, -100.0))  # over the table
    world.fast_forward(10.0)
    assert world.quantities()["caquelon.wine_ml"] == 0.0
    assert world.state.spilled["wine_ml"] == pytest.approx(140.0)


def test_upright_nothing_pours(world):
    p, R = world.frame_pose("wine_bottle.grasp")
    put_tool(world, "right", p, R)
    assert world.gripper(1, "grasp", target="wine_bottle.grasp") is None
    put_tool(world, "right", world.frame_pose("caquelon.opening")[0] + np.array([0, -0.09, 0.2]), tilt(R, -60.0))
    world.fast_forward(10.0)
    assert world.quantities()["wine_bottle.wine_ml"] == pytest.approx(140.0)


def test_the_burner_heats_only_the_pot_standing_on_it(world):
    w0 = world.quantities()["pot_temperature"]
    world.fast_forward(120.0)
    w1 = world.quantities()["pot_temperature"]
    assert w1 > w0 + 10.0  # an empty pot on a 500 W burner: quickly hot
    move_object(world, "caquelon", np.array([0.0, 0.30, 0.0]))  # off the burner
    world.fast_forward(120.0)
    assert world.quantities()["pot_temperature"] < w1


def test_a_long_wait_is_fast_forwarded(world):
    t0, steps, skipped = world.time, world.physics_steps, world.fast_forwarded_s
    world.fast_forward(600.0)
    assert world.time - t0 == pytest.approx(600.0)
    # ten simulated minutes without one physics step (they would be 600,000 at 1 kHz)
    assert world.physics_steps == steps
    assert world.fast_forwarded_s - skipped == pytest.approx(600.0)


def test_a_snapshot_restores_the_world(world):
    world.frames["wine_bottle.grasp"] = world.scene.objects["wine_bottle"].candidates["grasp"][1]  # a chosen turn
    p, R = world.frame_pose("wine_bottle.grasp")
    put_tool(world, "right", p, R)
    assert world.gripper(1, "grasp", target="wine_bottle.grasp") is None
    world.fast_forward(30.0)
    snap = snapshot(world)
    fresh = RecipeWorld(load_scene(SCENE), ENV)
    try:
        restore(fresh, snap)
        assert fresh.time == pytest.approx(world.time, abs=1.0)
        assert 1 in fresh.held and fresh.held[1].name == "wine_bottle"
        assert fresh.quantities()["pot_temperature"] == pytest.approx(world.quantities()["pot_temperature"], abs=0.5)
        np.testing.assert_allclose(fresh.tool_pose(1)[0], world.tool_pose(1)[0], atol=1e-6)
        np.testing.assert_allclose(fresh.frame_pose("wine_bottle.grasp")[1], world.frame_pose("wine_bottle.grasp")[1],
                                   atol=1e-12)  # the grasp chosen among the candidates
    finally:
        fresh.close()
