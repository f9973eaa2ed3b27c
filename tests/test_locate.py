"""The `locate` step: shapes fitted to rendered depth images (fondue_cli.geometry.shape_fit),
the step in the recipe format, its run in the recipe world and its report, and a hidden
kitchen found by it (`fondue sweep --hidden`)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from fondue_cli.backends import camera as cam
from fondue_cli.errors import FondueError
from fondue_cli.geometry import pinhole
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry import shape_fit as sf
from fondue_cli.recipe import locate as loc
from fondue_cli.recipe.report import build_recipe_report
from fondue_cli.recipe.runner import RecipeRunner
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.sweep.draw import draw
from fondue_cli.sweep.rollout import rollout
from fondue_cli.task import scene_edit as se
from fondue_cli.task.perturbations import space
from fondue_cli.task.recipe import load_recipe

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "fondue_cli" / "examples" / "scenes" / "fonduebot.yaml"
OBJECTS = ("caquelon", "wine_bottle", "cheese_pack", "spatula")  # the FondueBot's locate step
POSITION_TOLERANCE = 0.005  # m, the issue's
YAW_TOLERANCE = 3.0  # degrees


def _recipe(tmp_path: Path, steps: str, scene: str | None = None) -> Path:
    path = tmp_path / "look.yaml"
    path.write_text(f"fondue: 1\nrecipe: look\nparameters: {{persons: 2}}\nscene: {scene or SCENE}\n"
                    f"steps:\n{steps}")
    return path


LOOK = "  - locate: {objects: [caquelon, wine_bottle, cheese_pack], camera: scene}\n"


# -- the fits, on PyBullet's renders -------------------------------------------------------


@pytest.fixture
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(cid)


def _points(cid: int, body: int, eye, target, k: pinhole.Intrinsics):
    q = pinhole.look_at(np.asarray(eye, float), np.asarray(target, float))
    f = cam.render(cid, "c", 0.0, np.asarray(eye, float), q, k, labels={(body, -1): 1})
    assert f.segmentation is not None and f.depth is not None
    c = pinhole.back_project(f.depth, k, f.segmentation == 1)
    R = quat.to_matrix(q)
    return pinhole.to_world(c, np.asarray(eye, float), q), sf.pixel_areas(c, k.fx, k.fy, R.T @ [0.0, 0.0, 1.0])


@pytest.mark.parametrize("eye", [(0.3, 0.2, 1.3), (0.9, -0.4, 0.9)])
def test_a_cylinder_and_a_box_are_found_within_a_millimetre(client, eye):
    """Straight from the renderer: a cylinder of 7 cm radius and a 12 x 5 cm box turned by 37
    degrees, seen from above and from a slant; sizes measured, the box's yaw within 0.5 deg."""
    k = pinhole.Intrinsics.from_fov(320, 240, 50.0, 0.05, 3.0)
    col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.07, height=0.12, physicsClientId=client)
    cyl = pb.createMultiBody(0.0, col, -1, [0.32, 0.11, 0.06], physicsClientId=client)
    pts, w = _points(client, cyl, eye, (0.35, 0.0, 0.0), k)
    fit = sf.fit_cylinder(pts, 0.0, w)
    assert np.linalg.norm(fit.position - [0.32, 0.11, 0.06]) < 0.001
    assert fit.size["radius"] == pytest.approx(0.07, abs=0.001)
    assert fit.size["height"] == pytest.approx(0.12, abs=0.0015)
    assert fit.yaw is None and fit.residual < 0.001
    pb.removeBody(cyl, physicsClientId=client)
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.06, 0.025, 0.03], physicsClientId=client)
    yaw = math.radians(37.0)
    box = pb.createMultiBody(0.0, col, -1, [0.40, -0.05, 0.03],
                             quat.to_xyzw(quat.from_axis_angle([0, 0, 1], yaw)).tolist(), physicsClientId=client)
    pts, w = _points(client, box, eye, (0.35, 0.0, 0.0), k)
    fit = sf.fit_box(pts, np.array([0.12, 0.05, 0.06]), 0.0, w)
    assert np.linalg.norm(fit.position - [0.40, -0.05, 0.03]) < 0.001
    assert fit.yaw is not None and abs(math.degrees(sf.wrap(fit.yaw - yaw, math.pi))) < 0.5
    assert fit.size["size_x"] == pytest.approx(0.12, abs=0.004)
    assert fit.size["size_y"] == pytest.approx(0.05, abs=0.004)


