"""`fondue check --backend franka --robot ADDRESS`: a short self-check of the robot connection.

Connects, reads the state, reports firmware/library compatibility, the joint positions
against the limits, libfranka's model against fondue's, the computer's real-time setup, and
(unless ``--no-motion``) a tiny safe motion — joint 7 turns by 0.05 rad and back in one second
under joint velocity control — with its cycle times, missed cycles and command success rate.
The report is Markdown (printed, or ``--markdown FILE``) and JSON (``--json FILE``): attach it to
a bug report. Exit code 0 when every check passed, 1 otherwise.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

from fondue_cli.errors import FondueError
from fondue_cli.exceptions import HandshakeError
from fondue_cli.output.atomic import write_text
from fondue_cli.version import __version__

OK, WARN, FAIL, SKIP = "ok", "warn", "FAIL", "skipped"
ROBOT_NAMES = {"panda": "a Panda (Franka Emika Robot, FER)", "fr3": "an FR3 (Franka Research 3)"}


def _item(name: str, status: str, detail: str) -> dict[str, str]:
    return {"check": name, "status": status, "detail": detail}


def _environment(required: bool) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """The computer: versions, real-time kernel and limits (``required``: a robot on the network
    with real-time scheduling enforced; else a missing real-time kernel is only a warning)."""
    env: dict[str, Any] = {"fondue": __version__, "python": platform.python_version(),
                           "kernel": f"{platform.system()} {platform.release()}"}
    checks = []
    try:
        # lazy and optional: the franka extra
        import pylibfranka

        env["pylibfranka"] = pylibfranka.__version__
    except ImportError:
        env["pylibfranka"] = None
        checks.append(_item("pylibfranka", FAIL, "not installed: pip install 'fondue-cli[franka]'"))
        return env, checks
    from fondue_cli.backends.fci import protocol as P  # lazy: backends/ loads PyBullet, ~25 ms

    env["fci_protocol"] = P.VERSION
    rt_kernel = Path("/sys/kernel/realtime").is_file() and \
        Path("/sys/kernel/realtime").read_text().strip() == "1"
    rt_kernel = rt_kernel or "PREEMPT_RT" in platform.version()
    env["realtime_kernel"] = bool(rt_kernel)
    soft, hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    env["rtprio_limit"] = {"soft": soft, "hard": hard}
    gov = Path("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor")
    env["cpu_governor"] = gov.read_text().strip() if gov.is_file() else None
    if rt_kernel and (soft > 0 or os.geteuid() == 0):
        checks.append(_item("real-time kernel", OK, f"PREEMPT_RT, rtprio limit {soft}"))
    else:
        why = "not a PREEMPT_RT kernel" if not rt_kernel else f"rtprio limit {soft} (needs > 0)"
        checks.append(_item("real-time kernel", FAIL if required else WARN,
                            f"{why}: fine for the emulator; a real robot needs it (docs/franka.md)"))
    if env["cpu_governor"] not in (None, "performance"):
        checks.append(_item("CPU frequency governor", WARN, f"{env['cpu_governor']} (set "
                            "'performance' for steady cycle times)"))
    return env, checks


def _robot_section(name: str, address: str, realtime: str, recover: bool, motion: bool,
                   ) -> tuple[dict[str, Any], list[dict[str, str]]]:
    # lazy, like this module (cli.LazyGroup): PyBullet and Pinocchio, ~0.5 s
    from fondue_cli.backends.fci import protocol as P
    from fondue_cli.backends.fci.client import probe
    from fondue_cli.robot.model import identify, limits_of

    out: dict[str, Any] = {"name": name, "address": address}
    checks: list[dict[str, str]] = []
    who = f"{name} ({address})"
    try:
        p = probe(address)
    except HandshakeError as e:
        checks.append(_item(f"{who}: FCI handshake ({e.step})", FAIL, e.message))
        return out, checks
    out["server_protocol"] = p.server_version
    out["connect_ms"] = round(p.connect_ms, 2)
    out["handshake_ms"] = round(p.handshake_ms, 2)
    if not p.compatible:
        theirs = P.SERVER_VERSIONS.get(p.server_version, "a version libfranka's table does not list")
        checks.append(_item(f"{who}: firmware/library", FAIL,
                            f"the robot speaks FCI protocol v{p.server_version} ({theirs}); pylibfranka "
                            f"{P.LIBFRANKA_VERSION} speaks v{P.VERSION} ({P.SERVER_VERSIONS[P.VERSION]}) only: "
                            "update the robot's system in Desk (an FR3), or see docs/franka.md"))
        return out, checks
    checks.append(_item(f"{who}: firmware/library", OK, f"FCI protocol v{p.server_version} on both sides "
                        f"(TCP connect {p.connect_ms:.1f} ms, handshake {p.handshake_ms:.1f} ms)"))
    want = [f"joint{i}" for i in range(1, 8)]
    missing = [j for j in want if j not in p.joints]
    checks.append(_item(f"{who}: robot model", OK if not missing and p.has_flange else FAIL,
                        "URDF with joint1..joint7 and link8" if not missing and p.has_flange
                        else f"URDF lacks {', '.join(missing) or 'link8'}"))
    robot = identify(p.limits["q_min"], p.limits["q_max"], p.limits["dq_max"]) if p.limits is not None else None
    out["robot"] = robot
    if robot is not None:
        checks.append(_item(f"{who}: robot", OK, f"{ROBOT_NAMES[robot]}: its URDF's joint limits are the "
                            f"{robot}'s (fondue's robot model '{robot}'; the FCI does not name the robot)"))
    else:
        checks.append(_item(f"{who}: robot", WARN, "its URDF's joint limits are neither the Panda's nor the "
                            "FR3's: checked against the Panda's"))
    lim = limits_of(robot or "panda")
    st = p.state or {}
    out["state"] = st
    q = np.asarray(st.get("q", [0.0] * 7))
    lo, hi = np.asarray(lim.q_min), np.asarray(lim.q_max)
    margin = np.minimum(q - lo, hi - q)
    out["joint_margins_rad"] = [round(float(m), 4) for m in margin]
    j = int(np.argmin(margin))
    status = OK if margin.min() > 0.1 else (WARN if margin.min() > 0 else FAIL)
    checks.append(_item(f"{who}: joint positions", status,
                        f"closest to a limit: joint {j + 1} at {q[j]:.3f} rad, {margin[j]:.3f} rad inside "
                        f"[{lo[j]:.4f}, {hi[j]:.4f}]"))
    mode = st.get("robot_mode")
    errors = st.get("errors") or []
    status = OK if mode == "idle" and not errors else (WARN if mode == "reflex" and recover else FAIL)
    checks.append(_item(f"{who}: robot mode", status, f"{mode}" + (f", errors: {', '.join(errors)}" if errors
                                                                      else "")
                        + (" (--recover will clear it)" if mode == "reflex" and recover else "")))
    g = np.asarray(st.get("O_ddP_O", [0, 0, 0]))
    out["gravity_base"] = [round(float(x), 4) for x in g]
    if status == FAIL:
        return out, checks
    # libfranka itself: connect, model, (motion)
    from fondue_cli.backends.franka import FrankaBackend
    from fondue_cli.backends.franka_fault import RobotFault
    from fondue_cli.robot.model import PandaModel

    model = PandaModel(robot=robot or "panda")
    try:
        backend = FrankaBackend({name: address}, {name: model}, realtime=realtime, recover=recover,
                                check_mounting=False)
    except FondueError as e:
        checks.append(_item(f"{who}: libfranka connection", FAIL, str(e.diagnostics[0].message)))
        return out, checks
    try:
        checks.append(_item(f"{who}: libfranka connection", OK,
                            f"real-time scheduling {backend.realtime} ({backend.realtime_why})"))
        diff = backend.robots_figures()[name]["gravity_model_difference_nm"]
        out["gravity_model_difference_nm"] = diff
        checks.append(_item(f"{who}: dynamics model", OK if diff is not None and diff < 0.5 else WARN,
                            f"libfranka's gravity torques and fondue's differ by {diff:.2e} N m at the "
                            "current pose" + ("" if diff < 0.5 else " (another end effector or load set "
                                              "in Desk?)")))
        if motion:
            out["motion"] = _tiny_motion(backend, checks, who)
        else:
            checks.append(_item(f"{who}: tiny motion", SKIP, "--no-motion"))
    finally:
        try:
            backend.close()
        except RobotFault as f:
            checks.append(_item(f"{who}: finishing", FAIL, f.message))
    return out, checks


def _tiny_motion(backend, checks, who: str) -> dict[str, Any]:
    """Joint 7 by ±0.05 rad (away from its nearer limit) and back, ruckig's jerk-limited path, 1 s."""
    # lazy, like this module (cli.LazyGroup): PyBullet and Pinocchio, ~0.5 s
    from fondue_cli.backends.base import VELOCITY, Command, RobotState
    from fondue_cli.backends.franka_fault import RobotFault
    from fondue_cli.tracking.joint_path import JointPath

    st = RobotState()
    backend.read(0, st)
    q0 = st.q.copy()
    j = 6
    lim = backend.arms[0].model.limits  # the robot found's (Panda or FR3)
    room_up, room_down = lim.q_max[j] - q0[j], q0[j] - lim.q_min[j]
    if max(room_up, room_down) < 0.15:
        checks.append(_item(f"{who}: tiny motion", SKIP, "joint 7 has no room (< 0.15 rad to its limits)"))
        return {}
    step = 0.05 if room_up >= room_down else -0.05
    q1 = q0.copy()
    q1[j] += step
    paths = [JointPath(q0, q1, lim, min_duration=0.5, dt=backend.dt),
             JointPath(q1, q0, lim, min_duration=0.5, dt=backend.dt)]
    cmd = Command(mode=VELOCITY)
    qd, dqd, ddqd = np.zeros(7), np.zeros(7), np.zeros(7)
    err = 0.0
    t0 = backend.time
    try:
        for path in paths:
            start = backend.time
            while backend.time - start < path.duration + 0.05:
                backend.read(0, st)
                path.sample(backend.time - start, qd, dqd, ddqd)
                np.subtract(qd, st.q, out=cmd.dq)
                cmd.dq *= 5.0
                cmd.dq += dqd
                err = max(err, float(np.abs(qd - st.q).max()))
                backend.write(0, cmd)
                backend.step()
    except RobotFault as f:
        checks.append(_item(f"{who}: tiny motion", FAIL, f.message))
        return {"error": f.message}
    fig = backend.realtime_figures(slice(2, None))  # after the start (libfranka's handshake)
    moved = float(np.abs(st.q[j] - q0[j]))
    name = backend.arm_names[0]
    missed = fig["missed_cycles"][name]
    rate = fig["command_success_rate"][name]["min"]
    status = OK if err < 0.01 and missed == 0 else WARN
    checks.append(_item(f"{who}: tiny motion", status,
                        f"joint 7 by {step:+.2f} rad and back in {backend.time - t0:.2f} s: followed within "
                        f"{err * 1e3:.2f} mrad, back within {moved * 1e3:.3f} mrad; cycle median "
                        f"{fig['cycle_us']['median']:.0f} µs, p99 {fig['cycle_us']['p99']:.0f} µs; "
                        f"{missed} missed cycles; command success rate min {rate * 100:.0f} %"))
    return {"joint": 7, "step_rad": step, "max_error_rad": err, "return_error_rad": moved,
            "duration_s": backend.time - t0, "realtime": fig}


