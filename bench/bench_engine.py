"""Closed-loop engines side by side in one run: the Python hybrid engine and the compiled loop.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_engine.py [--repeat 3] [--duration 10]

For each shipped-gait configuration (phase controller on flat, rough and soft ground, with a
push, at the thesis's settings rtol = atol = 1e-8 with a 1 ms step limit; ffpd on flat
ground) the same ``ClosedLoop`` problem runs alternately on ``engine="python"`` (the generic
:class:`~bipedcli.simulate.hybrid.Simulator`, the engine before the compiled loop) and
``engine="compiled"`` (:mod:`bipedcli.simulate.walker_loop`), ``repeat`` times each; printed:
the best CPU time of each, the real-time factor, the speed-up, and the largest differences of
the final state, the samples, the event times and the last touch-down position
(``tests/test_walker_loop.py`` checks equivalence on 2 s runs).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

CONFIGS = [
    ("ch6-ba", "phase", {}),
    ("ch6-ba", "phase", {"rtol": 1e-8, "atol": 1e-8, "max_step": 1e-3}),
    ("ch6-ba", "phase", {"terrain": "rough", "delta": 0.02, "seed": 0}),
    ("ch6-ba", "phase", {"ground": "soft", "k": 90e3, "d": 10.0}),
    ("ch6-ba", "phase", {"pushes": ("5.0:5.1:100:0",)}),
    ("ch4-min-sr-ba", "ffpd", {}),
]


def _loops(gait, ctrl, kw, duration, lib):
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.simulate.walker import ClosedLoop

    prep = prepare(RunRequest(gait=gait, controller=ctrl, duration=duration, **kw), lib)
    ground = (prep.request.k, prep.request.d) if prep.request.ground == "soft" else None
    return {engine: ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain,
                               prep.pushes, prep.options, prep.request.limits, ground=ground,
                               engine=engine)
            for engine in ("python", "compiled")}


def run_both(loops, duration, repeat):
    """Best-of-``repeat`` (python, compiled) walk results, alternating."""
    best = {"python": None, "compiled": None}
    for _ in range(repeat):
        for name, cl in loops.items():
            wr = cl.run(duration)
            if best[name] is None or wr.cpu_time < best[name].cpu_time:
                best[name] = wr
    return best["python"], best["compiled"]


def _last_td(wr) -> float:
    xs = [e.info["x"] for e in wr.sim.events if e.name == "touchdown"]
    return float(xs[-1]) if xs else 0.0


def differences(a, b) -> dict[str, float]:
    """Largest differences between two walk results (state, event times, end time)."""
    ta = np.array([e.t for e in a.sim.events])
    tb = np.array([e.t for e in b.sim.events])
    same_events = len(ta) == len(tb) and [e.name for e in a.sim.events] == [
        e.name for e in b.sim.events]
    return {"x_end": float(np.max(np.abs(a.sim.x_end - b.sim.x_end))),
            "x_samples": float(np.max(np.abs(a.sim.x - b.sim.x)))
            if a.sim.x.shape == b.sim.x.shape else float("inf"),
            "event_t": float(np.max(np.abs(ta - tb))) if same_events and len(ta) else (
                0.0 if same_events else float("inf")),
            "t_end": abs(a.sim.t_end - b.sim.t_end),
            "last_td_x": abs(_last_td(a) - _last_td(b)),
            "same_outcome": float(a.fall == b.fall)}


def main() -> None:
    """Run the comparison and print one line per configuration."""
    from bipedcli.store import open_library

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args()
    lib = open_library()
    print(f"cpu count {os.cpu_count()}, load {os.getloadavg()[0]:.2f}, {args.duration:g} s "
          f"walks, best of {args.repeat}")
    for gait, ctrl, kw in CONFIGS:
        loops = _loops(gait, ctrl, kw, args.duration, lib)
        for cl in loops.values():
            cl.run(min(args.duration, 1.0))  # build and load the compiled code
        t0 = time.perf_counter()
        old, new = run_both(loops, args.duration, args.repeat)
        d = differences(old, new)
        rtf_o, rtf_n = old.sim.t_end / old.cpu_time, new.sim.t_end / new.cpu_time
        print(f"{ctrl:5s} {gait:14s} {kw!s:58s} python {old.cpu_time:6.3f} s "
              f"({rtf_o:5.1f}x)  compiled {new.cpu_time:6.3f} s ({rtf_n:6.1f}x)  "
              f"x{old.cpu_time / new.cpu_time:.1f}  diff x_end {d['x_end']:.1e} "
              f"samples {d['x_samples']:.1e} events {d['event_t']:.1e} "
              f"last touch-down x {d['last_td_x']:.1e} "
              f"{'same outcome' if d['same_outcome'] else 'OUTCOME DIFFERS'} "
              f"({'walked' if new.fall is None else 'fell'}; "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