def test_pixel_areas_add_up_to_a_slanted_face():
    """A 10 x 10 cm square 1 m away at 45 degrees to the camera: the areas of the pixels whose
    rays meet it sum to 0.01 m²."""
    k = pinhole.Intrinsics.from_fov(400, 400, 40.0)
    n = np.array([0.0, -math.sqrt(0.5), -math.sqrt(0.5)])  # the face's normal, optical frame
    e1, e2, o = np.array([1.0, 0, 0]), np.cross(n, [1.0, 0, 0]), np.array([0.0, 0.0, 1.0])
    v, u = np.mgrid[0:k.height, 0:k.width]
    rays = np.column_stack([(u.ravel() - k.cx) / k.fx, (v.ravel() - k.cy) / k.fy, np.ones(u.size)])
    c = rays * ((n @ o) / (rays @ n))[:, None]  # where each pixel's ray meets the plane
    inside = (np.abs((c - o) @ e1) <= 0.05) & (np.abs((c - o) @ e2) <= 0.05)
    assert inside.sum() > 2000
    assert sf.pixel_areas(c[inside], k.fx, k.fy, n).sum() == pytest.approx(0.01, rel=0.01)


# -- the FondueBot's kitchen, perturbed as the sweep does ----------------------------------


@pytest.fixture(scope="module")
def look(tmp_path_factory):
    return load_recipe(_recipe(tmp_path_factory.mktemp("look"), LOOK), check_reach=False)


#: 43: the spatula shows its top and one 1.5 cm face (17 degrees off without the box's yaw search)
@pytest.mark.parametrize("seed", [0, 3, 7, 11, 43])
def test_the_pot_the_bottle_the_pack_and_the_spatula_are_found_in_a_perturbed_kitchen(look, seed):
    """The sweep's default ranges (±10 cm, ±30 deg, the pot's diameter ±20 %, the bottle's
    height ±30 %), the recipe's scene nominal: the estimates within 5 mm and 3 degrees of the
    simulator's truth (measured over 50 draws: benchmarks/locate.py)."""
    fonduebot = load_recipe(ROOT / "fondue_cli" / "examples" / "fondue.yaml", check_reach=False)
    sp = {n: d for n, d in space(dict(fonduebot.sweep), fonduebot.scene).items()
          if n.split(".")[-1] in ("position_x", "position_y", "yaw", "diameter", "height")}
    d = draw(look.scene, sp, seed)
    with RecipeWorld(d.world_scene, look.env()) as world:
        known = {n: (o.position, o.orientation) for n, o in look.scene.objects.items()}
        found, scene, frame, why = loc.locate(world, look.scene, look.scene.cameras["scene"], OBJECTS, known)
    assert why is None and [e.name for e in found] == list(OBJECTS)
    for e in found:
        assert e.position_error_m is not None and e.position_error_m < POSITION_TOLERANCE, e.name
        assert e.residual_m < 0.002
        if e.name == "wine_bottle":  # round: no yaw to see
            assert not e.yaw_observed and e.yaw_error_deg is None
            truth = d.world_scene.objects["wine_bottle"].shape["height"]
            assert e.size["height"] == pytest.approx(truth, abs=0.003)
        else:
            assert e.yaw_error_deg is not None and abs(e.yaw_error_deg) < YAW_TOLERANCE, e.name
    # the recipe's scene follows: the pot's handle frame (scaled with its diameter) where the true one is
    true_handle = d.world_scene.objects["caquelon"]
    est = scene.objects["caquelon"]
    for o in (true_handle, est):
        assert o.shape is not None
    hp = [o.position + quat.to_matrix(o.orientation) @ o.frames["handle"][0] for o in (true_handle, est)]
    assert np.linalg.norm(hp[0] - hp[1]) < 0.006
    assert np.linalg.norm(scene.objects["bottle_place"].position - d.world_scene.objects["bottle_place"].position) \
        < POSITION_TOLERANCE
    # the spatula's support (fixed, in its footprint) moves with it
    assert np.linalg.norm(scene.objects["spatula_support"].position
                          - d.world_scene.objects["spatula_support"].position) < POSITION_TOLERANCE


