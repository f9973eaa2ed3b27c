"""`fondue log view --rrd`: the arms drawn from the URDF, moving with the logged joint states.

The .rrd is read back with Rerun's own reader (``rerun.chunk.RrdReader``); a link's pose is
composed from the transforms in the file — the log's ``/tf_static`` (world → base, as Rerun's
MCAP loader converted it), the URDF's root on the base, and the joints' transforms at the
time — and compared with Pinocchio's forward kinematics of the logged q at that time.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs.arms_view import JOINT_EVERY, model_frame
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel

from test_log_helpers import two_arm_run, write_run


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    from fondue_cli.logs.view import build

    d = tmp_path_factory.mktemp("arms")
    log = write_run(d / "run.mcap")
    out = d / "view.rrd"
    added = build(log, rrd=out)
    return log, out, added


def _transforms(path):
    """(parent, child) per frame: static (quaternion xyzw, translation) and timed (ns, q, t)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    static: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
    timed: dict[str, tuple[str, np.ndarray, np.ndarray, np.ndarray]] = {}
    meshes: dict[str, tuple[str, str]] = {}  # entity -> (frame, media type)
    frames: dict[str, str] = {}
    media: dict[str, str] = {}
    for c in RrdReader(path).stream().to_chunks():
        rb = c.to_record_batch()
        names = rb.schema.names
        if "CoordinateFrame:frame" in names:
            frames[c.entity_path] = rb.column("CoordinateFrame:frame").to_pylist()[0][0]
        if "Asset3D:media_type" in names and len(rb.column("Asset3D:blob").to_pylist()[0][0]) > 1000:
            media[c.entity_path] = rb.column("Asset3D:media_type").to_pylist()[0][0]
        if "Transform3D:child_frame" not in names or "Transform3D:quaternion" not in names:
            if "Transform3D:child_frame" in names:  # identity (the URDF's root on the base)
                child = rb.column("Transform3D:child_frame").to_pylist()[0][0]
                parent = rb.column("Transform3D:parent_frame").to_pylist()[0][0]
                static[child] = (parent, np.array([0.0, 0, 0, 1]), np.zeros(3))
            continue
        child = [x[0] for x in rb.column("Transform3D:child_frame").to_pylist()]
        parent = [x[0] for x in rb.column("Transform3D:parent_frame").to_pylist()]
        qs = np.array([x[0] for x in rb.column("Transform3D:quaternion").to_pylist()], float)
        ts = np.array([x[0] for x in rb.column("Transform3D:translation").to_pylist()], float)
        if c.is_static or c.entity_path == "/tf_static":
            for i, ch in enumerate(child):
                static[ch] = (parent[i], qs[i], ts[i])
        elif "message_log_time" in names and c.entity_path.startswith("/fondue/"):
            ns = rb.column("message_log_time").cast(pa.int64()).to_numpy()
            assert len(set(child)) == 1
            timed[child[0]] = (parent[0], ns, qs, ts)
    for e, m in media.items():
        meshes[e] = (frames[e], m)
    return static, timed, meshes


def _pose_at(static, timed, frame: str, ns: int) -> tuple[np.ndarray, np.ndarray]:
    """World pose of ``frame`` at ``ns``: the chain of transforms, latest at ns."""
    R, p = np.eye(3), np.zeros(3)
    while frame != "world":
        if frame in timed:
            parent, t, qs, ts = timed[frame]
            i = int(np.searchsorted(t, ns, side="right")) - 1
            assert i >= 0 and t[i] == ns, "a joint transform at exactly the logged time"
            q, tr = qs[i], ts[i]
        else:
            parent, q, tr = static[frame]
        Rj = quat.to_matrix(np.array([q[3], q[0], q[1], q[2]]) / np.linalg.norm(q))
        R, p = Rj @ R, Rj @ p + tr  # X_parent_frame = X_joint * X_child
        frame = parent
    return p, R


def test_the_rrd_has_every_link_mesh_on_its_frame(rrd):
    _, out, added = rrd
    _, timed, meshes = _transforms(out)
    for arm in ("left", "right"):
        want = {f"panda_link{i}" for i in range(8)} | {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
        assert set(added["arm_links"][arm]) == want
        mine = {e: fm for e, fm in meshes.items() if e.startswith(f"/fondue/{arm}/robot/")}
        assert {fm[0] for fm in mine.values()} == {model_frame(arm, link) for link in want}
        assert {fm[1] for fm in mine.values()} == {"model/stl"}
        for j in panda.JOINT_NAMES:  # the arm joints move over the log's timeline
            parent, ns, qs, _ = timed[model_frame(arm, "panda_link" + j[-1])]
            assert parent == model_frame(arm, f"panda_link{int(j[-1]) - 1}")
            assert len(ns) > 100 and np.ptp(ns) > 3e9


def test_a_links_logged_pose_is_pinocchios_fk_of_the_logged_q(rrd):
    from fondue_cli.logs.load import load_log

    log, out, _ = rrd
    static, timed, _ = _transforms(out)
    data = load_log(log)
    task, _, _ = two_arm_run()
    worst = 0.0
    for arm, a in data.arms.items():
        spec = task.arms[arm]
        m = PandaModel(base=(spec.base_position, quat.to_matrix(spec.base_orientation)))
        d = m.model.createData()
        ns_all = data.start_ns + np.round(a.t * 1e9).astype(np.int64)
        for i in (0, JOINT_EVERY * 17, JOINT_EVERY * 230, len(a.t) - 1):
            pin.framesForwardKinematics(m.model, d, a.q[i])
            for link in ("panda_link3", "panda_link7", "panda_hand_tcp", "panda_leftfinger"):
                p, R = _pose_at(static, timed, model_frame(arm, link), int(ns_all[i]))
                X = d.oMf[m.model.getFrameId(link)]
                worst = max(worst, float(np.linalg.norm(p - X.translation)))
                assert np.linalg.norm(p - X.translation) < 1e-6, (arm, link, i)
                assert np.abs(R - X.rotation).max() < 1e-6
        assert np.ptp(a.q[:, 0]) > 0.05  # the joints do move: the check is not of one pose
    assert worst > 0.0  # float32 in the file: not bit-equal, and not compared with itself
