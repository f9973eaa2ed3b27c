"""One rollout from its seed alone: the world it runs in, the same outcome twice, the replay
command, the unreachable draws; and the sweep command resuming an interrupted sweep.

The recipe is a short one in the FondueBot's kitchen (tests/sweep_recipes.py): two
one-second motions and a wait, a rollout in seconds."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pybullet as pb
import pytest
from sweep_recipes import ROOT, short_recipe

from fondue_cli.backends.base import RobotState
from fondue_cli.sweep.draw import draw
from fondue_cli.sweep.rollout import build_world, rollout
from fondue_cli.task.perturbations import Distribution, space
from fondue_cli.task.reach import arm_model
from fondue_cli.task.recipe import load_recipe

SEED = 3


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short")
    recipe = load_recipe(short_recipe(folder))
    return folder, recipe, space(recipe.sweep, recipe.scene)


@pytest.fixture(scope="module")
def twice(short):
    """Rollout SEED, twice."""
    _, recipe, sp = short
    return rollout(recipe, sp, SEED), rollout(recipe, sp, SEED)


def _same(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in ("wall_s", "worker")}


def test_the_world_is_the_draw_s_kitchen(short):
    _, recipe, sp = short
    d = draw(recipe.scene, sp, SEED)
    with build_world(d, recipe.env()) as world:
        for name in ("caquelon", "wine_bottle", "probe", "bottle_place"):
            p, q = world.poses[name]
            assert np.allclose(p, d.scene.objects[name].position) and np.allclose(q, d.scene.objects[name].orientation)
        body = world.bodies["wine_bottle"]
        assert pb.getDynamicsInfo(body, -1, physicsClientId=world.cid)[1] == pytest.approx(
            d.values["wine_bottle.friction"])
        st = RobotState()
        for i, arm in enumerate(world.arm_names):  # the bases where they really stand, not as the recipe believes
            world.read(i, st)
            p, R = world.tool_pose(i)  # PyBullet's
            p_true, R_true = arm_model(*d.world_scene.bases[arm]).tool_pose(st.q)
            p_believed, _ = arm_model(*recipe.scene.bases[arm]).tool_pose(st.q)
            assert np.allclose(p, p_true, atol=1e-6) and np.allclose(R, R_true, atol=1e-6)
            assert np.linalg.norm(p - p_believed) > 1e-3
        pot = world.state.pots["pot_temperature"]
        assert pot.burner_power == pytest.approx(1000.0 * d.values["pot_temperature.burner_power"])
        reads = [world.quantities()["pot_temperature"] - pot.temperature for _ in range(400)]
        assert np.mean(reads) == pytest.approx(d.values["pot_temperature.thermometer_offset"], abs=0.08)
        assert np.std(reads) == pytest.approx(d.values["pot_temperature.thermometer_noise"], rel=0.2, abs=0.01)


def test_a_rollout_is_reproducible_from_its_seed(twice):
    a, b = twice
    assert a.row["outcome"] == "ok", a.row["reason"]
    assert _same(a.row) == _same(b.row)
    assert a.report["arms"] == b.report["arms"]  # the same physics, to the last digit
    assert a.report["temperatures"] == b.report["temperatures"]
    assert a.row["sim_s"] > 2.0


def test_fondue_run_perturb_seed_replays_the_rollout(short, twice, run_cli):
    folder, _, _ = short
    r = run_cli("run", str(folder / "short.yaml"), "--perturb-seed", str(SEED), "--report", str(folder / "one.json"))
    assert r.code == 0, r.err
    replayed = json.loads((folder / "one.json").read_text())
    assert _same(replayed["rollout"]) == json.loads(json.dumps(_same(twice[0].row)))
    assert replayed["arms"] == json.loads(json.dumps(twice[0].report["arms"]))
    assert f"rollout {SEED}: ok" in r.out
    r = run_cli("run", str(ROOT / "tasks" / "reach.yaml"), "--fidelity", "kinematic")
    assert r.code == 2 and "replay a rollout of `fondue sweep` on a recipe" in r.err


def test_a_draw_out_of_reach_is_not_rolled_out_nor_the_recipe_s_failure(tmp_path):
    # the left hand above the cheese, 42 cm beyond it: within reach as written (0.89 m from the
    # shoulder); with the cheese 9-10 cm further in x and y, 0.97 m: beyond the Panda's 0.947 m
    recipe = load_recipe(short_recipe(tmp_path, cheese_x=0.42))
    far = space({"cheese_pack.position": Distribution("uniform", 0.09, 0.10)}, recipe.scene, defaults={})
    out = rollout(recipe, far, 0)
    assert out.row["outcome"] == "unreachable" and out.row["unreachable"] and not out.row["ok"]
    assert out.row["step"] == "above the cheese" and out.row["path"] == "1"
    assert "arm 'left' cannot reach its goal pose: 0.97 m from the shoulder" in out.row["reason"]
    assert out.result is None and out.row["sim_s"] is None  # decided before: nothing ran


def test_a_kinematic_rollout_follows_the_planned_joints_exactly(short):
    """The same kitchen, the same plans: the arms are on the planned joints at every visited
    sample (no dynamics, no physics step in a motion), the world's logic ran (the pot warmed)."""
    _, recipe, sp = short
    out = rollout(recipe, sp, SEED, "kinematic")
    assert out.row["outcome"] == "ok", out.row["reason"]
    assert out.row["fidelity"] == "kinematic"
    moves = [s for s in out.result.steps if s.run is not None]
    assert len(moves) == 2
    for step in moves:
        run = step.run
        assert run.controller == "kinematic" and run.outcome.ok
        for name, rec in run.record.arms.items():
            a = rec.arrays()
            jt = run.plan.joints[name]
            assert np.array_equal(a["q"], jt.q[a["k"]])  # exactly the plan's joints
            assert a["k"][-1] == jt.q.shape[0] - 1  # to the plan's last sample
            assert np.max(a["position_error"]) < 1e-4  # FK of the planned joints: the hand's path
    assert all(s["ok"] for s in out.report["steps"])  # the wait on the (perturbed) thermometer too
    rep = out.report  # not one physics step: the motions' time passed kinematically, the wait's fast-forwarded
    assert rep["physics_s"] == 0.0 and rep["kinematic_s"] >= 2.0 - 1e-9
    assert rep["kinematic_s"] + rep["fast_forwarded_s"] == pytest.approx(rep["duration_s"], abs=1e-9)
    assert out.report["temperatures"]["pot_temperature"]["final_c"] > 21.0  # the burner heated


