"""Benchmark of logging camera frames: python benchmarks/log_frames.py [--frames 60] [--size 320x240]

Renders ``--frames`` frames (rgb, depth, segmentation) of a box and a cylinder with PyBullet's
CPU renderer, then writes them to a log by each writer — in this process (``RunLogWriter``:
its worker thread encodes) and through the writer process (``BackgroundLogWriter``, what
``fondue run --log`` uses) — and reports:

1. the cost of ``write_frame`` on the caller's thread (µs per frame: median, p95, max), against
   a plain copy of the frame's three images (the least any writer that keeps them can do):
   paced at ``--rate`` frames per second between 1 kHz ticks (1 ms sleeps, as the control
   loop calls it; the writer's threads finish a frame before the next), and back to back (the
   calls then wait for the GIL that the writer's threads hold while they send the frames
   before); for the process writer also with ``copy=False`` (the caller hands its arrays over,
   as the camera rig's frames are);
2. the time from the first frame to the closed log, back to back (the throughput), per frame;
3. the background's work per frame, timed on one thread (``CameraChannels.write``: PNG, the
   depth's CDR, protobuf, the MCAP chunks and their zstd) and its ratio to ``write_frame`` on
   the caller's thread;
4. the PNG encoding alone (fondue_cli/logs/png.py) and the sizes: PNG, depth, segmentation.

Measured once (60 frames of 320×240, 2 cores shared with other work: load average 2.5),
24 Dec 2026::

    a copy of the three images, paced: median 116.2 µs; back to back: median 36.6 µs
    RunLogWriter           at 10 Hz:     write_frame median 424.3 µs, p95 519.9 µs (3.7× the paced copy)
    RunLogWriter           back to back: write_frame median 2525.3 µs (it waits: 8 frames queued at
                                         most); 2.62 ms per frame to the closed log, 15 KiB per frame
    BackgroundLogWriter    at 10 Hz:     write_frame median 352.8 µs, p95 422.7 µs (3.0× the paced copy)
    BackgroundLogWriter    back to back: write_frame median 478.8 µs, p95 734.3 µs; 4.41 ms per frame
    ... copy=False         at 10 Hz:     write_frame median 241.0 µs, p95 277.7 µs
    ... copy=False         back to back: write_frame median  11.1 µs, p95  14.6 µs
    the background's work per frame:     median 1433.5 µs, p95 1657.4 µs
    ratio background work / write_frame: BackgroundLogWriter 4× at 10 Hz (6× with copy=False),
                                         3× back to back (129× with copy=False); RunLogWriter 3×
    PNG encoding: median 950.3 µs; 2.6 KiB against 225 KiB raw (depth 300 KiB, segmentation
    150 KiB raw, zstd in the chunks)

What the caller keeps is the checks, the one copy and a queue put
(:func:`fondue_cli.logs.frames.owned`): 11 µs without the copy when the caller runs hot, but
on this shared machine a call after idle ticks finds its caches gone and takes 10–20× that
(the same checks measured alone: 159 µs for the first call after the ticks, 23 µs for the
next one). The PNG, the CDR and the zstd (1.4 ms per frame) run elsewhere. At a camera's 2 Hz
the caller's part is a quarter to half a millisecond every 500 control steps. Back to back
the process writer moves a frame (675 KiB of raw images) in 4.4 ms, the thread writer
encodes one in 2.6 ms, both far above a camera's rate.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)

TASK = ROOT / "tasks" / "two-arms-meet.yaml"


def frames(n: int, width: int, height: int) -> list:
    import numpy as np
    import pybullet as pb

    from fondue_cli.backends import camera as cam
    from fondue_cli.geometry import pinhole

    cid = pb.connect(pb.DIRECT)
    table = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.3, 0.3, 0.01],
                                                          physicsClientId=cid), -1, [0.55, 0, -0.01],
                               physicsClientId=cid)
    box = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.08, 0.05, 0.04],
                                                        physicsClientId=cid), -1, [0.5, -0.05, 0.04],
                             physicsClientId=cid)
    cyl = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.04, height=0.16,
                                                        physicsClientId=cid), -1, [0.6, 0.12, 0.08],
                             physicsClientId=cid)
    pb.changeVisualShape(box, -1, rgbaColor=[0.9, 0.3, 0.1, 1], physicsClientId=cid)
    lut = {(table, -1): 1, (box, -1): 2, (cyl, -1): 3}
    k = pinhole.Intrinsics.from_fov(width, height, 55.0, 0.05, 3.0)
    out = []
    for i in range(n):
        a = 0.1 * i
        eye = np.array([0.55 + 0.45 * np.sin(a), -0.45 * np.cos(a), 0.6])
        out.append(cam.render(cid, "scene", 0.5 * i, eye, pinhole.look_at(eye, np.array([0.55, 0.03, 0.05])), k,
                              labels=lut))
    pb.disconnect(cid)
    return out


def _ticks(rate: float) -> None:
    """The time between two frames at ``rate`` as a 1 kHz loop spends it: 1 ms sleeps. (After
    one long sleep the next call is much slower on a shared machine, its caches gone: a
    write_frame without copy took 120 µs after 100 ms of sleep, 22 µs after 1 ms, 7 µs after none.)"""
    for _ in range(max(1, round(1000.0 / rate))):
        time.sleep(0.001)


def _us(values: list[float]) -> str:
    v = sorted(values)
    return (f"median {statistics.median(v) * 1e6:7.1f} µs, p95 {v[int(0.95 * (len(v) - 1))] * 1e6:7.1f} µs, "
            f"max {v[-1] * 1e6:7.1f} µs")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--rate", type=float, default=10.0, help="frames per second of the paced run")
    args = ap.parse_args()
    width, height = (int(x) for x in args.size.split("x"))

    import numpy as np

    from fondue_cli.geometry.pinhole import Labels
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.frames import owned
    from fondue_cli.logs.png import encode_rgb
    from fondue_cli.logs.writer import RunLogWriter
    from fondue_cli.task.load import load_task

    fs = frames(args.frames, width, height)
    print(f"{len(fs)} frames of {width}×{height}: rgb, depth, segmentation")
    copies = {}  # paced: between 1 kHz ticks, as write_frame below
    for paced in (True, False):
        copies[paced] = []
        for f in fs:
            if paced:
                _ticks(args.rate)
            t0 = time.perf_counter()
            _ = (f.rgb.copy(), f.depth.copy(), f.segmentation.copy())
            copies[paced].append(time.perf_counter() - t0)
        print(f"  a copy of the three images, {'paced' if paced else 'back to back'}: {_us(copies[paced])}")
    task = load_task(TASK)
    labels = Labels(["nothing", "table", "box", "cylinder"])
    caller: list[tuple[str, str, float]] = []  # (writer, how, median s of write_frame)
    with tempfile.TemporaryDirectory(prefix="fondue-bench-frames-") as d:
        for name, cls, copy in (("RunLogWriter (worker thread)", RunLogWriter, True),
                                ("BackgroundLogWriter (process)", BackgroundLogWriter, True),
                                ("BackgroundLogWriter, copy=False", BackgroundLogWriter, False)):
            for paced in (True, False):
                w = cls(Path(d) / "frames.mcap", task, None, info={"backend": "benchmark"})
                w.set_labels(labels)
                calls = []
                t_start = time.perf_counter()
                for f in fs:
                    if paced:
                        _ticks(args.rate)
                    t0 = time.perf_counter()
                    w.write_frame(f, copy=copy)
                    calls.append(time.perf_counter() - t0)
                w.close()
                total = time.perf_counter() - t_start
                size = (Path(d) / "frames.mcap").stat().st_size
                how = f"at {args.rate:g} Hz" if paced else "back to back"
                caller.append((name, how, statistics.median(calls)))
                print(f"  {name:<32} {how:>12}: write_frame {_us(calls)}; "
                      f"median / copy {statistics.median(calls) / statistics.median(copies[paced]):.1f}×"
                      + ("" if paced else f"; {total / len(fs) * 1e3:.2f} ms per frame to the closed log, "
                         f"{size / len(fs) / 1024:.0f} KiB per frame"))
    # what the background does per frame, timed here on one thread: CameraChannels.write (PNG,
    # CDR, protobuf, the MCAP writer's chunks and their zstd), as the writer's worker runs it
    with tempfile.TemporaryDirectory(prefix="fondue-bench-frames-") as d:
        w = RunLogWriter(Path(d) / "encode.mcap", task, None, info={"backend": "benchmark"})
        cam = w._camera(fs[0].camera, fs[0].intrinsics)
        work = []
        for f in fs:
            g = owned(f)
            t0 = time.perf_counter()
            cam.write(g, w._ns(g.t))
            work.append(time.perf_counter() - t0)
        w.close()
    print(f"  the background's work per frame (encoding and writing, one thread): {_us(work)}")
    for name, how, median in caller:
        print(f"  ratio background work / write_frame on the caller's thread, {name} {how}: "
              f"{statistics.median(work) / median:.0f}×")
    enc = []
    for f in fs:
        t0 = time.perf_counter()
        png = encode_rgb(f.rgb)
        enc.append(time.perf_counter() - t0)
    f = fs[0]
    print(f"  PNG encoding (fondue_cli/logs/png.py): {_us(enc)}; {len(png) / 1024:.1f} KiB against "
          f"{f.rgb.nbytes / 1024:.0f} KiB raw; depth {f.depth.nbytes / 1024:.0f} KiB, segmentation "
          f"{f.segmentation.nbytes / 1024:.0f} KiB raw (zstd in the chunks); "
          f"{np.isnan(f.depth).mean() * 100:.0f} % of the depth is NaN")


if __name__ == "__main__":
    main()
