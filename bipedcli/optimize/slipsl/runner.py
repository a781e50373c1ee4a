"""Optimize SLIP-SL gaits into the library: request -> spec -> cache lookup -> solve -> entry.

The canonical spec holds everything that changes the result: the template preset, every
setting of :class:`~bipedcli.optimize.slipsl.settings.SlipslSettings` (target kind and value
included), the IPOPT options that matter and the warm-start source. Asking twice for the same
gait returns the stored entry without solving (``force=True`` re-solves).

Named trajectories (Figure 2.7): ``A`` step length 0.25 m; ``B``, ``C``, ``D`` average speed
1.0, 1.25, 1.5 m/s. A family (``--family speed=0.7:1.5:0.1``) is solved by continuation in
the NLP constant ``target``: one solver object, each member warm-started (primal and dual)
from the previous successful member, which is also recorded in the member's spec.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bipedcli.errors import InputError
from bipedcli.models import slipsl
from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.optimize import Result, Solver, SolverOptions, cached_solver
from bipedcli.optimize.slipsl.builder import DS_UNITS, P_UNITS, SS_UNITS, slipsl_problem
from bipedcli.optimize.slipsl.guess import default_guess
from bipedcli.optimize.slipsl.metrics import slipsl_metrics
from bipedcli.optimize.slipsl.settings import (
    TARGET_RANGE,
    SlipslSettings,
    apply_overrides,
    settings_from_dict,
    validate_settings,
)
from bipedcli.optimize.slipsl.trajectory import dense, natural_trajectory, result_from_entry
from bipedcli.ranges import parse_values, split_key
from bipedcli.store import Entry, Library

ProgressFn = Callable[[int, float, float, float], Any]

#: Figure 2.7's trajectories: name -> (target kind, value in m or m/s).
TRAJECTORIES: dict[str, tuple[str, float]] = {
    "A": ("step_length", 0.25),
    "B": ("avg_speed", 1.0),
    "C": ("avg_speed", 1.25),
    "D": ("avg_speed", 1.5),
}

#: Family keys accepted by ``--family KEY=...`` and the target kind each one varies.
FAMILY_KEYS = {"speed": "avg_speed", "avg_speed": "avg_speed", "step": "step_length",
               "step_length": "step_length"}

#: Template preset of every SLIP-SL gait (Table 2.1).
PRESET = "table_2_1"


@dataclass(frozen=True)
class SlipslRequest:
    """What the user asked for, before canonicalisation.

    Attributes
    ----------
    target : str
        ``step_length`` or ``avg_speed``.
    value : float
        Step length (m) or average speed (m/s).
    nodes, degree : int or None
        Collocation grid per phase (default 10 elements, degree 3).
    overrides : dict of str to str
        ``--set`` overrides of :class:`SlipslSettings`.
    linear_solver : str
        IPOPT linear solver.
    warm_start : str or None
        Gait id whose solution is the initial guess.
    """

    target: str = "step_length"
    value: float = 0.25
    nodes: int | None = None
    degree: int | None = None
    overrides: dict[str, str] = field(default_factory=dict)
    linear_solver: str = "mumps"
    warm_start: str | None = None


#: Reading of trajectories B-D (``fig-2.7-steps``, the default): section 2.4 names only their
#: average speeds, but Figure 2.7 draws them with steps of 0.39 / 0.48 / 0.54 m; speed alone
#: lets C and D slide to long-step local optima (0.90 / 0.93 m, docs/slipsl.md). The figure's
#: step lengths are therefore upper bounds (``step_length_max``) of the reference problems.
#: The literal ``speed-only`` reading is ``--set step_length_max=1.0`` (the default range)
#: and ships as ``slipsl-B-speed-only`` etc.
FIG_2_7_STEP_CAPS: dict[str, float] = {"B": 0.39, "C": 0.48, "D": 0.54}


def trajectory_request(name: str, **kwargs: Any) -> SlipslRequest:
    """The request of a named Figure 2.7 trajectory (``A``-``D``, case-insensitive).

    B-D carry Figure 2.7's step length as ``step_length_max`` (:data:`FIG_2_7_STEP_CAPS`)
    unless ``overrides`` set it.
    """
    key = str(name).strip().upper()
    if key not in TRAJECTORIES:
        raise InputError(f"unknown trajectory {name!r}; allowed: {', '.join(TRAJECTORIES)}")
    target, value = TRAJECTORIES[key]
    if key in FIG_2_7_STEP_CAPS:
        overrides = dict(kwargs.pop("overrides", None) or {})
        if not {"step_length", "step_length_max"} & set(overrides):
            overrides["step_length_max"] = f"{FIG_2_7_STEP_CAPS[key]:g}"
        kwargs["overrides"] = overrides
    return SlipslRequest(target=target, value=value, **kwargs)


def resolve(request: SlipslRequest) -> tuple[dict[str, Any], SlipslSettings]:
    """Canonical spec and validated settings of a request (raises :class:`InputError`)."""
    st = SlipslSettings(target=request.target, value=float(request.value))
    grid: dict[str, str] = {}
    if request.nodes is not None:
        grid["nodes"] = str(request.nodes)
    if request.degree is not None:
        grid["degree"] = str(request.degree)
    st = validate_settings(apply_overrides(apply_overrides(st, grid), dict(request.overrides)))
    SolverOptions(linear_solver=request.linear_solver)  # validates the name
    spec = {
        "problem": "slipsl",
        "model": {"preset": PRESET},
        "settings": st.to_dict(),
        "ipopt": {"linear_solver": request.linear_solver, "tol": 1e-8},
        "warm_start": request.warm_start,
    }
    return spec, st


def build_model(spec: dict[str, Any]) -> SLIPSLModel:
    """The template of a canonical spec."""
    return slipsl(preset=spec["model"]["preset"])


def solver_for(spec: dict[str, Any]) -> Solver:
    """The process-wide cached solver of a spec's structure (the target value is a constant)."""
    st = settings_from_dict(spec["settings"])
    structure = {k: v for k, v in spec["settings"].items() if k != "value"}
    key = ("slipsl", json.dumps(spec["model"], sort_keys=True),
           json.dumps(structure, sort_keys=True), spec["ipopt"]["linear_solver"])

    def build() -> Solver:
        problem = slipsl_problem(build_model(spec), st)
        return Solver(problem, SolverOptions(scheme=st.scheme, degree=st.degree,
                                             linear_solver=spec["ipopt"]["linear_solver"],
                                             max_iter=int(st.max_iter),
                                             tol=float(spec["ipopt"]["tol"])))

    return cached_solver(key, build)


