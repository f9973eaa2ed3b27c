"""Many rollouts at once: as Ray tasks on a local or remote Ray cluster, or one after another.

:func:`run_ray` submits one Ray task per seed (``num_cpus=1``: as many rollouts at once as
the cluster has cores) and hands each result to ``on_row`` as soon as it is there
(``ray.wait``), in the order they finish. Ray is imported here and only here, when a sweep
starts (``import ray`` takes about 1-2 s, starting a local instance 15-20 s on a loaded
2-core machine: no other command pays for it).

* **Where**: ``address`` None starts a local Ray instance in this process (``address="local"``:
  never an instance someone else started), with ``workers`` CPUs (default: all cores); an
  address (``--ray``, or ``RAY_ADDRESS``) connects to a running cluster, whose nodes must
  have the same fondue installed (a rollout replays only with the same code).
* **A worker that dies** (its process killed, its node lost) loses no rollout: Ray runs the
  task again, up to :data:`MAX_RETRIES` times; a rollout that still fails so is reported as
  ``lost`` (and run again when the sweep is resumed). Exceptions inside a rollout are not
  retried (a rollout catches them and reports ``error``: retrying a bug does not fix it).
* **Interrupted** (Ctrl-C): the rollouts already finished are in the report; the pending
  tasks end with the driver.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fondue_cli.errors import FondueError
from fondue_cli.sweep.rollout import rollout
from fondue_cli.task.perturbations import Distribution
from fondue_cli.task.recipe import Recipe

MAX_RETRIES = 3  # Ray's retries of a rollout whose worker died
OBJECT_STORE_BYTES = 256 * 1024 * 1024  # of a local instance (a recipe is ~130 kB)

OnRow = Callable[[dict[str, Any]], None]


def run_serial(recipe: Recipe, space: dict[str, Distribution], seeds: list[int], fidelity: str,
               controller: str | None, on_row: OnRow, hidden: bool = False) -> dict[str, Any]:
    """The rollouts one after another in this process."""
    for seed in seeds:
        on_row(rollout(recipe, space, seed, fidelity, controller, hidden=hidden).row)
    return {"mode": "serial", "address": None, "max_retries": 0, "nodes": 1, "cpus": 1}


def _remote_rollout(recipe: Recipe, space: dict[str, Distribution], seed: int, fidelity: str,
                    controller: str | None, hidden: bool = False) -> dict[str, Any]:
    """What a Ray worker runs: one rollout's row, with the Ray node that ran it."""
    import ray

    row = rollout(recipe, space, seed, fidelity, controller, hidden=hidden).row
    row["node"] = ray.get_runtime_context().get_node_id()
    return row


def _lost(seed: int, err: BaseException) -> dict[str, Any]:
    return {"seed": seed, "outcome": "lost", "ok": False, "unreachable": False, "reachable": False,
            "step": None, "path": None,
            "reason": f"the rollout's worker died {MAX_RETRIES + 1} times ({type(err).__name__}); "
                      "--resume the sweep to run it again", "values": {}, "wall_s": 0.0, "sim_s": None,
            "layout_attempts": 0, "worker": None}


def start_ray(address: str | None, workers: int | None) -> Any:
    """Connect to ``address``, or start a local Ray instance with ``workers`` CPUs."""
    import ray

    if address:
        try:
            return ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, ValueError) as err:
            raise FondueError(f"--ray {address}: cannot connect to a Ray cluster there ({err})",
                              exit_code=1) from None
    # local workers import the fondue_cli this process runs (not another copy on sys.path)
    root = str(Path(__file__).resolve().parents[2])
    paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if root not in paths:
        os.environ["PYTHONPATH"] = os.pathsep.join([root, *paths])
    return ray.init(address="local", num_cpus=workers or os.cpu_count(), object_store_memory=OBJECT_STORE_BYTES,
                    include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)


def run_ray(recipe: Recipe, space: dict[str, Distribution], seeds: list[int], fidelity: str,
            controller: str | None, on_row: OnRow, address: str | None = None,
            workers: int | None = None, warm_up: bool = False, hidden: bool = False) -> dict[str, Any]:
    """The rollouts as Ray tasks, each row to ``on_row`` as it finishes; Ray is shut down after.

    ``warm_up`` (benchmarks/sweep.py): first one throwaway rollout per core of the cluster, so
    that every worker has imported fondue and built its first world and models before the
    rollouts are timed (``warm_s`` in the result: its wall time)."""
    import ray
    from ray.exceptions import RayTaskError

    t0 = time.perf_counter()
    start_ray(address, workers)
    started = time.perf_counter() - t0
    try:
        resources = ray.cluster_resources()
        info: dict[str, Any] = {"mode": "ray", "address": address or "local", "max_retries": MAX_RETRIES,
                "nodes": sum(1 for n in ray.nodes() if n.get("Alive")), "cpus": int(resources.get("CPU", 0)),
                "start_s": started}
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_remote_rollout)
        recipe_ref = ray.put(recipe)
        if warm_up:
            w0 = time.perf_counter()
            ray.get([task.remote(recipe_ref, space, seeds[0], fidelity, controller, hidden)
                     for _ in range(max(1, info["cpus"]))])
            info["warm_s"] = time.perf_counter() - w0
        pending = {task.remote(recipe_ref, space, seed, fidelity, controller, hidden): seed for seed in seeds}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                seed = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except RayTaskError as err:  # the rollout raised what it does not catch
                    cause = err.cause if getattr(err, "cause", None) is not None else err
                    raise cause from None
                except ray.exceptions.RayError as err:  # the worker died more than MAX_RETRIES times
                    row = _lost(seed, err)
                on_row(row)
        return info
    finally:
        ray.shutdown()