# -- the step ------------------------------------------------------------------------------


@pytest.mark.parametrize("step, message", [
    ("  - locate: {objects: [caquelon, wine_botle], camera: scene}\n", "unknown object 'wine_botle'"),
    ("  - locate: {objects: [serving_place], camera: scene}\n", "'serving_place' has no shape"),
    ("  - locate: {objects: [caquelon], camera: top}\n", "unknown camera 'top'"),
    ("  - locate: {objects: [], camera: scene}\n", "objects is empty"),
    ("  - locate: {objects: [caquelon]}\n", "camera"),
])
def test_a_wrong_locate_step_is_reported_at_its_place(tmp_path, step, message):
    with pytest.raises(FondueError) as err:
        load_recipe(_recipe(tmp_path, step), check_reach=False)
    text = str(err.value)
    assert message in text and "look.yaml:6" in text


def test_a_camera_without_depth_cannot_locate(tmp_path):
    scene = SCENE.read_text().replace("    rate_hz: 2\n  left_wrist:",
                                      "    images: [rgb]\n    rate_hz: 2\n  left_wrist:")
    (tmp_path / "scene.yaml").write_text(scene)
    with pytest.raises(FondueError) as err:
        load_recipe(_recipe(tmp_path, LOOK, str(tmp_path / "scene.yaml")), check_reach=False)
    assert "the camera 'scene' takes no depth and no segmentation image" in str(err.value)


def test_the_step_updates_what_the_recipe_knows_and_reports_it(look, tmp_path):
    """The pot 4 cm off where the recipe's scene says (hidden): after the step the recipe
    knows it within 5 mm, the report has the estimate and its error, the log the points the
    step fitted and the pose the recipe now knows."""
    from fondue_cli.logs.load import load_log
    from fondue_cli.recipe.log import RecipeLog
    from fondue_cli.recipe.runner import _placeholder_task
    from fondue_cli.task.scene import world_objects

    truth = se.shift(look.scene, "caquelon", (0.04, -0.03))
    task = dataclasses.replace(_placeholder_task(look), objects=world_objects(look.scene))
    log = RecipeLog(tmp_path / "look.mcap", look, task, info={"backend": "sim"}, background=False)
    with RecipeWorld(truth, look.env()) as world:
        nominal = {n: (o.position, o.orientation) for n, o in look.scene.objects.items() if n in world.poses}
        runner = RecipeRunner(look, world, known=nominal, log=log)
        assert np.linalg.norm(runner.poses()["caquelon"][0] - world.poses["caquelon"][0]) > 0.04
        result = runner.run()
        knows = runner.poses()
        log.close()
        assert result.ok, result.reason
        assert np.linalg.norm(runner.poses()["caquelon"][0] - world.poses["caquelon"][0]) < POSITION_TOLERANCE
        assert np.linalg.norm(runner.poses()["burner"][0] - world.poses["burner"][0]) < POSITION_TOLERANCE
        report = build_recipe_report(result, world, "osc", hidden=True)
    assert report["hidden"] is True and report["steps"][0]["kind"] == "locate"
    e = report["locate"]["caquelon"]
    assert set(e) == {"position", "yaw_deg", "yaw_observed", "size", "residual_m", "pixels",
                      "position_error_m", "yaw_error_deg"}
    assert e["position_error_m"] < POSITION_TOLERANCE and e["pixels"] > 300
    assert report["locate"]["wine_bottle"]["yaw_error_deg"] is None
    data = load_log(tmp_path / "look.mcap")
    assert set(data.located) == set(report["locate"])
    pot = data.located["caquelon"]
    np.testing.assert_allclose(pot.position[0], knows["caquelon"][0], atol=1e-12)
    assert quat.angle_between(pot.orientation[0], knows["caquelon"][1]) < 1e-9
    reach = np.linalg.norm(pot.points[0][:, :2] - knows["caquelon"][0][:2], axis=1)
    # the pixels of the pot (its top, rim and side; its handle beyond): most within its radius
    assert len(pot.points[0]) == e["pixels"] and (reach < e["size"]["radius"] + 0.005).mean() > 0.8
    (ev,) = [x for x in data.events if x["kind"] == "locate" and x["message"].startswith("caquelon")]
    assert ev["step"] is not None and "residual" in ev["message"]


