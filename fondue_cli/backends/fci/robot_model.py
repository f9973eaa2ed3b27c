"""The robot description an FCI server hands to libfranka, derived from fondue's Panda model.

libfranka 0.21 asks the robot for its URDF right after connecting (GetRobotModel) and builds
its own dynamics model from it (``franka::Model``): the arm only, links ``link0`` … ``link8``
(``link8`` is the flange frame, where the end effector's load is attached), joints
``joint1`` … ``joint7`` with ``<limit>`` and ``<position_based_velocity_limits>``. The end
effector (the Franka Hand) is not in that URDF: the robot reports it in every state as a load
on the flange (``m_ee``, ``F_x_Cee``, ``I_ee``), and libfranka adds it to the last link.

:func:`fci_urdf` rewrites example-robot-data's Panda (the URDF of :mod:`fondue_cli.robot.panda`)
that way: ``panda_linkN``/``panda_jointN`` renamed, hand and fingers removed, visuals and
collision meshes dropped (a model only), and each joint given position-based velocity limits
with no offset and the robot's acceleration limit as deceleration (the speed from which the
joint can still stop before its limit). ``fci_urdf("fr3")`` is the same arm with the FR3's
joint limits in its ``<limit>`` tags (Franka's FR3 has the Panda's kinematic chain; fondue
gives it the Panda's inertias too): the robot model a client can tell the robots apart by
(:func:`fondue_cli.robot.model.identify`). :func:`end_effector_load` is the hand with both
fingers at fondue's locked opening, computed from fondue's Pinocchio model, so that
libfranka's model of the robot and fondue's :class:`~fondue_cli.robot.model.PandaModel`
are the same robot (the tests compare their gravity and mass matrices).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fondue_cli.robot import panda
from fondue_cli.robot.model import build_arm_model, limits_of

#: libfranka's name of the flange frame (``franka::RobotModel::kLastLinkName``).
FLANGE = "link8"


@dataclass(frozen=True)
class Load:
    """A rigid load on the flange: ``mass`` (kg), centre of mass ``com`` (3,) in the flange
    frame (m), inertia ``inertia`` (3, 3) about the centre of mass in flange axes (kg m²)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def _find(element: ET.Element, path: str) -> ET.Element:
    """The sub-element at ``path`` (the Panda URDF has it)."""
    found = element.find(path)
    if found is None:
        raise ValueError(f"<{element.tag} name={element.get('name')!r}> of the Panda URDF has no {path}")
    return found


def _arm_name(name: str) -> str:
    return name[len("panda_"):] if name.startswith("panda_") else name


@functools.lru_cache(maxsize=2)
def fci_urdf(robot: str = "panda") -> str:
    """The URDF that GetRobotModel returns for ``robot`` (panda or fr3; module docstring)."""
    lim = limits_of(robot)
    root = ET.parse(panda.urdf_path()).getroot()
    keep_links = {f"panda_link{i}" for i in range(9)}
    keep_joints = {f"panda_joint{i}" for i in range(1, 9)}
    out = ET.Element("robot", name=robot)
    out.append(ET.Comment(
        f" fondue FCI emulator: the arm of example-robot-data {panda.package_version()} "
        "(Gaz et al. 2019 inertias); the hand is the end-effector load of the robot state "))
    for link in root.findall("link"):
        if link.get("name") not in keep_links:
            continue
        new = ET.SubElement(out, "link", name=_arm_name(link.attrib["name"]))
        inertial = link.find("inertial")
        if inertial is not None:
            new.append(inertial)
    ddq = dict(zip(panda.JOINT_NAMES, lim.ddq_max))
    index = {name: i for i, name in enumerate(panda.JOINT_NAMES)}
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name not in keep_joints:
            continue
        new = ET.SubElement(out, "joint", name=_arm_name(joint.attrib["name"]), type=joint.attrib["type"])
        for tag in ("origin", "parent", "child", "axis", "limit", "dynamics"):
            el = joint.find(tag)
            if el is None:
                continue
            el = ET.fromstring(ET.tostring(el))
            if tag in ("parent", "child"):
                el.set("link", _arm_name(el.attrib["link"]))
            if tag == "limit" and name in index:  # the robot's range and speed
                i = index[name]
                el.set("lower", repr(float(lim.q_min[i])))
                el.set("upper", repr(float(lim.q_max[i])))
                el.set("velocity", repr(float(lim.dq_max[i])))
                el.set("effort", repr(float(lim.tau_max[i])))
            new.append(el)
        if name in ddq:
            ET.SubElement(new, "position_based_velocity_limits", velocity_offset="0.0",
                          deceleration_limit=repr(float(ddq[name])))
    return '<?xml version="1.0" ?>\n' + ET.tostring(out, encoding="unicode") + "\n"


@functools.lru_cache(maxsize=1)
def end_effector_load() -> Load:
    """The hand and fingers of fondue's model as a load on the flange (see module docstring).

    fondue's reduced model has them merged into joint 7's body; this takes joint 7's inertia
    and removes ``panda_link7``'s own (from the URDF), then moves it to the flange frame.
    """
    model = build_arm_model()
    j7 = model.getJointId(panda.JOINT_NAMES[-1])
    root = ET.parse(panda.urdf_path()).getroot()
    link7 = next(link for link in root.findall("link") if link.get("name") == "panda_link7")
    xyz = [float(v) for v in _find(link7, "inertial/origin").attrib["xyz"].split()]
    t = _find(link7, "inertial/inertia")
    ixx, ixy, ixz, iyy, iyz, izz = (float(t.attrib[k]) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    I7 = pin.Inertia(float(_find(link7, "inertial/mass").attrib["value"]), np.array(xyz),
                     np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    ee_in_j7 = model.inertias[j7] - I7
    flange = model.frames[model.getFrameId("panda_link8")].placement  # in joint 7's frame
    ee = flange.actInv(ee_in_j7)
    return Load(float(ee.mass), np.array(ee.lever), np.array(ee.inertia))


@functools.lru_cache(maxsize=1)
def flange_to_tool() -> np.ndarray:
    """F_T_EE (4×4): fondue's tool frame (between the fingertips) in the flange frame."""
    model = build_arm_model()
    data = model.createData()
    q = np.array(panda.READY_Q)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    F = data.oMf[model.getFrameId("panda_link8")]
    T = data.oMf[model.getFrameId(panda.TOOL_FRAME)]
    return (F.actInv(T)).homogeneous
