"""A realistic run without a simulator, for the log's tests and benchmark.

From a real plan: each arm's joints follow the plan by resolved-rate inverse kinematics
(q̇ = J⁺ [v + k e_p; ω + k e_R], integrated at the control rate from the joints reaching the
plan's start); the "measured" tool pose is the forward kinematics of those joints, the
torques are gravity plus M q̈ of the model, so every channel holds the numbers a run has.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs.background import BackgroundLogWriter
from fondue_cli.logs.samples import ArmSamples, SampleChunk
from fondue_cli.logs.writer import RunLogWriter
from fondue_cli.planning.plan import plan_task
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel
from fondue_cli.task.load import load_task
from fondue_cli.tracking.joint_path import start_configuration

GAIN = 20.0  # 1/s, the IK's feedback on the pose error


@dataclass
class SyntheticRun:
    """Per-sample arrays of every arm over the plan (n = the plan's samples)."""

    t: np.ndarray
    arms: dict[str, ArmSamples]

    def __len__(self) -> int:
        return len(self.t)

    def chunk(self, start: int, stop: int, t_offset: float = 0.0) -> SampleChunk:
        """Samples [start, stop) as a chunk, times shifted by ``t_offset`` s."""
        sl = slice(start, stop)
        arms = {name: ArmSamples(a.q[sl], a.dq[sl], a.tau[sl], a.position[sl], a.orientation[sl],
                                 a.target_position[sl], a.target_orientation[sl], _part(a.position_error, sl),
                                 _part(a.orientation_error, sl), _part(a.control_us, sl), None)
                for name, a in self.arms.items()}
        return SampleChunk(self.t[sl] + t_offset, arms)


def _part(x: np.ndarray | None, sl: slice) -> np.ndarray | None:
    return None if x is None else x[sl]


def synthetic_run(plan) -> SyntheticRun:
    """Track ``plan`` kinematically (see the module docstring); a few tenths of a second per arm."""
    arms = {}
    t = None
    rng = np.random.default_rng(0)
    for name, ap in plan.arms.items():
        arm = plan.task.arms[name]
        model = PandaModel(base=(arm.base_position, quat.to_matrix(arm.base_orientation)), robot=arm.robot)
        s = ap.samples
        t = s.t
        n = len(t)
        dt = float(t[1] - t[0]) if n > 1 else plan.task.dt
        R_ref = quat.to_matrix(s.orientation)
        q, _, _ = start_configuration(model, s.position[0], R_ref[0], np.array(panda.READY_Q))
        Q = np.zeros((n, 7))
        P = np.zeros((n, 3))
        O = np.zeros((n, 4))  # noqa: E741 - orientations, beside Q and P
        for k in range(n):
            p, R = model.tool_pose(q)
            Q[k], P[k], O[k] = q, p, quat.from_matrix(R)
            e_p = s.position[k] - p
            e_R = quat.to_rotvec(quat.multiply(s.orientation[k], quat.conjugate(O[k])))
            J = model.tool_jacobian(q)
            v = np.concatenate([s.velocity[k] + GAIN * e_p, s.angular_velocity[k] + GAIN * e_R])
            q = q + dt * np.linalg.lstsq(J, v, rcond=None)[0]
        dQ = np.gradient(Q, dt, axis=0)
        ddQ = np.gradient(dQ, dt, axis=0)
        tau = np.zeros((n, 7))
        for k in range(0, n):
            model.update(Q[k], dQ[k])
            tau[k] = model.mass_matrix() @ ddQ[k] + model.nonlinear_effects()
        O = quat.make_continuous(O)  # noqa: E741
        pe = np.linalg.norm(s.position - P, axis=1)
        oe = np.asarray(quat.angle_between(s.orientation, O))
        control_us = 40.0 + 5.0 * rng.standard_normal(n).clip(-3, 3)
        arms[name] = ArmSamples(Q, dQ, tau, P, O, s.position.copy(), s.orientation.copy(), pe, oe,  # type: ignore[arg-type]
                                control_us)  # (np.gradient of one axis is one array; numpy's stubs say a tuple)
    return SyntheticRun(np.asarray(t, float), arms)


def main(argv: list[str] | None = None) -> int:
    """``python -m fondue_cli.run.synthetic LOG``: log the run of two-arms-meet again and again.

    For the crash tests and the benchmark: ``--pace F`` feeds samples at F times real time
    (0 = as fast as possible), ``--repeat N`` runs the plan N times back to back,
    ``--background`` writes in a writer process. Prints ``writer PID`` (background) and
    ``fed N`` (samples handed to the writer so far) after every chunk, flushed.
    """
    ap = argparse.ArgumentParser(prog="python -m fondue_cli.run.synthetic")
    ap.add_argument("log")
    ap.add_argument("--task", default=str(Path(__file__).resolve().parents[1] / "examples" / "two-arms-meet.yaml"))
    ap.add_argument("--pace", type=float, default=0.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--every", type=int, default=100)
    ap.add_argument("--background", action="store_true")
    args = ap.parse_args(argv)
    task = load_task(args.task)
    plan = plan_task(task)
    run = synthetic_run(plan)
    if args.background:
        w = BackgroundLogWriter(args.log, task, plan, info={"backend": "synthetic"})
        print(f"writer {w.pid}", flush=True)
    else:
        w = RunLogWriter(args.log, task, plan, info={"backend": "synthetic"})
    n = len(run)
    period = float(run.t[-1]) + plan.task.dt
    fed = 0
    t_wall = time.perf_counter()
    for r in range(args.repeat):
        w.step_started(r * period, f"motion{r}")
        for i in range(0, n, args.every):
            chunk = run.chunk(i, min(i + args.every, n), r * period)
            if args.pace > 0:
                ahead = (chunk.t[0] / args.pace) - (time.perf_counter() - t_wall)
                if ahead > 0:
                    time.sleep(ahead)
            w.write_samples(chunk)
            fed += len(chunk)
            print(f"fed {fed} sent {getattr(w, 'sent_samples', fed)}", flush=True)
        w.step_finished(r * period + float(run.t[-1]), f"motion{r}", True)
    print(f"closed {w.close()}", flush=True)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
