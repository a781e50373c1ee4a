"""delta-bar sweep cost: per grid point, growth with the number of points, parallel speed-up.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_sweep.py [--points 1,2,4,8] [--seeds 1] [--resolution 0.001]
    .venv/bin/python bench/bench_sweep.py --cluster 1,2 --points 4 [--seeds 2]

``--cluster 1,2``: the scaling curve on a *real* Dask cluster instead: for each worker count
a ``dask scheduler`` process and that many single-threaded ``dask worker`` processes are
started, the same sweep (first N points, fresh library) runs on them by address, and the
wall time, runs per second and the speed-up over one worker are printed.

Runs ``bipedcli.analysis.sweep.delta_bar_sweep`` on the shipped ``ch6-ba`` gait (phase
controller, 10 s walks, bisection on [0, 0.1] m) over ``r = 1`` and the first N values of
``kappa_bar = 0, 10, 20, ...`` Nm (all walk on flat ground, so every point costs one flat run
plus ``ceil(log2(n + 1))`` rough runs per seed), each time into a fresh temporary library (no
cache hits). Prints, per configuration, the wall time, the wall time per point and the runs
simulated; then a least-squares line ``wall = a + b * points`` (linear growth: the residuals
stay small) and the speed-up of 2 local processes and of a 2-worker Dask LocalCluster over
the serial sweep of the largest grid. The machine may be shared: the 1-minute load average is
printed beside the figures.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _sweep(points: int, seeds: int, resolution: float, kind: str, workers: int
           ) -> tuple[float, int, float]:
    """One fresh sweep; returns (wall [s], runs simulated, mean delta_bar [m])."""
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.analysis.sweep import delta_bar_sweep, make_grid
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.store import open_library

    kappa = ",".join(str(10 * k) for k in range(points))
    grid = make_grid("1.0", kappa, f"0:{seeds - 1}", resolution=resolution)
    lib = open_library(Path(tempfile.mkdtemp(prefix="bench_sweep_")) / "lib")
    base = RunRequest(gait="ch6-ba", controller="phase", duration=10.0)
    t0 = time.perf_counter()
    res = delta_bar_sweep(base, grid, lib, executor=executor_spec(kind, workers))
    wall = time.perf_counter() - t0
    return wall, int(res.entry.solver["simulated"]), float(res.entry.array("delta_bar").mean())


def _cluster(n_workers: int) -> tuple[str, list]:
    """Start a scheduler and ``n_workers`` workers; returns (address, processes)."""
    import json
    import shutil
    import subprocess
    import sys

    exe = shutil.which("dask", path=str(Path(sys.executable).parent)) or "dask"
    sched = Path(tempfile.mkdtemp(prefix="bench_dask_")) / "scheduler.json"
    procs = [subprocess.Popen([exe, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    while not sched.is_file():
        time.sleep(0.1)
    address = json.loads(sched.read_text())["address"]
    procs += [subprocess.Popen([exe, "worker", "--scheduler-file", str(sched), "--nthreads",
                                "1", "--nworkers", "1", "--no-dashboard", "--memory-limit",
                                "0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
              for _ in range(n_workers)]
    from distributed import Client

    with Client(address, timeout=60) as client:
        client.wait_for_workers(n_workers, timeout=120)
    return address, procs


def _cluster_curve(counts: list[int], points: int, seeds: int, resolution: float) -> None:
    """Wall time of the same sweep on real clusters of ``counts`` workers."""
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.analysis.sweep import delta_bar_sweep, make_grid
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.store import open_library

    kappa = ",".join(str(10 * k) for k in range(points))
    grid = make_grid("1.0", kappa, f"0:{seeds - 1}", resolution=resolution)
    base = RunRequest(gait="ch6-ba", controller="phase", duration=10.0)
    first = None
    for n in counts:
        address, procs = _cluster(n)
        try:
            lib = open_library(Path(tempfile.mkdtemp(prefix="bench_sweep_")) / "lib")
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            res = delta_bar_sweep(base, grid, lib,
                                  executor=executor_spec("dask", n, address))
            wall = time.perf_counter() - t0
        finally:
            for p in procs[::-1]:
                p.terminate()
            for p in procs:
                p.wait(timeout=30)
        runs = int(res.entry.solver["simulated"])
        first = first or wall
        print(f"dask cluster {n} worker(s)  {points} points x {seeds} seed(s)  wall "
              f"{wall:7.2f} s  {runs} runs  {runs / wall:.2f} runs/s  speed-up x"
              f"{first / wall:.2f}  (load {load0:.2f} -> {os.getloadavg()[0]:.2f})",
              flush=True)


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", default="1,2,4,8")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--resolution", type=float, default=0.001)
    ap.add_argument("--cluster", default=None,
                    help="worker counts of real Dask clusters, e.g. 1,2 (scaling curve)")
    args = ap.parse_args()
    pts = [int(p) for p in args.points.split(",")]
    if args.cluster:
        print(f"cpu count {os.cpu_count()}, load {os.getloadavg()[0]:.2f}, gait ch6-ba, 10 s "
              f"walks, resolution {args.resolution:g} m, bisection, real Dask clusters")
        _cluster_curve([int(c) for c in args.cluster.split(",")], pts[-1], args.seeds,
                       args.resolution)
        return
    print(f"cpu count {os.cpu_count()}, load {os.getloadavg()[0]:.2f}, gait ch6-ba, 10 s "
          f"walks, {args.seeds} seed(s), resolution {args.resolution:g} m, bisection")
    _sweep(1, 1, 0.05, "serial", 1)  # warm-up: compiled functions, gait read
    walls = []
    for n in pts:
        wall, runs, db = _sweep(n, args.seeds, args.resolution, "serial", 1)
        walls.append(wall)
        print(f"serial     {n:3d} points  wall {wall:7.2f} s  {wall / n:6.2f} s/point  "
              f"{runs:4d} runs  {wall / runs:.3f} s/run  mean delta_bar {100 * db:.2f} cm",
              flush=True)
    if len(pts) > 1:
        b, a = np.polyfit(pts, walls, 1)
        fit = a + b * np.asarray(pts)
        rel = np.max(np.abs(fit - walls) / np.asarray(walls))
        print(f"linear fit wall = {a:.2f} s + {b:.2f} s x points (largest residual "
              f"{100 * rel:.1f} %)")
    n = pts[-1]
    for kind in ("processes", "dask"):
        wall, runs, _ = _sweep(n, args.seeds, args.resolution, kind, 2)
        print(f"{kind:10s} {n:3d} points  wall {wall:7.2f} s  {wall / n:6.2f} s/point  "
              f"{runs:4d} runs  speed-up x{walls[-1] / wall:.2f} over serial (2 workers, "
              f"load {os.getloadavg()[0]:.2f})", flush=True)


if __name__ == "__main__":
    main()
