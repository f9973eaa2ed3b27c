"""A look at a robot before libfranka connects: the FCI handshake in plain Python, with timeouts.

libfranka's own connection can block forever on a server that accepts the TCP connection but
never answers, and says little about why a connection fails. :func:`probe` does the first
steps of the protocol itself (:mod:`.protocol`): TCP connect to port 1337, Connect with the
library's version, one UDP state, GetRobotModel; every step has a deadline and a failure
says which step failed and what to check. It leaves the robot as it found it (it only reads).
"""

from __future__ import annotations

import socket
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.exceptions import HandshakeError

from . import protocol as P


@dataclass
class ProbeResult:
    """What the robot said: its protocol version, one state, the model's joints, timings (ms)."""

    address: str
    server_version: int
    compatible: bool
    connect_ms: float = 0.0
    handshake_ms: float = 0.0
    state: dict | None = None
    joints: list[str] = field(default_factory=list)
    has_flange: bool = False
    #: the URDF's <limit> of joint1..joint7: q_min, q_max, dq_max (rad, rad/s), when it has them
    limits: dict[str, list[float]] | None = None


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    out = bytearray()
    while len(out) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError()
        sock.settimeout(left)
        chunk = sock.recv(n - len(out))
        if not chunk:
            raise ConnectionResetError("closed")
        out += chunk
    return bytes(out)


def _response(sock: socket.socket, command: int, cid: int, deadline: float) -> bytes:
    while True:
        head = _recv_exactly(sock, P.HEADER.size, deadline)
        c, i, size = P.HEADER.unpack(head)
        body = _recv_exactly(sock, size - P.HEADER.size, deadline)
        if c == command and i == cid:
            return body


def state_summary(rec: np.void) -> dict:
    """The fields of a wire state a check reports (see :data:`.protocol.ROBOT_STATE`)."""
    errors = [P.ERROR_NAMES[i] for i in np.flatnonzero(rec["errors"])]
    last = [P.ERROR_NAMES[i] for i in np.flatnonzero(rec["reflex_reason"])]
    try:
        mode = P.RobotMode(int(rec["robot_mode"])).name.lower()
    except ValueError:
        mode = f"unknown ({int(rec['robot_mode'])})"
    return {
        "time_s": int(rec["message_id"]) / 1000.0,
        "robot_mode": mode,
        "q": [float(x) for x in rec["q"]],
        "dq": [float(x) for x in rec["dq"]],
        "tau_J": [float(x) for x in rec["tau_J"]],
        "O_ddP_O": [float(x) for x in rec["O_ddP_O"]],
        "m_ee": float(rec["m_ee"]),
        "F_T_EE": [float(x) for x in rec["F_T_EE"]],
        "errors": errors,
        "last_motion_errors": last,
        "control_command_success_rate": float(rec["control_command_success_rate"]),
    }


def probe(address: str, timeout: float = 2.0, model: bool = True) -> ProbeResult:
    """The FCI handshake with ``address`` (see the module docstring); raises
    :class:`~fondue_cli.exceptions.HandshakeError`."""
    t0 = time.monotonic()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        tcp.settimeout(timeout)
        try:
            tcp.connect((address, P.COMMAND_PORT))
        except ConnectionRefusedError:
            raise HandshakeError("connect", f"nothing accepts connections at {address}:{P.COMMAND_PORT} "
                                 "(connection refused): is the Franka Control Interface (FCI) activated "
                                 "in Desk, and is this the robot's address (the control box's, not the "
                                 "arm's)?") from None
        except TimeoutError:
            raise HandshakeError("connect", f"no answer from {address}:{P.COMMAND_PORT} within "
                                 f"{timeout:g} s: is the robot on, on this network (ping {address}), "
                                 "and not behind a firewall?") from None
        except OSError as e:
            raise HandshakeError("connect", f"cannot reach {address}:{P.COMMAND_PORT}: {e.strerror or e}; "
                                 "check the address and the network cable") from None
        tcp.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        udp.bind((tcp.getsockname()[0], 0))  # the interface that reaches the robot, not all of them
        t1 = time.monotonic()
        port = udp.getsockname()[1]
        tcp.sendall(P.header(P.Command.CONNECT, 0, P.CONNECT_REQUEST.size)
                    + P.CONNECT_REQUEST.pack(P.VERSION, port))
        try:
            body = _response(tcp, P.Command.CONNECT, 0, time.monotonic() + timeout)
        except (TimeoutError, ConnectionResetError, OSError):
            raise HandshakeError("handshake", f"{address}:{P.COMMAND_PORT} accepted the connection but did "
                                 f"not answer the FCI handshake within {timeout:g} s: is it a Franka robot "
                                 "with FCI active (and not already busy with another client)?") from None
        status, version = P.CONNECT_RESPONSE.unpack_from(body)
        t2 = time.monotonic()
        result = ProbeResult(address, int(version), status == P.ConnectStatus.SUCCESS,
                             (t1 - t0) * 1e3, (t2 - t1) * 1e3)
        if not result.compatible:
            return result
        udp.settimeout(timeout)
        try:
            data, _ = udp.recvfrom(4096)
        except TimeoutError:
            raise HandshakeError("state", f"the robot at {address} accepted the connection but sent no "
                                 f"state (UDP) within {timeout:g} s: a firewall on this computer may block "
                                 "UDP from the robot") from None
        if len(data) != P.ROBOT_STATE_SIZE:
            raise HandshakeError("state", f"the robot at {address} sends {len(data)}-byte states; this "
                                 f"libfranka ({P.LIBFRANKA_VERSION}) expects {P.ROBOT_STATE_SIZE}: the "
                                 "robot's system version and the library do not match")
        result.state = state_summary(np.frombuffer(data, P.ROBOT_STATE)[0])
        if model:
            tcp.sendall(P.header(P.Command.GET_ROBOT_MODEL, 1, 0))
            try:
                body = _response(tcp, P.Command.GET_ROBOT_MODEL, 1, time.monotonic() + timeout)
            except (TimeoutError, ConnectionResetError, OSError):
                raise HandshakeError("model", f"the robot at {address} did not send its model (URDF) "
                                     f"within {timeout:g} s") from None
            try:
                root = ET.fromstring(body[1:].decode("utf-8", "replace"))
                result.joints = [j.get("name", "") for j in root.iter("joint")]
                result.has_flange = any(link.get("name") == "link8" for link in root.iter("link"))
                result.limits = _joint_limits(root)
            except ET.ParseError:
                raise HandshakeError("model", f"the robot at {address} sent a model that is not valid "
                                     "URDF") from None
        return result
    finally:
        tcp.close()
        udp.close()


def _joint_limits(root: ET.Element) -> dict[str, list[float]] | None:
    """q_min, q_max, dq_max of ``joint1`` ... ``joint7`` from their ``<limit>`` tags (None
    when one is missing or not a number)."""
    rows = {}
    for joint in root.iter("joint"):
        lim = joint.find("limit")
        if lim is not None and joint.get("name") in {f"joint{i}" for i in range(1, 8)}:
            try:
                rows[joint.get("name")] = [float(lim.attrib[k]) for k in ("lower", "upper", "velocity")]
            except (KeyError, ValueError):
                return None
    if len(rows) != 7:
        return None
    table = [rows[f"joint{i}"] for i in range(1, 8)]
    return {"q_min": [r[0] for r in table], "q_max": [r[1] for r in table], "dq_max": [r[2] for r in table]}
