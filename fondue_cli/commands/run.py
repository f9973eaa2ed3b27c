"""`fondue run TASK --backend sim|franka`: plan, move to the start, track, report."""

from __future__ import annotations

import click

from fondue_cli.commands.run_recipe import run_recipe
from fondue_cli.errors import FondueError
from fondue_cli.sweep import FIDELITIES
from fondue_cli.task.model import CONTROLLERS


@click.command("run")
@click.argument("task_file", metavar="TASK", type=click.Path(dir_okay=False))
@click.option("--backend", type=click.Choice(["sim", "franka"]), default="sim", show_default=True,
              help="Where the arms are: sim = PyBullet; franka = real Pandas (or `fondue fci-sim`) "
              "through pylibfranka, addressed with --robot.")
@click.option("--controller", type=click.Choice(CONTROLLERS), default=None,
              help="Tracker (default: the task's tracking.controller): ik joint velocities, "
              "osc operational-space torques, mpc LQT/MPC torques.")
@click.option("--gui", is_flag=True, help="Open a PyBullet window (needs a display; real time).")
@click.option("--model-error", type=click.FloatRange(0.0, 0.5), default=0.0, show_default=True,
              help="Controller masses and inertias off by this fraction, plus joint friction and "
              "torque noise in the simulator (0.1 = 10 %).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --model-error.")
@click.option("--log", "log_file", type=click.Path(dir_okay=False),
              help="Write the run's MCAP log (open it with `fondue log view`); a name ending in "
              ".npz writes the raw samples as NumPy arrays instead.")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False),
              help="Draw the run (paths, tracking errors, torques) into a PNG.")
@click.option("--report", "report_file", type=click.Path(dir_okay=False),
              help="Write the run report (JSON, see docs/run-report.md).")
@click.option("--no-cameras", "no_cameras", is_flag=True,
              help="Render none of the task's or the scene's cameras (docs/run-report.md, Cameras).")
@click.option("--from-step", type=int, default=0, show_default=True,
              help="Recipes: start at this step (with --resume, from a failed run's saved state).")
@click.option("--resume", type=click.Path(dir_okay=False, exists=True),
              help="Recipes: the state a failed run saved (RECIPE.resume.json).")
@click.option("--thermometer", default="model", show_default=True, metavar="model|firmware|PORT",
              help="Recipes: read the pot's temperature from the heat model, through the real "
              "firmware on a simulated Nano fed by the heat model (firmware), or from a probe on "
              "a serial port.")
@click.option("--perturb-seed", type=click.IntRange(0), default=None,
              help="Recipes: replay rollout S of `fondue sweep` exactly (its perturbed kitchen).")
@click.option("--fidelity", type=click.Choice(FIDELITIES), default="physics", show_default=True,
              help="With --perturb-seed: the sweep's fidelity.")
@click.option("--vary", multiple=True, metavar="NAME=DISTRIBUTION", help="With --perturb-seed: the sweep's --vary.")
@click.option("--hidden", is_flag=True, help="With --perturb-seed: the sweep's --hidden (the recipe is not "
              "told the perturbed kitchen; its `locate` steps find it).")
@click.option("--robot", "robots", multiple=True, metavar="NAME=ADDRESS",
              help="franka: the FCI address of the task's arm NAME (repeat for each arm).")
@click.option("--realtime", type=click.Choice(["auto", "enforce", "ignore"]), default="auto",
              show_default=True, help="franka: libfranka's real-time scheduling; auto enforces it "
              "for robots on the network and ignores it for loopback addresses (the emulator).")
@click.option("--recover", is_flag=True,
              help="franka: run the robot's automatic error recovery after a reflex (and before "
              "starting, if an arm is found in reflex).")
def run(task_file: str, backend: str, controller: str | None, gui: bool, model_error: float,
        seed: int, log_file: str | None, plot_file: str | None, report_file: str | None,
        from_step: int, resume: str | None, thermometer: str = "model",
        perturb_seed: int | None = None, fidelity: str = "physics", vary: tuple[str, ...] = (),
        robots: tuple[str, ...] = (), realtime: str = "auto", recover: bool = False,
        no_cameras: bool = False, hidden: bool = False) -> None:
    """Plan TASK and track it on simulated Pandas; print the tracking figures.

    With --backend franka, on real Pandas (or `fondue fci-sim`) through pylibfranka at 1 kHz:
    give each arm's address with --robot NAME=ADDRESS (docs/franka.md).

    TASK may be a recipe (tasks/fondue.yaml): its steps run one after the other, waits
    fast-forward the simulated clock, and the report lists every step.

    Exit code 4 when the run was stopped (a limit, the tracking-error bound, NaN, a
    collision); the reason is printed and the arms are held still.
    """
    # lazy, like this module (cli.LazyGroup): numpy, SciPy, Pinocchio, ~0.7 s
    from fondue_cli.task.recipe import is_recipe

    if backend == "franka":  # real Pandas (or the FCI emulator) through pylibfranka
        if is_recipe(task_file):
            raise FondueError(f"{task_file}: recipes run in the simulated kitchen only (--backend sim); "
                              "run their motions as tasks on the robots", exit_code=2)
        if gui:
            raise FondueError("--gui is the simulator's window; it has no meaning with --backend franka",
                              exit_code=2)
        if perturb_seed is not None or vary or fidelity != "physics" or hidden:
            raise FondueError("--perturb-seed, --fidelity, --vary and --hidden replay a rollout of `fondue sweep` "
                              "in the simulated kitchen (--backend sim)", exit_code=2)
    else:
        if robots or recover or realtime != "auto":
            raise FondueError("--robot, --realtime and --recover are options of --backend franka", exit_code=2)
        if perturb_seed is not None and is_recipe(task_file):  # one rollout of a sweep, replayed
            from fondue_cli.commands.sweep import replay

            return replay(task_file, perturb_seed, fidelity=fidelity, vary=vary, controller=controller,
                          log_file=log_file, plot_file=plot_file, report_file=report_file, hidden=hidden)
        if perturb_seed is not None or vary or fidelity != "physics" or hidden:
            raise FondueError("--perturb-seed, --fidelity, --vary and --hidden replay a rollout of `fondue sweep` "
                              "on a recipe", exit_code=2)
        if is_recipe(task_file):  # a recipe: its state machine in the simulated kitchen
            return run_recipe(task_file, controller=controller, gui=gui, model_error=model_error, seed=seed,
                              log_file=log_file, plot_file=plot_file, report_file=report_file,
                              from_step=from_step, resume=resume, thermometer=thermometer,
                              cameras=not no_cameras)
    # lazy: the run loop, trackers and PyBullet, ~0.3 s, not needed for a recipe
    from fondue_cli.run.session import run_file

    run_file(task_file, backend=backend, controller=controller, model_error=model_error, seed=seed,
             log_file=log_file, plot_file=plot_file, report_file=report_file, gui=gui, robots=robots,
             realtime=realtime, recover=recover, cameras=not no_cameras, echo=click.echo)
