"""The FCI wire format against the real pylibfranka client: sizes, order of the error flags,
and libfranka's model of the emulated robot against fondue's.

The emulator's server runs in a thread of this process and the client in a child process
(pylibfranka keeps the GIL while it waits on the network). If a pylibfranka upgrade changes a
struct, these tests say which one.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from fondue_cli.backends.fci import protocol as P

from conftest import need_pylibfranka


def test_struct_sizes_are_libfranka_0_21s():
    assert P.ROBOT_STATE.itemsize == 1377
    assert P.ROBOT_COMMAND.itemsize == 371
    assert P.HEADER.size == 12
    assert P.CONNECT_REQUEST.size == 4 and P.CONNECT_RESPONSE.size == 3
    assert P.MOVE_REQUEST_HEAD.size == 56 <= P.MOVE_REQUEST_SIZE == 113
    assert len(P.ERROR_NAMES) == P.N_ERRORS == 41
    # field offsets the client depends on first
    assert P.ROBOT_STATE.fields["O_T_EE"][1] == 8
    assert P.ROBOT_STATE.fields["robot_mode"][1] == 1377 - 5
    assert P.ROBOT_COMMAND.fields["tau_J_d"][1] == 371 - 57


CLIENT = textwrap.dedent("""
    import json, sys
    import numpy as np
    import pylibfranka as f
    out = {"version": f.__version__}
    r = f.Robot(sys.argv[1], f.RealtimeConfig.kIgnore)
    s = r.read_once()
    out["q"] = list(s.q)
    out["O_T_EE"] = list(s.O_T_EE)
    out["O_ddP_O"] = list(s.O_ddP_O)
    out["mode"] = s.robot_mode.name
    m = r.load_model()
    out["gravity"] = list(m.gravity(s))
    out["mass"] = list(m.mass(s))
    names = []
    for i in range(41):
        r.set_joint_impedance([float(i)] + [3000.0] * 6)   # the test server raises error i
        r.read_once()
        names.append(str(r.read_once().current_errors))
    r.set_joint_impedance([99.0] + [3000.0] * 6)           # clears them
    r.read_once(); r.read_once()
    out["errors"] = names
    ctrl = r.start_torque_control()
    for k in range(20):
        st, period = ctrl.readOnce()
        t = f.Torques([0.0] * 7)
        t.motion_finished = k == 19
        ctrl.writeOnce(t)
    out["after"] = r.read_once().robot_mode.name
    # joint position control: joint 7 by +0.01 rad on a minimum-jerk path in 0.3 s
    ctrl = r.start_joint_position_control(f.ControllerMode.JointImpedance)
    st, _ = ctrl.readOnce()
    q0 = list(st.q)
    for k in range(1, 351):
        s = min(k / 300.0, 1.0)
        q = list(q0)
        q[6] += 0.01 * s ** 3 * (10 - 15 * s + 6 * s * s)
        cmd = f.JointPositions(q)
        cmd.motion_finished = k == 350
        ctrl.writeOnce(cmd)
        if k < 350:
            st, _ = ctrl.readOnce()
    out["position_control"] = [q0[6], r.read_once().q[6]]
    print(json.dumps(out))
""")


class _Recording:
    """What the client sent (the server's trace), and error flags on demand: the client's
    ``set_joint_impedance([i, ...])`` raises error i (99 clears them)."""

    def __init__(self, server) -> None:
        server.trace = self.trace = []
        setter = server._setter

        def error_setter(body, c, payload):
            status = setter(body, c, payload)
            if c == P.Command.SET_JOINT_IMPEDANCE:
                i = int(np.frombuffer(payload[:8], "<f8")[0])
                body.errors[:] = 0
                if i < P.N_ERRORS:
                    body.errors[i] = 1
            return status

        server._setter = error_setter

    @property
    def sizes(self) -> list[int]:
        return [t[1] for t in self.trace if t[0] == "udp"]

    @property
    def commands(self) -> list[tuple[int, int]]:
        return [(t[1], t[2]) for t in self.trace if t[0] == "tcp"]

    @property
    def connect_version(self) -> int | None:
        for t in self.trace:
            if t[0] == "tcp" and t[1] == P.Command.CONNECT:
                return P.CONNECT_REQUEST.unpack_from(t[3])[0]
        return None


@pytest.fixture(scope="module")
def session():
    """One client session against the emulator's server (in a thread here)."""
    need_pylibfranka()
    from fondue_cli.backends.fci.bridge import World, default_layout
    from fondue_cli.backends.fci.server import FCIServer
    from fondue_cli.backends.fci.testing import free_loopback

    address = free_loopback(1)[0]
    world = World(default_layout(1))
    server = FCIServer(world, [address], clock="lockstep", log=lambda line: None)
    rec = _Recording(server)
    thread = threading.Thread(target=server.serve, kwargs={"duration": 60.0}, daemon=True)
    thread.start()
    try:
        proc = subprocess.run([sys.executable, "-c", CLIENT, address], capture_output=True, text=True,
                              timeout=60)
    finally:
        server.stop()
        thread.join(timeout=5)
        server.close()
        world.close()
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), rec


