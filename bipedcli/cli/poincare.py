"""``bipedcli poincare``: return maps, fixed points and Floquet multipliers of closed-loop gaits."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import typer

from bipedcli.cli.naming import NameOption, NamingLibrary, check_name_key, naming_library
from bipedcli.cli.output import emit, info, table
from bipedcli.cli.state import STATE
from bipedcli.cli.units import header, metric_header
from bipedcli.errors import InputError, JobFailedError
from bipedcli.readings import DEFAULT_FALL_RULES, DEFAULT_PHASE_OUTPUTS
from bipedcli.store import Entry, open_library


def poincare(
    target: Annotated[str, typer.Argument(
        metavar="RUN_OR_GAIT", help="A run id, or a gait id/name to simulate (cached) first.")],
    controller: Annotated[str, typer.Option(
        help="With a gait: controller, ffpd | phase.")] = "phase",
    model: Annotated[str | None, typer.Option(
        help="With a SLIP-SL gait: the template whose lift-off map is analysed, slipsl "
             "(constant stiffness) | vslipsl (section 3.2.1 controller; the default).")] = None,
    gains: Annotated[str | None, typer.Option(
        help="With a gait: controller gains (see `bipedcli simulate --help`).")] = None,
    steps: Annotated[int, typer.Option(help="With a gait: steps to simulate.")] = 12,
    section: Annotated[str, typer.Option(
        help="Listed section: vlo (vertical leg orientation) | touchdown | alpha=<rad>.")
    ] = "vlo",
    transient: Annotated[int, typer.Option(
        help="Map iterations from the gait's start before the fixed-point search.")] = 3,
    h: Annotated[float, typer.Option(help="Relative finite-difference step.")] = 1e-4,
    tol: Annotated[float, typer.Option(help="Fixed-point tolerance [rad, rad/s].")] = 1e-9,
    perturb: Annotated[int, typer.Option(
        help="Basin probe: number of random perturbations of the fixed point.")] = 0,
    scale: Annotated[float, typer.Option(help="Basin probe: relative perturbation size.")
                     ] = 0.01,
    workers: Annotated[int, typer.Option(help="Basin probe: local processes.")] = 1,
    seed: Annotated[int, typer.Option("--probe-seed", help="Basin probe: random seed.")] = 0,
    zero_dynamics: Annotated[bool, typer.Option(
        help="Also the multiplier of the map restricted to the hybrid zero dynamics "
             "(phase controller).")] = False,
    plot: Annotated[Path | None, typer.Option(
        help="Draw the section points and the multipliers (.png, .pdf, .svg).")] = None,
    fall_rules: Annotated[str, typer.Option(
        help="Gait target: fall-rule set of its run, knee-stop | strict | thesis "
             "(docs/chapter6.md).")
                          ] = DEFAULT_FALL_RULES,
    fall_limit: Annotated[list[str] | None, typer.Option(
        help="Gait target: override one fall limit, NAME=VALUE or NAME=off; repeatable.")
                          ] = None,
    phase_outputs: Annotated[str, typer.Option(
        help="Gait target, phase: the outputs of eq. 6.17, joints | torso "
             "(docs/chapter6.md).")] = DEFAULT_PHASE_OUTPUTS,
    force: Annotated[bool, typer.Option(help="Recompute even if stored.")] = False,
    name: NameOption = None,
) -> None:
    """Stability of a closed-loop gait as numbers: section points, fixed point, multipliers.

    The section points of the run's steps are listed with their distance to the last one
    (thesis Figs. 2.12, 4.9). The fixed point and the Floquet multipliers use the
    touch-down-to-touch-down map of the same closed loop on flat rigid ground (conjugate to
    the map of any other section: same non-zero multipliers). Verdict: stable if every
    modulus is below 1 - 1e-3, unstable above 1 + 1e-3, else marginal.

    A SLIP-SL gait is analysed as the template itself (--model slipsl | vslipsl): its
    lift-off-to-lift-off map, section points the map's iterates from the gait's lift-off.

    Examples:

    \b
      bipedcli poincare ch6-ba
      bipedcli poincare 3fa2c1 --section touchdown --json
      bipedcli poincare ch6-ba --perturb 40 --scale 0.02 --workers 2 --plot ch6.png
      bipedcli poincare slipsl-A --model slipsl
      bipedcli poincare slipsl-A --model vslipsl --json
      bipedcli poincare ch6-ba --name ch6-ba-map
    """
    from bipedcli.analysis.poincare_run import PoincareRequest, analyse, run_request_of
    from bipedcli.simulate.runs import RunRequest, simulate_run
    from bipedcli.simulate.walker import fall_limits

    limits = fall_limits(fall_rules, fall_limit or ())  # validated before any work
    if workers < 1:
        raise InputError(f"--workers {workers!r} must be >= 1")
    if steps < 2:
        raise InputError(f"--steps {steps!r}: need at least 2 steps for a return map")
    if plot is not None:
        from bipedcli.report.plots import check_output

        check_output(plot)
    settings = PoincareRequest(run=None, section=section, transient=transient, h=h, tol=tol,
                               perturb=perturb, scale=scale, seed=seed,
                               zero_dynamics=zero_dynamics)
    settings.validate()  # before anything is simulated or written
    lib = naming_library(open_library(STATE.library), name, "poincare")
    entry = lib.get(target)
    if (entry.kind, entry.subkind) == ("gait", "slipsl"):
        given = {"--controller": controller != "phase", "--gains": gains is not None,
                 "--steps": steps != 12, "--section": section != "vlo",
                 "--perturb": perturb != 0, "--zero-dynamics": zero_dynamics}
        _template(entry, model or "vslipsl", [k for k, v in given.items() if v], transient, h,
                  tol, plot, force, lib)
        return
    if model is not None:
        raise InputError(f"--model applies to SLIP-SL gaits; {entry.id[:12]} is a "
                         f"{entry.kind}/{entry.subkind}")
    if entry.kind == "run":
        run = entry
        if run.subkind not in ("ffpd", "phase"):
            raise InputError(f"run {run.id[:12]} is a {run.subkind} run; poincare analyses "
                             "5-link runs under ffpd or phase (a task-fl run stores its own "
                             "VLO section points)")
        if run.status != "ok":
            raise InputError(f"run {run.id[:12]} has status {run.status!r} "
                             f"({run.metrics.get('fall_reason', 'no reason')}); a return map "
                             "needs a run that walked")
        request = run_request_of(run)
    elif entry.kind == "gait":
        request = RunRequest(gait=entry.id, controller=controller, gains=gains,
                             steps=steps, duration=60.0,
                             limits=limits, phase_outputs=phase_outputs)
        replace(settings, run=request).validate()
        _check_name_early(lib, replace(settings, run=request))
        run, _ = simulate_run(request, lib)
        if run.status != "ok":
            raise JobFailedError(f"the gait fell under {controller}: "
                                 f"{run.metrics.get('fall_reason')} (run {run.id[:12]})")
    else:
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}; give a run or a gait")
    if run.metrics.get("steps", 0) < 2:
        raise InputError(f"run {run.id[:12]} has {run.metrics.get('steps', 0)} steps; "
                         "need at least 2 section crossings")
    req = replace(settings, run=request)
    req.validate()
    result, cached = analyse(req, lib, run, force=force, workers=workers, progress=info)
    if cached:
        info(f"analysis {result.id[:12]} found in the library (--force recomputes)")
    _render(result, {"run": run.id}, cached)
    if plot is not None:
        from bipedcli.report.poincare_plots import plot_poincare

        info(f"wrote {plot_poincare(result, plot, library=open_library(STATE.library))}")
    if result.status != "ok":
        raise JobFailedError(f"analysis failed: {result.solver.get('reason')} "
                             f"(stored as {result.id[:12]})")


def _check_name_early(lib: Any, req: Any) -> None:
    """``--name`` against the analysis id, known from the run's key before it is simulated."""
    from bipedcli.analysis.poincare_run import analysis_key
    from bipedcli.analysis.pushmap import base_key
    from bipedcli.store import entry_id

    if isinstance(lib, NamingLibrary):
        check_name_key(lib, *analysis_key(req, entry_id(*base_key(req.run, lib))))