def solve_slipsl(spec: dict[str, Any], library: Library | None = None,
                 progress: ProgressFn | None = None) -> tuple[Result, SLIPSLModel]:
    """Solve a spec (no caching): from its warm start if any, else the default guess."""
    st = settings_from_dict(spec["settings"])
    model = build_model(spec)
    solver = solver_for(spec)
    warm = None
    guess = None
    if spec.get("warm_start"):
        if library is None:
            raise InputError("a warm start needs a library")
        warm = result_from_entry(library.get(spec["warm_start"]))
    else:
        guess = default_guess(model, st)
    result = solver.solve(guess=guess, constants={"target": st.value}, warm_start=warm,
                          progress=progress)
    return result, model


def status_of(result: Result) -> str:
    """Library status of a solve: ``ok``, ``infeasible``, ``maxiter`` or ``failed``."""
    if result.success:
        return "ok"
    if "Infeasible" in result.status:
        return "infeasible"
    if "Maximum_Iterations" in result.status:
        return "maxiter"
    return "failed"


def verify_gait(entry: Entry) -> Entry:
    """Re-integrate a freshly solved gait (``verify --physics``'s check) before it is stored;
    a successful solve that fails it gets status ``inaccurate``
    (:func:`bipedcli.optimize.verified.verify_solved`)."""
    from bipedcli.optimize.slipsl.reintegrate import problems_of, reintegration_errors
    from bipedcli.optimize.verified import verify_solved

    return verify_solved(entry, reintegration_errors, problems_of)


