"""``bipedcli tune``: controller gains by particle swarm (thesis sections 2.4, 4.4) or CMA-ES."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
import typer

from bipedcli.cli.naming import NameOption, naming_library
from bipedcli.cli.output import emit, info, table
from bipedcli.cli.progress import GridProgress
from bipedcli.cli.state import STATE
from bipedcli.cli.units import DELTA_BAR_SCALE, DELTA_BAR_UNIT, header
from bipedcli.store import Entry, open_library


def summary(entry: Entry, cached: bool) -> dict[str, Any]:
    """The ``--json`` form of a tune."""
    return {"id": entry.id, "kind": entry.kind, "subkind": entry.subkind,
            "status": entry.status, "cached": cached, "metrics": entry.metrics,
            "baselines": entry.meta.get("baselines", {}), "solver": entry.solver,
            "gain_names": entry.meta.get("gain_names"),
            "best_gains": entry.array("best_gains"),
            "history": {k.split("/", 1)[1]: entry.array(k) for k in entry.arrays
                        if k.startswith("history/")},
            "spec": entry.spec}


def render(entry: Entry, cached: bool) -> None:
    """The best gains beside the baselines, and the search's statistics."""
    m, s = entry.metrics, entry.solver
    crit = m["criterion"]
    names = entry.meta.get("gain_names", [])
    units = entry.meta.get("gain_units", [])
    best = entry.array("best_gains")
    rows: list[list[Any]] = [[f"{n} [{u}]", float(v), float(lo), float(hi)]
                             for n, u, v, lo, hi in zip(names, units, best,
                                                        entry.array("lower"),
                                                        entry.array("upper"), strict=True)]
    tab = table(f"tune {entry.id[:12]} ({entry.subkind}, criterion {crit}): best gains",
                ["gain", "best", "lower", "upper"], rows)
    unit = entry.unit("history/value")
    cols = ["gains", header(crit, "-" if unit == "1" else unit), "walked", "run"]
    comp: list[list[Any]] = [[f"tuned (evaluation {m['best_evaluation']})",
                              m["best_value"], m["best_walked"], m["best_run"][:12]]]
    for name, b in entry.meta.get("baselines", {}).items():
        comp.append([name, b["value"], b["outcome"] == 1, b["run"][:12]])
    if "history/delta_bar" in entry.arrays:  # the criterion is -delta_bar [m]: shown in cm
        cols[1] = header("delta_bar", DELTA_BAR_UNIT)
        found = [entry.array("history/delta_bar")[m["best_evaluation"]],
                 *(b["delta_bar"] for b in entry.meta.get("baselines", {}).values())]
        for row, d in zip(comp, found, strict=True):
            row[1] = None if d is None or not np.isfinite(d) else DELTA_BAR_SCALE * d
    ctab = table(f"{crit} (fall: penalty >= {entry.meta.get('fall_penalty')})", cols, comp)
    stat = (f"{m['n_evaluations']} evaluations ({m['n_walked']} walked, {m['n_fell']} fell, "
            f"{m['n_failed']} failed); {s.get('simulated')} runs simulated, "
            f"{s.get('read_back')} read back; CPU {s.get('cpu_time_evaluations_s', 0):.0f} s "
            f"in evaluations, wall {s.get('wall_time_s', 0):.0f} s "
            f"({s.get('executor')} x {s.get('workers')})")
    ctab.caption = stat + ("" if not cached else "; read back from the library")
    if STATE.json:
        emit(summary(entry, cached), None)
        return
    from bipedcli.cli.output import stdout_console

    emit(summary(entry, cached), tab)
    stdout_console().print(ctab)