def _markdown(report: dict[str, Any]) -> str:
    env = report["environment"]
    lines = ["# fondue check: franka", "",
             f"{time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(report['time']))} — "
             f"**{'all checks passed' if report['ok'] else 'some checks failed'}**", "",
             "| check | status | detail |", "| --- | --- | --- |"]
    for c in report["checks"]:
        detail = c["detail"].replace("|", "\\|")
        lines.append(f"| {c['check']} | {c['status']} | {detail} |")
    lines += ["", "## Environment", ""]
    for k, v in env.items():
        lines.append(f"- {k}: {v}")
    for r in report["robots"]:
        lines += ["", f"## {r['name']} ({r['address']})", ""]
        st = r.get("state") or {}
        if st:
            lines.append(f"- robot mode: {st.get('robot_mode')}; "
                         f"errors: {', '.join(st.get('errors') or []) or 'none'}; "
                         f"last motion errors: {', '.join(st.get('last_motion_errors') or []) or 'none'}")
            lines.append(f"- q (rad): {', '.join(f'{x:.4f}' for x in st.get('q', []))}")
            lines.append(f"- margins to the joint limits (rad): "
                         f"{', '.join(f'{x:.3f}' for x in r.get('joint_margins_rad', []))}")
            lines.append(f"- gravity in the base frame (m/s²): {r.get('gravity_base')}; end effector "
                         f"mass {st.get('m_ee', 0):.3f} kg")
        for k in ("server_protocol", "connect_ms", "handshake_ms", "gravity_model_difference_nm"):
            if k in r:
                lines.append(f"- {k}: {r[k]}")
    return "\n".join(lines) + "\n"


