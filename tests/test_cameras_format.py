"""`cameras:` of scenes and task files (fondue_cli.task.cameras): what is read, and every
mistake at its place with what would be right."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot import panda
from fondue_cli.task.cameras import DEFAULT_LINK, DEFAULT_RATE_HZ
from fondue_cli.task.load import load_task_text
from fondue_cli.task.scene import load_scene
from fondue_cli.task.schema import schema

ROOT = Path(__file__).resolve().parents[1]
FONDUEBOT = ROOT / "tasks" / "scenes" / "fonduebot.yaml"

SCENE = """fondue: 1
scene: s
arms:
  left:  {base: {position: [0.0, 0.45, 0.0]}}
  right: {base: {position: [0.0, -0.45, 0.0]}}
cameras:
"""

TASK = """fondue: 1
duration: 1.0
arms:
  right: {goal: {position: [0.4, 0.1, 0.4]}}
cameras:
"""


def scene(tmp_path: Path, cameras: str):
    f = tmp_path / "scene.yaml"
    f.write_text(SCENE + cameras)
    return load_scene(f)


def errors(tmp_path: Path, cameras: str) -> list[tuple[str, str, str]]:
    """(line:column, message, hint) of each mistake."""
    with pytest.raises(FondueError) as e:
        scene(tmp_path, cameras)
    return [(f"{d.mark.line}:{d.mark.column}" if d.mark else "", d.message, d.hint or "")
            for d in e.value.diagnostics]


def test_the_fonduebot_has_a_scene_camera_and_one_on_each_wrist():
    cams = load_scene(FONDUEBOT).cameras
    assert set(cams) == {"scene", "left_wrist", "right_wrist"}
    s = cams["scene"]
    assert s.arm is None and s.link is None and 1.3 <= s.position[2] <= 1.6
    z = quat.to_matrix(s.orientation)[:, 2]
    assert z[2] < -0.9  # looking down
    # the ray through the image's centre meets the table (z = 0) near its centre
    hit = s.position + z * (-s.position[2] / z[2])
    assert np.linalg.norm(hit[:2] - [0.55, 0.0]) < 0.05
    # the whole table (0.9 × 1.6 m centred at (0.55, 0), top at z = 0) projects into the image
    k = s.intrinsics
    R = quat.to_matrix(s.orientation)
    for x in (0.1, 1.0):
        for y in (-0.8, 0.8):
            c = R.T @ (np.array([x, y, 0.0]) - s.position)
            u, v = k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy
            assert 0 <= u <= k.width - 1 and 0 <= v <= k.height - 1, (x, y, u, v)
    for arm in ("left", "right"):
        w = cams[f"{arm}_wrist"]
        assert w.arm == arm and w.link == "panda_hand" and set(w.images) == {"rgb", "depth", "segmentation"}


def test_a_camera_is_read_with_its_defaults(tmp_path):
    s = scene(tmp_path, """  top: {mount: world, position: [0, 0, 2], look_at: [0, 0, 0], width: 64, height: 48,
        fov_deg: 90}
  hand: {mount: {arm: right}, position: [0.05, 0, 0], width: 100, height: 50,
         fx: 80, fy: 81, cx: 49.5, cy: 24.5, near: 0.1, far: 2, images: [depth], rate_hz: 5}
