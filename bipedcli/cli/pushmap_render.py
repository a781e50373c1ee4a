"""``bipedcli simulate ... --push-grid fx=A:B:S,fy=C:D:S``: disturbance maps (thesis Fig. 3.11).

Called by :mod:`bipedcli.cli.simulate` (5-link and task-fl runs),
:mod:`bipedcli.cli.simulate_template` (template runs) and ``bipedcli sweep push``
(:mod:`bipedcli.cli.sweep`) once the base request is built; the computation is
:func:`bipedcli.analysis.pushmap.push_map`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from bipedcli.analysis.executors import ExecutorSpec
from bipedcli.analysis.pushmap import (
    FELL,
    RECOVERY_TIME,
    SURVIVED,
    PushGrid,
    PushMapResult,
    default_window,
    parse_push_grid,
    parse_push_window,
    push_map,
)
from bipedcli.cli.output import emit, info, table
from bipedcli.cli.progress import GridProgress
from bipedcli.cli.state import STATE
from bipedcli.errors import InputError, JobFailedError

#: Table symbols: survived, fell, failed (integrator).
SYMBOLS = {SURVIVED: "o", FELL: "x", -1: "!"}


@dataclass(frozen=True)
class PushMapOptions:
    """The push-map options of ``bipedcli simulate`` (validated).

    Attributes
    ----------
    grid : PushGrid
        Push forces, N.
    window : tuple of float or None
        ``--push-window`` (t0, t1) [s]; None: the thesis's window for the run type.
    workers : int
        ``--workers``: local processes.
    duration_given : bool
        Whether ``--duration`` was given on the command line (if not, a map's runs last
        ``max(10 s, window end + RECOVERY_TIME)``).
    keep_runs : bool
        ``--keep-runs``: store every point's run as a ``run`` entry.
    executor : ExecutorSpec or None
        Where the points run (``bipedcli sweep push --executor``); None: local processes
        with ``workers``.
    """

    grid: PushGrid
    window: tuple[float, float] | None
    workers: int
    duration_given: bool
    keep_runs: bool = False
    executor: ExecutorSpec | None = None


def duration_given() -> bool:
    """Whether ``--duration`` came from the command line (the click context's parameter source).

    Typer >= 0.20 vendors click as ``typer._click``; older versions use ``click``. Without a
    context (a direct call) the duration counts as given.
    """
    ctx = None
    for mod in ("typer._click.globals", "click.globals"):
        try:
            get = __import__(mod, fromlist=["get_current_context"]).get_current_context
        except (ImportError, AttributeError):
            continue
        ctx = get(silent=True)
        if ctx is not None:
            break
    if ctx is None:
        return True
    src = ctx.get_parameter_source("duration")
    return src is not None and getattr(src, "name", "") != "DEFAULT"


def parse_options(push_grid: str | None, push_window: str | None, workers: int,
                  fail_on_fall: bool = False, keep_runs: bool = False
                  ) -> PushMapOptions | None:
    """Validate the push-map options; None when no ``--push-grid`` is given.

    Parameters
    ----------
    push_grid : str or None
        ``fx=A:B:S,fy=C:D:S`` [N].
    push_window : str or None
        ``t0:t1`` [s].
    workers : int
        Local processes, >= 1.
    fail_on_fall : bool
        ``--fail-on-fall``: refused with ``--push-grid`` (falls are the map's results).
    keep_runs : bool
        ``--keep-runs``: store each point's run entry.

    Raises
    ------
    InputError
        A bad value, or ``--push-window`` / ``--workers`` without ``--push-grid``.
    """
    if push_grid is None:
        if push_window is not None:
            raise InputError("--push-window applies to --push-grid maps only")
        if workers != 1:
            raise InputError("--workers applies to --push-grid maps only")
        if keep_runs:
            raise InputError("--keep-runs applies to --push-grid maps only")
        return None
    if fail_on_fall:
        raise InputError("--fail-on-fall does not apply to --push-grid (falls are the map's "
                         "results; exit 0 unless a point's run failed)")
    grid = parse_push_grid(push_grid)
    window = parse_push_window(push_window) if push_window is not None else None
    if workers < 1:
        raise InputError(f"--workers {workers!r} must be an integer >= 1")
    return PushMapOptions(grid, window, workers, duration_given(), keep_runs)


def summary(res: PushMapResult) -> dict[str, Any]:
    """The ``--json`` form of a push map."""
    e = res.entry
    return {"id": e.id, "kind": e.kind, "subkind": e.subkind, "status": e.status,
            "cached": res.cached, "simulated": res.simulated,
            "fx": e.array("fx"), "fy": e.array("fy"),
            "outcome": [[{SURVIVED: "survived", FELL: "fell"}.get(int(c), "failed")
                         for c in row] for row in e.array("outcome")],
            "layout": "outcome[i][j]: fy[i], fx[j] (N)",
            "points": e.meta.get("points", []), "metrics": e.metrics, "spec": e.spec}


def render(res: PushMapResult) -> None:
    """Print a push map: rows fy (largest on top), columns fx; ``o`` survived, ``x`` fell."""
    e = res.entry
    fx, fy, out = e.array("fx"), e.array("fy"), e.array("outcome")
    w = e.spec["window"]
    base = e.spec["base"]
    cols = ["fy \\ fx [N]"] + [f"{v:g}" for v in fx]
    rows = [[f"{fy[i]:g}"] + [SYMBOLS.get(int(c), "?") for c in out[i]]
            for i in range(len(fy) - 1, -1, -1)]
    m = e.metrics
    title = (f"push map {e.id[:12]}: {base['subkind']} run of gait "
             f"{str(base['spec'].get('gait', ''))[:12]}, push {w['t0']:g}-{w['t1']:g} s")
    tab = table(title, cols, rows)
    tab.caption = (f"o survived, x fell{', ! failed' if m.get('n_failed') else ''}: "
                   f"{m['n_survived']}/{m['n_points']} survived "
                   f"({'cached' if res.cached else f'{res.simulated} simulated'})")
    emit(summary(res), tab)


def run_push_map(base: Any, opts: PushMapOptions, force: bool, name: str | None = None
                 ) -> None:
    """Compute (or read back) and print the push map of a validated base request.

    Parameters
    ----------
    base : RunRequest or TemplateRequest
        The run each grid point starts from.
    opts : PushMapOptions
        Grid, window, workers.
    force : bool
        Re-simulate every point.
    name : str, optional
        ``--name``: the name given to the map's entry (:mod:`bipedcli.cli.naming`).
    """
    from bipedcli.cli.naming import naming_library
    from bipedcli.store import open_library

    window = opts.window or default_window(base)
    if not opts.duration_given:
        base = replace(base, duration=max(float(base.duration), window[1] + RECOVERY_TIME))
    lib = naming_library(open_library(STATE.library), name, "sweep", "push-map")
    label = f"push map {base.gait} ({opts.grid.size} points)"
    with GridProgress(label) as progress:
        res = push_map(base, opts.grid, window, lib, workers=opts.workers, force=force,
                       keep_runs=opts.keep_runs, progress=progress, executor=opts.executor)
    if res.cached:
        info(f"push map {res.entry.id[:12]} found in the library (not simulated again; "
             "--force re-runs)")
    render(res)
    n_failed = int(res.entry.metrics.get("n_failed") or 0)
    if n_failed:
        bad = next(p for p in res.entry.meta.get("points", []) if p["outcome"] == "failed")
        raise JobFailedError(f"push map {res.entry.id[:12]}: {n_failed} point(s) failed "
                             f"(integrator), e.g. [{bad['fx']:g}, {bad['fy']:g}] N: "
                             f"{bad['fall_reason']}; map stored with status 'partial'")
