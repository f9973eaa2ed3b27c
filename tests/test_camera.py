"""The pinhole camera (fondue_cli.geometry.pinhole, rendered by fondue_cli.backends.camera)
against PyBullet's own renderer: what K says a point projects to is where the segmentation sees
it, and back-projected depth lands on the surfaces that were rendered."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from fondue_cli.backends import camera as cam
from fondue_cli.backends.camera_process import egl_plugin
from fondue_cli.geometry import pinhole
from fondue_cli.geometry import quaternion as quat


@pytest.fixture(params=[cam.TINY, cam.OPENGL])
def client(request):
    """A PyBullet client and its renderer: the CPU one, or OpenGL through the EGL plugin
    (skipped only where the plugin cannot load)."""
    cid = pb.connect(pb.DIRECT)
    if request.param == cam.OPENGL:
        plugin = egl_plugin()
        if plugin is None or pb.loadPlugin(plugin, "_eglRendererPlugin", physicsClientId=cid) < 0:
            pb.disconnect(cid)
            pytest.skip("PyBullet's EGL renderer plugin cannot load here")
    yield cid, request.param
    pb.disconnect(cid)


def _box(cid: int, half, position) -> int:
    """A box with a visual shape (the EGL renderer draws those only) as its collision shape."""
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.8, 0.3, 0.2, 1], physicsClientId=cid)
    return pb.createMultiBody(0.0, shape, visual, position, physicsClientId=cid)


def test_look_at_is_a_right_handed_optical_frame():
    q = pinhole.look_at(np.array([1.0, 0.2, 1.5]), np.array([0.5, 0.0, 0.0]))
    R = quat.to_matrix(q)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    assert R[:, 2] @ np.array([-0.5, -0.2, -1.5]) / np.linalg.norm([0.5, 0.2, 1.5]) == pytest.approx(1.0)
    assert R[2, 1] < 0  # the image's y (down) points down in the world


@pytest.mark.parametrize("k", [pinhole.Intrinsics.from_fov(160, 120, 50.0, 0.1, 4.0),
                               pinhole.Intrinsics(150, 100, 140.0, 120.0, 60.3, 41.7, 0.1, 4.0)])
def test_a_small_cube_is_seen_where_K_projects_it(client, k):
    """Also the check of PIXEL_SAMPLE: each renderer's offsets put the cube's pixels where K
    projects its centre (the CPU renderer's corners, OpenGL's centres: 0.5 px apart)."""
    client, renderer = client
    eye, centre = np.array([0.3, -0.2, 1.2]), np.array([0.05, 0.04, 0.0])
    q = pinhole.look_at(eye, np.zeros(3))
    body = _box(client, [0.012] * 3, centre)
    f = cam.render(client, "c", 0.0, eye, q, k, renderer=renderer)
    assert f.rgb is not None and f.rgb.shape == (k.height, k.width, 3) and f.rgb.dtype == np.uint8
    assert f.body is not None and f.depth is not None
    rows, cols = np.nonzero(f.body == body)
    assert len(rows) > 3
    c = quat.to_matrix(q).T @ (centre - eye)
    u, v = k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy
    assert abs(cols.mean() - u) < 0.6 and abs(rows.mean() - v) < 0.6
    assert np.all(f.link[f.body == body] == -1)


def test_back_projected_depth_lies_on_the_rendered_faces(client):
    client, renderer = client
    k = pinhole.Intrinsics.from_fov(200, 150, 45.0, 0.1, 4.0)
    eye = np.array([0.6, 0.4, 1.0])
    q = pinhole.look_at(eye, np.array([0.0, 0.0, 0.0]))
    body = _box(client, [0.1, 0.07, 0.05], [0.0, 0.0, 0.05])
    f = cam.render(client, "c", 0.0, eye, q, k, renderer=renderer, labels={(body, -1): 3})
    assert f.segmentation is not None and set(np.unique(f.segmentation)) == {0, 3}
    assert np.array_equal(f.segmentation == 3, f.body == body)
    pts = pinhole.to_world(pinhole.back_project(f.depth, k, f.body == body), eye, q)
    assert len(pts) > 500
    # every point is on the box's surface: on one face, within the box
    d = np.abs(pts - [0.0, 0.0, 0.05]) - [0.1, 0.07, 0.05]
    assert np.abs(d.max(axis=1)).max() < 2e-3
    top = pts[pts[:, 2] > 0.099]
    assert len(top) > 100 and np.abs(top[:, 2] - 0.1).max() < 1e-3
    assert np.isnan(f.depth[f.body == -1]).all()


def test_each_renderers_pixel_offsets_are_its_own(client, monkeypatch):
    """PIXEL_SAMPLE measured: on a cube of ~900 pixels each renderer's own offsets put it within
    0.25 px of where K projects it, the other renderer's offsets 0.3 px or more off."""
    client, renderer = client
    k = pinhole.Intrinsics.from_fov(640, 480, 20.0, 0.1, 4.0)
    eye, centre = np.array([0.3, -0.2, 1.2]), np.array([0.05, 0.04, 0.0])
    q = pinhole.look_at(eye, np.zeros(3))
    body = _box(client, [0.012] * 3, centre)
    c = quat.to_matrix(q).T @ (centre - eye)
    u, v = k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy

    def off(offsets) -> float:
        monkeypatch.setitem(cam.PIXEL_SAMPLE, renderer, offsets)
        f = cam.render(client, "c", 0.0, eye, q, k, renderer=renderer)
        rows, cols = np.nonzero(f.body == body)
        assert len(rows) > 500
        return float(np.hypot(cols.mean() - u, rows.mean() - v))

    other = cam.OPENGL if renderer == cam.TINY else cam.TINY
    assert off(cam.PIXEL_SAMPLE[renderer]) < 0.25
    assert off(cam.PIXEL_SAMPLE[other]) > 0.3
