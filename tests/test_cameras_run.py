"""Cameras rendered off the control loop (fondue_cli.backends.camera_process): frames at their
rates of simulated time, a wrist camera where the hand is, the renderer's copy of the world the
simulator's, and a renderer that dies or a run that fails leaving no process behind."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from fondue_cli.backends import camera as cam
from fondue_cli.backends.camera_process import TABLE
from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import Intrinsics
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel
from fondue_cli.task.cameras import CameraSpec
from fondue_cli.task.model import SceneObject
from fondue_cli.task.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
BASE = np.array([0.0, -0.2, 0.0])
SMALL = Intrinsics.from_fov(40, 30, 60.0, 0.05, 3.0)


def camera(name: str, rate: float, arm: str | None = None, k: Intrinsics = SMALL,
           images=("rgb", "depth", "segmentation"), position=(0.5, 0.0, 1.2), orientation=None) -> CameraSpec:
    q = np.array([0.0, 1.0, 0.0, 0.0]) if orientation is None else np.asarray(orientation, float)  # looking down
    return CameraSpec(name, arm, "panda_hand" if arm else None, np.array(position, float), q, k, tuple(images), rate)


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists (a zombie counts: it was not reaped)."""
    return os.path.exists(f"/proc/{pid}")


@pytest.fixture
def sim():
    objects = [SceneObject("box", np.array([0.5, 0.1, 0.05]), np.array([1.0, 0, 0, 0]),
                           {"type": "box", "size": np.array([0.1, 0.06, 0.1])}),
               SceneObject("ball", np.array([0.45, -0.15, 0.04]), np.array([1.0, 0, 0, 0]),
                           {"type": "sphere", "radius": 0.04})]
    s = SimBackend([ArmSpec("arm", BASE, np.array([1.0, 0, 0, 0]))], objects=objects)
    yield s
    s.close()


@pytest.mark.parametrize("how", ["step", "coast"])
def test_frames_arrive_at_their_rates_of_simulated_time(sim, how):
    frames = []
    rig = sim.attach_cameras({"top": camera("top", 10.0), "hand": camera("hand", 4.0, arm="arm", images=("depth",))},
                             frames.append)
    for _ in range(100 if how == "coast" else 1000):  # 1 s (the kinematic runs' 10 ms strides, or 1 ms steps)
        sim.coast(10) if how == "coast" else sim.step()
    rig.close()
    for name, rate in (("top", 10.0), ("hand", 4.0)):
        got = [f for f in frames if f.camera == name]
        i = rig.names.index(name)
        assert len(got) == rig.frames[i] >= 1
        assert rig.frames[i] + rig.dropped[i] == int(rate)  # due at k / rate for 0 <= k/rate < 1 s
        ks = [f.t * rate for f in got]
        assert np.allclose(ks, np.round(ks), atol=1e-6) and np.all(np.diff(ks) > 0.5)  # on the grid, in order
    hand = next(f for f in frames if f.camera == "hand")
    assert hand.rgb is None and hand.segmentation is None and hand.depth.shape == (30, 40)


def test_a_wrist_camera_follows_the_hand(sim):
    offset_p, offset_q = np.array([-0.065, 0.0, 0.03]), quat.from_rpy(0.0, np.radians(18.0), 0.0)
    spec = dataclasses.replace(camera("wrist", 2.0, arm="arm"), position=offset_p, orientation=offset_q)
    sim.attach_cameras({"wrist": spec}, periodic=False)
    model = PandaModel(base=(BASE, np.eye(3)))
    hand = model.model.getFrameId("panda_hand")
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = panda.READY_Q + rng.uniform(-0.4, 0.4, 7)
        sim.reset(0, q)
        f = sim.capture("wrist")
        pin.framesForwardKinematics(model.model, model.data, q)
        M = model.data.oMf[hand]
        p_expected = M.translation + M.rotation @ offset_p
        R_expected = M.rotation @ quat.to_matrix(offset_q)
        assert np.linalg.norm(f.position - p_expected) < 1e-6
        assert np.abs(quat.to_matrix(f.orientation) - R_expected).max() < 1e-6
        assert f.t == pytest.approx(sim.time)