def _template(gait: Entry, model: str, refused: list[str], transient: int, h: float,
              tol: float, plot: Path | None, force: bool, lib: Any) -> None:
    """The template's lift-off map (:mod:`bipedcli.analysis.template_poincare`)."""
    from bipedcli.analysis.template_poincare import TemplatePoincareRequest, analyse_template

    if refused:
        raise InputError(f"{', '.join(refused)}: not for a SLIP-SL gait (its template's "
                         "lift-off map is analysed; options: --model, --transient, --h, --tol)")
    req = TemplatePoincareRequest(gait=gait.id, model=model, transient=transient, h=h, tol=tol)
    result, cached = analyse_template(req, lib, force=force,
                                      progress=info)
    if cached:
        info(f"analysis {result.id[:12]} found in the library (--force recomputes)")
    _render(result, {"gait": gait.id, "model": model}, cached)
    if plot is not None:
        from bipedcli.report.poincare_plots import plot_poincare

        info(f"wrote {plot_poincare(result, plot, library=open_library(STATE.library))}")
    if result.status != "ok":
        raise JobFailedError(f"analysis failed: {result.solver.get('reason')} "
                             f"(stored as {result.id[:12]})")


def _render(entry: Entry, source: dict[str, str], cached: bool) -> None:
    """Print an analysis; ``source``: what was analysed (``run``, or ``gait`` and ``model``)."""
    pts = entry.array("section_points")
    dist = entry.array("distance_to_last")
    names = entry.meta.get("section_names", [])
    data: dict[str, Any] = {
        "id": entry.id, **source, "status": entry.status, "cached": cached,
        "verdict": entry.solver.get("verdict"), "metrics": entry.metrics,
        "section": entry.subkind, "section_names": names,
        "section_points": pts.tolist(), "distance_to_last": dist.tolist(),
    }
    if "multipliers" in entry.arrays:
        mult = entry.array("multipliers")
        data["multipliers"] = mult.tolist()
        data["moduli"] = entry.array("moduli").tolist()
        data["fixed_point"] = entry.array("fixed_point").tolist()
    if STATE.json:
        emit(data, None)
        return
    units = entry.unit("section_points").split(",")
    shown = [header(n, u) for n, u in zip(names[:3], units[:3] if len(units) > 1
                                          else units * 3, strict=False)]
    rows = [[k + 1, *(float(v) for v in p[:3]), float(d)] for k, (p, d) in
            enumerate(zip(pts, dist, strict=True))]
    emit(data, table(f"section points ({entry.subkind})",
                     ["step", *shown, "relative distance to last [-]"], rows))
    summary = [("analysis id", entry.id), *((k, v[:12] if k != "model" else v)
                                            for k, v in source.items()),
               ("verdict", entry.solver.get("verdict", entry.status))]
    summary += [(metric_header(k), v) for k, v in entry.metrics.items() if k != "verdict"]
    if "moduli" in entry.arrays:
        mult = entry.array("multipliers")
        big = [f"{m[0]:+.4f}{m[1]:+.4f}j" for m, r in zip(mult, entry.array("moduli"),
                                                          strict=True) if r > 1e-6]
        summary.append(("multipliers (|.| > 1e-6)", ", ".join(big) or "none"))
    from bipedcli.cli.output import stdout_console

    stdout_console().print(table("stability", ["quantity", "value"], summary))
