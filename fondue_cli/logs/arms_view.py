"""The Panda arms in ``fondue log view``: the URDF's link meshes, moved by the logged joints.

Rerun's URDF loader (``rerun.urdf.UrdfTree``) reads a display copy of the Panda URDF
(:func:`display_urdf`) and gives every link's mesh an entity under ``/fondue/ARM/robot``,
attached to the named frame ``ARM/model/LINK``. The frames are chained by one
``Transform3D`` per URDF joint, parent link → child link (``/fondue/ARM/robot/joints/JOINT``):

* the arm joints ``panda_joint1..7`` at every ``JOINT_EVERY``-th logged joint state (and the
  last), on the log's ``message_log_time`` timeline: ``T_j(q_j) = T_origin,j · Rot(axis_j, q_j)``
  from the URDF's ``<origin>`` and ``<axis>`` (``UrdfJoint.compute_transform_columns``);
* the fixed joints (flange, hand, tool point) and the fingers, static; the fingers at the
  model's opening (:data:`fondue_cli.robot.model.DEFAULT_FINGER_POSITION`, open: the log does
  not record the gripper);
* ``ARM/panda_link0`` → ``ARM/model/panda_link0``, static identity: the URDF's root on the
  arm's base, which the log's ``/tf_static`` places in ``world`` (Rerun's MCAP loader turns it
  into a Transform3D ``world`` → ``ARM/panda_link0``).

So a link's pose in the world at time t is ``T_base · Π_j T_j(q_j(t))`` down the chain, the
same product as Pinocchio's forward kinematics of the logged q. Rerun stores transforms in
float32: the poses agree with Pinocchio's to about 1e-7 m.

The meshes are the URDF's collision STL meshes (as PyBullet shows the arm, untextured): the
visual COLLADA meshes are 7 MB per arm against 0.3 MB.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from fondue_cli.robot import panda

#: Every how many logged joint states the arms' joints are sent (10 ms at 1 kHz).
JOINT_EVERY = 10
#: Colour of the arms' meshes (RGB).
ARM_MESH_COLOR = (225, 225, 230)


def display_urdf(directory: str | Path) -> Path:
    """Write the Panda URDF for display into ``directory``: mesh URIs made absolute paths, each
    visual ``.dae`` replaced by the link's collision ``.stl``, the ``<collision>`` elements left
    out (Rerun would draw them too). The kinematics are the URDF's, untouched."""
    root = ET.parse(panda.urdf_path()).getroot()
    for link in root.iter("link"):
        for c in link.findall("collision"):
            link.remove(c)
    base = panda.description_dir()
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename", "")
        if not uri.startswith(panda._PACKAGE_PREFIX):
            raise ValueError(f"unexpected mesh URI {uri!r} in the Panda URDF")
        rel = uri[len(panda._PACKAGE_PREFIX):]
        if rel.startswith("meshes/visual/") and rel.endswith(".dae"):
            rel = "meshes/collision/" + rel[len("meshes/visual/"):-len(".dae")] + ".stl"
        mesh.set("filename", (base / rel).as_posix())
    out = Path(directory) / "panda-display.urdf"
    ET.ElementTree(root).write(out, encoding="unicode")
    return out


def model_frame(arm: str, link: str) -> str:
    """The named frame of ``link`` of ``arm``'s drawn model."""
    return f"{arm}/model/{link}"


def robot_entity(arm: str) -> str:
    return f"/fondue/{arm}/robot"


def log_arm(rec, urdf: Path, arm: str, base_frame: str, t_ns: np.ndarray, q: np.ndarray,
            timeline: str, every: int = JOINT_EVERY) -> dict:
    """Log ``arm``'s meshes and joints to ``rec``: ``q`` (n, 7) rad at ``t_ns`` (n,) ns since
    the epoch. Returns what was logged (``links`` with a mesh, ``joint_times`` per joint)."""
    import rerun as rr
    from rerun.urdf import UrdfTree

    from fondue_cli.robot.model import DEFAULT_FINGER_POSITION

    tree = UrdfTree.from_file_path(urdf, None, frame_prefix=f"{arm}/model/",
                                   static_transform_entity_path=f"{robot_entity(arm)}/urdf_static")
    root = f"/{tree.name}"
    prefix = robot_entity(arm)
    chunks = [c.with_entity_path(prefix + c.entity_path[len(root):])
              for c in tree.stream(include_joint_transforms=False).to_chunks()]
    rec.send_chunks(chunks)
    links = sorted({c.entity_path.split("/visual_geometries/")[1].split("/")[0]
                    for c in chunks if "/visual_geometries/" in c.entity_path})
    for link in links:
        for path in tree.get_visual_geometry_paths(link):
            rec.log(prefix + path[len(root):], rr.Asset3D.from_fields(albedo_factor=ARM_MESH_COLOR),
                    static=True)
    rec.log(f"{prefix}/base", rr.Transform3D(parent_frame=base_frame,
                                             child_frame=model_frame(arm, panda.BASE_FRAME)), static=True)
    keep = np.unique(np.r_[np.arange(0, len(t_ns), every), len(t_ns) - 1]) if len(t_ns) else np.zeros(0, int)
    index = [rr.TimeColumn(timeline, timestamp=np.asarray(t_ns)[keep].astype("datetime64[ns]"))]
    for joint in tree.joints():
        path = f"{prefix}/joints/{joint.name}"
        if joint.name in panda.JOINT_NAMES:
            if len(keep):
                j = panda.JOINT_NAMES.index(joint.name)
                rec.send_columns(path, indexes=index,
                                 columns=joint.compute_transform_columns(q[keep, j].tolist(), clamp=False))
        elif joint.joint_type in ("prismatic", "revolute", "continuous"):
            rec.log(path, joint.compute_transform(float(DEFAULT_FINGER_POSITION), clamp=False), static=True)
        else:
            rec.log(path, joint.compute_transform(0.0), static=True)
    return {"links": links, "joint_times": int(len(keep))}
