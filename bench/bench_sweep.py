"""delta-bar sweep cost: per grid point, growth with the number of points, parallel speed-up.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_sweep.py [--points 1,2,4,8] [--seeds 1] [--resolution 0.001]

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


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", default="1,2,4,8")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--resolution", type=float, default=0.001)
    args = ap.parse_args()
    pts = [int(p) for p in args.points.split(",")]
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
