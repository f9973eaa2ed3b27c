"""The Franka Emika Panda: where its URDF lives, its ready pose and its published limits.

One robot description serves every stage of fondue (planning, reachability, tracking,
the PyBullet simulation): the Panda URDF of the ``example-robot-data`` package. Its
inertial parameters are those identified by Gaz et al. 2019, "Dynamic Identification of
the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
Penalty-Based Optimization" (thesis reference [16]). ``pybullet_data``'s Panda is *not*
used: its inertias are 0.1 kg m² placeholders.

Limits are those Franka publishes for the Panda (FER) in "Robot and interface
specifications", https://frankaemika.github.io/docs/control_parameters.html (also in
libfranka's ``rate_limiting.h``). The position, velocity and torque limits are checked
against the URDF by :func:`urdf_limits` in the tests. The FR3 (Franka Research 3) has the same
kinematics and other limits: ``FR3_*`` below.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

#: The distribution that ships the robot description.
DISTRIBUTION = "example-robot-data"
_PANDA_DIR = "cmeel.prefix/share/example-robot-data/robots/panda_description"
_PACKAGE_PREFIX = "package://example-robot-data/robots/panda_description/"

#: The seven arm joints, base to flange.
JOINT_NAMES: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
#: The two prismatic finger joints (``panda_finger_joint2`` mimics the first in the URDF).
FINGER_JOINT_NAMES: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
#: The tool frame: between the fingertips, 0.1034 m beyond ``panda_hand`` along its z axis.
TOOL_FRAME = "panda_hand_tcp"
#: Named points fixed to the hand, in the tool frame (m), for constraints on the hand
#: (``keep_out``'s ``point:``): the tool point, the flange (``panda_link8``, where the hand
#: is mounted) and the wrist (``panda_link7``'s origin, the centre of the last joint).
HAND_POINTS: dict[str, tuple[float, float, float]] = {
    "tool": (0.0, 0.0, 0.0),
    "flange": (0.0, 0.0, -0.1034),
    "wrist": (0.0, 0.0, -0.2104),
}
#: The arm base frame (the frame placed in the world by a base placement).
BASE_FRAME = "panda_link0"
#: The links of the URDF, base to fingers (a camera may be mounted on any; checked against the
#: URDF in tests/test_cameras_format.py). PyBullet's copy adds ``*_inertia`` links (not listed).
LINK_NAMES: tuple[str, ...] = tuple(f"panda_link{i}" for i in range(9)) + (
    "panda_hand", "panda_hand_tcp", "panda_leftfinger", "panda_rightfinger")
#: Number of arm joints.
NQ = 7

#: The Panda's ready configuration ("home"), rad: q = [0, -π/4, 0, -3π/4, 0, π/2, π/4].
READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
READY_Q.flags.writeable = False

#: Joint position limits q_min, q_max (rad).
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Joint velocity limits dq_max (rad/s).
DQ_MAX = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
#: Joint acceleration limits ddq_max (rad/s²), Franka's specification page (FER).
DDQ_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
#: Joint jerk limits dddq_max (rad/s³), Franka's specification page (FER).
DDDQ_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
#: Joint torque limits tau_max (N m).
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Joint torque rate limit dtau_max (N m/s), all joints.
DTAU_MAX = np.full(7, 1000.0)
#: Cartesian limits of the flange (same page): translation m/s, m/s², m/s³; rotation rad/s, ...
CARTESIAN_LIMITS = {
    "velocity": 1.7,
    "acceleration": 13.0,
    "jerk": 6500.0,
    "angular_velocity": 2.5,
    "angular_acceleration": 25.0,
    "angular_jerk": 12500.0,
}
#: Finger joint range (m, each finger): the gripper opening is twice this.
FINGER_MIN, FINGER_MAX = 0.0, 0.04

# The Franka Research 3 (FR3): the same kinematic chain (Franka's Denavit-Hartenberg table is
# one for both robots: a, d, α of joints 1-7 and the flange's d = 0.107 m) and the same
# Franka Hand; fondue uses the Panda's URDF and Gaz et al.'s inertias for it too (Franka
# publishes no FR3 inertias; the FR3's links differ in mass by a few %, which the trackers'
# integral action absorbs like any model error). Its joint limits differ: Franka's "Limits for
# Franka Research 3" table (frankaemika/docs, source/control-parameters-joint-fr3.csv, the
# same page as above): a narrower range on joints 1, 5 and a wider one on 2, 3, 6, 7; faster
# joints; 10 rad/s² and 5000 rad/s³ on every joint. The FR3's position-based velocity limits
# (slower near the range ends) are not modelled: fondue keeps 0.3 of the velocity limit in
# the move to the start and its plans far inside the range.
#: FR3 joint position limits q_min, q_max (rad).
FR3_Q_MIN = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
FR3_Q_MAX = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
#: FR3 joint velocity limits (rad/s).
FR3_DQ_MAX = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
#: FR3 joint acceleration limits (rad/s²).
FR3_DDQ_MAX = np.full(7, 10.0)
#: FR3 joint jerk limits (rad/s³).
FR3_DDDQ_MAX = np.full(7, 5000.0)
#: FR3 joint torque and torque-rate limits: the Panda's (N m, N m/s).
FR3_TAU_MAX = TAU_MAX.copy()
FR3_DTAU_MAX = DTAU_MAX.copy()
#: The robot models fondue knows (``robot:`` of an arm in a task).
ROBOTS = ("panda", "fr3")

for _a in (Q_MIN, Q_MAX, DQ_MAX, DDQ_MAX, DDDQ_MAX, TAU_MAX, DTAU_MAX, FR3_Q_MIN, FR3_Q_MAX, FR3_DQ_MAX,
           FR3_DDQ_MAX, FR3_DDDQ_MAX, FR3_TAU_MAX, FR3_DTAU_MAX):
    _a.flags.writeable = False


def package_version() -> str:
    """Version of the installed ``example-robot-data`` distribution."""
    return importlib.metadata.version(DISTRIBUTION)


def description_dir() -> Path:
    """``.../panda_description`` inside the installed ``example-robot-data``."""
    path = Path(str(importlib.metadata.distribution(DISTRIBUTION).locate_file(_PANDA_DIR)))
    if not (path / "urdf" / "panda.urdf").is_file():
        raise FileNotFoundError(
            f"the Panda URDF of {DISTRIBUTION} {package_version()} is not at {path}/urdf; "
            "reinstall it: pip install --force-reinstall example-robot-data"
        )
    return path


def urdf_path() -> Path:
    """The Panda URDF (with ``package://`` mesh URIs, as Pinocchio reads it)."""
    return description_dir() / "urdf" / "panda.urdf"


def _find(element: ET.Element, path: str) -> ET.Element:
    """The sub-element at ``path`` (the Panda URDF has it)."""
    found = element.find(path)
    if found is None:
        raise ValueError(f"<{element.tag} name={element.get('name')!r}> of the Panda URDF has no {path}")
    return found


def urdf_limits() -> dict[str, np.ndarray]:
    """Limits read from the URDF's ``<limit>`` tags of the arm joints (for cross-checks).

    Returns ``q_min``, ``q_max``, ``dq_max``, ``tau_max`` arrays of shape (7,).
    """
    root = ET.parse(urdf_path()).getroot()
    rows = {}
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name in JOINT_NAMES:
            lim = _find(joint, "limit")
            rows[name] = [float(lim.attrib[k]) for k in ("lower", "upper", "velocity", "effort")]
    table = np.array([rows[n] for n in JOINT_NAMES])
    keys = ("q_min", "q_max", "dq_max", "tau_max")
    return {k: table[:, i] for i, k in enumerate(keys)}


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fondue"


# Bump when the rewriting below changes, so that stale copies are not reused.
_PYBULLET_COPY_REVISION = 5

#: Suffix of the massive links added to the PyBullet copy (see :func:`pybullet_urdf_text`).
INERTIA_LINK_SUFFIX = "_inertia"


def _rpy(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (R = R_z(y) R_y(p) R_x(r)) of a rotation matrix."""
    return np.array(
        [
            np.arctan2(R[2, 1], R[2, 2]),
            np.arctan2(-R[2, 0], np.hypot(R[2, 1], R[2, 2])),
            np.arctan2(R[1, 0], R[0, 0]),
        ]
    )


def _principal_axes(I: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: E741 - the inertia I
    """``I = V diag(e) Vᵀ`` with V a rotation close to identity (numpy ``eigh``, exact)."""
    e, V = np.linalg.eigh(I)
    order = np.argmax(np.abs(V), axis=1)  # the principal axis closest to each link axis
    if sorted(order.tolist()) == [0, 1, 2]:
        e, V = e[order], V[:, order]
        V = V * np.sign(np.diag(V))
    if np.linalg.det(V) < 0:
        V[:, 2] *= -1.0
    return e, V


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def pybullet_urdf_text() -> str:
    """The Panda URDF rewritten for PyBullet, with the same kinematics, inertias and limits.

    * PyBullet resolves neither ``package://`` URIs nor COLLADA (``.dae``) meshes: every
      mesh URI becomes an absolute file path, and every visual ``.dae`` is replaced by the
      collision ``.stl`` of the same link (PyBullet shows the collision shapes, in its
      default colour, untextured).
    * Each moving link whose inertia tensor is not diagonal (``panda_link1`` … ``7``) gets
      its mass and inertia moved to a new child link ``<name>_inertia``, attached by a
      fixed joint placed at the centre of mass and rotated to the principal axes
      (``numpy.linalg.eigh``, exact), with a diagonal tensor. Why: Bullet only stores
      diagonal inertias and diagonalises a full tensor itself with a Jacobi iteration
      that stops at a 1e-6 threshold, which leaves panda_link1's axes ~1e-8 rad off
      (M differs from Pinocchio's by 1.1e-10 kg m², one 1 ms step's q̈ by up to 1e-6);
      and a rotated ``<inertial><origin rpy>`` breaks PyBullet's ``calculateJacobian``
      and ``calculateInverseDynamics`` (measured with pybullet 3.2.7), while a rotated
      fixed joint does not. The original links keep their PyBullet indices (the new
      joints come last in the file, so they get the last indices) but report zero mass.
    """
    directory = description_dir()
    root = ET.parse(urdf_path()).getroot()
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename", "")
        if not uri.startswith(_PACKAGE_PREFIX):
            raise ValueError(f"unexpected mesh URI {uri!r} in the Panda URDF")
        rel = uri[len(_PACKAGE_PREFIX) :]
        if rel.startswith("meshes/visual/") and rel.endswith(".dae"):
            rel = "meshes/collision/" + rel[len("meshes/visual/") : -len(".dae")] + ".stl"
        target = directory / rel
        if not target.is_file():
            raise FileNotFoundError(f"mesh {target} referenced by the Panda URDF is missing")
        mesh.set("filename", target.as_posix())

    children = {_find(j, "child").attrib["link"] for j in root.iter("joint")}
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    added = []
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None or link.get("name") not in children:
            continue  # the fixed base keeps its inertial (PyBullet gives it mass 0 anyway)
        tensor = _find(inertial, "inertia")
        ixx, ixy, ixz, iyy, iyz, izz = (float(tensor.get(k, "0")) for k in keys)
        if ixy == ixz == iyz == 0.0:
            continue
        origin = inertial.find("origin")
        if origin is None:
            origin = ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        xyz = origin.get("xyz", "0 0 0")
        rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
        if any(rpy):
            raise ValueError(f"{link.get('name')}: rotated <inertial> origins are not handled")
        e, V = _principal_axes(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
        mass = _find(inertial, "mass").attrib["value"]
        name = link.attrib["name"] + INERTIA_LINK_SUFFIX
        # an explicit zero inertial (PyBullet gives a link without one a mass of 1 kg)
        origin.set("xyz", "0 0 0")
        _find(inertial, "mass").set("value", "0")
        for k in keys:
            tensor.set(k, "0")
        new_link = ET.Element("link", name=name)
        new_inertial = ET.SubElement(new_link, "inertial")
        ET.SubElement(new_inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(new_inertial, "mass", value=mass)
        diagonal = (e[0], 0.0, 0.0, e[1], 0.0, e[2])
        ET.SubElement(new_inertial, "inertia", {k: _fmt([x]) for k, x in zip(keys, diagonal)})
        joint = ET.Element("joint", name=name + "_joint", type="fixed")
        ET.SubElement(joint, "parent", link=link.attrib["name"])
        ET.SubElement(joint, "child", link=name)
        ET.SubElement(joint, "origin", xyz=" ".join(xyz.split()), rpy=_fmt(_rpy(V)))
        added += [new_link, joint]
    for element in added:
        root.append(element)
    header = (
        f"<!-- fondue: PyBullet copy of {urdf_path()} ({DISTRIBUTION} {package_version()}): "
        "absolute mesh paths, STL visuals, inertias on fixed principal-axes child links. -->\n"
    )
    return '<?xml version="1.0" ?>\n' + header + ET.tostring(root, encoding="unicode") + "\n"


def pybullet_urdf_path() -> Path:
    """Path of a PyBullet-loadable copy of the Panda URDF, written once and cached.

    The copy lives in ``$XDG_CACHE_HOME/fondue/`` (default ``~/.cache/fondue/``), named
    after the ``example-robot-data`` version and a hash of the install location (the copy
    holds absolute mesh paths), and is written atomically so that concurrent runs are safe.
    See :func:`pybullet_urdf_text` for what changes. Load it with
    ``p.URDF_USE_INERTIA_FROM_FILE``, otherwise PyBullet replaces the URDF inertias by
    ones computed from the collision shapes.
    """
    directory = description_dir()
    tag = hashlib.sha1(f"{directory}|{_PYBULLET_COPY_REVISION}".encode()).hexdigest()[:10]
    path = _cache_dir() / f"panda-{DISTRIBUTION}-{package_version()}-{tag}.urdf"
    if path.is_file():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(pybullet_urdf_text())
    os.replace(tmp, path)
    return path
