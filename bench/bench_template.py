"""The SLIP-SL / VSLIP-SL template loop, previous and compiled engine side by side.

For each case the same computation runs with ``BIPEDCLI_ENGINE=python`` (the reference
lookup ``NaturalReference.ss``/``.ds`` in Python, SciPy's integrators on a compiled
right-hand side) and with the compiled engine (:mod:`bipedcli.simulate.template_fns`: the
lookup inside the compiled right-hand side; ``RK45`` as ``RK45C``, one compiled
Dormand–Prince attempt per call), in this process, after one warm-up each (so compilation is
not timed), best CPU time of ``--repeat``:

* ``run:<model>``: ``bipedcli simulate <gait> --model <model> --duration D`` without the
  library (loop construction, the run with its samples, the entry's metrics); printed: CPU
  time of the whole and of the simulation alone, real-time factor, speed-up, the largest
  state difference, whether the events agree and by how much in time;
* ``poincare:<model>``: ``bipedcli poincare <gait> --model <model>`` (the whole analysis,
  into a scratch library); printed: CPU time, map calls, speed-up, the largest difference of
  the multipliers' moduli and of the fixed points.

Run as a script::

    .venv/bin/python bench/bench_template.py [--gait slipsl-A] [--duration 10] [--repeat 2]
        [--cases run:vslipsl,run:slipsl,poincare:vslipsl,poincare:slipsl]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from typing import Any

import numpy as np

CASES = ("run:vslipsl", "run:slipsl", "poincare:vslipsl", "poincare:slipsl")


def _run(gait: str, model: str, duration: float) -> dict[str, Any]:
    from bipedcli.simulate.template import (
        TemplateLoop,
        TemplateRequest,
        make_template_entry,
        prepare_template,
    )
    from bipedcli.store import open_library

    prep = prepare_template(TemplateRequest(gait=gait, model=model, duration=duration),
                            open_library())
    c0 = time.process_time()
    loop = TemplateLoop(prep.reference, model, options=prep.options)
    run = loop.run(duration)
    entry = make_template_entry(prep, loop, run, 0.0)
    return {"cpu": time.process_time() - c0, "sim_cpu": run.cpu_time, "engine": loop.engine,
            "x": run.sim.x, "events": run.events, "t_end": float(run.sim.t_end),
            "outcome": entry.metrics["outcome"]}


def _poincare(gait: str, model: str) -> dict[str, Any]:
    from bipedcli.analysis.template_poincare import TemplatePoincareRequest, analyse_template
    from bipedcli.store import open_library

    with tempfile.TemporaryDirectory(prefix="bench-template-") as tmp:
        c0 = time.process_time()
        entry, _ = analyse_template(TemplatePoincareRequest(gait=gait, model=model),
                                    open_library(tmp), force=True)
        cpu = time.process_time() - c0
    return {"cpu": cpu, "calls": entry.solver.get("map_calls"), "status": entry.status,
            "verdict": entry.metrics.get("verdict"), "id": entry.id,
            "moduli": np.sort(np.asarray(entry.array("moduli"), dtype=float))[::-1],
            "z": np.asarray(entry.array("fixed_point"), dtype=float)}


def _best(fn: Any, engine: str, repeat: int) -> dict[str, Any]:
    os.environ["BIPEDCLI_ENGINE"] = engine
    fn()  # warm-up: compiled functions built and loaded
    runs = [fn() for _ in range(repeat)]
    return min(runs, key=lambda r: r["cpu"])


def main() -> None:
    """Run the cases and print the comparison."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--gait", default="slipsl-A")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--cases", default=",".join(CASES))
    args = ap.parse_args()
    for case in args.cases.split(","):
        kind, model = case.split(":")
        if kind == "run":
            def fn(model: str = model) -> dict[str, Any]:
                return _run(args.gait, model, args.duration)
        else:
            def fn(model: str = model) -> dict[str, Any]:
                return _poincare(args.gait, model)
        old, new = _best(fn, "python", args.repeat), _best(fn, "compiled", args.repeat)
        print(f"{case} ({args.gait}):")
        print(f"  python   CPU {old['cpu']:7.2f} s")
        print(f"  compiled CPU {new['cpu']:7.2f} s   speed-up x{old['cpu'] / new['cpu']:.1f}")
        if kind == "run":
            assert new["engine"] == "compiled" and old["engine"] == "python"
            print(f"  simulation alone: {old['sim_cpu']:.2f} s -> {new['sim_cpu']:.2f} s "
                  f"(x{old['sim_cpu'] / new['sim_cpu']:.1f}); real-time factor "
                  f"{old['t_end'] / old['sim_cpu']:.1f} -> {new['t_end'] / new['sim_cpu']:.1f}")
            same = [e["kind"] for e in old["events"]] == [e["kind"] for e in new["events"]]
            dt = max((abs(a["t"] - b["t"]) for a, b in zip(old["events"], new["events"],
                                                             strict=False)), default=0.0)
            n = min(len(old["x"]), len(new["x"]))
            print(f"  outcome {old['outcome']}/{new['outcome']}, events same: {same} "
                  f"(times within {dt:.1e} s), max state difference "
                  f"{np.abs(old['x'][:n] - new['x'][:n]).max():.1e}")
        else:
            print(f"  map calls {old['calls']} / {new['calls']}, verdict {old['verdict']}/"
                  f"{new['verdict']}, same id: {old['id'] == new['id']}")
            print(f"  largest moduli {old['moduli'][:2]} / {new['moduli'][:2]}: max difference "
                  f"{np.abs(old['moduli'] - new['moduli']).max():.1e}; fixed points differ "
                  f"by {np.abs(old['z'] - new['z']).max():.1e}")


if __name__ == "__main__":
    main()
