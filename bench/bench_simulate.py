"""Closed-loop simulation speed: real-time factor of a 10 s walk at the default settings.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_simulate.py [--library PATH] [--repeat 3]

Solves two coarse gaits into a temporary library when ``--library`` holds no reference gaits
(``ch4-min-sr-ba`` for ffpd, ``ch6-ba`` for phase), then times ``ClosedLoop.run`` (the
simulation itself, compiled functions already built) and the whole ``simulate_run`` (with
per-sample outputs, metrics and the entry write). Prints one line per configuration with the
best-of-``repeat`` CPU time of the process (robust to other load on the machine; the wall
time beside it), the real-time factor (simulated time / CPU time) and the integrator
counters. Every configuration runs with SciPy's ``RK45`` and again with the default
``RK45C`` (the same method and step control, each step attempt one compiled call;
``--methods`` selects).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from bipedcli.store import open_library


def _gaits(lib_path: Path | None) -> tuple[object, str, str]:
    from bipedcli.optimize.gaits.runner import WalkRequest, optimize_walk

    if lib_path is not None:
        lib = open_library(lib_path)
        if lib.list(kind="gait", tag="reference:ch6-ba") and lib.list(
                kind="gait", tag="reference:ch4-min-sr-ba"):
            return lib, "ch4-min-sr-ba", "ch6-ba"
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    lib = open_library(tmp / "lib")
    ch4, _ = optimize_walk(WalkRequest(chapter=4, criterion="min-sr", biarticular=True), lib)
    ch6, _ = optimize_walk(WalkRequest(chapter=6, biarticular=True), lib)
    return lib, ch4.id, ch6.id


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--methods", default="RK45,RK45C",
                    help="comma-separated integrators for the RK45 configurations")
    args = ap.parse_args()
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.simulate.walker import ClosedLoop

    lib, g4, g6 = _gaits(args.library)
    print(f"cpu count {os.cpu_count()}, duration {args.duration:g} s, best of {args.repeat}")
    configs = [
        (g4, "ffpd", {}), (g4, "ffpd", {"gains": "table-4.3"}), (g6, "phase", {}),
        (g6, "phase", {"terrain": "rough", "delta": 0.05, "seed": 3}),
        (g6, "phase", {"rtol": 1e-8, "atol": 1e-8, "max_step": 1e-3}),
        (g6, "phase", {"ground": "soft", "k": 90e3, "d": 10.0}),
    ]
    configs = [(g, c, {**kw, "method": m}) for g, c, kw in configs for m in methods]
    configs.append((g6, "phase", {"method": "LSODA"}))
    for gid, ctrl, kw in configs:
        prep = prepare(RunRequest(gait=gid, controller=ctrl, duration=args.duration, **kw), lib)
        ground = (prep.request.k, prep.request.d) if prep.request.ground == "soft" else None
        cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                        prep.options, ground=ground)
        best = None
        for _ in range(args.repeat):
            wr = cl.run(args.duration)
            if best is None or wr.cpu_time < best.cpu_time:
                best = wr
        t0 = time.perf_counter()
        cl.samples(best)
        t_samples = time.perf_counter() - t0
        st = best.sim.stats
        label = f"{ctrl:5s} {str(gid)[:14]:14s} {kw}"
        rtf = best.sim.t_end / best.cpu_time
        print(f"{label:72s} cpu {best.cpu_time:.3f} s (wall {best.wall_time:.3f})  RTF {rtf:5.1f}x"
              f"  {'walked' if best.walked else 'fell: ' + str(best.fall)}"
              f"  steps {st.n_steps} nfev {st.nfev} restarts {st.n_segments}"
              f"  (+{t_samples:.3f} s per-sample outputs)", flush=True)


if __name__ == "__main__":
    main()
