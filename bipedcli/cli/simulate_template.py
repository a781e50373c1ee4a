"""``bipedcli simulate <slipsl-gait> --model slipsl|vslipsl``: the template itself (section 3.3.1).

The ``--model`` check and the printed summary of a run of type ``template``
(:mod:`bipedcli.simulate.run_types`); :mod:`bipedcli.cli.simulate` runs it.
"""

from __future__ import annotations

from typing import Any

from bipedcli.cli.output import emit, table
from bipedcli.cli.units import metric_header
from bipedcli.errors import InputError
from bipedcli.store import Entry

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
