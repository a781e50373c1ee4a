"""``bipedcli sweep``: grids of closed-loop runs (delta-bar robustness maps, push maps).

``sweep delta-bar`` is thesis section 6.4.3 (Figs. 6.10-6.12, :mod:`bipedcli.analysis.sweep`);
``sweep push`` is the push map of ``bipedcli simulate ... --push-grid`` (Fig. 3.11,
:mod:`bipedcli.analysis.pushmap`), the same entry, with the executors of
:mod:`bipedcli.analysis.executors`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.markup import escape

from bipedcli.cli.naming import NameOption, check_name_key, naming_library
from bipedcli.cli.output import emit, info, stdout_console, table
from bipedcli.cli.progress import GridProgress
from bipedcli.cli.state import STATE
from bipedcli.errors import InputError, JobFailedError
from bipedcli.readings import DEFAULT_FALL_RULES, DEFAULT_PHASE_OUTPUTS

app = typer.Typer(help="Grids of closed-loop runs: delta-bar robustness maps (Figs. 6.10-6.12) "
                       "and push maps (Fig. 3.11).", no_args_is_help=True)

_WORKERS_HELP = "Worker processes (processes: local; dask: LocalCluster size)."
_EXECUTOR_HELP = ("serial | processes (local, spawn) | dask (Dask distributed, extra "
                  "bipedcli[distributed]); results are identical.")
_SCHEDULER_HELP = ("--executor dask: scheduler address, e.g. tcp://host:8786 (workers must see "
                   "the library folder); default: a LocalCluster of --workers processes.")


def _cm(values: Any) -> list[Any]:
    """Metres to centimetres for a table row (None for NaN)."""
    return [None if not np.isfinite(v) else float(100.0 * v) for v in values]


#: Arrays of a delta-bar sweep in its ``--json`` form (their units under ``units``: SI, m).
_SUMMARY_ARRAYS = ("r", "kappa_bar", "delta_bar", "delta_bar_mean", "sr_flat", "speed_flat",
                   "sr_rough", "sr_rough_mean")


def summary(res: Any) -> dict[str, Any]:
    """The ``--json`` form of a delta-bar sweep (SI units, named in ``units``)."""
    e = res.entry
    return {"id": e.id, "kind": e.kind, "subkind": e.subkind, "status": e.status,
            "cached": res.cached, "simulated": res.simulated,
            "r": e.array("r"), "kappa_bar": e.array("kappa_bar"), "seeds": e.array("seeds"),
            "delta_bar": e.array("delta_bar"), "delta_bar_mean": e.array("delta_bar_mean"),
            "capped": e.array("capped"), "walks_flat": e.array("walks_flat"),
            "sr_flat": e.array("sr_flat"), "speed_flat": e.array("speed_flat"),
            **({"sr_rough": e.array("sr_rough"), "sr_rough_mean": e.array("sr_rough_mean")}
               if "sr_rough" in e.arrays else {}),
            "runs_per_search": e.array("runs_per_search"),
            "layout": "delta_bar[i][j][s]: r[i], kappa_bar[j] (Nm), seeds[s]; values in m; "
                      "*_flat[i][j]: flat ground (SR eq. 6.18, speed m/s)",
            "units": {n: e.unit(n) for n in e.arrays if n in _SUMMARY_ARRAYS},
            "metrics": e.metrics, "solver": e.solver, "spec": e.spec}


def _best_caption(res: Any, extra: str) -> str:
    """The best point of a sweep, ``extra``, and whether it was read back or simulated."""
    m = res.entry.metrics
    return escape(f"best: r = {m['best_r']:g}, kappa_bar = {m['best_kappa_bar']:g} Nm, "
                  f"{100 * m['best_delta_bar_mean']:.3g} cm{extra} "
                  f"({'cached' if res.cached else f'{res.simulated} runs simulated'})")


def render(res: Any) -> None:
    """Print a delta-bar sweep: mean delta-bar [cm] and flat-ground SR, rows r, columns kappa."""
    e = res.entry
    r, kb = e.array("r"), e.array("kappa_bar")
    mean, sr, wf = e.array("delta_bar_mean"), e.array("sr_flat"), e.array("walks_flat")
    m = e.metrics
    if STATE.json:
        emit(summary(res), None)
        return
    title = (f"delta-bar sweep {e.id[:12]}: mean delta_bar [cm] over {m['n_seeds']} seed(s), "
             f"search {e.spec['search']}, resolution {100 * e.spec['resolution']:g} cm")
    if len(kb) > MAX_TABLE_COLUMNS:  # one column per kappa_bar would not fit a terminal
        _render_by_row(res, title)
        return
    cols = ["r [-] \\ kappa_bar [Nm]"] + [f"{v:g}" for v in kb]
    rows = [[f"{r[i]:g}"] + [c if wf[i, j] else "fell (flat)" for j, c in
                             enumerate(_cm(mean[i]))] for i in range(len(r))]
    tab = table(escape(title), cols, rows)
    tab.caption = _best_caption(res, f"; default model (kappa_bar = 0): "
                                     f"{100 * m['default_delta_bar_mean']:.3g} cm"
                                if "default_delta_bar_mean" in m else "")
    emit(summary(res), tab)
    sr_rows = [[f"{r[i]:g}"] + [float(v) if np.isfinite(v) else None for v in sr[i]]
               for i in range(len(r))]
    stdout_console().print(table("specific resistance SR on flat ground (eq. 6.18; - fell)",
                                 cols, sr_rows))
    if m.get("sr_delta") is not None and "sr_rough_mean" in e.arrays:
        srr = e.array("sr_rough_mean")
        rows_r = [[f"{r[i]:g}"] + [float(v) if np.isfinite(v) else None for v in srr[i]]
                  for i in range(len(r))]
        stdout_console().print(table(escape(
            f"SR on rough terrain, delta = {100 * m['sr_delta']:g} cm (Fig. 6.12), mean over "
            "the seeds that walked (- none)"), cols, rows_r))


#: More kappa_bar values than this: ``render`` prints one row per r with its best point
#: instead of the full tables (the arrays are in ``--json``, the figures in ``--plot``).
MAX_TABLE_COLUMNS = 12


def _render_by_row(res: Any, title: str) -> None:
    """A wide sweep in one row per r: delta_bar at kappa_bar = 0, the best kappa_bar there
    and its delta_bar [cm] and flat-ground SR, and how many points fell on flat ground."""
    e = res.entry
    r, kb = e.array("r"), e.array("kappa_bar")
    mean, sr, wf = e.array("delta_bar_mean"), e.array("sr_flat"), e.array("walks_flat")
    rows = []
    for i in range(len(r)):
        walked = np.flatnonzero(wf[i])
        if walked.size == 0:
            rows.append([f"{r[i]:g}", None, None, None, None, f"{len(kb)} of {len(kb)}"])
            continue
        j = int(walked[np.argmax(mean[i, walked])])
        at0 = _cm(mean[i, :1])[0] if wf[i, 0] and kb[0] == 0 else None
        rows.append([f"{r[i]:g}", at0, f"{kb[j]:g}", _cm(mean[i, j:j + 1])[0],
                     float(sr[i, j]) if np.isfinite(sr[i, j]) else None,
                     f"{len(kb) - walked.size} of {len(kb)}"])
    cols = ["r [-]", "at kappa_bar 0 [cm]", "best kappa_bar [Nm]", "best [cm]", "its SR (flat)",
            "fell (flat)"]
    tab = table(escape(title + f"; {len(kb)} kappa_bar values, best per r"), cols, rows)
    tab.caption = _best_caption(res, f"; every value: --json, figures: --plot FILE or report "
                                     f"plot {e.id[:12]}")
    emit(summary(res), tab)


@app.command("delta-bar")
def delta_bar(
    gait: Annotated[str, typer.Argument(help="Chapter 6 gait id (prefix) or name, e.g. ch6-ba.")],
    r: Annotated[str | None, typer.Option(
        "--r", help="Lever-arm ratios r = r_h/r_k [-], START:STOP:STEP or a list; each in "
                    "0.01..5.")] = None,
    kappa: Annotated[str | None, typer.Option(
        "--kappa-bar", help="Spring constants kappa_bar = kappa r_k^2 [Nm], START:STOP:STEP or a "
                        "list; each in 0..2000.")] = None,
    grid_name: Annotated[str | None, typer.Option(
        "--grid", help="thesis: the whole Fig. 6.10 grid, --r 1:5:0.2 --kappa-bar 0:200:5 (861 "
                       "points; hours here). Needed when --r and --kappa-bar are not given.")
    ] = None,
    seeds: Annotated[str, typer.Option(
        help="Rough-terrain seeds, START:STOP[:STEP] or a list (the thesis: 10 terrains).")
    ] = "0:9",
    delta_max: Annotated[float, typer.Option(
        help="Largest terrain amplitude searched [m], at most 0.1.")] = 0.1,
    resolution: Annotated[float, typer.Option(
        help="delta grid spacing [m] (the thesis stepped by 0.001).")] = 0.001,
    search: Annotated[str, typer.Option(
        help="bisect (log2 runs; assumes the outcome is monotone in delta) | step (the "
             "thesis: up from 0 to the first fall).")] = "bisect",
    sr_delta: Annotated[float, typer.Option(
        help="Terrain amplitude of the rough-terrain SR of Fig. 6.12 [m] (one more run per "
             "point and seed unless the search ran it; 0: not measured).")] = 0.025,
    duration: Annotated[float, typer.Option(help="Walk time that counts as success [s].")
                        ] = 10.0,
    workers: Annotated[int, typer.Option(help=_WORKERS_HELP)] = 1,
    executor: Annotated[str, typer.Option(help=_EXECUTOR_HELP)] = "processes",
    scheduler: Annotated[str | None, typer.Option(help=_SCHEDULER_HELP)] = None,
    keep_runs: Annotated[bool, typer.Option(
        help="Also store every run entry (~3 MB per 10 s run).")] = False,
    plot: Annotated[Path | None, typer.Option(
        help="Draw delta_bar vs kappa_bar per r (Fig. 6.11) and 1/SR (.png, .pdf, .svg).")
    ] = None,
    fall_rules: Annotated[str, typer.Option(
        help="Fall-rule set of every run: knee-stop | strict | thesis (docs/chapter6.md).")
    ] = DEFAULT_FALL_RULES,
    fall_limit: Annotated[list[str] | None, typer.Option(
        help="Override one fall limit, NAME=VALUE or NAME=off (e.g. knee_min=-0.2 rad); "
             "repeatable.")] = None,
    controller_springs: Annotated[str, typer.Option(
        help="The springs eq. 6.15 compensates: plant (each point's springs, cancelled "
             "exactly) | gait (the ones the gait was optimized with; docs/sweep.md).")
                                  ] = "plant",
    phase_outputs: Annotated[str, typer.Option(
        help="The outputs of eq. 6.17: joints | torso (docs/chapter6.md).")
                             ] = DEFAULT_PHASE_OUTPUTS,
    force: Annotated[bool, typer.Option(help="Re-simulate and recompute even if stored.")
                     ] = False,
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="Print the cost estimate (runs, measured s per run, wall time) and "
                          "stop; times one flat run unless it is recorded.")] = False,
    name: NameOption = None,
) -> None:
    """Largest rough-terrain amplitude walked, per biarticular spring combination (Fig. 6.10).

    For each (r, kappa_bar) the stored gait walks with its springs replaced (same reference
    trajectory, phase controller of section 6.3) on rough terrains (section 6.1.3): delta_bar
    is the largest delta on the grid k * resolution that walks --duration s without falling,
    per seed and averaged over the seeds. The flat-ground run (delta = 0) of each point also
    gives SR (eq. 6.18) and speed; a run at --sr-delta per seed the SR of Fig. 6.12.
    Stored as a sweep entry; asking again reads it back.
    Give the axes (--r, --kappa) or --grid thesis for the thesis's 861 points x 10 seeds
    (hours on 2 cores). Every finished run is recorded in the library as it completes, so
    an interrupted sweep (Ctrl-C, kill) resumes where it stopped; a sweep estimated to take
    more than 2 minutes prints the estimate first, --dry-run prints only the estimate.

    Examples:

    \b
      bipedcli sweep delta-bar ch6-ba --r 1,1.8,2.2,3 --kappa-bar 0,30,105,150 --seeds 0:3
      bipedcli sweep delta-bar ch6-ba --r 2.2 --kappa-bar 0:200:25 --seeds 0:9 --search step
      bipedcli sweep delta-bar ch6-ba --grid thesis --dry-run
      bipedcli --json sweep delta-bar ch6-ba --r 1,2.2 --kappa-bar 0,105 --executor dask --workers 2
      bipedcli sweep delta-bar ch6-ba --r 2,3 --kappa-bar 0,100 --seeds 0 --plot fig6-11.png
      bipedcli sweep delta-bar ch6-ba --r 2.2 --kappa-bar 0,105 --seeds 0:9 --fall-rules thesis
      bipedcli sweep delta-bar ch6-ba --r 2.2 --kappa-bar 0,105 --controller-springs gait
      bipedcli sweep delta-bar ch6-ba --r 2.2 --kappa-bar 0,105 --phase-outputs torso
      bipedcli sweep delta-bar ch6-ba --r 2.2 --kappa-bar 105 --seeds 0 --name ba-point
    """
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.analysis.sweep import (
        NOTICE_SECONDS,
        delta_bar_sweep,
        estimate_sweep,
        make_grid,
        sweep_key,
    )
    from bipedcli.cli.progress import format_duration
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.walker import fall_limits
    from bipedcli.store import open_library

    given_r, given_kappa = r, kappa
    r, kappa = _axes(r, kappa, grid_name)
    grid = make_grid(r, kappa, seeds, delta_max, resolution, search,
                     None if sr_delta == 0 else sr_delta)
    ex = executor_spec(executor, workers, scheduler)
    if plot is not None:
        from bipedcli.report.plots import check_output

        check_output(plot)
    base = RunRequest(gait=gait, controller="phase", duration=duration,
                      limits=fall_limits(fall_rules, fall_limit or ()),
                      controller_springs=controller_springs, phase_outputs=phase_outputs)
    lib = naming_library(open_library(STATE.library), name, "sweep", "delta-bar")
    key = sweep_key(base, grid, lib)  # gait, controller, duration: refused before the first message
    check_name_key(lib, "sweep", "delta-bar", key)  # before the estimate's timing run
    if grid_name is None and (given_r is None or given_kappa is None):  # never by default
        missing = " and ".join(o for o, v in (("--r", given_r), ("--kappa-bar", given_kappa))
                               if v is None)
        raise InputError(f"{missing} not given; give both axes (e.g. --r 1,2.2 --kappa-bar "
                         "0,105) or --grid thesis for the whole Fig. 6.10 grid (861 points; "
                         "--dry-run prints its cost)")
    n_pts = len(grid.r) * len(grid.kappa_bar)
    info(f"delta-bar sweep of {gait}: {len(grid.r)} r x {len(grid.kappa_bar)} kappa_bar = "
         f"{n_pts} points x {len(grid.seeds)} seed(s), delta 0..{100 * grid.delta_max:g} cm by "
         f"{100 * grid.resolution:g} cm ({grid.search}), {ex.kind} x {ex.workers}")
    est = estimate_sweep(base, grid, lib, ex, force=force)
    if est.cached:
        text = "stored in the library: read back, nothing to simulate"
    else:
        text = (f"estimate: {est.runs} runs ({est.points} flat + {est.searches} searches x "
                f"~{est.runs_per_search:g}; {est.recorded} flat run(s) already recorded) x "
                f"{est.seconds_per_run:.2f} s per run (measured"
                + ("" if est.cpu_per_run is None else f", {est.cpu_per_run:.2f} s CPU")
                + f") / {est.workers} worker(s) = about {format_duration(est.seconds)}"
                + (f" ({est.runs_per_search_basis})" if est.runs_per_search_basis else ""))
    if dry_run:
        if STATE.json:
            emit({"dry_run": True, "estimate": est.describe()}, None)
        else:
            info(text)
        return
    if est.seconds > NOTICE_SECONDS:
        info(text + "; finished runs are recorded as they complete (a rerun resumes)")
    with GridProgress(f"delta-bar {gait}", "flat runs + (point, seed) searches") as progress:
        res = delta_bar_sweep(base, grid, lib, executor=ex, force=force, keep_runs=keep_runs,
                              progress=progress)
    if res.cached:
        info(f"sweep {res.entry.id[:12]} found in the library (not simulated again; --force "
             "recomputes)")
    render(res)
    if plot is not None:
        from bipedcli.report.sweep_plots import plot_delta_bar

        info(f"wrote {plot_delta_bar(res.entry, plot)}")
    if res.entry.status != "ok":
        raise JobFailedError(f"sweep {res.entry.id[:12]}: {res.entry.metrics['n_failed_runs']} "
                             "run(s) failed (integrator); stored with status 'partial'")


#: The thesis's Fig. 6.10 axes (``--grid thesis``): r = 1:0.2:5, kappa_bar = 0:5:200 Nm.
THESIS_AXES = ("1:5:0.2", "0:200:5")


def _axes(r: str | None, kappa: str | None, grid_name: str | None) -> tuple[str, str]:
    """``--r`` and ``--kappa`` (the thesis's where not given, for validation only: a sweep
    without both axes needs ``--grid thesis``, checked after the other options)."""
    if grid_name is not None:
        if grid_name != "thesis":
            raise InputError(f"--grid {grid_name!r} unknown; allowed: thesis")
        if r is not None or kappa is not None:
            raise InputError("--grid thesis sets --r and --kappa; give either --grid or the "
                             "axes")
    return r or THESIS_AXES[0], kappa or THESIS_AXES[1]


@app.command("push")
def push(
    gait: Annotated[str, typer.Argument(help="Gait id (prefix) or reference name.")],
    grid: Annotated[str, typer.Option(
        "--push-grid", help="Push forces fx=A:B:S,fy=C:D:S [N] (an axis left out is 0 N; "
        "at most 2000 points).")],
    window: Annotated[str | None, typer.Option(
        "--push-window",
        help="Push window t0:t1 [s] (default 10.0:10.1 5-link, 2.0:2.1 template).")] = None,
    model: Annotated[str, typer.Option(
        help="5link | slipsl | vslipsl (a SLIP-SL gait's template itself).")] = "5link",
    controller: Annotated[str, typer.Option(
        help="5link: phase | ffpd | task-fl | vslipsl | vs-ba (see bipedcli simulate).")
    ] = "phase",
    gains: Annotated[str | None, typer.Option(
        help="5link: controller gains (see bipedcli simulate --help).")] = None,
    springs: Annotated[str | None, typer.Option(
        help="phase, ffpd: the gait's biarticular springs replaced by R,KAPPA_BAR [-, Nm].")
    ] = None,
    controller_springs: Annotated[str, typer.Option(
        help="phase with --springs: the springs eq. 6.15 compensates, plant | gait "
             "(docs/sweep.md).")] = "plant",
    phase_outputs: Annotated[str, typer.Option(
        help="phase: the outputs of eq. 6.17, joints | torso (docs/chapter6.md).")
                             ] = DEFAULT_PHASE_OUTPUTS,
    duration: Annotated[float, typer.Option(
        help="Simulated time [s] (default max(10, t1 + 5)).")] = 10.0,
    workers: Annotated[int, typer.Option(help=_WORKERS_HELP)] = 1,
    executor: Annotated[str, typer.Option(help=_EXECUTOR_HELP)] = "processes",
    scheduler: Annotated[str | None, typer.Option(help=_SCHEDULER_HELP)] = None,
    keep_runs: Annotated[bool, typer.Option(
        help="Also store every point's run entry (resumable; ~1-5 MB each).")] = False,
    force: Annotated[bool, typer.Option(help="Re-simulate every point.")] = False,
    name: NameOption = None,
) -> None:
    """Disturbance map over push forces (thesis figure 3.11): o survived, x fell.

    The same map (and library entry) as `bipedcli simulate GAIT --push-grid ...` with the
    same options, here with the sweep executors.

    Examples:

    \b
      bipedcli sweep push ch6-ba --push-grid fx=-300:300:100,fy=-300:300:100 --workers 2
      bipedcli sweep push slipsl-A --model vslipsl --push-grid fx=-150:150:25,fy=-150:150:25
      bipedcli --json sweep push ch6-ba --push-grid fx=-300:0:100 --executor dask --workers 2
      bipedcli sweep push ch6-ba --push-grid fx=-200:200:100 --phase-outputs torso
    """
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.analysis.pushmap import parse_push_grid, parse_push_window
    from bipedcli.cli.pushmap_render import PushMapOptions, duration_given, run_push_map
    from bipedcli.cli.simulate_template import check_model

    check_model(model)
    pgrid = parse_push_grid(grid, option="--push-grid")
    pwindow = parse_push_window(window, option="--push-window") if window is not None else None
    ex = executor_spec(executor, workers, scheduler)
    base: Any
    if model == "5link":
        from bipedcli.simulate.runs import RunRequest
        from bipedcli.simulate.springs import parse_springs

        base = RunRequest(gait=gait, controller=controller, gains=gains, duration=duration,
                          springs=parse_springs(springs),
                          controller_springs=controller_springs, phase_outputs=phase_outputs)
    else:
        from bipedcli.simulate.template import TemplateRequest

        bad = [flag for flag, given in (("--controller", controller != "phase"),
                                        ("--gains", gains is not None),
                                        ("--springs", springs is not None),
                                        ("--controller-springs", controller_springs != "plant"),
                                        ("--phase-outputs",
                                         phase_outputs != DEFAULT_PHASE_OUTPUTS))
               if given]
        if bad:
            raise InputError(f"{', '.join(bad)} do(es) not apply to --model {model} "
                             "(template runs)")
        base = TemplateRequest(gait=gait, model=model, duration=duration)
    opts = PushMapOptions(pgrid, pwindow, workers, duration_given(), keep_runs, ex)
    run_push_map(base, opts, force, name=name)


def _numbers(text: str, option: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        vals = ()
    if not vals:
        raise InputError(f"{option} {text!r} must be comma-separated numbers")
    return vals


@app.command("vsba-gaits")
def vsba_gaits(
    speeds: Annotated[str, typer.Option(
        help="Template average speeds [m/s], comma-separated (optimize slipsl --avg-speed).")
    ] = "0.30,0.33,0.36",
    step_lengths: Annotated[str, typer.Option(
        help="Step-length bounds [m], comma-separated (--set step_length_max=L).")
    ] = "0.28,0.30,0.32",
    push_times: Annotated[str, typer.Option(
        help="Push start times [s], comma-separated (the claim: 10.0).")] = "10.0",
    duration: Annotated[float, typer.Option(help="Run duration [s].")] = 12.0,
    workers: Annotated[int, typer.Option(help=_WORKERS_HELP)] = 1,
    plot: Annotated[Path | None, typer.Option(
        help="Draw the map (.png, .pdf, .svg).")] = None,
    force: Annotated[bool, typer.Option(help="Recompute the map and its runs.")] = False,
    name: NameOption = None,
) -> None:
    """Search for the chapter 7 gait: where the section 7.3 claim holds (docs/vsba.md).

    For every SLIP-SL gait (--speeds x --step-lengths, optimized or read back) and push
    start, two --controller vs-ba runs with the [-100, 0] N push for 0.1 s: with and without
    stiffness control. A point agrees when the first walks and the second falls after the
    push. Stored as a sweep entry (vsba-gait-search); the runs as ordinary run entries.

    Examples:

    \b
      bipedcli sweep vsba-gaits --workers 2 --plot vsba-search.png   # 3 x 3 gaits, push 10 s
      bipedcli --json sweep vsba-gaits --speeds 0.33 --step-lengths 0.3
    """
    from bipedcli.analysis.vsba_search import SUBKIND, GaitSearchGrid, plot_search, search
    from bipedcli.store import open_library

    grid = GaitSearchGrid(_numbers(speeds, "--speeds"), _numbers(step_lengths, "--step-lengths"),
                          _numbers(push_times, "--push-times"), duration=duration)
    ex = executor_spec_of(workers)
    if plot is not None:
        from bipedcli.report.plots import check_output

        check_output(plot)
    lib = naming_library(open_library(STATE.library), name, "sweep", SUBKIND)
    nv, nl, nt = grid.shape
    info(f"chapter 7 gait search: {nv} speeds x {nl} step bounds x {nt} push times, "
         f"2 runs each, {ex.workers} worker(s)")
    with GridProgress("vsba-gaits", "runs") as progress:
        res = search(grid, lib, executor=ex, force=force, progress=progress)
    e = res.entry
    rows = []
    def fall(row: dict) -> str:
        if row["outcome"] == "survived":
            return "walks"
        return "-" if row["fall_time"] is None else f"{row['fall_time']:.2f}"

    for p in e.meta["points"]:
        rows.append([f"{p['speed']:g}", f"{p['step_length_max']:g}", f"{p['push_t0']:g}",
                     (p["gait"] or "")[:12], p["outcome"], fall(p["on"]), fall(p["off"])])
    for g in e.meta["gaits"]:
        if g["status"] != "ok":
            rows.append([f"{g['speed']:g}", f"{g['step_length_max']:g}", "", g["gait"][:12],
                         f"no gait ({g['status']})", "", ""])
    tab = table(escape(f"chapter 7 gait search {e.id[:12]}"),
                ["V [m/s]", "L [m]", "push [s]", "gait", "outcome", "on: fall [s]",
                 "off: fall [s]"], rows)
    best = e.meta.get("best")
    tab.caption = escape(("best: " + f"{best['gait'][:12]} (V {best['speed']:g} m/s, L "
                          f"{best['step_length_max']:g} m, agrees at {best['n_agrees']} push "
                          "time(s))") if best else "no gait agrees with the claim")
    emit({"id": e.id, "kind": e.kind, "subkind": e.subkind, "cached": res.cached,
          "metrics": e.metrics, "points": e.meta["points"], "gaits": e.meta["gaits"],
          "best": best, "spec": e.spec}, tab)
    if plot is not None:
        info(f"wrote {plot_search(e, plot)}")


def executor_spec_of(workers: int) -> Any:
    """Local processes (the search's runs; the optimizations run in this process)."""
    from bipedcli.analysis.executors import executor_spec

    return executor_spec("processes", workers)


__all__ = ["app", "delta_bar", "push", "render", "summary", "vsba_gaits"]