UNITS_NOTE = ("phases/0 (single stance): x = [x_M, y_M, theta, r, rates] in m, rad, m/s, "
              "rad/s; phases/1 (double stance): x = [x_CoM, y_CoM, xdot, ydot] in m, m/s; "
              "z: spring power slacks in W; frame: single stance foot at x = 0")


def make_entry(spec: dict[str, Any], result: Result, model: SLIPSLModel,
               tags: list[str] | None = None) -> Entry:
    """A ``gait/slipsl`` entry: collocation arrays, dense samples, natural trajectories.

    Parameters
    ----------
    spec : dict
        Canonical spec (the cache key).
    result : Result
        The solve.
    model : SLIPSLModel
        The template.
    tags : list of str, optional
        Tags (family, trajectory name).

    Returns
    -------
    Entry
        Ready for :meth:`bipedcli.store.Library.put`.
    """
    st = settings_from_dict(spec["settings"])
    metrics: dict[str, Any] = {"objective": float(result.objective),
                               "max_violation": float(result.max_violation)}
    units = {"phases/0/x": list(SS_UNITS), "phases/1/x": list(DS_UNITS), "z": "W",
             "p": list(P_UNITS)}
    arrays: dict[str, tuple[np.ndarray, str]] = {}
    for name, (v, unit) in result.to_arrays(units).items():
        u = unit if isinstance(unit, str) else ",".join(unit)
        arrays[name] = (np.asarray(v), u or "1")
    ok = bool(np.all(np.isfinite(result.w)))
    if ok:
        metrics.update(slipsl_metrics(model, result, st))
        d = dense(model, result)
        arrays["t"] = (d["t"], "s")
        arrays["phase"] = (d["phase"], "1")
        arrays["com"] = (d["com"], "m,m,m/s,m/s")
        arrays["swing_foot"] = (d["swing_foot"], "m,m")
        if result.success and metrics.get("x_com_monotonic"):
            tab = natural_trajectory(result, model).table()
            arrays["natural/ss_x_com"] = (tab["ss_x_com"], "m")
            arrays["natural/ss_state"] = (tab["ss_state"], ",".join(SS_UNITS))
            arrays["natural/ds_x_com"] = (tab["ds_x_com"], "m")
            arrays["natural/ds_state"] = (tab["ds_state"], ",".join(DS_UNITS))
    solver_info = {
        "status": result.status, "success": bool(result.success),
        "iterations": int(result.iterations), "objective": float(result.objective),
        "max_violation": float(result.max_violation), "t_build_s": float(result.t_build),
        "t_solve_s": float(result.t_solve), "violations": result.violations,
        "ipopt_stats": {k: v for k, v in result.stats.items()
                        if isinstance(v, (int, float, str, bool))},
    }
    meta = {
        "param_names": list(result.param_names), "param_units": list(P_UNITS),
        "constants": dict(result.constants), "degree": result.degree,
        "scheme": result.scheme, "phase_names": [ph.name for ph in result.phases],
        "model": repr(model), "units": UNITS_NOTE, "solved_on": socket.gethostname(),
        "cost": "CoT (absolute spring power / (m g L)) + foot_weight/T1 * "
                "int (y_swFoot/h_obs)^2 dt",
    }
    from bipedcli.optimize.gaits.runner import ipopt_version

    return Entry(kind="gait", subkind="slipsl", spec=spec, status=status_of(result),
                 metrics=metrics, solver=solver_info, tags=list(tags or []), meta=meta,
                 arrays=arrays, versions={"ipopt": ipopt_version()})