def test_a_kinematic_run_stops_at_a_collision(short):
    """An object put on the path of a motion stops the kinematic run there, with the contact."""
    from fondue_cli.recipe.runner import RecipeRunner
    from fondue_cli.recipe.world import RecipeWorld

    _, recipe, _ = short
    with RecipeWorld(recipe.scene, recipe.env()) as world:
        runner = RecipeRunner(recipe, world, fidelity="kinematic")
        steps = []
        st = RobotState()
        world.read(world.arm_names.index("right"), st)
        p0, _ = runner.models["right"].tool_pose(st.q)
        goal = world.frame_pose("wine_bottle")[0] + np.array([0.0, 0.0, 0.25])
        mid = 0.5 * (p0 + goal)
        box = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.05, physicsClientId=world.cid)
        body = pb.createMultiBody(0.0, box, -1, mid.tolist(), physicsClientId=world.cid)
        world.body_names[body] = "object 'intruder'"
        ok = runner._run_with_retries(recipe.steps[0])
        steps = runner.result.steps
    assert not ok and "touched object 'intruder'" in (steps[-1].reason or "")
    run = steps[-1].run
    assert run is not None and run.outcome.stop.value == "collision"
    assert 0 < run.record.arms["right"].n < len(run.plan.joints["right"].q) // 10


def _sweep(folder, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("RAY_ADDRESS", None)
    return subprocess.Popen([sys.executable, "-m", "fondue_cli", "sweep", str(folder / "short.yaml"),
                             "--serial", "--fidelity", "kinematic", "--report", str(folder / "sweep.json"), *extra],
                            cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _rows(path) -> list[dict]:
    try:
        return json.loads(path.read_text())["rollouts"]
    except (OSError, ValueError, KeyError):
        return []


def test_an_interrupted_sweep_resumes_from_its_report(tmp_path, run_cli):
    short_recipe(tmp_path)
    report = tmp_path / "sweep.json"
    proc = _sweep(tmp_path, "--perturb", "4")
    deadline = time.monotonic() + 300
    while not _rows(report) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    before = {r["seed"]: r for r in _rows(report)}
    if proc.returncode == 0:  # it finished before the signal: nothing to resume (a very fast machine)
        pytest.skip("the sweep ended before it could be interrupted")
    assert proc.returncode == 130, err
    assert "interrupted" in err and f"add --resume {report} to the same command" in err
    assert 1 <= len(before) < 4 and not json.loads(report.read_text())["complete"]
    # resumed: only the missing seeds run, the finished rollouts are kept as they were
    proc = _sweep(tmp_path, "--perturb", "4", "--resume", str(report), "--plot", str(tmp_path / "sweep.png"))
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert f"resuming {report}: {len(before)} of 4 rollouts done, {4 - len(before)} to run" in out
    final = json.loads(report.read_text())
    assert final["complete"] and [r["seed"] for r in final["rollouts"]] == [0, 1, 2, 3]
    for seed, row in before.items():
        assert final["rollouts"][seed] == row  # not run again (the same wall time, to the digit)
    assert final["session"]["rollouts"] == 4 - len(before)
    assert "success rate" in out and (tmp_path / "sweep.csv").read_text().count("\n") == 5
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # refused before any rollout: another sweep's report, an existing report without --resume
    kept = report.read_text()
    common = ("sweep", str(tmp_path / "short.yaml"), "--serial", "--fidelity", "kinematic", "--perturb", "4")
    r = run_cli(*common, "--vary", "yaw=off", "--resume", str(report))
    assert r.code == 2 and "is the report of another sweep (its perturbations differ" in r.err
    r = run_cli(*common, "--report", str(report))
    assert r.code == 2 and f"--report {report} exists: --resume {report}" in r.err
    assert report.read_text() == kept
