"""Benchmark of the MCAP log: python benchmarks/log.py [--gb 1.0] [--skip-big]

1. Messages per second the writer writes for a realistic 1 kHz two-arm run (the synthetic
   run of tasks/two-arms-meet.yaml: 10 messages per sample), in this process and through the
   writer process (fed in chunks of 100 samples, timed until the log is closed).
2. The cost per control step of logging: the PyBullet run of two-arms-meet with no log,
   with the writer process (what `fondue run --log` uses) and with the in-process writer;
   median over 3 runs of the tracked motion's wall time per control cycle.
3. `fondue log inspect` on a ~1 GB log, process start included: with --quick (the summary
   alone; target < 0.5 s) and as it runs by default (every byte of the data checked against
   the data section's CRC); the log is written by the real writer into a temporary
   directory, inspected 5 times each (median), deleted.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)

TASK = ROOT / "tasks" / "two-arms-meet.yaml"


def _setup():
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.run.synthetic import synthetic_run
    from fondue_cli.task.load import load_task

    task = load_task(TASK)
    plan = plan_task(task)
    return task, plan, synthetic_run(plan)


def write_rate(tmp: Path, repeat: int = 3) -> None:
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.info import read_info
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, run = _setup()
    n = len(run)
    for name, cls in (("in-process RunLogWriter", RunLogWriter), ("writer process (BackgroundLogWriter)",
                                                                 BackgroundLogWriter)):
        path = tmp / "rate.mcap"
        w = cls(path, task, plan, info={"backend": "synthetic"})
        t0 = time.perf_counter()
        feed = 0.0
        for r in range(repeat):
            for i in range(0, n, 100):
                c0 = time.perf_counter()
                w.write_samples(run.chunk(i, min(i + 100, n), r * 4.001))
                feed += time.perf_counter() - c0
        w.close()
        wall = time.perf_counter() - t0
        info = read_info(path)
        msgs = info.messages
        print(f"  {name}: {msgs} messages ({repeat * n} samples, 2 arms) in {wall:.2f} s = "
              f"{msgs / wall:,.0f} messages/s = {repeat * n / wall / 1000:.1f}x real time; "
              f"{info.size_bytes / 1e6:.1f} MB ({info.size_bytes / (repeat * 4.0) / 1e6:.2f} MB per s of run); "
              f"caller's time per sample {feed / (repeat * n) * 1e6:.1f} µs")
        path.unlink()


def step_cost(tmp: Path, runs: int = 3) -> None:
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.logs.run_sink import McapSink
    from fondue_cli.run.loop import run_task
    from fondue_cli.task.load import load_task

    task = load_task(TASK)
    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    results, in_sink = {}, {}
    for mode in ("off", "writer process", "in-process"):
        per_step, sink_us = [], []
        for _ in range(runs):
            sink = None
            if mode != "off":
                sink = McapSink(tmp / "sim.mcap", task, info={"backend": "sim"}, background=mode == "writer process")
                sink.spent = 0.0
                write = sink.write

                def timed(record, start, stop, write=write, sink=sink):
                    c0 = time.perf_counter()
                    write(record, start, stop)
                    sink.spent += time.perf_counter() - c0
                sink.write = timed
            with SimBackend(specs, dt=task.dt, objects=task.objects.values()) as sim:
                result = run_task(task, sim, sink=sink)
            steps = int(round(result.duration_s / task.dt)) + 1
            per_step.append(result.wall_s / steps * 1e6)
            if sink is not None:
                rows = min(a.n for a in result.record.arms.values())
                sink_us.append(sink.spent / rows * 1e6)
                sink.finish()
        results[mode] = statistics.median(per_step)
        in_sink[mode] = statistics.median(sink_us) if sink_us else 0.0
    off = results["off"]
    for mode, us in results.items():
        extra = "" if mode == "off" else (f" (+{us - off:.1f} µs, {100 * (us - off) / off:+.1f} %; of which "
                                          f"{in_sink[mode]:.1f} µs inside the loop's sink.write calls)")
        print(f"  logging {mode}: {us:.1f} µs per control cycle of both arms{extra}")


def inspect_big(tmp: Path, gb: float) -> None:
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, run = _setup()
    path = tmp / "big.mcap"
    n = len(run)
    t0 = time.perf_counter()
    w = RunLogWriter(path, task, plan, info={"backend": "synthetic"})
    r = 0
    while True:
        for i in range(0, n, 1000):
            w.write_samples(run.chunk(i, min(i + 1000, n), r * 4.001))
        r += 1
        if w.partial.stat().st_size >= gb * 1e9:
            break
    w.close()
    size = path.stat().st_size
    print(f"  wrote {size / 1e9:.2f} GB ({r * 4.0:.0f} s of run) in {time.perf_counter() - t0:.0f} s")
    fondue = [sys.executable, "-m", "fondue_cli"]  # this checkout (run from the repository's root)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import click, fondue_cli.cli"], check=True, cwd=ROOT)
    start = time.perf_counter() - t
    for flags, what, target in ((["--quick"], "--quick (the summary alone)", "; target < 500 ms"),
                                ([], "(every byte checked against its CRC)", "")):
        times = []
        for _ in range(5):
            t = time.perf_counter()
            out = subprocess.run([*fondue, "log", "inspect", *flags, str(path)], capture_output=True,
                                 text=True, cwd=ROOT)
            times.append(time.perf_counter() - t)
            assert out.returncode == 0, out.stderr
        print(f"  fondue log inspect {what} on {size / 1e9:.2f} GB: median "
              f"{statistics.median(times) * 1e3:.0f} ms (min {min(times) * 1e3:.0f}, max "
              f"{max(times) * 1e3:.0f}) including process start (python + fondue's CLI import alone: "
              f"{start * 1e3:.0f} ms){target}")
    print("\n".join("    " + line for line in out.stdout.splitlines()[:4]))
    path.unlink()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--gb", type=float, default=1.0)
    ap.add_argument("--skip-big", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="fondue-log-bench-"))
    try:
        print("1. writing a 1 kHz two-arm run")
        write_rate(tmp)
        print("2. cost per control step (PyBullet, two-arms-meet)")
        step_cost(tmp)
        if not args.skip_big:
            print(f"3. inspect on a {args.gb:g} GB log")
            inspect_big(tmp, args.gb)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
