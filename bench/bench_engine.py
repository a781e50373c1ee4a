"""Closed-loop engine: today's dense output against the previous one, side by side in one run.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_engine.py [--repeat 3] [--duration 10]

For each shipped-gait configuration (phase controller on flat, rough and soft ground, with a
push, at the thesis's settings rtol = atol = 1e-8 with a 1 ms step limit; ffpd on flat
ground) the same ``ClosedLoop`` runs alternately with the previous ``RkDense.__call__``
(``legacy``, restored for the run) and the current one, ``repeat`` times each; printed: the
best CPU time of each, the real-time factor, the speed-up, and the largest differences of the
final state, the event times and the metrics-relevant end time (equal within 1e-6 is the
acceptance criterion; ``tests/test_engine_equivalence.py`` checks it on short runs).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from bipedcli.simulate import dense


def legacy_call(self, t):  # the RkDense.__call__ before the scalar fast path
    """``RkDense.__call__`` as it was (reference for the comparison)."""
    x = (t - self.t_old) / self.h
    if np.ndim(t) == 0:
        p = [x]
        for _ in range(self.n - 1):
            p.append(p[-1] * x)
        return self.y_old + self.h * self.Q.dot(p)
    p2 = np.cumprod(np.broadcast_to(x, (self.n, x.size)), axis=0)
    return self.y_old[:, None] + self.h * self.Q.dot(p2)


CONFIGS = [
    ("ch6-ba", "phase", {}),
    ("ch6-ba", "phase", {"rtol": 1e-8, "atol": 1e-8, "max_step": 1e-3}),
    ("ch6-ba", "phase", {"terrain": "rough", "delta": 0.02, "seed": 0}),
    ("ch6-ba", "phase", {"ground": "soft", "k": 90e3, "d": 10.0}),
    ("ch6-ba", "phase", {"pushes": ("5.0:5.1:100:0",)}),
    ("ch4-min-sr-ba", "ffpd", {}),
]


def _loop(gait, ctrl, kw, duration, lib):
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.simulate.walker import ClosedLoop

    prep = prepare(RunRequest(gait=gait, controller=ctrl, duration=duration, **kw), lib)
    ground = (prep.request.k, prep.request.d) if prep.request.ground == "soft" else None
    return ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                      prep.options, ground=ground)


def run_both(cl, duration, repeat):
    """Best-of-``repeat`` (legacy, current) walk results, alternating."""
    new_call = dense.RkDense.__call__
    best = {"legacy": None, "current": None}
    for _ in range(repeat):
        for name, call in (("legacy", legacy_call), ("current", new_call)):
            dense.RkDense.__call__ = call
            try:
                wr = cl.run(duration)
            finally:
                dense.RkDense.__call__ = new_call
            if best[name] is None or wr.cpu_time < best[name].cpu_time:
                best[name] = wr
    return best["legacy"], best["current"]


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
        cl = _loop(gait, ctrl, kw, args.duration, lib)
        cl.run(min(args.duration, 1.0))  # build the compiled functions
        t0 = time.perf_counter()
        old, new = run_both(cl, args.duration, args.repeat)
        d = differences(old, new)
        rtf_o, rtf_n = old.sim.t_end / old.cpu_time, new.sim.t_end / new.cpu_time
        print(f"{ctrl:5s} {gait:14s} {kw!s:58s} legacy {old.cpu_time:6.3f} s "
              f"({rtf_o:5.1f}x)  current {new.cpu_time:6.3f} s ({rtf_n:5.1f}x)  "
              f"x{old.cpu_time / new.cpu_time:.2f}  diff x_end {d['x_end']:.1e} "
              f"samples {d['x_samples']:.1e} events {d['event_t']:.1e} "
              f"{'same outcome' if d['same_outcome'] else 'OUTCOME DIFFERS'} "
              f"({'walked' if new.fall is None else 'fell'}; "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