def test_an_object_out_of_view_fails_the_step_by_name(look):
    with RecipeWorld(se.far_away(look.scene, "cheese_pack", 2.5), look.env()) as world:
        result = RecipeRunner(look, world).run()
    assert not result.ok
    assert "locate: cheese_pack not seen by camera 'scene' (0 pixels)" in (result.reason or "")


def test_a_hidden_rollout_keeps_the_recipe_nominal_and_locate_finds_the_kitchen(look):
    """`fondue sweep --hidden`: the world perturbed, the recipe not told; the rollout's
    report says so and its locate step finds the pot within 5 mm."""
    sp = {n: d for n, d in space({}, look.scene).items() if n.startswith("caquelon.position")}
    told = rollout(look, sp, 5, fidelity="kinematic")
    hidden = rollout(look, sp, 5, fidelity="kinematic", hidden=True)
    assert told.row["ok"] and hidden.row["ok"] and hidden.row["hidden"] and not told.row["hidden"]
    assert hidden.report is not None and told.report is not None and hidden.report["hidden"]
    shift = math.hypot(hidden.row["values"]["caquelon.position_x"], hidden.row["values"]["caquelon.position_y"])
    assert shift > 0.01  # the pot really moved
    for out in (told, hidden):
        assert out.report is not None
        assert out.report["locate"]["caquelon"]["position_error_m"] < POSITION_TOLERANCE
    # told, the recipe's scene already had the pot there; hidden, it had it at the nominal place
    p_told = np.array(told.report["locate"]["caquelon"]["position"])
    p_hidden = np.array(hidden.report["locate"]["caquelon"]["position"])
    assert np.linalg.norm(p_told - p_hidden) < 0.002
    assert dataclasses.replace(look).scene.objects["caquelon"].position[0] == pytest.approx(0.55)


def test_fondue_sweep_hidden_says_so_and_replays_hidden(tmp_path, run_cli):
    """The sweep's definition and rows say `hidden`, a told report cannot be resumed hidden,
    and `fondue run --perturb-seed S --hidden` replays the hidden rollout."""
    import json

    recipe = _recipe(tmp_path, LOOK)
    report = tmp_path / "sweep.json"
    res = run_cli("sweep", str(recipe), "--perturb", "1", "--serial", "--hidden", "--fidelity", "kinematic",
                  "--vary", "yaw=off", "--report", str(report))
    assert res.code == 0, res.err
    data = json.loads(report.read_text())
    assert data["hidden"] is True and data["rollouts"][0]["hidden"] is True and data["succeeded"] == 1
    res = run_cli("sweep", str(recipe), "--perturb", "2", "--serial", "--fidelity", "kinematic",
                  "--vary", "yaw=off", "--resume", str(report))
    assert res.code == 2 and "hidden" in res.err
    out = tmp_path / "run.json"
    res = run_cli("run", str(recipe), "--perturb-seed", "0", "--hidden", "--fidelity", "kinematic",
                  "--vary", "yaw=off", "--report", str(out))
    assert res.code == 0, res.err
    run = json.loads(out.read_text())
    assert run["hidden"] is True and run["locate"]["caquelon"]["position_error_m"] < POSITION_TOLERANCE
    assert "hidden: the recipe was not told" in res.out
