"""What stopped a robot, in words: a pylibfranka exception turned into a :class:`RobotFault`.

:func:`robot_fault` names the kind (``timeout``: the watchdog closed a connection that did
not answer; ``reflex``: the robot stopped the motion, with its error flags and a hint of
what to change, :func:`reflex_hint`; ``network``: the connection was lost, and who closed
it; ``command``, ``control``, ``error``) and keeps libfranka's own message
(:func:`one_line`). The backend that raises them is :mod:`.franka`.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from .base import BackendFault
from .fci.watchdog import tcp_state


class RobotFault(BackendFault):
    """The robot stopped the run: a reflex, a lost connection, a robot that stopped answering.

    A :class:`~.base.BackendFault` (exit code 4) whose ``message`` carries the robot's own
    reason: ``arm``, ``address``; ``kind`` (reflex, network, timeout, command, control,
    error); ``errors`` (the robot's error flags, for a reflex); ``robot_message``
    (libfranka's words); ``t`` (control time, s); ``stopped``: whether the robot is known to
    have stopped itself.
    """


def reflex_errors(message: str) -> list[str]:
    """The error flags in a libfranka message (``[a, "b", ...]``), or none."""
    m = re.search(r"\[([^\]]*)\]", message)
    if not m:
        return []
    return [e.strip().strip('"') for e in m.group(1).split(",") if e.strip()]


def one_line(message) -> str:
    """libfranka's message on one line, without its ``libfranka:`` prefixes."""
    text = " ".join(str(message).split())
    while text.lower().startswith("libfranka:"):
        text = text[len("libfranka:"):].strip()
    return text


def robot_fault(fr: Any, exc: Exception, arm: str, address: str, what: str, t: float, running: bool,
                timeout: float, *, tripped: bool, peer_closed: Callable[[], bool],
                last_errors: Callable[[], list[str]]) -> RobotFault:
    """The exception of a pylibfranka call as a :class:`RobotFault` (robot's words kept).

    ``fr``: the pylibfranka module; ``what``: the call, in words; ``t``: the control time
    (said when ``running``); ``timeout``: the call's deadline; ``tripped``: whether the
    watchdog closed the connection at it; ``peer_closed()``: whether the robot closed its
    end first (asked of a network error only); ``last_errors()``: the reflex's flags from the
    robot's state (asked when libfranka's message has none).
    """
    msg = one_line(exc)
    who = f"arm '{arm}' ({address})"
    when = f" at t = {t:.3f} s" if running else ""
    if tripped:
        kind = "timeout"
        text = (f"{who}: the robot did not answer ({what}){when} within {timeout:g} s; fondue "
                "closed the connection. Check the robot in Desk (is FCI still active, an "
                "error?), the network cable, and that no other client uses the robot")
    elif isinstance(exc, fr.ControlException) and "reflex" in msg.lower():
        kind = "reflex"
        errors = reflex_errors(msg) or last_errors()
        reason = ", ".join(errors) or "no reason given"
        text = (f"{who}: the robot stopped the motion by a reflex{when}: {reason} "
                f"(libfranka: {msg}). {reflex_hint(errors)}; run with --recover to clear "
                "the reflex automatically afterwards")
        return RobotFault(text, arm=arm, address=address, kind=kind, robot_message=msg,
                          errors=errors, t=t, stopped=True)
    elif isinstance(exc, fr.NetworkException):
        kind = "network"
        low = msg.lower()
        if peer_closed() or "server closed connection" in low:
            cause = "the robot closed the connection"
        elif "udp receive" in low and "timeout" in low:
            cause = "the robot stopped sending its state (none for 1 s)"
        elif "interrupted" in low or "closed" in low or "reset" in low:
            cause = "the connection to the robot was lost"
        else:
            cause = "a network error"
        text = (f"{who}: {cause} while {what}{when} (libfranka: {msg}). The robot stops "
                "by itself when commands stop coming; check the network cable, the robot (Desk) "
                "and that nothing else loads this computer's network")
    elif isinstance(exc, fr.CommandException):
        kind = "command"
        text = f"{who}: the robot refused {what}: {msg}"
    elif isinstance(exc, fr.ControlException):
        kind = "control"
        text = f"{who}: the motion was aborted while {what}{when}: {msg}"
    else:
        kind = "error"
        text = f"{who}: {what} failed: {type(exc).__name__}: {msg}"
    return RobotFault(text, arm=arm, address=address, kind=kind, robot_message=msg, t=t)


def reflex_hint(errors: list[str]) -> str:
    """What to change after a reflex with these error flags, in a sentence."""
    e = set(errors)
    if "communication_constraints_violation" in e:
        return ("Commands came too late or not at all (20 missed in a row): use a real-time kernel, "
                "a direct cable, and keep the computer otherwise idle")
    if "tau_J_range_violation" in e or "controller_torque_discontinuity" in e:
        return "The commanded torque was beyond what the robot accepts: make the task slower or smaller"
    if e & {"cartesian_reflex", "joint_reflex"}:
        return "The robot felt a collision (external force above the thresholds): clear the way"
    if e & {"joint_position_limits_violation", "joint_velocity_violation"}:
        return "A joint reached its limit: move the goal or the constraints away from the edge"
    if any(x.startswith("joint_motion_generator") for x in e):
        return "The joint velocity command was not smooth enough for the robot"
    return "See Franka's documentation of these errors"


def peer_closed(fd: int) -> bool:
    """Whether the robot closed the TCP connection first (libfranka may close its side later)."""
    if fd < 0:
        return False
    return tcp_state(fd) in ("CLOSE_WAIT", "LAST_ACK", "CLOSING")
