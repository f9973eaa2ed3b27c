"""`fondue fci-sim`: emulated Franka Pandas that the real libfranka client talks to.

The emulator is its own process (pylibfranka holds the GIL while it waits on the network, so
the robot cannot live in the client's process). It serves the FCI protocol of libfranka 0.21
(:mod:`fondue_cli.backends.fci.server`) on loopback addresses, backed by the same PyBullet
simulation as ``fondue run --backend sim`` (:mod:`fondue_cli.backends.fci.bridge`).
See docs/franka.md.
"""

from __future__ import annotations

import dataclasses
import signal
import sys

import click

from fondue_cli.errors import FondueError


class _Stop(Exception):
    pass


@click.command("fci-sim")
@click.option("--arms", type=click.IntRange(1, 8), default=None,
              help="How many Pandas (default 1, or the task's arms with --task).")
@click.option("--clock", type=click.Choice(["lockstep", "wall"]), default="lockstep", show_default=True,
              help="lockstep: one tick per command, deterministic and as fast as the client "
              "(tests); wall: a tick every millisecond of wall time, like the robot.")
@click.option("--task", "task_file", type=click.Path(dir_okay=False, exists=True),
              help="Place the arms (and the scene's objects) as this task does; its arms in order "
              "get the addresses.")
@click.option("--address", "addresses", multiple=True, metavar="ADDR",
              help="Address of each arm in order (default 127.0.0.1, 127.0.0.2, ...). libfranka "
              "always uses port 1337, so every arm needs its own address.")
@click.option("--allow-remote", is_flag=True,
              help="Allow addresses that are not loopback (the emulator then serves the network).")
@click.option("--fault", "faults", multiple=True, metavar="SPEC",
              help="Inject a fault (tests): silent@SECONDS, drop-tcp@SECONDS (after the first "
              "motion starts), ignore:COMMAND, torque-limit:FRACTION.")
@click.option("--model-error", type=click.FloatRange(0.0, 0.5), default=0.0, show_default=True,
              help="Joint friction and torque noise of the simulated joints (as fondue run's).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --model-error.")
@click.option("--lockstep-timeout", type=click.FloatRange(0.001, 10.0), default=0.5, show_default=True,
              help="lockstep: wall seconds to wait for a command before the tick counts it lost.")
@click.option("--quiet", is_flag=True, help="Print only the ready line and errors.")
@click.option("--robot-model", type=click.Choice(["panda", "fr3"]), default=None,
              help="Which robot every arm is: its joint limits (in the URDF it serves and in its "
              "checks). Default: each arm's robot: in --task, else panda.")
def fci_sim(arms: int | None, clock: str, task_file: str | None, addresses: tuple[str, ...],
            allow_remote: bool, faults: tuple[str, ...], model_error: float, seed: int,
            lockstep_timeout: float, quiet: bool, robot_model: str | None) -> None:
    """Emulate Franka Pandas for the real libfranka client (FCI, libfranka 0.21).

    Prints one line per arm with its address, then "ready"; runs until Ctrl-C or SIGTERM.
    """
    # lazy, like this module (cli.LazyGroup): PyBullet and Pinocchio, ~0.5 s
    from fondue_cli.backends.fci import protocol as P
    from fondue_cli.backends.fci.bridge import World, default_layout
    from fondue_cli.backends.fci.server import Fault, FCIServer, is_loopback
    from fondue_cli.backends.sim import ArmSpec

    parsed = [Fault.parse(f) for f in faults]
    objects = ()
    names: list[str] = []
    if task_file:
        from fondue_cli.task.load import load_task

        task = load_task(task_file, check_reach=False)
        if arms is not None and arms != len(task.arms):
            raise FondueError(f"--arms {arms}: the task {task_file} has {len(task.arms)} arms",
                              exit_code=2)
        specs = [ArmSpec(n, a.base_position, a.base_orientation, robot=robot_model or a.robot)
                 for n, a in task.arms.items()]
        names = list(task.arms)
        objects = tuple(task.objects.values())
    else:
        specs = [dataclasses.replace(s, robot=robot_model or "panda") for s in default_layout(arms or 1)]
    n = len(specs)
    if addresses and len(addresses) != n:
        raise FondueError(f"--address given {len(addresses)} times for {n} arm(s): give one per arm",
                          exit_code=2)
    addrs = list(addresses) or [f"127.0.0.{i + 1}" for i in range(n)]
    for a in addrs:
        if not is_loopback(a) and not allow_remote:
            raise FondueError(f"--address {a} is not a loopback address: the emulator serves "
                              "loopback only unless --allow-remote is given", exit_code=2)
    if len(set(addrs)) != n:
        raise FondueError("every arm needs its own address (libfranka always connects to port 1337)",
                          exit_code=2)
    scale = min([float(f.arg) for f in parsed if f.kind == "torque-limit"] or [1.0])

    def log(line: str) -> None:
        if not quiet:
            click.echo(f"fci-sim: {line}", err=True)

    world = World(specs, objects, torque_limit_scale=scale, model_error=model_error, seed=seed)
    try:
        server = FCIServer(world, addrs, clock=clock, faults=parsed,
                           lockstep_timeout=lockstep_timeout, log=log)
    except BaseException:
        world.close()
        raise
    out = []
    for i, (spec, a) in enumerate(zip(specs, addrs)):
        x, y, z = (float(v) for v in spec.base_position)
        label = f" (task arm '{names[i]}')" if names else ""
        out.append(f"arm {i + 1}: {a}:{P.COMMAND_PORT}{label}, base at ({x:.2f}, {y:.2f}, {z:.2f}) m")
    robots = " ".join(f"--robot {names[i] if names else 'ARM'}={a}" for i, a in enumerate(addrs))
    if not quiet:
        click.echo(f"fci-sim: {n} emulated Panda{'s' if n > 1 else ''}, FCI protocol v{P.VERSION} "
                   f"(libfranka {P.LIBFRANKA_VERSION}), {clock} clock"
                   + (f", faults: {', '.join(faults)}" if faults else ""))
        for line in out:
            click.echo(f"  {line}")
        click.echo(f"  connect with: fondue run TASK --backend franka {robots}")
    click.echo("fci-sim: ready", err=False)
    sys.stdout.flush()

    def _signal(signum, frame):
        raise _Stop()

    old = {s: signal.signal(s, _signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        server.serve()
    except _Stop:
        pass
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        st = server.stats()
        server.close()
        world.close()
        lost = ", ".join(f"arm {i + 1}: {a['commands']} commands, {a['lost']} lost"
                         for i, a in enumerate(st["arms"]))
        log(f"stopped after {st['ticks']} ticks ({lost})"
            + (f"; the emulator fell behind the wall clock {st['overruns']} times"
               if st["overruns"] and clock == "wall" else ""))