def test_the_renderers_world_is_the_simulators(sim):
    """The copy's silhouettes are the simulator's own (PyBullet renders its collision shapes),
    also for an object moved in the simulator; the labels name them."""
    k = Intrinsics.from_fov(120, 90, 50.0, 0.05, 3.0)
    spec = camera("top", 1.0, k=k, position=(0.6, 0.0, 1.3))
    sim.attach_cameras({"top": spec}, periodic=False)
    body = next(b for b, n in sim.objects.items() if n == "box")
    pb.resetBasePositionAndOrientation(body, [0.55, 0.25, 0.05], quat.to_xyzw(quat.from_rpy(0, 0, 0.5)).tolist(),
                                       physicsClientId=sim.cid)
    sim.reset(0, panda.READY_Q + 0.2)
    f = sim.capture("top")
    own = cam.render(sim.cid, "top", 0.0, f.position, f.orientation, k)
    labels = sim.cameras.labels
    for name, b, link in (("box", body, -1), ("ball", next(b for b, n in sim.objects.items() if n == "ball"), -1),
                          (TABLE, sim.table, -1), ("arm/panda_hand", sim.arms[0].body, 8)):
        ours, theirs = f.segmentation == labels.of(name), (own.body == b) & (own.link == link)
        assert theirs.sum() > 20, name
        assert (ours & theirs).sum() / (ours | theirs).sum() > 0.97, name
    seen = np.isfinite(f.depth) & np.isfinite(own.depth)
    assert np.median(np.abs(f.depth[seen] - own.depth[seen])) < 1e-4
    # objects in distinct colours, none the table's
    colours = {n: f.rgb[f.segmentation == labels.of(n)].mean(axis=0) for n in ("box", "ball", TABLE)}
    assert min(np.linalg.norm(colours[a] - colours[b]) for a, b in (("box", "ball"), ("box", TABLE),
                                                                     ("ball", TABLE))) > 40


def test_a_dead_renderer_is_a_warning_and_the_run_goes_on(sim):
    said = []
    frames = []
    rig = sim.attach_cameras({"top": camera("top", 50.0)}, frames.append, warn=said.append)
    pid = rig.pid
    for _ in range(100):
        sim.step()
    os.kill(pid, signal.SIGKILL)
    rig._proc.wait(30)  # gone (a process on idle CPU time may take a moment to be scheduled to die)
    for _ in range(400):
        sim.step()  # no exception
    assert rig.stopped is not None and len(said) == 1 and "the run goes on" in said[0]
    n = len(frames)
    for _ in range(100):
        sim.step()
    assert len(frames) == n
    with pytest.raises(FondueError, match="not running"):
        sim.capture("top")
    sim.close()
    assert not alive(pid)


def test_no_process_is_left_after_an_error(sim):
    rig = sim.attach_cameras({"top": camera("top", 5.0)})
    pid = rig.pid
    assert pid is not None and alive(pid)
    with pytest.raises(RuntimeError):
        with sim:
            sim.step()
            raise RuntimeError("a failing run")
    assert not alive(pid) and sim.cameras is None


def test_a_recipe_world_feeds_the_cameras_in_gripper_actions_and_after_a_wait():
    scene = load_scene(ROOT / "tasks" / "scenes" / "fonduebot.yaml")
    cams = {n: dataclasses.replace(c, rate_hz=10.0, intrinsics=SMALL) for n, c in scene.cameras.items()}
    frames = []
    with RecipeWorld(scene, {"persons": 2.0}) as world:
        rig = world.attach_cameras(cams, frames.append)
        world.gripper(0, "open")  # 0.4 s of the fingers moving, not step()
        world.fast_forward(10.0)
        world.step()
        rig.close()
    for i, name in enumerate(cams):
        ts = [f.t for f in frames if f.camera == name]
        # due at 0, 0.1, 0.2, 0.3 s of the gripper's 0.4 s, and once after the 10 s jump (not 100 times)
        assert rig.frames[i] + rig.dropped[i] == 5 and len(ts) == rig.frames[i] >= 1
        assert all(min(abs(t - d) for d in (0.0, 0.1, 0.2, 0.3, 10.4)) < 1e-6 for t in ts), ts


