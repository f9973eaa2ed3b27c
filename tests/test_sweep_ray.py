"""The sweep on a Ray cluster: two nodes on the loopback, one killed mid-sweep, every rollout
accounted for; and Ray imported by the sweep only.

The cluster is Ray's own local-cluster API (``ray.cluster_utils.Cluster``: a head node and a
worker node, one core each), started by the test and shut down by its finalizer (which kills
exactly the processes it started); the sweep is the `fondue sweep` command in its own process,
given the cluster's address. Everything is on the loopback: Ray turns 127.0.0.1 in an address
into the machine's address unless ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (despite its name, the
switch of Ray's single-machine mode, in which every node and driver uses 127.0.0.1)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from sweep_recipes import ROOT, short_recipe

N = 6


@pytest.fixture(scope="module")
def cluster():
    with pytest.MonkeyPatch.context() as mp:
        # the nodes' workers import this checkout's fondue_cli (and inherit its one BLAS thread)
        mp.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        mp.delenv("RAY_ADDRESS", raising=False)
        mp.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # the loopback only (see the module docstring)
        from ray._private import ray_constants
        from ray.cluster_utils import Cluster

        mp.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)  # if Ray was imported before
        small = {"num_cpus": 1, "object_store_memory": 80 * 1024 * 1024}
        c = Cluster(initialize_head=True, head_node_args={**small, "include_dashboard": False},
                    enable_token_auth=False)
        try:
            worker = c.add_node(**small)
            c.wait_for_nodes()
            assert c.address.startswith("127.0.0.1:")
            yield c, worker, dict(os.environ)
        finally:
            c.shutdown()


def _rows(path) -> list[dict]:
    try:
        return json.loads(path.read_text())["rollouts"]
    except (OSError, ValueError, KeyError):
        return []


def test_a_node_killed_mid_sweep_loses_no_rollout(cluster, tmp_path):
    c, worker, env = cluster
    short_recipe(tmp_path)
    report = tmp_path / "sweep.json"
    proc = subprocess.Popen([sys.executable, "-m", "fondue_cli", "sweep", str(tmp_path / "short.yaml"),
                             "--perturb", str(N), "--fidelity", "kinematic", "--ray", c.address,
                             "--report", str(report)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 600
        killed_at: list[dict] = []
        while proc.poll() is None and time.monotonic() < deadline:
            rows = _rows(report)
            if any(r.get("node") == worker.node_id for r in rows) and len(rows) <= N - 2:
                c.remove_node(worker, allow_graceful=False)  # mid-sweep: its next rollout is running
                killed_at = rows
                break
            time.sleep(0.1)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert killed_at, f"the worker node ran no rollout while others were left: {out}"
    final = json.loads(report.read_text())
    assert final["complete"] and final["done"] == N and final["lost"] == 0
    assert sorted(r["seed"] for r in final["rollouts"]) == list(range(N))  # each exactly once
    # every rollout ran to its verdict (at the wide default ranges a draw may fail or be out of
    # reach: the recipe's business); none raised, none was lost with the node
    assert all(r["outcome"] in ("ok", "failed", "unreachable") for r in final["rollouts"]), final["rollouts"]
    assert all(r["fidelity"] == "kinematic" for r in final["rollouts"])
    head = c.head_node.node_id
    before = {r["seed"] for r in killed_at}
    assert all(r["node"] == head for r in final["rollouts"] if r["seed"] not in before)  # the rest: on the head
    assert {r["node"] for r in killed_at} >= {worker.node_id}
    session = final["session"]
    assert session["mode"] == "ray" and session["nodes"] == 2 and session["cpus"] == 2
    assert session["max_retries"] == 3 and session["address"] == c.address


def test_ray_is_imported_by_the_sweep_only():
    code = """
import sys
from fondue_cli.cli import main
for argv in (["validate", "tasks/fondue.yaml"], ["plan", "tasks/reach.yaml", "-o", "/dev/null"]):
    try:
        main(argv)
    except SystemExit as e:
        assert e.code == 0, (argv, e.code)
import fondue_cli.commands.sweep, fondue_cli.sweep.dispatch, fondue_cli.commands.run
print(sorted(m for m in sys.modules if m.split('.')[0] in ('ray', 'rich')))
"""
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"
