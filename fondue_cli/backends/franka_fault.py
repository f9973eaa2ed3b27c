"""What a failed pylibfranka call means: :class:`RobotFault` and the sentence it carries.

libfranka reports a failure as an exception whose type says what failed (``ControlException``:
the motion was aborted, a reflex when its message says so; ``NetworkException``: the
connection; ``CommandException``: a command the robot refused) and whose message holds the
robot's own words (for a reflex, its error flags in brackets). :func:`robot_fault` turns such
an exception into a :class:`RobotFault`: which arm, what it was doing, when, the cause in
plain words, the robot's words kept, and what to do about it (:func:`reflex_hint`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from .base import BackendFault


class RobotFault(BackendFault):
    """The robot stopped the run: a reflex, a lost connection, a robot that stopped answering.

    A :class:`~.base.BackendFault` (exit code 4) whose ``message`` carries the robot's own
    reason: ``arm``, ``address``; ``kind`` (reflex, network, timeout, command, control,
    error); ``errors`` (the robot's error flags, for a reflex); ``robot_message``
    (libfranka's words); ``t`` (control time, s); ``stopped``: whether the robot is known to
    have stopped itself.
    """


def robot_fault(fr: Any, exc: Exception, *, arm: str, address: str, what: str, t: float, running: bool,
                timeout: float, tripped: bool, peer_closed: Callable[[], bool],
                last_errors: Callable[[], list[str]]) -> RobotFault:
    """The exception ``exc`` of a pylibfranka call (module ``fr``) as a :class:`RobotFault`.

    ``what``: what the arm was doing ("sending a command"); ``t``: the control time, said when
    ``running`` (a motion); ``tripped``: whether the watchdog aborted the call after
    ``timeout`` s. Asked only when they matter: ``peer_closed()``, whether the robot closed the
    connection first (for a network error), and ``last_errors()``, the reflex's error flags
    from the robot's state (for a reflex whose message names none).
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
        errors = reflex_errors(msg) or last_errors()
        reason = ", ".join(errors) or "no reason given"
        text = (f"{who}: the robot stopped the motion by a reflex{when}: {reason} "
                f"(libfranka: {msg}). {reflex_hint(errors)}; run with --recover to clear "
                "the reflex automatically afterwards")
        return RobotFault(text, arm=arm, address=address, kind="reflex", robot_message=msg,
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


def one_line(message: object) -> str:
    """libfranka's message on one line, without its ``libfranka:`` prefixes."""
    text = " ".join(str(message).split())
    while text.lower().startswith("libfranka:"):
        text = text[len("libfranka:"):].strip()
    return text


def reflex_errors(message: str) -> list[str]:
    """The error flags a message lists in brackets (``[a, "b"]`` -> ``["a", "b"]``)."""
    m = re.search(r"\[([^\]]*)\]", message)
    if not m:
        return []
    return [e.strip().strip('"') for e in m.group(1).split(",") if e.strip()]


def reflex_hint(errors: list[str]) -> str:
    """What to do about a reflex with these error flags (one sentence)."""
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
