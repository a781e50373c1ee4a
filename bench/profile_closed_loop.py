"""Where a closed-loop 5-link run spends its time: a cProfile breakdown of ``ClosedLoop.run``.

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/profile_closed_loop.py [--gait ch6-ba] [--controller phase]
        [--duration 10] [--thesis] [--top 25]

Builds the run exactly as ``bipedcli simulate`` does (``bipedcli.simulate.runs.prepare``),
runs it once to build the compiled functions, then profiles one more run and prints the CPU
time, the real-time factor, the integrator counters and the functions with the largest own
(``tottime``) and cumulative time. ``--thesis`` uses the thesis's settings (rtol = atol =
1e-8, 1 ms step limit). Needs the shipped library (reference gaits) or ``--library``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from pathlib import Path


def main() -> None:
    """Profile one run and print the breakdown."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--gait", default="ch6-ba")
    ap.add_argument("--controller", default="phase")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--thesis", action="store_true")
    ap.add_argument("--terrain", default="flat")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--library", type=Path, default=None)
    args = ap.parse_args()
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.simulate.walker import ClosedLoop
    from bipedcli.store import open_library

    lib = open_library(args.library)
    kw = {"rtol": 1e-8, "atol": 1e-8, "max_step": 1e-3} if args.thesis else {}
    if args.terrain == "rough":
        kw.update(terrain="rough", delta=0.02, seed=0)
    prep = prepare(RunRequest(gait=args.gait, controller=args.controller,
                              duration=args.duration, **kw), lib)
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                    prep.options)
    cl.run(args.duration)  # build and warm up
    plain = min((cl.run(args.duration) for _ in range(2)), key=lambda w: w.cpu_time)
    prof = cProfile.Profile()
    c0 = time.process_time()
    prof.enable()
    wr = cl.run(args.duration)
    prof.disable()
    cpu = time.process_time() - c0
    st = wr.sim.stats
    print(f"{args.gait} {args.controller} {kw}: cpu {plain.cpu_time:.3f} s (profiled "
          f"{cpu:.3f} s), RTF {plain.sim.t_end / plain.cpu_time:.1f}x, steps "
          f"{st.n_steps}, nfev {st.nfev}, segments {st.n_segments}, transitions "
          f"{st.n_transitions}, guard evaluations {st.n_guard_evals}")
    for key in ("tottime", "cumulative"):
        s = io.StringIO()
        pstats.Stats(prof, stream=s).strip_dirs().sort_stats(key).print_stats(args.top)
        print(s.getvalue())


if __name__ == "__main__":
    main()
