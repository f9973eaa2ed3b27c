"""Collision checking speed: URDF meshes against the capsule model, per configuration and batched.

    python benchmarks/collision.py            # about a minute on 2 cores

One run prints one table. The trajectory: tasks/two-arms-meet.yaml stretched to 5 s (the two
hands meet 30 cm apart at mid motion), planned by `fondue plan`'s planner and turned into
joint paths by damped least squares at every 1 ms sample (5,001 samples per arm), near
three objects (a vase: cylinder, a ball: sphere, a crate: box, each 3-6 cm from a hand at
its closest) on the simulator's table. Every pair the capsule model checks is checked by
each method:

* URDF meshes: Pinocchio's ``buildGeomFromUrdf`` collision geometry of both arms (BVH meshes,
  the fingers' boxes) with the objects and the table as coal primitives,
  ``pin.computeDistances`` per configuration;
* capsules, one Pinocchio model of both arms: :meth:`CollisionModel.distances`;
* capsules, a GeometryModel per arm and coal from Python for the pairs across the arms (the
  other way to build a model of several arms);
* capsules, :meth:`CollisionModel.sweep` over the whole trajectory at once, exact below a
  threshold (5 cm, 10 cm, and everywhere).

Per-configuration methods are timed on every 25th sample (201 configurations) and scaled to
5,001; the sweeps on all samples (median of 5). Ratios are against the meshes, in this run.
Target (issue 12): the check of a 5 s two-arm plan at every 1 ms sample < 0.3 s.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import coal
import numpy as np
import pinocchio as pin

import fondue_cli  # noqa: F401  (first: its one BLAS thread before numpy loads)
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.plan import plan_task
from fondue_cli.robot import panda
from fondue_cli.robot.collision import CollisionModel
from fondue_cli.robot.collision_scene import Obstacle
from fondue_cli.robot.model import PandaModel
from fondue_cli.task.load import load_task_text

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
OBJECTS = [
    Obstacle("vase", np.array([0.42, 0.0, 0.18]), IDENTITY, {"type": "cylinder", "radius": 0.04, "height": 0.36}),
    Obstacle("ball", np.array([0.50, 0.62, 0.20]), IDENTITY, {"type": "sphere", "radius": 0.05}),
    Obstacle("crate", np.array([0.52, -0.62, 0.125]), IDENTITY, {"type": "box", "size": [0.16, 0.16, 0.25]}),
]
STRIDE = 25  # per-configuration methods: every 25th sample


def trajectory() -> tuple[dict[str, PandaModel], dict[str, np.ndarray]]:
    """The arms and their joint paths (5001, 7) along the planned hand paths."""
    text = (ROOT / "tasks" / "two-arms-meet.yaml").read_text().replace("duration: 4.0", "duration: 5.0")
    task = load_task_text(text, "two-arms-meet-5s.yaml")
    plan = plan_task(task)
    arms, qs = {}, {}
    for name, arm in task.arms.items():
        model = PandaModel(base=(arm.base_position, quat.to_matrix(arm.base_orientation)))
        samples = plan.arms[name].samples
        q = np.array(panda.READY_Q, float)
        out = np.empty((len(samples.t), 7))
        for i in range(len(samples.t)):
            p_d, R_d = samples.position[i], quat.to_matrix(samples.orientation[i])
            for _ in range(3):  # damped least squares onto the planned pose
                p, R = model.tool_pose(q)
                e = np.r_[p_d - p, pin.log3(R_d @ R.T)]
                if np.abs(e).max() < 1e-10:
                    break
                J = model.tool_jacobian(q)
                q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
            out[i] = q
        arms[name], qs[name] = model, out
    return arms, qs


def mesh_model(cm: CollisionModel):
    """The URDF's collision geometry of every arm on cm's combined model, the objects and the
    table as cm has them, and the same body pairs."""
    gm = pin.GeometryModel()
    owner: dict[str, list[int]] = {}
    for arm in cm.arms:
        m = cm.arm_models[arm].model
        # package://example-robot-data/... resolves under share/, two levels above the description
        share = str(panda.description_dir().parents[2])
        urdf = pin.buildGeomFromUrdf(m, str(panda.urdf_path()), pin.COLLISION, package_dirs=[share])
        ids = cm._joint_ids[arm]
        for g in urdf.geometryObjects:
            link = g.name.rsplit("_", 1)[0]
            joint = 0 if g.parentJoint == 0 else ids[g.parentJoint - 1]
            k = gm.addGeometryObject(pin.GeometryObject(f"{arm}/{g.name}", joint, g.placement, g.geometry))
            owner.setdefault(f"arm '{arm}' {link}", []).append(k)
    for n, piece in enumerate(cm._pieces):
        body = cm.bodies[piece.body]
        if body.startswith("arm "):
            continue
        joint = cm._anchor_joint[piece.anchor]
        k = gm.addGeometryObject(pin.GeometryObject(f"{body} #{n}", joint, pin.SE3(piece.R, piece.p), piece.geometry))
        owner.setdefault(body, []).append(k)
    groups = []
    for pair in cm.pairs:
        start = len(gm.collisionPairs)
        for u in owner[pair.a]:
            for v in owner[pair.b]:
                gm.addCollisionPair(pin.CollisionPair(u, v))
        groups.append(start)
    return gm, pin.GeometryData(gm), np.array(groups)


def per_config(fn, configs) -> tuple[float, list[np.ndarray]]:
    out = []
    t0 = time.perf_counter()
    for q in configs:
        out.append(fn(q))
    return (time.perf_counter() - t0) / len(configs), out


def main() -> None:
    arms, qs = trajectory()
    N = len(next(iter(qs.values())))
    t0 = time.perf_counter()
    cm = CollisionModel(arms, OBJECTS, table=0.0)
    build = time.perf_counter() - t0
    stacked = np.hstack([qs[a] for a in cm.arms])
    configs = stacked[::STRIDE]

    gm, gd, starts = mesh_model(cm)
    data = cm._model.createData()

    def mesh_distances(q):
        pin.computeDistances(cm._model, data, gm, gd, q)
        d = np.array([r.min_distance for r in gd.distanceResults])
        return np.minimum.reduceat(d, starts)

    t_mesh, d_mesh = per_config(mesh_distances, configs)
    # what a mesh pair costs: mesh-mesh against mesh-primitive, at mid motion
    kinds = {k: type(g.geometry).__name__.startswith("BVH") for k, g in enumerate(gm.geometryObjects)}
    classes = {"mesh-mesh": [], "mesh-primitive": []}
    for k, cp in enumerate(gm.collisionPairs):
        if kinds[cp.first] or kinds[cp.second]:
            classes["mesh-mesh" if kinds[cp.first] and kinds[cp.second] else "mesh-primitive"].append(k)
    per_pair = {}
    for name, ks in classes.items():
        for k in range(len(gm.collisionPairs)):
            gd.deactivateCollisionPair(k)
        for k in ks:
            gd.activateCollisionPair(k)
        t0 = time.perf_counter()
        for _ in range(10):
            pin.computeDistances(cm._model, data, gm, gd, stacked[N // 2])
        per_pair[name] = ((time.perf_counter() - t0) / 10 / len(ks), len(ks))
    for k in range(len(gm.collisionPairs)):
        gd.activateCollisionPair(k)
    t_caps, d_caps = per_config(cm.distances, configs)

    # a GeometryModel per arm (with the objects and the table), coal from Python across arms
    singles = {a: CollisionModel({a: arms[a]}, OBJECTS, table=0.0) for a in cm.arms}
    cross = [(k, u, v) for k, (i, j) in enumerate(cm._pair_bodies)
             for u, v in cm._shape_pairs[cm._starts[k]:cm._starts[k] + 1]
             if cm._bodies[i].kind == cm._bodies[j].kind == "link" and cm._bodies[i].arm != cm._bodies[j].arm]
    request, result = coal.DistanceRequest(), coal.DistanceResult()

    def split_distances(q):
        out = [singles[a].distances(q[7 * k:7 * k + 7]) for k, a in enumerate(cm.arms)]
        pin.updateGeometryPlacements(cm._model, cm._data, cm._gmodel, cm._gdata, q)
        oMg = cm._gdata.oMg
        for _k, u, v in cross:
            result.clear()
            out.append(coal.distance(cm._pieces[u].geometry, coal.Transform3s(oMg[u]),
                                     cm._pieces[v].geometry, coal.Transform3s(oMg[v]), request, result))
        return out

    t_split, _ = per_config(split_distances, configs)

    sweeps = {}
    for label, threshold in (("5 cm", 0.05), ("10 cm", 0.10), ("everywhere", math.inf)):
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            sw = cm.sweep(qs, threshold=threshold)
            times.append(time.perf_counter() - t0)
        sweeps[label] = (statistics.median(times), sw)

    D_mesh, D_caps = np.array(d_mesh), np.array(d_caps)
    exact = sweeps["everywhere"][1].distances[::STRIDE]
    print(f"collision check of a 5 s two-arm plan at every 1 ms sample: {N} samples, "
          f"{len(cm.pairs)} pairs ({len(cm._shape_pairs)} capsule shape pairs, "
          f"{len(gm.collisionPairs)} with meshes), model built in {build * 1e3:.0f} ms")
    print(f"{'method':<58} {'per sample (µs)':>16} {'5001 samples (s)':>17} {'vs meshes':>10}")
    rows = [("URDF meshes, pin.computeDistances", t_mesh, True),
            ("capsules, one Pinocchio model of both arms", t_caps, True),
            ("capsules, a model per arm + coal across the arms", t_split, True)]
    rows += [(f"capsules, sweep, exact below {label}" if label != "everywhere" else "capsules, sweep, exact everywhere",
              t / N, False) for label, (t, _) in sweeps.items()]
    for label, t, scaled in rows:
        total = t * N
        print(f"{label:<58} {t * 1e6:>16.1f} {total:>14.3f}{' *' if scaled else '  '} {t_mesh / t:>9.0f}x")
    print("  * measured on every 25th sample and scaled to 5001")
    print("  meshes: " + ", ".join(f"{n} {name} pairs {t * 1e6:.0f} µs each" for name, (t, n) in per_pair.items())
          + " (at mid motion)")
    for label, (t, sw) in sweeps.items():
        print(f"sweep exact below {label}: {t:.3f} s, minimum {sw.minimum * 1e3:.1f} mm at sample {sw.sample} "
              f"({sw.pair}); exact shape pairs {sw.exact} of {sw.shape_pairs}")
    t5 = sweeps["5 cm"][0]
    print(f"target: the sweep (exact below 5 cm) < 0.3 s: {t5:.3f} s, "
          f"{'met' if t5 < 0.3 else 'MISSED'}")
    gap = D_mesh - D_caps
    print(f"capsules against meshes on the {len(configs)} configurations: capsule distance <= mesh "
          f"distance in {np.mean(gap >= -1e-9) * 100:.1f} % of {gap.size} pair samples "
          f"(meshes report 0 when they overlap); median gap {np.median(gap) * 1e3:.1f} mm; "
          f"sweep = per-configuration distances to {np.abs(exact - D_caps).max():.1e} m")


if __name__ == "__main__":
    main()
