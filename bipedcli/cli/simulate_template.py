"""``bipedcli simulate <slipsl-gait> --model slipsl|vslipsl``: the template itself (section 3.3.1).

Called by :mod:`bipedcli.cli.simulate` when ``--model`` is not ``5link``; the simulation is
:func:`bipedcli.simulate.template.simulate_template`.
"""

from __future__ import annotations

from typing import Any

from bipedcli.cli.naming import naming_library
from bipedcli.cli.output import emit, table
from bipedcli.cli.progress import SimProgress
from bipedcli.cli.run_report import finish_run
from bipedcli.cli.state import STATE
from bipedcli.cli.units import metric_header
from bipedcli.errors import InputError
from bipedcli.store import Entry, open_library

#: ``--model`` values of ``bipedcli simulate``.
MODELS = ("5link", "slipsl", "vslipsl")

_KEYS = ("outcome", "fall_reason", "fall_time", "t_end", "steps", "distance", "avg_speed",
         "cot", "mean_step_length", "tracking_rms", "tracking_max", "tracking_max_before_push",
         "tracking_max_last_s", "speed_error_rms", "k_st_ss_min", "k_st_ss_max", "k_swLeg_min",
         "k_swLeg_max", "k_swFoot_min", "k_swFoot_max", "k_lead_ds_min", "k_lead_ds_max",
         "k_trail_ds_min", "k_trail_ds_max", "max_abs_u", "max_landing_excess",
         "real_time_factor")


def check_model(model: str) -> None:
    """Refuse an unknown ``--model`` value (one line naming it and what is allowed).

    Parameters
    ----------
    model : str
        The ``--model`` value.
    """
    if model not in MODELS:
        raise InputError(f"--model {model!r} unknown; allowed: {', '.join(MODELS)}")


def _refuse_5link_options(given: dict[str, Any]) -> None:
    """Options of the 5-link simulation that a template run does not have."""
    bad = [name for name, (value, default) in given.items() if value != default]
    if bad:
        raise InputError(f"{', '.join(bad)} do(es) not apply to --model slipsl/vslipsl "
                         "(flat ground, template pushes only)")


def render(entry: Entry, cached: bool) -> None:
    """Print a template run (table or ``--json``).

    Parameters
    ----------
    entry : Entry
        The run entry.
    cached : bool
        Whether it was read from the library.
    """
    sp = entry.spec
    ig = sp.get("integrator", {})
    c = sp.get("controller", {})
    s = entry.solver
    rows: list[tuple[str, Any]] = [
        ("run id", entry.id),
        ("gait", sp.get("gait", "")[:12]),
        ("model", sp.get("model")),
        ("controller", c.get("name") if c.get("name") == "none" else
         f"vslipsl (kappa_p={c.get('kappa_p'):g}, kappa_d={c.get('kappa_d'):g}, "
         f"kappa_v={c.get('kappa_v'):g}, eps={c.get('eps_num'):g}/|det A_ss|)"),
        ("pushes", ", ".join(f"{p['t0']:g}-{p['t1']:g} s [{p['fx']:g}, {p['fy']:g}] N"
                             for p in sp.get("pushes", [])) or "none"),
        ("integrator", f"{ig.get('method')} rtol={ig.get('rtol'):g} atol={ig.get('atol'):g} "
                       f"max_step={ig.get('max_step')}"),
        ("status", f"{entry.status} ({'cached' if cached else 'simulated'})"),
        ("wall time [s]", f"{s.get('sim_wall_time_s', 0.0):.3f} simulation, "
                          f"{s.get('t_total_s', 0.0):.3f} total"),
    ]
    rows += [(metric_header(k), entry.metrics.get(k)) for k in _KEYS if k in entry.metrics]
    summary = {"id": entry.id, "kind": entry.kind, "subkind": entry.subkind,
               "status": entry.status, "cached": cached,
               "outcome": entry.metrics.get("outcome"), "metrics": entry.metrics,
               "spec": entry.spec}
    emit(summary, table(None, ["quantity", "value"], rows))


def run_template(gait: str, model: str, *, duration: float, steps: int | None,
                 pushes: tuple[str, ...], method: str | None, rtol: float | None,
                 atol: float | None, max_step: float | None, force: bool,
                 fail_on_fall: bool, given: dict[str, Any], push_map: Any = None,
                 name: str | None = None) -> None:
    """Validate, simulate (or read back) and print a template run.

    Parameters
    ----------
    gait : str
        SLIP-SL gait id prefix or reference name.
    model : {"slipsl", "vslipsl"}
        Template.
    duration : float
        Simulated time, s.
    steps : int, optional
        Stop after this many touch-downs.
    pushes : tuple of str
        ``t0:t1:fx:fy`` [s, s, N, N].
    method, rtol, atol, max_step : optional
        Integrator overrides.
    force : bool
        Re-run even if stored.
    fail_on_fall : bool
        Exit code 1 when the template falls.
    given : dict of str to (value, default)
        5-link-only options as given, refused when not at their defaults.
    push_map : PushMapOptions, optional
        ``--push-grid`` options: map pushes instead (:mod:`bipedcli.cli.pushmap_render`).
    name : str, optional
        ``--name``: the name given to the entry (:mod:`bipedcli.cli.naming`).
    """
    from bipedcli.simulate.template import TemplateRequest, simulate_template

    check_model(model)
    _refuse_5link_options(given)
    req = TemplateRequest(gait=gait, model=model, pushes=pushes, duration=duration,
                          steps=steps, method=method, rtol=rtol, atol=atol, max_step=max_step)
    if push_map is not None:  # disturbance map over pushes (bipedcli.analysis.pushmap)
        from bipedcli.cli.pushmap_render import run_push_map

        run_push_map(req, push_map, force, name=name)
        return
    lib = naming_library(open_library(STATE.library), name, "run", model)
    with SimProgress(f"simulate {gait} ({model})") as progress:
        entry, cached = simulate_template(req, lib, force=force, progress=progress)
    finish_run(entry, cached, render, fail_on_fall, model)
