"""Benchmark of the cameras: python benchmarks/camera.py [--repeat 5] [--quick]

One table, all in one run (issue 17, item 3: rendered "not at the control loop's expense"):

1. ms of CPU time (the process's, all its threads; on an idle core the same as wall time) per
   frame of each of the FondueBot's cameras at its defaults (the two arms at home, the
   table, the objects) with PyBullet's CPU renderer (TinyRenderer) and its OpenGL renderer
   through the EGL plugin ("n/a" when the plugin is missing), and of the scene camera at
   640×480 (not with --quick); the mean of 5 frames after a warm-up, each renderer in a client
   of its own, as the renderer process has them;
2. the PyBullet run of tasks/two-arms-meet.yaml (planned once) without cameras, with the
   FondueBot's three cameras at their defaults (tasks/scenes/fonduebot.yaml), and with them and
   the renderer at normal priority instead of the idle class (what the renderer would cost the
   loop if it competed for the cores): the real-time factor (tracked simulated time / wall
   time) and its ratio to the one without cameras (target >= 0.5 at the defaults); the
   control cycle — the wall time of a whole tracking cycle (both arms' trackers, the
   simulator's step and the cameras' tick) — p50, p99 and max; frames taken / due; the CPU the
   machine's other processes used meanwhile (in cores: the noise the timings carry); the
   renderer's start and its choice. Runs alternate (without, with, normal), medians over
   ``--repeat`` (--quick: one of each), min–max beside them, and the medians of the quiet
   runs alone (the other processes used < 0.25 cores), when every kind has one;
3. the same run into an MCAP log as `fondue run --log` writes it, without and with the
   cameras (every frame handed to the log's writer process on the loop's thread).

Measured 2026-12-24 11:03 UTC on this 2-core machine, shared with other helpers whose
processes used ~1.1 cores throughout (no quiet run), python benchmarks/camera.py::

    CPU ms per frame, TinyRenderer / EGL (OpenGL)
      scene, 320×240                                       20.1 / 44.0 ms
      left_wrist, 320×240                                  17.5 / 23.9 ms
      right_wrist, 320×240                                 17.8 / 23.5 ms
      scene, 640×480                                       81.9 / 39.2 ms
    two-arms-meet, 4.0 s tracked, 5 run(s) each:           without / with / normal
      (with: 3 cameras at the defaults, 320×240, 2 Hz;     medians (min–max)
       normal: the same, the renderer at normal priority)
      real-time factor                                     4.16 (3.84–5.15) / 4.92 (3.99–5.16) / 3.01 (2.19–3.33)
      ratio to without (target >= 0.5 at the defaults)     1.18 with, 0.72 normal
      control cycle p50, µs                                165 / 168 / 172
      control cycle p99, µs                                614 (402–3259) / 422 (400–2676) / 4424 (4366–7408)
      control cycle max, µs                                5220 / 4501 / 8959
      frames taken (of due), with / normal                 3 (30) / 30 (30)
      frames per camera per wall second, with / normal     1.2 / 7.5
      other processes' CPU meanwhile, cores                1.13 (1.02–1.18) / 1.25 (1.22–1.31) / 1.10 (1.09–1.13)
      quiet runs only (others < 0.25 cores)                none of some kind (a busy machine)
    renderer start (process, world, both timed)            2163 ms
    renderer chosen (CPU ms for all cameras)               opengl 3×, tiny 7× (tiny 107, opengl 114)

Read: with the renderer in the idle class (the default) the run keeps its speed (ratio 1.18:
noise) and the control cycle's p99 is unchanged (422 µs against 614 µs without, both within
the runs' spread), but when the spare core is taken by others the renderer gets few frames
(3 of 30). At normal priority it renders every frame and costs the loop a quarter of its speed
(ratio 0.72, still >= 0.5) and a p99 of ~4.4 ms: what the idle class avoids. A second run
(11:08 UTC) caught quiet moments — the quiet runs alone (others < 0.25 cores: 3 without, 3 with,
1 normal): ratio 1.33 with, 1.38 normal; p99 695 / 586 / 576 µs; 30 of 30 and 29 of 30 frames
(all runs: ratio 0.94 with, 0.90 normal; p99 695 / 711 / 4317 µs; 23 of 30 frames with).
The renderers are close at 320×240 (the CPU one ahead on the scene camera, EGL's llvmpipe on
the wrists, depending on the moment); at 640×480 EGL takes half the CPU one's time.

Measured again 2026-12-24 12:17 UTC, the machine quiet (others < 0.1 cores), --repeat 3, with
the log rows (the writer's pipe widened to 1 MiB: before, with the default 64 KiB, a frame
took eleven writes and the logged p99 rose from 744 (715–795) µs without the cameras to 1019
(959–1436) µs with them)::

    two-arms-meet, 4.0 s tracked, 3 run(s) each:           without / with / normal
      real-time factor                                     6.60 (6.40–6.82) / 6.32 (6.04–6.32) / 6.45 (6.04–6.70)
      ratio to without (target >= 0.5 at the defaults)     0.96 with, 0.98 normal
      control cycle p99, µs                                323 (317–339) / 348 (339–354) / 335 (321–355)
      frames taken (of due), with / normal                 30 (30) / 30 (30)
      into an MCAP log (--log), without / with the cameras
        real-time factor                                   5.93 / 6.11
        ratio to without (target >= 0.5 at the defaults)   1.03
        control cycle p50, p99 (min–max), max, µs          141, 719 (650–884), 4278 / 139, 709 (674–788), 2402
        frames logged (of due)                             29 (30)

The log itself doubles the control cycle's p99 (323 -> 719 µs: the samples' writer, not the
cameras); the cameras' frames into it leave it as it was.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)

QUIET = 0.25  # cores of other processes' CPU below which a run counts as quiet
TASK = ROOT / "tasks" / "two-arms-meet.yaml"
SCENE = ROOT / "tasks" / "scenes" / "fonduebot.yaml"


def frame_times(n: int = 5, big: bool = True) -> dict[tuple[str, str], float | None]:
    """ms of CPU time per frame, per (camera, renderer) (None: the renderer is missing): the FondueBot's
    cameras at their defaults, and the scene camera at 640×480 (``big``)."""
    from fondue_cli.backends import camera as cam
    from fondue_cli.backends.camera_process import _Renderer, world_copy
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.geometry.pinhole import Intrinsics
    from fondue_cli.quiet import quiet_c_output
    from fondue_cli.task.scene import load_scene, world_objects

    scene = load_scene(SCENE)
    specs = {f"{name}, {c.intrinsics.width}×{c.intrinsics.height}": c for name, c in scene.cameras.items()}
    if big:
        s = scene.cameras["scene"]
        specs["scene, 640×480"] = dataclasses.replace(s, intrinsics=Intrinsics.from_fov(
            640, 480, 50.0, s.intrinsics.near, s.intrinsics.far))
    objects = [o for n_, o in world_objects(scene).items() if "." not in n_ and o.shape is not None]
    out: dict[tuple[str, str], float | None] = {}
    with quiet_c_output(), SimBackend([ArmSpec(a, p, q) for a, (p, q) in scene.bases.items()], objects=objects) as sim:
        copy = world_copy(sim, list(specs.values()))
        for renderer in (cam.TINY, cam.OPENGL):
            try:
                r = _Renderer(copy, [], renderer)
            except RuntimeError:
                out.update({(label, renderer): None for label in specs})
                continue
            r.apply(_home(len(copy.arms)), _poses(copy))
            for label, spec in zip(specs, copy.cameras):
                r.render(spec, 0.0)  # warm-up
                t0 = time.process_time()  # CPU time (all threads): a busy machine does not skew it
                for _ in range(n):
                    r.render(spec, 0.0)
                out[(label, renderer)] = 1e3 * (time.process_time() - t0) / n
            r.close()
    return out


def _cpu() -> tuple[float, float]:
    """(CPU seconds of the whole machine busy, of this process and its reaped children)."""
    import os
    import resource

    with open("/proc/stat") as f:
        user, nice, system, _idle, _iowait, irq, softirq, steal = map(int, f.readline().split()[1:9])
    machine = (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")
    own = sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))
    return machine, own


def _home(arms: int):
    import numpy as np

    from fondue_cli.robot import panda

    return np.tile(np.concatenate([panda.READY_Q, [panda.FINGER_MAX] * 2]), (arms, 1))


def _poses(copy):
    import numpy as np

    return np.array([list(b.position) + list(b.orientation) for b in copy.bodies])


def one_run(plan, cameras, priority: str = "idle", log: bool = False) -> dict:
    """The run of ``plan`` on a fresh simulator, with ``cameras`` (a dict, maybe empty), the
    renderer at ``priority`` (``idle``: the default, SCHED_IDLE; ``normal``: its full cost);
    ``log``: into an MCAP log as `fondue run --log` writes it (the samples, and every frame
    handed to the log's writer on the loop's thread), in a temporary folder."""
    import functools
    import os
    import tempfile

    import numpy as np

    from fondue_cli.backends.camera_process import PRIORITY_ENV
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.logs.run_sink import McapSink
    from fondue_cli.run.loop import run_plan

    task = plan.task
    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    stamps = np.zeros(task.N + 8)

    def on_cycle(k: int, backend) -> None:
        stamps[k] = time.perf_counter()

    os.environ[PRIORITY_ENV] = priority  # the renderer process inherits it
    folder = tempfile.TemporaryDirectory(prefix="fondue-bench-camera-")
    sink = McapSink(Path(folder.name) / "run.mcap", task) if log else None
    frame_sink = functools.partial(sink.write_frame, copy=False) if sink is not None else (lambda f: None)
    labels_sink = sink.set_labels if sink is not None else None
    machine0, own0 = _cpu()
    w0 = time.perf_counter()
    with SimBackend(specs, dt=task.dt) as sim:
        t0 = time.perf_counter()
        rig = sim.attach_cameras(cameras, frame_sink, labels_sink=labels_sink) if cameras else None
        start_s = time.perf_counter() - t0
        result = run_plan(plan, sim, on_cycle=on_cycle, sink=sink)
        if rig is not None:
            rig.close()
    if sink is not None:
        sink.finish()
    folder.cleanup()
    os.environ.pop(PRIORITY_ENV, None)
    machine1, own1 = _cpu()
    others = max(0.0, (machine1 - machine0) - (own1 - own0)) / (time.perf_counter() - w0)
    n = result.record.arms[next(iter(task.arms))].n
    cycles = np.diff(stamps[: min(n, task.N)]) * 1e6
    cycles = cycles[cycles > 0]
    figures = rig.figures() if rig is not None else None
    frames = sum(c["frames"] for c in figures["cameras"].values()) if figures else 0
    dropped = sum(c["dropped"] for c in figures["cameras"].values()) if figures else 0
    return {"rtf": result.duration_s / result.wall_s, "p50": float(np.percentile(cycles, 50)),
            "p99": float(np.percentile(cycles, 99)), "max": float(cycles.max()),
            "frames": frames, "dropped": dropped, "start_s": start_s,
            "renderer": figures["renderer"] if figures else None, "sim_s": result.duration_s,
            "timing": figures["timing_ms"] if figures else {},
            "wall_s": result.wall_s, "others": others}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each kind, alternating (default 5)")
    ap.add_argument("--quick", action="store_true", help="one run of each kind, 320×240 frames only")
    args = ap.parse_args()
    repeat = 1 if args.quick else args.repeat
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.task.load import load_task
    from fondue_cli.task.scene import load_scene

    ft = frame_times(big=not args.quick)
    task = load_task(TASK)
    plan = plan_task(task)
    cameras = load_scene(SCENE).cameras
    rates = sorted({c.rate_hz for c in cameras.values()})
    sizes = sorted({(c.intrinsics.width, c.intrinsics.height) for c in cameras.values()})
    kinds = {"without": ({}, "idle"), "with": (cameras, "idle"), "normal": (cameras, "normal")}
    logged = {"log": {}, "log+cams": cameras}  # the same into an MCAP log (`fondue run --log`)
    runs: dict[str, list[dict]] = {k: [] for k in (*kinds, *logged)}
    for _ in range(repeat):
        for kind, (cams, priority) in kinds.items():
            runs[kind].append(one_run(plan, cams, priority))
        for kind, cams in logged.items():
            runs[kind].append(one_run(plan, cams, log=True))

    def med(key: str, which: str, among: dict[str, list[dict]] = runs) -> float:
        return statistics.median(r[key] for r in among[which])

    def each(key: str, fmt: str = ".0f", among: dict[str, list[dict]] = runs, spread: bool = True) -> str:
        """without / with / normal: medians, (min–max) beside them with more than one run."""
        out = []
        for k in kinds:
            v = [r[key] for r in among[k]]
            out.append(f"{statistics.median(v):{fmt}}"
                       + (f" ({min(v):{fmt}}–{max(v):{fmt}})" if spread and len(v) > 1 else ""))
        return " / ".join(out)

    def ms(v: float | None) -> str:
        return "n/a (no EGL plugin)" if v is None else f"{v:.1f}"

    size = ", ".join(f"{w}×{h}" for w, h in sizes)
    rate = ", ".join(f"{r:g}" for r in rates)
    rows = [("CPU ms per frame, TinyRenderer / EGL (OpenGL)", "")]
    for label in dict.fromkeys(k[0] for k in ft):
        rows.append((f"  {label}", f"{ms(ft[(label, 'tiny')])} / {ms(ft[(label, 'opengl')])} ms"))
    rtf0 = med("rtf", "without")
    rows += [
        (f"two-arms-meet, {runs['with'][0]['sim_s']:.1f} s tracked, {repeat} run(s) each:", "without / with / normal"),
        (f"  (with: {len(cameras)} cameras at the defaults, {size}, {rate} Hz;", "medians (min–max)"),
        ("   normal: the same, the renderer at normal priority)", ""),
        ("  real-time factor", each("rtf", ".2f")),
        ("  ratio to without (target >= 0.5 at the defaults)",
         f"{med('rtf', 'with') / rtf0:.2f} with, {med('rtf', 'normal') / rtf0:.2f} normal"),
        ("  control cycle p50, µs", each("p50", spread=False)),
        ("  control cycle p99, µs", each("p99")),
        ("  control cycle max, µs", each("max", spread=False)),
        ("  frames taken (of due), with / normal",
         " / ".join(f"{med('frames', k):.0f} ({med('frames', k) + med('dropped', k):.0f})"
                    for k in ("with", "normal"))),
        ("  frames per camera per wall second, with / normal",
         " / ".join(f"{med('frames', k) / len(cameras) / med('wall_s', k):.1f}" for k in ("with", "normal"))),
        ("  other processes' CPU meanwhile, cores", each("others", ".2f")),
    ]
    r_log = med("rtf", "log")
    rows += [
        ("  into an MCAP log (--log), without / with the cameras", ""),
        ("    real-time factor", " / ".join(f"{med('rtf', k):.2f}" for k in logged)),
        ("    ratio to without (target >= 0.5 at the defaults)", f"{med('rtf', 'log+cams') / r_log:.2f}"),
        ("    control cycle p50, p99 (min–max), max, µs",
         " / ".join(f"{med('p50', k):.0f}, {med('p99', k):.0f} ({min(r['p99'] for r in runs[k]):.0f}–"
                    f"{max(r['p99'] for r in runs[k]):.0f}), {med('max', k):.0f}" for k in logged)),
        ("    frames logged (of due)", f"{med('frames', 'log+cams'):.0f} "
                                      f"({med('frames', 'log+cams') + med('dropped', 'log+cams'):.0f})"),
    ]
    quiet = {k: [r for r in v if r["others"] < QUIET] for k, v in runs.items()}
    if all(quiet.values()):
        n = "/".join(str(len(v)) for v in quiet.values())
        r0 = med("rtf", "without", quiet)
        rows += [(f"  quiet runs only (others < {QUIET:g} cores: {n})", ""),
                 ("    ratio to without, with / normal",
                  f"{med('rtf', 'with', quiet) / r0:.2f} / {med('rtf', 'normal', quiet) / r0:.2f}"),
                 ("    control cycle p99, µs", each("p99", among=quiet, spread=False)),
                 ("    frames taken, with / normal",
                  " / ".join(f"{med('frames', k, quiet):.0f}" for k in ("with", "normal")))]
    else:
        rows.append((f"  quiet runs only (others < {QUIET:g} cores)", "none of some kind (a busy machine)"))
    with_runs = runs["with"] + runs["normal"]
    chosen = collections.Counter(r["renderer"] for r in with_runs)
    timing = ", ".join(f"{k} {statistics.median(r['timing'][k] for r in with_runs):.0f}"
                       for k in with_runs[0]["timing"])
    rows += [("renderer start (process, world, both timed)", f"{1e3 * med('start_s', 'with'):.0f} ms"),
             ("renderer chosen (CPU ms for all cameras)", ", ".join(f"{k} {v}×" for k, v in chosen.items())
              + f" ({timing})")]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name.ljust(width)}  {value}".rstrip())


if __name__ == "__main__":
    main()