""")
    top, hand = s.cameras["top"], s.cameras["hand"]
    assert top.images == ("rgb", "depth", "segmentation") and top.rate_hz == DEFAULT_RATE_HZ
    assert top.intrinsics.fy == pytest.approx(24.0) and top.intrinsics.cx == pytest.approx(31.5)
    assert top.intrinsics.near == 0.05 and top.intrinsics.far == 5.0
    assert quat.to_matrix(top.orientation)[:, 2] == pytest.approx([0, 0, -1])
    assert hand.arm == "right" and hand.link == DEFAULT_LINK
    assert (hand.intrinsics.fx, hand.intrinsics.fy, hand.intrinsics.cx) == (80, 81, 49.5)
    assert hand.images == ("depth",) and hand.rate_hz == 5 and hand.period == pytest.approx(0.2)
    assert np.array_equal(hand.orientation, [1, 0, 0, 0])  # the mount's own frame
    # the optical pose follows the mount: p = p_m + R(q_m) position, q = q_m ⊗ orientation
    qm = quat.from_rpy(0.0, 0.0, np.pi / 2)
    p, q = hand.world_pose(np.array([1.0, 2.0, 3.0]), qm)
    assert p == pytest.approx([1.0, 2.05, 3.0]) and q == pytest.approx(qm)


def test_a_task_file_has_cameras_too():
    task = load_task_text(TASK + "  wrist: {mount: {arm: right, link: panda_link7}, position: [0, 0, 0.1], "
                          "width: 32, height: 24, fov_deg: 40}\n", "t.yaml", check_reach=False)
    assert task.cameras["wrist"].link == "panda_link7"
    with pytest.raises(FondueError) as e:
        load_task_text(TASK + "  wrist: {mount: {arm: left}, position: [0, 0, 0.1], width: 32, height: 24, "
                       "fov_deg: 40}\n", "t.yaml", check_reach=False)
    (d,) = e.value.diagnostics
    assert "unknown arm 'left'" in d.message and "right" in d.hint and d.mark.line == 6


CAM = "  c: {mount: world, position: [0, 0, 1], width: 32, height: 24, "
BAD = [
    (CAM + "fov_deg: 40, images: [rgb, colour]}\n", "colour", "must be one of rgb, depth, segmentation; 'colour'",
     "use one of"),
    (CAM + "fov_deg: 180}\n", "180}", "fov_deg must be between 0 and 180", "vertical field of view"),
    (CAM + "fov_deg: 0}\n", "0}", "fov_deg must be between 0 and 180", ""),
    (CAM + "fx: 30, fy: 30, cx: 15}\n", "{mount", "has no field of view: it lacks cy", "fov_deg"),
    (CAM + "near: 0.1}\n", "{mount", "neither `fov_deg` nor fx, fy, cx, cy", "fov_deg: 60"),
    (CAM + "fov_deg: 40, fx: 30}\n", "30}", "has both `fov_deg` and fx", "or all of fx"),
    ("  c: {mount: {arm: middle}, position: [0, 0, 1], width: 32, height: 24, fov_deg: 40}\n", "middle",
     "unknown arm 'middle'", "the arms are: left, right"),
    ("  c: {mount: {arm: left, link: panda_hnd}, position: [0, 0, 1], width: 32, height: 24, fov_deg: 40}\n",
     "panda_hnd", "must be one of panda_link0", "did you mean 'panda_hand'?"),
    ("  c: {mount: table, position: [0, 0, 1], width: 32, height: 24, fov_deg: 40}\n", "table",
     "must be `world` or {arm: ..., link: ...}", "mount: world"),
    (CAM + "fov_deg: 40, near: 1, far: 0.5}\n", "0.5}", "far = 0.5 m is not beyond near = 1 m", "farther"),
    (CAM + "fov_deg: 40, look_at: [0, 0, 1]}\n", "[0, 0, 1]}", "look_at is the camera's own position", ""),
    (CAM + "fov_deg: 40, look_at: [0, 0, 0], orientation: {rpy_deg: [0, 0, 0]}}\n", "{rpy_deg",
     "both `look_at` and `orientation`", "give one"),
    (CAM + "fov_deg: 40, rate_hz: 0}\n", "0}", "rate_hz must be positive", ""),
    (CAM + "fov_deg: 40, images: [rgb, rgb]}\n", "rgb]", "names rgb twice", ""),
    (CAM + "fov_deg: 40, images: []}\n", "[]}", "images is empty", ""),
    ("  c: {mount: world, position: [0, 0, 1], width: 0, height: 24, fov_deg: 40}\n", "0, height",
     "width must be at least 1", ""),
    (CAM + "fov_deg: 40, zoom: 2}\n", "zoom", "unknown key 'zoom' in cameras.c", "known keys"),
    ("  a.b: {mount: world, position: [0, 0, 1], width: 32, height: 24, fov_deg: 40}\n", "a.b",
     "camera name 'a.b' has characters other than", "/cameras/NAME/rgb"),
    ("  c: {mount: world, width: 32, height: 24, fov_deg: 40}\n", "{mount", "missing the required key 'position'",
     ""),
]


@pytest.mark.parametrize(("cameras", "where", "message", "hint"), BAD, ids=[b[2][:30] for b in BAD])
def test_a_bad_camera_is_reported_at_its_place(tmp_path, cameras, where, message, hint):
    """``where``: the text the mistake is reported at (on line 7; ``{mount``: the camera itself)."""
    (got,) = errors(tmp_path, cameras)
    where = f"7:{cameras.index(where) + 1}"
    assert got[0] == where and message in got[1] and hint in got[2], got


def test_every_mistake_of_a_file_is_reported_at_once(tmp_path):
    got = errors(tmp_path, CAM + "fov_deg: 200, images: [x]}\n  d: {mount: {arm: up}, position: [0, 0, 1], "
                 "width: 32, height: 24, fov_deg: 40}\n")
    assert len(got) == 3 and [g[0][0] for g in got] == ["7", "7", "8"]


@pytest.mark.parametrize(("cameras", "ok"), [
    (CAM + "fov_deg: 40}\n", True), (CAM + "fx: 30, fy: 30, cx: 15, cy: 12}\n", True),
    (BAD[0][0], False), (BAD[1][0], False), (BAD[3][0], False), (BAD[4][0], False), (BAD[5][0], False),
    (BAD[7][0], False), (BAD[8][0], False), (BAD[11][0], False), (BAD[16][0], False), (BAD[17][0], False)])
def test_the_schema_judges_cameras_as_the_loader_does(cameras, ok):
    doc = yaml.safe_load(SCENE + cameras)
    valid = jsonschema.Draft7Validator(schema("scene")).is_valid(doc)
    assert valid == ok


def test_the_link_names_are_the_urdfs():
    root = ET.parse(panda.urdf_path()).getroot()
    assert set(panda.LINK_NAMES) == {link.get("name") for link in root.findall("link")}
