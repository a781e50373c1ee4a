"""The template-driven robots, previous and current engine side by side (issue 18).

For each case the same run is simulated with the previous path and the current one in this
process (after one warm-up run each, so compilation is not timed), best CPU time of
``--repeat``:

* ``task-fl``: ``TrackingLoop(compiled_allocation=False)`` (the allocation QPs in Python,
  SciPy's RK45 on a Python right-hand side) against the default (QPs in generated code, the
  closed loop as one compiled Dormand–Prince step, RK45C);
* ``vslipsl`` (the Table 3.2 robot on VSLIP-SL) and ``vs-ba``: the Python loop
  (``loop.compiled_loop = False``, as ``BIPEDCLI_ENGINE=python``: encoder-decoder by
  Levenberg-Marquardt in NumPy, the VSLIP-SL controller and the right-hand sides in
  generated C, RK4 in Python) against the fused control periods
  (:mod:`bipedcli.simulate.vslipsl_fns`, :mod:`bipedcli.simulate.vsba_fns`: the control
  instant, the record and both RK4 steps in one C call); with contact limits (no fused
  periods) the contact QP in Python against generated C.

Printed per case: CPU time [s] and real-time factor (simulated time, up to a fall, over CPU
time) of both, the speed-up, the largest state
difference between them (robots on VSLIP-SL: also up to 0.1 s before a fall, the largest
relative difference of the metrics, whether the events agree and by how much in time, and
the periods run fused / in Python) and the previous engine's own round-off sensitivity
(the largest state difference after scaling its initial state by ``1 + 1e-13``): on gaits
whose allocations switch active sets at grazing contacts, and on the robots on VSLIP-SL whose
walks diverge towards a fall (vs-ba on slipsl-vsba: x10 per 0.75 s), that sensitivity is as
large as the difference between the engines.

Run as a script::

    .venv/bin/python bench/bench_template_robots.py [--duration 10] [--repeat 2]
        [--cases task-fl:slipsl-A,vslipsl:slipsl-ch3,vs-ba:slipsl-vsba]
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

#: Default cases, ``run type[+variant]:gait`` (:data:`VARIANTS`; ``vs-ba+contact``:
#: ``--ds-control pd-gravity --contact-limits``, a QP per right-hand side, no fused periods).
CASES = ("task-fl:slipsl-A", "task-fl:slipsl-A-slow", "task-fl:slipsl-ch3",
         "vslipsl:slipsl-ch3", "vs-ba:slipsl-vsba", "vs-ba+off-push:slipsl-vsba",
         "vs-ba+contact:slipsl-vsba")


def _taskfl(gait: str, duration: float, compiled: bool, scale: float = 1.0
            ) -> tuple[float, np.ndarray, str, dict[str, Any], float]:
    from bipedcli.models import five_link
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.tracking import SlipslReference, TrackingLoop, prepare_taskfl
    from bipedcli.store import open_library

    req = RunRequest(gait=gait, controller="task-fl", duration=duration, torque_limit=200.0)
    _, entry, settings, options = prepare_taskfl(req, open_library())
    loop = TrackingLoop(five_link(preset="table_2_3", actuation="full"),
                        SlipslReference(entry), settings, options,
                        compiled_allocation=compiled)
    if scale != 1.0:
        x0 = loop.initial_state()
        loop.initial_state = lambda: x0 * scale  # type: ignore[method-assign]
    tr = loop.run(duration)
    return tr.cpu_time, tr.sim.x, tr.sim.outcome, loop.step_counts, float(tr.sim.t_end)


#: Variants of the robot-on-template cases (``vs-ba+off:slipsl-vsba``): extra request fields.
VARIANTS = {"contact": {"contact_limits": True, "ds_control": "pd-gravity"},
            "off": {"stiffness_control": False},
            "push": {"pushes": ("4.0:4.1:-100:0",)},
            "off-push": {"stiffness_control": False, "pushes": ("4.0:4.1:-100:0",)}}
#: Metrics that are timings (not compared between the engines).
_TIMING = ("encode_", "decode_", "real_time_factor")


def _on_vslipsl(run_type: str, gait: str, duration: float, compiled: bool,
                scale: float = 1.0) -> tuple[float, np.ndarray, str, dict[str, Any], float]:
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.store import open_library

    base, _, variant = run_type.partition("+")
    if base == "vslipsl":
        from bipedcli.simulate.vslipsl_robot import RobotLoop as Loop
        from bipedcli.simulate.vslipsl_robot import prepare_vslipsl_robot as prepare
        from bipedcli.simulate.vslipsl_robot import robot_metrics as metrics_of
    else:
        from bipedcli.simulate.vsba_robot import VSBALoop as Loop
        from bipedcli.simulate.vsba_robot import prepare_vsba as prepare
        from bipedcli.simulate.vsba_robot import vsba_metrics as metrics_of
    prep = prepare(RunRequest(gait=gait, controller=base, duration=duration,
                              torque_limit=200.0, **VARIANTS.get(variant, {})), open_library())
    loop = Loop(NaturalReference(result_from_entry(prep.gait)), prep.settings)
    loop.compiled_loop = compiled and loop.compiled_loop  # False: the Python loop
    if scale != 1.0:
        x0 = loop.initial_state()
        loop.initial_state = lambda: x0 * scale  # type: ignore[method-assign]
    for table in ("_rhs", "_aux", "_lam"):  # vs-ba contact QPs (_ContactTorques)
        for fn in getattr(loop, table, {}).values():
            if hasattr(fn, "alloc"):
                fn.compiled = compiled
    run = loop.run(duration, prep.pushes)
    outcome = "walked" if run.walked else f"fell at {run.t_end:.2f} s ({run.fall})"
    info = {"metrics": metrics_of(loop, run), "events": run.events,
            "ticks": dict(loop.tick_counts)}
    return run.cpu_time, run.samples["x"], outcome, info, float(run.t_end)


def _metric_difference(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Largest relative difference of the numeric, non-timing metrics."""
    worst = 0.0
    for k, v in a.items():
        if k.startswith(_TIMING) or not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        w = b.get(k)
        if isinstance(w, (int, float)) and np.isfinite(v) and np.isfinite(w):
            worst = max(worst, abs(v - w) / max(abs(v), 1e-12))
    return worst