def tune(
    gait: Annotated[str, typer.Argument(help="Gait id (prefix) or reference name.")],
    controller: Annotated[str, typer.Option(
        help="ffpd (ten gains Kp1..5, Kd1..5, eq. 4.26) | phase (Kp, Kd, eq. 6.16) | task-fl "
             "(KP_G,KD_G,KP_sw,KD_sw,KP_T,KD_T, eqs. 2.32/2.40).")] = "ffpd",
    criterion: Annotated[str, typer.Option(
        help="Minimized: sr (eq. 4.24, the thesis's) | cot | tracking (tracking_rms) | "
             "task-goal (task-fl: worst of CoM/10 mm, swing foot/30 mm, trunk/20 mrad RMS; "
             "+100 if the CoP leaves the foot) | delta-bar (largest rough amplitude walked, "
             "maximized; ffpd, phase).")] = "sr",
    method: Annotated[str, typer.Option(
        help="pso (particle swarm, pymoo; the thesis's) | cma (CMA-ES, cma).")] = "pso",
    budget: Annotated[int, typer.Option(
        help="Closed-loop evaluations of the search (a multiple of --pop).")] = 100,
    pop: Annotated[int, typer.Option(
        help="Points per generation (swarm size / CMA-ES population).")] = 10,
    seed: Annotated[int, typer.Option(help="Optimizer seed (same seed: same history).")] = 0,
    bounds: Annotated[str | None, typer.Option(
        help="Gain box overrides NAME=LO:HI,... with NAME a gain (Kp3, KD_sw) or a group "
             "(Kp, Kd; task-fl KP, KD); defaults: docs/tune.md.")] = None,
    duration: Annotated[float, typer.Option(help="Simulated time of each run [s].")] = 10.0,
    interpolation: Annotated[str, typer.Option(
        help="ffpd reference interpolation: linear | collocation.")] = "linear",
    terrain_seeds: Annotated[str, typer.Option(
        help="--criterion delta-bar: rough-terrain seeds (e.g. 0:2).")] = "0",
    delta_max: Annotated[float, typer.Option(
        help="--criterion delta-bar: largest amplitude searched [m].")] = 0.05,
    resolution: Annotated[float, typer.Option(
        help="--criterion delta-bar: amplitude grid [m].")] = 0.002,
    executor: Annotated[str, typer.Option(
        help="serial | processes | dask (bipedcli[distributed]); same history.")
                        ] = "processes",
    workers: Annotated[int, typer.Option(
        help="Worker processes (processes: local; dask: LocalCluster size).")] = 1,
    scheduler: Annotated[str | None, typer.Option(
        help="--executor dask: scheduler address (tcp://host:8786).")] = None,
    keep_runs: Annotated[bool, typer.Option(
        "--keep-runs/--no-keep-runs",
        help="Store every evaluation's run (~3 MB per 10 s run) so a killed tune resumes.")
                         ] = True,
    force: Annotated[bool, typer.Option(
        help="Recompute the tune (stored runs are read back).")] = False,
    name: NameOption = None,
) -> None:
    """Tune a controller's gains on a stored gait by closed-loop runs.

    Every evaluation is a cached run (a killed tune started again resumes); the finished
    tune is a library entry read back on a second call. The controller's named gain sets
    (ffpd: 550-40 and table-4.3; phase: default; task-fl: table-2.2) are evaluated beside
    the search. A fall is an infeasible point (docs/tune.md). Use the result with
    `bipedcli simulate GAIT --controller C --gains tune:ID`.

    Examples:

    \b
      bipedcli tune ch4-min-sr-ba --criterion sr --method pso --budget 200 --workers 2
      bipedcli tune ch4-min-sr-ba --criterion sr --method cma --budget 200 --workers 2
      bipedcli tune slipsl-A --controller task-fl --criterion tracking --budget 12 --pop 6
      bipedcli tune ch6-ba --controller phase --bounds Kp=5000:15000,Kd=100:400 \
          --duration 1.5 --budget 6 --pop 3
      bipedcli tune ch6-ba --controller phase --criterion delta-bar --duration 1.5 \
          --budget 2 --pop 2 --delta-max 0.02 --resolution 0.01
      bipedcli simulate ch4-min-sr-ba --controller ffpd --gains tune:ch4-min-sr-ba-pso
      bipedcli tune ch6-ba --controller phase --duration 1.5 --budget 6 --pop 3 --name kp-kd
      bipedcli simulate ch6-ba --controller phase --gains tune:kp-kd
    """
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.tune.problem import gain_space, make_criterion
    from bipedcli.tune.run import make_settings
    from bipedcli.tune.run import tune as run_tune

    ts = make_settings(method, budget, pop, seed)
    space = gain_space(controller, bounds)
    crit = make_criterion(criterion, controller, terrain_seeds, delta_max, resolution)
    ex = executor_spec(executor, workers, scheduler)
    base = RunRequest(gait=gait, controller=controller, duration=duration,
                      interpolation=interpolation)
    lib = naming_library(open_library(STATE.library), name, "tune", ts.method)
    info(f"tune {gait}: {controller} gains ({space.dim}), {criterion}, {method}, "
         f"{ts.generations} x {ts.pop} evaluations, seed {seed}, {ex.kind} x {ex.workers}")
    with GridProgress(f"tune {gait}", "evaluations") as progress:
        res = run_tune(base, space, crit, ts, lib, executor=ex, force=force,
                       keep_runs=keep_runs, progress=progress)
    if res.cached:
        info(f"tune {res.entry.id[:12]} found in the library (--force recomputes)")
    render(res.entry, res.cached)