def test_fondue_run_renders_the_tasks_cameras_and_no_cameras_switches_them_off(run_cli, tmp_path):
    task = tmp_path / "reach.yaml"
    task.write_text("""fondue: 1
duration: 1.0
arms:
  right: {start: home, goal: {position: [0.35, 0.05, 0.45]}}
cameras:
  top: {mount: world, position: [0.4, 0.0, 1.4], look_at: [0.4, 0.0, 0.0], width: 32, height: 24, fov_deg: 60,
        rate_hz: 4}
""")
    report, log = tmp_path / "r.json", tmp_path / "run.mcap"
    res = run_cli("run", str(task), "--report", str(report), "--log", str(log))
    assert res.code == 0, res.err
    cams = json.loads(report.read_text())["cameras"]
    c = cams["cameras"]["top"]
    assert c["frames"] >= 1 and c["frames"] + c["dropped"] >= 4 and cams["renderer"] in ("tiny", "opengl")
    assert "cameras: top" in res.out
    # every frame the report counts is in the log, at the camera's pose, with the labels
    from fondue_cli.logs.load import load_log

    data = load_log(log)
    got = data.cameras["top"]
    assert len(got.t) == c["frames"] and got.rgb.shape == (c["frames"], 24, 32, 3)
    assert got.depth.shape == (c["frames"], 24, 32) and got.segmentation.dtype == np.uint16
    np.testing.assert_allclose(got.position, np.tile([0.4, 0.0, 1.4], (c["frames"], 1)), atol=1e-9)
    assert "table" in data.labels.values() and set(np.unique(got.segmentation)) <= set(data.labels)
    res = run_cli("run", str(task), "--report", str(report), "--no-cameras")
    assert res.code == 0, res.err
    assert "cameras" not in json.loads(report.read_text()) and "cameras:" not in res.out


def test_run_in_sim_hands_the_labels_once_then_every_frame_to_its_sinks(tmp_path):
    """The one place a run's frames leave it (run_in_sim's frame_sink / labels_sink, which the
    log connects to): the labels first and once, then the frames the report counts, each
    segmentation value one of the labels."""
    from fondue_cli.run.session import run_in_sim
    from fondue_cli.task.load import load_task

    path = tmp_path / "reach.yaml"
    path.write_text("""fondue: 1
duration: 0.6
arms:
  right: {start: home, goal: {position: [0.35, 0.05, 0.45]}}
objects:
  box: {position: [0.45, -0.2, 0.04], shape: {box: {size: [0.08, 0.08, 0.08]}}}
cameras:
  top: {mount: world, position: [0.4, 0.0, 1.4], look_at: [0.4, 0.0, 0.0], width: 40, height: 30, fov_deg: 60,
        rate_hz: 5}
""")
    got: list = []
    done = run_in_sim(load_task(str(path)), frame_sink=lambda f: got.append(("frame", f)),
                      labels_sink=lambda labels: got.append(("labels", labels)))
    kinds = [k for k, _ in got]
    assert kinds[0] == "labels" and kinds.count("labels") == 1
    frames = [f for k, f in got if k == "frame"]
    assert len(frames) == done.report["cameras"]["cameras"]["top"]["frames"] >= 1
    names = got[0][1].names
    assert {"table", "box", "right/panda_hand"} <= set(names)
    seen = set(np.unique(np.concatenate([f.segmentation.ravel() for f in frames])).tolist())
    assert seen <= set(range(len(names))) and names.index("box") in seen


def test_a_recipe_run_logs_its_cameras_frames(run_cli, tmp_path):
    """`fondue run RECIPE --log`: the FondueBot scene's three cameras, every frame the report
    counts in the log, with the labels of the kitchen's objects and the arms' links; a locate
    step's camera takes a frame at the step, and what the step found is in the log too."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from sweep_recipes import short_recipe

    from fondue_cli.logs.load import load_log

    path = short_recipe(tmp_path)
    text = path.read_text().replace("  - name: above the cheese\n", """  - name: look
    locate: {objects: [caquelon, cheese_pack], camera: scene}
  - name: above the cheese
""")
    path.write_text(text)
    report, log = tmp_path / "r.json", tmp_path / "short.mcap"
    res = run_cli("run", str(path), "--report", str(report), "--log", str(log))
    assert res.code == 0, res.err
    counted = json.loads(report.read_text())["cameras"]["cameras"]
    data = load_log(log)
    assert set(data.cameras) == set(counted) == {"scene", "left_wrist", "right_wrist"}
    for name, c in counted.items():
        assert c["frames"] >= 1 and len(data.cameras[name].t) == c["frames"], name
        assert data.cameras[name].rgb.shape[1:] == (240, 320, 3)
    assert {"caquelon", "wine_bottle", "cheese_pack", "left/panda_hand"} <= set(data.labels.values())
    # the scene camera also at the locate step (between its periodic frames); what it found
    (t_look,) = [e["t_s"] for e in data.events if e["kind"] == "locate" and e["message"].startswith("caquelon")]
    assert min(abs(data.cameras["scene"].t - t_look)) < 1e-6 and min(abs(t_look * 2 - round(t_look * 2)), 1) > 1e-3
    assert set(data.located) == {"caquelon", "cheese_pack"}