def optimize_slipsl(request: SlipslRequest, library: Library, force: bool = False,
                    progress: ProgressFn | None = None, tags: list[str] | None = None
                    ) -> tuple[Entry, bool]:
    """Get a SLIP-SL gait from the library or solve and store it.

    Parameters
    ----------
    request : SlipslRequest
        What to solve.
    library : Library
        Where to look and store.
    force : bool
        Re-solve even when stored.
    progress : callable, optional
        IPOPT iteration callback.
    tags : list of str, optional
        Tags stored with a newly solved entry.

    Returns
    -------
    tuple of (Entry, bool)
        The entry and whether it came from the cache.
    """
    spec, _ = resolve(request)
    if spec["warm_start"]:
        wentry = library.get(spec["warm_start"])
        if wentry.kind != "gait" or wentry.subkind != "slipsl":
            raise InputError(f"warm start {wentry.id[:12]} is a {wentry.kind}/{wentry.subkind}, "
                             "not a slipsl gait")
        spec["warm_start"] = wentry.id  # full id in the spec

    def compute() -> Entry:
        t0 = time.perf_counter()
        result, model = solve_slipsl(spec, library, progress)
        entry = verify_gait(make_entry(spec, result, model, tags=tags))
        entry.solver["t_total_s"] = time.perf_counter() - t0
        return entry

    return library.get_or_compute("gait", "slipsl", spec, compute, force=force)


def parse_family(text: str) -> tuple[str, list[float]]:
    """Parse ``KEY=START:STOP:STEP`` or ``KEY=v1,v2,...`` (KEY ``speed`` or ``step``).

    Parameters
    ----------
    text : str
        E.g. ``speed=0.7:1.5:0.1`` (m/s) or ``step_length=0.2,0.25,0.3`` (m).

    Returns
    -------
    tuple of (str, list of float)
        Target kind (``avg_speed`` or ``step_length``) and the values in order.

    Raises
    ------
    InputError
        Malformed text, unknown key, a zero/negative step or one that does not go from
        START towards STOP, an empty range, more than 200 members, or a value outside the
        allowed range of the target.
    """
    key, rhs = split_key(text, "--family", "speed=START:STOP:STEP or step=v1,v2,...")
    if key not in FAMILY_KEYS:
        raise InputError(f"--family key {key!r} unknown; allowed: speed, step "
                         "(or avg_speed, step_length)")
    target = FAMILY_KEYS[key]
    values = parse_values(rhs, "--family", text)
    lo, hi = TARGET_RANGE[target]
    unit = "m" if target == "step_length" else "m/s"
    bad = [v for v in values if not lo <= v <= hi]
    if bad:
        raise InputError(f"--family {text!r}: value {bad[0]:g} {unit} out of range; allowed "
                         f"{lo:g} to {hi:g} {unit}")
    return target, values


def family(base: SlipslRequest, target: str, values: list[float], library: Library,
           force: bool = False, progress: ProgressFn | None = None,
           tag: str | None = None) -> list[tuple[Entry, bool]]:
    """Solve a family by continuation, each member warm-started from its predecessor.

    Every member is validated before any is solved. A failed member is stored and does not
    start the next one (the last success does).

    Parameters
    ----------
    base : SlipslRequest
        Grid, overrides, solver and the first member's warm start.
    target : str
        ``avg_speed`` or ``step_length``.
    values : list of float
        Target values in order (m/s or m).
    library : Library
        Where to look and store.
    force : bool
        Re-solve members even when stored.
    progress : callable, optional
        IPOPT iteration callback.
    tag : str, optional
        Family tag (default ``family:<target>=<first>:<last>``).

    Returns
    -------
    list of (Entry, bool)
        Each member and whether it came from the cache.
    """
    members = [replace(base, target=target, value=float(v)) for v in values]
    for m in members:
        resolve(m)
    label = tag or f"family:{target}={values[0]:g}:{values[-1]:g}"
    out: list[tuple[Entry, bool]] = []
    warm = base.warm_start
    for m in members:
        entry, hit = optimize_slipsl(replace(m, warm_start=warm), library, force=force,
                                     progress=progress, tags=[label])
        out.append((entry, hit))
        if entry.status == "ok":
            warm = entry.id
    return out


__all__ = [
    "FAMILY_KEYS",
    "TRAJECTORIES",
    "SlipslRequest",
    "family",
    "make_entry",
    "optimize_slipsl",
    "parse_family",
    "resolve",
    "solve_slipsl",
    "trajectory_request",
]
