"""CPU per delta-bar sweep run: what one run of a search costs, with both engines.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_sweep_run.py [--searches 4] [--repeat 3]

Runs the worker side of ``sweep delta-bar`` (``bipedcli.analysis.sweep._search_task``: a
bisection search on 10 s ``ch6-ba`` walks over rough terrain, each run looked up, simulated,
sampled, turned into metrics and an outcome record, not stored) for ``--searches`` (point,
seed) pairs, re-simulating everything (``force``), first on the compiled loop, then on the
Python engine (``BIPEDCLI_ENGINE=python`` in a child process), and prints the best CPU time
per run of ``--repeat`` repetitions for each, with the 1-minute load average.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def _measure(searches: int, repeat: int) -> dict[str, float]:
    from bipedcli.analysis.sweep import _search_task, make_grid
    from bipedcli.simulate.runs import RunRequest

    root = os.environ["BIPEDCLI_LIBRARY"]
    base = RunRequest(gait="ch6-ba", controller="phase")
    grid = make_grid("2.2", "105", "0:9")
    _search_task((root, base, (2.2, 105.0), 0, grid, True, False))  # warm: compile, read
    best, runs = float("inf"), 0
    for _ in range(repeat):
        t0, runs = time.process_time(), 0
        for s in range(1, searches + 1):
            out = _search_task((root, base, (1.6, 60.0 + s), s, grid, True, False))
            runs += len(out["trace"])
        best = min(best, (time.process_time() - t0) / runs)
    return {"cpu_per_run_s": best, "runs": runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--searches", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    os.environ.setdefault("BIPEDCLI_LIBRARY", tempfile.mkdtemp(prefix="bench_sweep_run_"))
    if a.child:
        print(json.dumps(_measure(a.searches, a.repeat)))
        return
    rows = {}
    for engine in ("compiled", "python"):
        env = dict(os.environ, BIPEDCLI_ENGINE=engine)
        out = subprocess.run([sys.executable, __file__, "--child", "--searches",
                              str(a.searches), "--repeat", str(a.repeat)], env=env,
                             check=True, capture_output=True, text=True).stdout
        rows[engine] = json.loads(out.strip().splitlines()[-1])
    print(f"load {os.getloadavg()[0]:.2f}; {rows['compiled']['runs']} runs per repetition, "
          f"best of {a.repeat}")
    for engine, r in rows.items():
        print(f"{engine:9s} {1000 * r['cpu_per_run_s']:7.1f} ms CPU per run")
    print(f"speed-up x{rows['python']['cpu_per_run_s'] / rows['compiled']['cpu_per_run_s']:.1f}")


if __name__ == "__main__":
    main()
