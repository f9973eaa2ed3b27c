"""Drawing perturbed kitchens: seeded, within their ranges, physically sensible, and moving
what belongs to an object with it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sweep_recipes import ROOT, SCENE

from fondue_cli.geometry import quaternion as quat
from fondue_cli.sweep import draw as dr
from fondue_cli.sweep import layout
from fondue_cli.task import scene_edit as se
from fondue_cli.task.perturbations import Distribution, space
from fondue_cli.task.scene import load_scene, world_objects


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENE)


def _fixed(**values: float) -> dict[str, Distribution]:
    return {k.replace("__", "."): Distribution("uniform", v, v) for k, v in values.items()}


def test_a_seed_gives_the_same_kitchen_and_another_seed_another(scene):
    sp = space({}, scene)
    a, b, c = dr.draw(scene, sp, 7), dr.draw(scene, sp, 7), dr.draw(scene, sp, 8)
    assert a.values == b.values and a.layout_attempts == b.layout_attempts
    for name in scene.objects:
        assert np.array_equal(a.scene.objects[name].position, b.scene.objects[name].position)
    assert all(a.values[k] != c.values[k] for k in a.values)


def test_the_values_stay_in_their_ranges_and_every_kitchen_is_sensible(scene):
    sp = space({}, scene)
    redrawn = 0
    for seed in range(60):
        d = dr.draw(scene, sp, seed)
        assert not d.rejected, d.rejected
        assert set(d.values) == set(sp)
        for name, v in d.values.items():
            assert sp[name].lo <= v <= sp[name].hi, name
        assert layout.problems(d.scene, scene, d.world_scene.bases) == []
        redrawn += d.layout_attempts > 1
    assert 0 < redrawn < 30  # at ±10 cm some kitchens need a second draw, most do not


def test_one_perturbation_off_leaves_the_others_values(scene):
    full = space({}, scene)
    fewer = space({"yaw": False, "mass": False}, scene)
    a, b = dr.values(full, 3), dr.values(fewer, 3)
    assert set(a) - set(b) == {k for k in a if k.endswith((".yaw", ".mass"))}
    assert all(a[k] == b[k] for k in b)


def test_a_turn_turns_the_handle_and_the_grasp_side_with_the_object(scene):
    d = dr.draw(scene, _fixed(caquelon__yaw=30.0, wine_bottle__yaw=-30.0), 0)
    before, after = world_objects(scene), world_objects(d.scene)
    c = scene.objects["caquelon"].position
    Rz = quat.to_matrix(quat.from_axis_angle((0.0, 0.0, 1.0), math.radians(30.0)))
    assert np.allclose(after["caquelon.handle"].position, c + Rz @ (before["caquelon.handle"].position - c))
    assert math.degrees(quat.angle_between(after["caquelon.handle"].orientation,
                                           before["caquelon.handle"].orientation)) == pytest.approx(30.0)
    # the probe on its rim went round with it; the burner under it turned in place
    p0, p1 = scene.objects["probe"].position, d.scene.objects["probe"].position
    assert np.allclose(p1, c + Rz @ (p0 - c)) and not np.allclose(p0, p1)
    assert np.allclose(d.scene.objects["burner"].position, scene.objects["burner"].position)
    # the bottle's grasp frame (from the side) now comes from 30 degrees further round
    g0, g1 = before["wine_bottle.grasp"].orientation, after["wine_bottle.grasp"].orientation
    z0, z1 = quat.to_matrix(g0)[:, 2], quat.to_matrix(g1)[:, 2]  # the approach axis of the hand
    turned = math.degrees(math.atan2(z1[1], z1[0]) - math.atan2(z0[1], z0[0]))
    assert (turned + 180.0) % 360.0 - 180.0 == pytest.approx(-30.0)
    # and its place marker turned with it (put back as it stood)
    assert np.allclose(d.scene.objects["bottle_place"].orientation, d.scene.objects["wine_bottle"].orientation)


def test_a_wider_pot_and_a_taller_bottle(scene):
    d = dr.draw(scene, _fixed(caquelon__diameter=1.2, wine_bottle__height=0.7), 0)
    pot, pot0 = d.scene.objects["caquelon"], scene.objects["caquelon"]
    assert pot.shape["radius"] == pytest.approx(1.2 * pot0.shape["radius"])
    assert pot.frames["handle"][0][1] == pytest.approx(1.2 * pot0.frames["handle"][0][1])  # the handle moved out
    assert pot.frames["handle"][0][2] == pytest.approx(pot0.frames["handle"][0][2])  # not up
    probe = d.scene.objects["probe"].position - pot.position
    probe0 = scene.objects["probe"].position - pot0.position
    assert np.allclose(probe[:2], 1.2 * probe0[:2])  # still on the rim
    b, b0 = d.scene.objects["wine_bottle"], scene.objects["wine_bottle"]
    assert b.position[2] - 0.5 * b.shape["height"] == pytest.approx(b0.position[2] - 0.5 * b0.shape["height"])
    assert b.shape["height"] == pytest.approx(0.7 * b0.shape["height"])
    assert b.frames["mouth"][0][2] == pytest.approx(0.7 * b0.frames["mouth"][0][2])
    assert d.scene.objects["bottle_place"].position[2] == pytest.approx(b.position[2])  # put back standing


def test_the_arms_bases_are_off_in_the_world_only(scene):
    d = dr.draw(scene, space({}, scene), 11)
    for arm, (p, q) in scene.bases.items():
        assert np.array_equal(d.scene.bases[arm][0], p)  # what the recipe believes
        wp, wq = d.world_scene.bases[arm]
        assert 0 < np.linalg.norm(wp - p) <= math.sqrt(2) * 0.01 and wp[2] == p[2]
        assert 0 < math.degrees(quat.angle_between(wq, q)) <= 1.0


def test_masses_and_the_burner_are_scaled(scene):
    d = dr.draw(scene, _fixed(caquelon__mass=1.2, pot_temperature__burner_power=0.5), 0)
    assert d.scene.objects["caquelon"].mass == pytest.approx(1.2 * scene.objects["caquelon"].mass)
    assert d.world_scene.sensors["pot_temperature"].params["power_w"] == pytest.approx(500.0)


def test_an_impossible_kitchen_is_found_and_rejected(scene):
    on_support = se.shift(scene, "wine_bottle", (0.02, -0.18))  # onto the spatula's support
    assert any("'spatula_support' and 'wine_bottle' overlap" in p for p in layout.problems(on_support, scene))
    off = se.shift(scene, "cheese_pack", (0.0, 0.47))
    assert layout.problems(off, scene) == ["'cheese_pack' is not on the table"]
    d = dr.draw(scene, _fixed(cheese_pack__position_y=0.6), 0)  # always off the table
    assert d.rejected and d.layout_attempts == dr.MAX_ATTEMPTS and "not on the table" in d.rejected[0]


def test_the_gap_between_footprints():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert layout.gap(square, square + [1.5, 0.0]) == pytest.approx(0.5)
    assert layout.gap(square, square + [0.5, 0.5]) == pytest.approx(-0.5)
    assert layout.gap(square, square + [3.0, 4.0]) == pytest.approx(3.0)  # a lower bound of the 3.6 m...
    assert layout.gap(square, square + [3.0, 4.0]) <= math.hypot(2.0, 3.0)  # ...between the corners


def test_a_goal_at_a_frame_with_candidates_is_left_to_the_run():
    """The bottle turned -90 degrees: its grasp frame as written is out of the right arm's
    reach (no orientation within the joint limits), the frame offers turned candidates
    (tests/test_recipe_grasps.py): the draw is not excused as unreachable at the bottle, the
    run chooses its grasp."""
    import dataclasses

    from fondue_cli.errors import Diagnostics
    from fondue_cli.sweep.reach import out_of_reach
    from fondue_cli.task import recipe as rc
    from fondue_cli.task.reach import check_reach
    from fondue_cli.task.scene_edit import turn

    recipe = rc.load_recipe(ROOT / "tasks" / "fondue.yaml")
    scene = turn(recipe.scene, "wine_bottle", math.radians(-90.0))
    variant = dataclasses.replace(recipe, scene=scene)
    path, task = rc.validate_motions(variant, Diagnostics(recipe.file), check_reach=False)[0]
    diags = Diagnostics(recipe.file)
    check_reach({"right": dataclasses.replace(task.arms["right"], start=None)}, list(task.constraints), diags)
    assert path == "1" and diags  # the frame as written: out of reach
    far = out_of_reach(recipe, scene)
    assert far is None or far.path != "1", far