def measure(case: str, duration: float, repeat: int) -> dict[str, Any]:
    """Previous and current engine of one ``run type:gait`` case (module docstring)."""
    run_type, gait = case.split(":")

    def go(compiled: bool) -> tuple[float, np.ndarray, str, dict[str, Any], float]:
        if run_type == "task-fl":
            return _taskfl(gait, duration, compiled)
        return _on_vslipsl(run_type, gait, duration, compiled)

    go(False)
    go(True)  # warm-up: compiled functions built or loaded
    rows = {}
    for compiled in (False, True):
        best = None
        for _ in range(repeat):
            r = go(compiled)
            best = r if best is None or r[0] < best[0] else best
        rows[compiled] = best
    (c0, x0, o0, i0, t0), (c1, x1, o1, counts, t1) = rows[False], rows[True]
    n = min(len(x0), len(x1))
    out = {"case": case, "previous_cpu": c0, "current_cpu": c1, "previous_rtf": t0 / c0,
           "current_rtf": t1 / c1, "speedup": c0 / c1,
           "max_dx": float(np.max(np.abs(x0[:n] - x1[:n]))), "outcomes": (o0, o1),
           "steps": counts, "own_sensitivity": None}
    if run_type != "task-fl":
        ev0, ev1 = i0["events"], counts["events"]
        same = [e["name"] for e in ev0] == [e["name"] for e in ev1]
        out.update(steps={"fused periods": counts["ticks"]}, metric_rel=_metric_difference(
            i0["metrics"], counts["metrics"]), events_same=same, event_dt=max(
            (abs(a["t"] - b["t"]) for a, b in zip(ev0, ev1, strict=False)), default=0.0),
            max_dx_before=_before_last_event(x0, x1, ev0))
    if run_type == "task-fl":
        xp = _taskfl(gait, duration, False, 1.0 + 1e-13)[1]
        m = min(len(x0), len(xp))
        out["own_sensitivity"] = float(np.max(np.abs(x0[:m] - xp[:m])))
    else:
        _, xp, _, ip, _ = _on_vslipsl(run_type, gait, duration, False, 1.0 + 1e-13)
        out["own_sensitivity"] = _before_last_event(x0, xp, i0["events"])
        out["own_metric_rel"] = _metric_difference(i0["metrics"], ip["metrics"])
    return out


def _before_last_event(x0: np.ndarray, x1: np.ndarray, events: list[dict[str, Any]]
                       ) -> float:
    """Largest state difference up to 0.1 s before a fall (1 kHz samples; a fall's last
    instants amplify round-off without bound), else over the whole run."""
    fall = [e["t"] for e in events if e["name"] == "fall"]
    n = min(len(x0), len(x1))
    if fall:
        n = min(n, max(int((fall[0] - 0.1) * 1000), 1))
    return float(np.max(np.abs(x0[:n] - x1[:n])))


def main() -> None:
    """Measure the cases and print one line each."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--cases", default=",".join(CASES))
    args = ap.parse_args()
    print(f"{args.duration:g} s runs, best CPU time of {args.repeat}, load "
          f"{os.getloadavg()[0]:.1f}, {time.strftime('%Y-%m-%d %H:%M')}")
    for case in args.cases.split(","):
        r = measure(case, args.duration, args.repeat)
        sens = ("" if r["own_sensitivity"] is None
                else f"  previous vs previous(x0*(1+1e-13)) {r['own_sensitivity']:.1e}")
        steps = f"  steps {r['steps']}" if r["steps"] else ""
        if "metric_rel" in r:
            sens = ""  # printed below with the robots' other differences
            steps += (f"  metrics rel {r['metric_rel']:.1e}  events same {r['events_same']}"
                      f" (dt {r['event_dt']:.1e} s)  max|dx| before the fall "
                      f"{r['max_dx_before']:.1e}  previous vs previous(x0*(1+1e-13)): "
                      f"max|dx| before the fall {r['own_sensitivity']:.1e}, metrics rel "
                      f"{r['own_metric_rel']:.1e}")
        print(f"{r['case']:<22} previous {r['previous_cpu']:7.3f} s ({r['previous_rtf']:5.1f}x RT)"
              f"  current {r['current_cpu']:7.3f} s ({r['current_rtf']:5.1f}x RT)"
              f"  x{r['speedup']:.2f}  max|dx| {r['max_dx']:.1e}{sens}"
              f"  {r['outcomes'][0]} / {r['outcomes'][1]}{steps}")


if __name__ == "__main__":
    main()