def test_the_client_speaks_protocol_v10_with_these_sizes(session):
    out, rec = session
    assert rec.connect_version == P.VERSION, (
        f"pylibfranka {out['version']} connects with protocol v{rec.connect_version}; the emulator "
        f"speaks v{P.VERSION} (libfranka {P.LIBFRANKA_VERSION}): update fondue_cli/backends/fci/protocol.py")
    names = {c for c, _ in rec.commands}
    assert P.Command.GET_ROBOT_MODEL in names, "libfranka 0.21 asks for the robot's URDF"
    moves = [n for c, n in rec.commands if c == P.Command.MOVE]
    assert moves and set(moves) == {P.MOVE_REQUEST_SIZE}, (
        f"pylibfranka {out['version']} sends {sorted(set(moves))}-byte Move requests, the "
        f"emulator expects {P.MOVE_REQUEST_SIZE}")
    setters = {n for c, n in rec.commands if c == P.Command.SET_JOINT_IMPEDANCE}
    assert setters == {P.SETTER_PAYLOAD[P.Command.SET_JOINT_IMPEDANCE]}
    assert rec.sizes and set(rec.sizes) == {P.ROBOT_COMMAND_SIZE}, (
        f"pylibfranka {out['version']} sends {sorted(set(rec.sizes))}-byte RobotCommands, the "
        f"emulator expects {P.ROBOT_COMMAND_SIZE}")
    # the client accepted our 1377-byte states (it would throw 'incorrect object size') and ran
    assert out["mode"] == "Idle" and out["after"] == "Idle"


def test_joint_position_control_follows_the_commands(session):
    out, _ = session
    q0, q1 = out["position_control"]
    assert q1 - q0 == pytest.approx(0.01, abs=1e-6)


def test_the_state_carries_fondues_kinematics(session):
    from fondue_cli.robot import panda
    from fondue_cli.robot.model import PandaModel

    out, _ = session
    q = np.array(out["q"])
    np.testing.assert_allclose(q, panda.READY_Q, atol=1e-6)  # float32 on the wire
    m = PandaModel()
    p, R = m.tool_pose(q)
    T = P.from_column_major(out["O_T_EE"])
    np.testing.assert_allclose(T[:3, 3], p, atol=1e-6)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-6)
    np.testing.assert_allclose(out["O_ddP_O"], [0.0, 0.0, -9.81], atol=1e-6)


def test_libfrankas_model_of_the_emulated_robot_is_fondues(session):
    """libfranka builds its model from the URDF the robot sends plus the end-effector load of
    the state: it must be fondue's robot (then the robot's gravity compensation is fondue's)."""
    from fondue_cli.robot.model import PandaModel

    out, _ = session
    m = PandaModel()
    m.update(np.array(out["q"]), np.zeros(7))
    np.testing.assert_allclose(out["gravity"], m.gravity(), atol=1e-4)
    np.testing.assert_allclose(np.array(out["mass"]).reshape(7, 7), m.mass_matrix(), atol=1e-5)


def test_error_flags_are_in_libfrankas_order(session):
    out, _ = session
    got = [s.strip('[]"') for s in out["errors"]]
    assert got == list(P.ERROR_NAMES)


def test_the_urdf_has_what_libfranka_needs():
    import xml.etree.ElementTree as ET

    from fondue_cli.backends.fci.robot_model import end_effector_load, fci_urdf

    root = ET.fromstring(fci_urdf())
    joints = {j.get("name"): j for j in root.iter("joint")}
    for i in range(1, 8):
        j = joints[f"joint{i}"]
        assert j.find("limit") is not None
        pbvl = j.find("position_based_velocity_limits")
        assert pbvl is not None and float(pbvl.get("deceleration_limit")) > 0
    assert "link8" in {link.get("name") for link in root.iter("link")}
    assert "finger" not in fci_urdf() and "package://" not in fci_urdf()
    load = end_effector_load()
    assert load.mass == pytest.approx(0.76)  # the hand (0.73 kg) and two fingers (15 g each)
