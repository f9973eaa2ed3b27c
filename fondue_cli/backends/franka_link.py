"""The link to the robots: the pylibfranka binding, the robots' addresses and their sockets.

* :func:`pylibfranka`: the binding, imported when first needed (it is the optional ``franka``
  extra), with a clear error when it is not installed;
* :func:`scheduling`: libfranka's real-time scheduling for a set of addresses —
  ``RealtimeConfig.kEnforce`` (SCHED_FIFO, needs a PREEMPT_RT kernel and rtprio rights) for
  robots on the network, ``kIgnore`` for loopback addresses (:func:`is_loopback`: the
  emulator) or when asked;
* :func:`tcp_fds`, :func:`peer_closed`: the TCP connection libfranka opened to a robot (which
  the :mod:`.fci.watchdog` aborts after a deadline), and whether the robot closed it first.
"""

from __future__ import annotations

import ipaddress
import os
import socket
from collections.abc import Iterable
from typing import Any

from fondue_cli.errors import FondueError

from .fci.watchdog import robot_sockets, tcp_state


def pylibfranka() -> Any:
    """The ``pylibfranka`` module (libfranka's Python binding, the ``franka`` extra)."""
    try:
        import pylibfranka  # lazy and optional: the franka extra
    except ImportError:
        raise FondueError("the franka backend needs pylibfranka: pip install 'fondue-cli[franka]' "
                          "(pylibfranka 0.21.3, libfranka's Python binding)", exit_code=1) from None
    return pylibfranka


def is_loopback(address: str) -> bool:
    """Whether ``address`` (an IP or a host name) is this machine's loopback."""
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        pass
    try:
        return all(ipaddress.ip_address(info[4][0]).is_loopback
                   for info in socket.getaddrinfo(address, None, socket.AF_INET))
    except (OSError, ValueError):
        return False


def scheduling(realtime: str, addresses: Iterable[str]) -> tuple[str, str]:
    """``(scheduling, why)`` for ``realtime`` (``"auto"``, ``"enforce"`` or ``"ignore"``):
    ``auto`` ignores real-time scheduling when every address is a loopback one (the emulator)
    and enforces it otherwise (robots on the network)."""
    if realtime not in ("auto", "enforce", "ignore"):
        raise ValueError(realtime)
    loop = all(is_loopback(a) for a in addresses)
    if realtime == "auto":
        return ("ignore", "loopback address: the emulator") if loop else ("enforce", "robot on the network")
    return realtime, "--realtime " + realtime


def thread_scheduler() -> tuple[int, int]:
    """This thread's scheduling policy and priority (``os.sched_getscheduler(0)``), so that
    they can be put back: libfranka raises the thread to SCHED_FIFO 99 when real-time
    scheduling is enforced — even when it then refuses a kernel without real-time
    capabilities — and every process started from the thread afterwards inherits it (a
    reader spinning at real-time priority starves a 2-core machine)."""
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority


def restore_scheduler(saved: tuple[int, int]) -> None:
    """Put back what :func:`thread_scheduler` saved, if it changed."""
    policy, priority = saved
    if (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) != saved:
        try:
            os.sched_setscheduler(0, policy, os.sched_param(priority))
        except OSError:  # not allowed to lower it? nothing else to do
            pass


def tcp_fds(address: str) -> list[int]:
    """The file descriptors of this process's TCP connections to the robot at ``address``."""
    try:
        ip = socket.gethostbyname(address)
    except OSError:
        return []
    return robot_sockets(ip)


def peer_closed(fd: int) -> bool:
    """Whether the robot closed the TCP connection first (libfranka may close its side later)."""
    if fd < 0:
        return False
    return tcp_state(fd) in ("CLOSE_WAIT", "LAST_ACK", "CLOSING")
