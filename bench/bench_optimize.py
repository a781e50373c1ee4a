"""Wall time of the 5-link gait problems: construction vs IPOPT, cold vs warm-started.

For each problem (default grids of the thesis unless ``--nodes`` is given) and each repeat:

* **build**: transcription of the NLP and creation of the IPOPT solver object, from scratch
  (the runner's per-structure solver cache, ``runner._walking_solver``, is cleared first; the
  stepping-down problem is rebuilt by ``optimize_stepdown`` on every call anyway, because its
  start state is a bound, not an NLP parameter);
* **cold**: IPOPT from the problem's default initial guess (what ``optimize walk`` does);
* **warm build**: creating the warm-start solver object (first warm solve only);
* **warm same**: IPOPT warm-started (primal + multipliers) from the cold solution of the
  same problem and constants (what a re-solve with ``--warm-start`` of an identical
  structure costs);
* **warm +1cm**: IPOPT warm-started from the cold solution with the step length changed by
  +0.01 m (an NLP constant: no rebuild; a continuation step);
* **end-to-end**: ``optimize_walk`` / ``optimize_stepdown`` with ``force=True`` into a
  temporary library with a cleared solver cache (build + solve + metrics + HDF5 write), wall
  time and CPU time of this process (``time.process_time``: what "on one core" means, and
  less disturbed than the wall time when other work shares the machine).

Medians over ``--repeat`` runs are printed as a markdown table; iterations are those of the
last repeat. Run::

    .venv/bin/python bench/bench_optimize.py --repeat 3 --problems ch6-ba-walk,ch6-stepdown
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from bipedcli.optimize import Guess, Solver, SolverOptions
from bipedcli.optimize.gaits import runner
from bipedcli.optimize.gaits.builder import stepdown_problem
from bipedcli.optimize.gaits.guess import default_stepdown_guess, default_walking_guess
from bipedcli.optimize.gaits.runner import (
    BA_GUESS,
    STEPDOWN_KNEE_ST_MAX,
    STEPDOWN_KNEE_SW_MIN,
    WalkRequest,
    build_model,
    optimize_stepdown,
    optimize_walk,
    resolve,
    walking_solver,
)
from bipedcli.optimize.gaits.trajectory import result_from_entry
from bipedcli.store import open_library

#: Problems of issue 4 (Table 5.1: model 1 = no wobbling mass, no springs; model 6 = active
#: wobbling mass with biarticular springs).
WALKS = {
    "ch4-min-sr-nominal": dict(chapter=4, criterion="min-sr"),
    "ch4-min-sr-ba": dict(chapter=4, criterion="min-sr", biarticular=True),
    "ch4-max-speed": dict(chapter=4, criterion="max-speed"),
    "ch5-model1": dict(chapter=5),
    "ch5-model6": dict(chapter=5, wobbling_mass="active", biarticular=True),
    "ch6-ba-walk": dict(chapter=6, biarticular=True),
}
PROBLEMS = (*WALKS, "ch6-stepdown")


@dataclass
class Sample:
    build: list[float] = field(default_factory=list)
    cold: list[float] = field(default_factory=list)
    warm_build: list[float] = field(default_factory=list)
    warm_same: list[float] = field(default_factory=list)
    warm_step: list[float] = field(default_factory=list)
    end_to_end: list[float] = field(default_factory=list)
    end_to_end_cpu: list[float] = field(default_factory=list)
    iters: tuple[int, int, int] = (0, 0, 0)
    status: str = ""


def _request(name: str, nodes: int | None) -> WalkRequest:
    return WalkRequest(nodes=nodes, **WALKS[name])


def _bench_walk(name: str, lib, nodes: int | None, out: Sample) -> None:
    req = _request(name, nodes)
    spec, st = resolve(req)
    consts = {"torque_limit": st.torque_limit, "step_length": st.step_length}
    runner._walking_solver.cache_clear()
    t0 = time.perf_counter()
    solver = walking_solver(spec)
    out.build.append(time.perf_counter() - t0)
    model = build_model(spec["model"])
    guess = default_walking_guess(model, st.step_length, st.step_time or 0.6)
    if spec["optimize_ba"]:
        guess = Guess(phases=guess.phases, p=[BA_GUESS["kappa_bar"], BA_GUESS["r"]])
    _solve_three(solver, guess, consts, out)
    runner._walking_solver.cache_clear()
    t0, c0 = time.perf_counter(), time.process_time()
    optimize_walk(req, lib, force=True)
    out.end_to_end.append(time.perf_counter() - t0)
    out.end_to_end_cpu.append(time.process_time() - c0)


def _solve_three(solver: Solver, guess: Guess, consts: dict[str, float], out: Sample) -> None:
    cold = solver.solve(guess=guess, constants=consts)
    out.cold.append(cold.t_solve)
    t0 = time.perf_counter()
    solver.warm_nlpsol  # noqa: B018 - built on first use; timed separately
    out.warm_build.append(time.perf_counter() - t0)
    same = solver.solve(constants=consts, warm_start=cold)
    out.warm_same.append(same.t_solve)
    step = solver.solve(constants={**consts, "step_length": consts["step_length"] + 0.01},
                        warm_start=cold)
    out.warm_step.append(step.t_solve)
    out.iters = (cold.iterations, same.iterations, step.iterations)
    out.status = "/".join("ok" if r.success else r.status for r in (cold, same, step))


def _bench_stepdown(lib, nodes: int | None, out: Sample, drop: float = 0.10) -> None:
    walk, _ = optimize_walk(_request("ch6-ba-walk", nodes), lib)  # cached after the first
    if walk.status != "ok":
        raise SystemExit(f"walking gait {walk.id[:12]} is {walk.status}; cannot step down")
    t0 = time.perf_counter()
    # the same steps as runner.optimize_stepdown's compute()
    st = runner._settings_from_dict(walk.spec["settings"])
    from dataclasses import replace

    st = replace(st, knee_st=(st.knee_st[0], max(st.knee_st[1], STEPDOWN_KNEE_ST_MAX)),
                 knee_sw=(min(st.knee_sw[0], STEPDOWN_KNEE_SW_MIN), st.knee_sw[1]))
    p_model = walk.array("p_model")
    model_spec = dict(walk.spec["model"])
    model_spec["springs"] = {"kappa_bar": float(p_model[0]), "r": float(p_model[1])}
    model = build_model(model_spec)
    x_start = result_from_entry(walk).phases[0].xT
    problem = stepdown_problem(model, st, x_start, (-drop - 0.01, -drop))
    solver = Solver(problem, SolverOptions(scheme=st.scheme, degree=st.degree,
                                           max_iter=min(st.max_iter, 1000)))
    out.build.append(time.perf_counter() - t0)
    guess = default_stepdown_guess(model, x_start, st.step_length, -drop - 0.005)
    _solve_three(solver, guess, {"torque_limit": st.torque_limit,
                                 "step_length": st.step_length}, out)
    t0, c0 = time.perf_counter(), time.process_time()
    optimize_stepdown(walk.id, lib, drop=drop, force=True)
    out.end_to_end.append(time.perf_counter() - t0)
    out.end_to_end_cpu.append(time.process_time() - c0)


def _med(v: list[float]) -> str:
    return f"{statistics.median(v):.2f}" if v else "-"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per problem (median shown)")
    ap.add_argument("--problems", default=",".join(PROBLEMS),
                    help=f"comma-separated subset of: {', '.join(PROBLEMS)}")
    ap.add_argument("--nodes", type=int, default=None,
                    help="override the finite elements N of every problem (default: thesis)")
    args = ap.parse_args(argv)
    names = [p.strip() for p in args.problems.split(",") if p.strip()]
    unknown = [p for p in names if p not in PROBLEMS]
    if unknown:
        ap.error(f"unknown problem {unknown[0]!r}; allowed: {', '.join(PROBLEMS)}")
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    os.environ.setdefault("BIPEDCLI_SHIPPED_LIBRARY", "")
    results: dict[str, Sample] = {}
    with tempfile.TemporaryDirectory(prefix="bench_optimize_") as tmp:
        lib = open_library(Path(tmp) / "lib")
        for name in names:
            s = Sample()
            for i in range(args.repeat):
                if name == "ch6-stepdown":
                    _bench_stepdown(lib, args.nodes, s)
                else:
                    _bench_walk(name, lib, args.nodes, s)
                print(f"{name} run {i + 1}/{args.repeat}: build {s.build[-1]:.2f} s, "
                      f"cold {s.cold[-1]:.2f} s ({s.iters[0]} it), {s.status}",
                      file=sys.stderr, flush=True)
            results[name] = s
    print(f"\nmedian of {args.repeat} run(s); {os.cpu_count()} CPUs; "
          f"grid N = {args.nodes or 'thesis default'}, d = 3\n")
    print("| problem | build [s] | IPOPT cold [s] | it cold | warm build [s] "
          "| IPOPT warm same [s] | it | IPOPT warm +1 cm [s] | it | end-to-end [s] "
          "| end-to-end CPU [s] | status |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, s in results.items():
        print(f"| {name} | {_med(s.build)} | {_med(s.cold)} | {s.iters[0]} "
              f"| {_med(s.warm_build)} | {_med(s.warm_same)} | {s.iters[1]} "
              f"| {_med(s.warm_step)} | {s.iters[2]} | {_med(s.end_to_end)} "
              f"| {_med(s.end_to_end_cpu)} | {s.status} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