@click.command("check")
@click.option("--backend", type=click.Choice(["franka"]), default="franka", show_default=True,
              help="What to check (the real-robot backend).")
@click.option("--robot", "robots", multiple=True, required=True, metavar="[NAME=]ADDRESS",
              help="A robot's FCI address (repeat for each arm), e.g. --robot left=172.16.0.2.")
@click.option("--realtime", type=click.Choice(["auto", "enforce", "ignore"]), default="auto", show_default=True,
              help="libfranka's real-time scheduling, as for fondue run.")
@click.option("--recover", is_flag=True, help="Clear a reflex with the automatic error recovery first.")
@click.option("--no-motion", is_flag=True, help="Do not move: connection, state and model only.")
@click.option("--json", "json_file", type=click.Path(dir_okay=False), help="Write the report as JSON.")
@click.option("--markdown", "md_file", type=click.Path(dir_okay=False),
              help="Write the Markdown report to a file (it is printed otherwise).")
def check(backend: str, robots: tuple[str, ...], realtime: str, recover: bool, no_motion: bool,
          json_file: str | None, md_file: str | None) -> None:
    """Self-check the robots: connection, versions, state, limits, model, a tiny safe motion.

    The tiny motion turns joint 7 (the flange) by 0.05 rad and back in one second; keep the
    robot's surroundings clear and the user stop at hand.
    """
    # lazy, like this module (cli.LazyGroup): PyBullet and Pinocchio, ~0.5 s
    from fondue_cli.backends.franka_link import is_loopback

    parsed = []
    for i, spec in enumerate(robots):
        name, sep, addr = spec.partition("=")
        if not sep:
            name, addr = f"arm{i + 1}", spec
        if not addr.strip():
            raise FondueError(f"--robot {spec}: give an address, e.g. --robot 172.16.0.2", exit_code=2)
        parsed.append((name.strip(), addr.strip()))
    required = realtime == "enforce" or (realtime == "auto" and not all(is_loopback(a) for _, a in parsed))
    env, checks = _environment(required)
    sections = []
    if env.get("pylibfranka"):
        for name, addr in parsed:
            sec, more = _robot_section(name, addr, realtime, recover, not no_motion)
            sections.append(sec)
            checks += more
    report = {"fondue_check": 1, "backend": backend, "time": time.time(),
              "ok": all(c["status"] in (OK, WARN, SKIP) for c in checks),
              "checks": checks, "environment": env, "robots": sections}
    md = _markdown(report)
    if md_file:
        write_text(md_file, md)
        click.echo(f"report: {md_file}")
    else:
        click.echo(md, nl=False)
    if json_file:
        write_text(json_file, json.dumps(report, indent=2, default=float) + "\n")
    if not report["ok"]:
        raise FondueError("fondue check: some checks failed (see the report above)", exit_code=1)
