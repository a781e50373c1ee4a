"""Optimize 5-link gaits into the library: spec -> cache lookup -> solve on a miss -> entry.

The canonical spec of a gait holds everything that changes the result: the problem kind,
chapter and criterion, the model variant, every constraint setting, the collocation grid, the
IPOPT options that matter and the warm-start source. It is hashed into the entry id by
:mod:`bipedcli.store`, so asking twice for the same gait returns the stored one without
solving (``force=True`` re-solves).
"""

from __future__ import annotations

import functools
import json
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.optimize import Guess, Result, Solver, SolverOptions
from bipedcli.optimize.gaits.builder import stepdown_problem, walking_problem
from bipedcli.optimize.gaits.guess import default_stepdown_guess, default_walking_guess
from bipedcli.optimize.gaits.metrics import gait_metrics
from bipedcli.optimize.gaits.model_spec import BA_GUESS, build_model
from bipedcli.optimize.gaits.settings import (
    CH4_PREVIOUS_READINGS,
    GaitSettings,
    apply_overrides,
    settings_for,
    validate_settings,
)
from bipedcli.optimize.gaits.trajectory import dense, result_from_entry
from bipedcli.optimize.verified import INACCURATE
from bipedcli.store import Entry, Library

ProgressFn = Callable[[int, float, float, float], Any]


#: Spring stiffness [Nm] given to a biarticular problem started from a gait without
#: optimized springs: at kappa_bar = 0 (the lower bound of eq. 4.22) the BA model is the
#: nominal one, so the nominal optimum is a feasible point of the BA problem and the BA solve
#: (a close start: no push into the interior) starts from it. With 1 Nm (earlier) the point
#: was only almost feasible, and on chapter 4's min-SR problem with the absolute rate bound
#: IPOPT left it for a worse optimum (SR 0.0312 against the nominal 0.0290).
NOMINAL_EMBED_KAPPA = 0.0


@dataclass(frozen=True)
class WalkRequest:
    """What the user asked for (CLI flags or a TOML spec), before canonicalisation.

    Attributes
    ----------
    chapter : int
        4, 5 or 6.
    criterion : str or None
        Criterion (default: the chapter's first).
    biarticular : bool
        Model with biarticular springs.
    kappa_bar, r : float or None
        Fixed spring parameters [Nm, -]; when both are None and ``biarticular`` is set, they
        are optimized with the trajectory.
    wobbling_mass : str or None
        ``None``, ``"locked"`` or ``"active"``.
    preset : str
        Robot preset.
    overrides : dict of str to str
        ``--set`` settings overrides.
    nodes, degree : int or None
        Collocation grid (default: the chapter's).
    linear_solver : str
        IPOPT linear solver.
    warm_start : str or None
        Gait id whose solution is the initial guess.
    """

    chapter: int = 6
    criterion: str | None = None
    biarticular: bool = False
    kappa_bar: float | None = None
    r: float | None = None
    wobbling_mass: str | None = None
    preset: str = "table_2_3"
    overrides: dict[str, str] = field(default_factory=dict)
    nodes: int | None = None
    degree: int | None = None
    linear_solver: str = "mumps"
    warm_start: str | None = None
    starts: tuple[str, ...] | None = None


#: Starts a walking problem is solved from (the best successful solve is kept, issue 16):
#: ``default`` the default guess; ``contained`` the optimum of the problem this one contains
#: (the same problem without springs: at kappa_bar -> 0 the BA model is the nominal one, so
#: its optimum, embedded with :data:`NOMINAL_EMBED_KAPPA`, is a feasible point of the BA
#: problem); ``continuation`` the optimum of the same problem under chapter 4's previous
#: readings (:data:`~bipedcli.optimize.gaits.settings.CH4_PREVIOUS_READINGS`, whose solves
#: converge), solved and stored on the way; ``nearest`` the stored gait of the same family with
#: the closest settings (resolved to its id, which goes into the spec).
STARTS = ("default", "contained", "continuation", "nearest")


def default_starts(optimize_ba: bool, continued: bool = False) -> tuple[str, ...]:
    """The starts a problem family defines: a problem with optimized springs contains the
    nominal one, so it is solved from the default guess and from the nominal optimum; a
    chapter 4 problem under other readings than the previous ones (``continued``) also from
    the previous readings' optimum."""
    starts = ("default", "contained") if optimize_ba else ("default",)
    return (*starts, "continuation") if continued else starts


def _resolve_starts(request: WalkRequest, optimize_ba: bool, continued: bool
                    ) -> list[str] | None:
    """Validated start names of a request (``None``: one start, the spec's ``warm_start``
    or the default guess)."""
    if request.starts is None:
        if request.warm_start:
            return None
        starts = default_starts(optimize_ba, continued)
    else:
        starts = tuple(str(x).strip().lower() for x in request.starts)
        bad = [x for x in starts if x not in STARTS]
        if bad or not starts:
            raise InputError(f"--starts {','.join(request.starts)!r}: unknown start "
                             f"{(bad or [''])[0]!r}; allowed: a comma list of "
                             f"{', '.join(STARTS)}")
        if "contained" in starts and not optimize_ba:
            raise InputError("start 'contained' needs a problem that contains another "
                             "(--biarticular with optimized springs)")
        if "continuation" in starts and not continued:
            raise InputError("start 'continuation' needs a chapter 4 problem under other "
                             "readings than the previous ones (knee_st_min_deg=5, "
                             "rate_bound=relative)")
        if request.warm_start:
            raise InputError("give --warm-start or --starts, not both")
        starts = tuple(dict.fromkeys(starts))
    return None if starts == ("default",) else list(starts)


def actuation_of(chapter: int) -> str:
    """Chapter 4 uses the fully actuated robot, chapters 5 and 6 the point-foot one."""
    return "full" if chapter == 4 else "under"


def _request_settings(request: WalkRequest) -> GaitSettings:
    """The validated settings of a request (chapter defaults, grid, then ``--set``)."""
    st = settings_for(request.chapter, request.criterion)
    if request.nodes is not None:
        st = apply_overrides(st, {"nodes": str(request.nodes)})
    if request.degree is not None:
        st = apply_overrides(st, {"degree": str(request.degree)})
    return validate_settings(apply_overrides(st, dict(request.overrides)))


def continuation_request(request: WalkRequest) -> WalkRequest | None:
    """The neighbouring problem the ``continuation`` start solves first: the same request
    under chapter 4's previous readings (they replace the request's own values of those
    settings; its other ``--set`` values stay), solved from its own default starts. ``None``
    when that is the request's problem itself (or not chapter 4)."""
    if request.chapter != 4:
        return None
    kept = {k: v for k, v in request.overrides.items() if k not in CH4_PREVIOUS_READINGS}
    prev = replace(request, overrides={**kept, **CH4_PREVIOUS_READINGS}, warm_start=None,
                   starts=None)
    if _request_settings(prev) == _request_settings(request):
        return None
    return prev


def resolve(request: WalkRequest) -> tuple[dict[str, Any], GaitSettings]:
    """Canonical spec and settings of a walking-gait request (validates everything)."""
    st = _request_settings(request)
    fixed = (request.kappa_bar, request.r)
    if (fixed[0] is None) != (fixed[1] is None):
        raise InputError("give both --kappa-bar and --r to fix the springs, or neither")
    if fixed[0] is not None and not request.biarticular:
        raise InputError("--kappa-bar/--r need --biarticular")
    if request.wobbling_mass not in (None, "locked", "active"):
        raise InputError(
            f"wobbling mass {request.wobbling_mass!r} unknown; allowed: none, locked, active"
        )
    if request.chapter != 5 and request.wobbling_mass is not None:
        raise InputError("the wobbling mass belongs to the chapter 5 problems (--chapter 5)")
    SolverOptions(linear_solver=request.linear_solver)  # validates the name
    model_spec = {
        "preset": request.preset if request.chapter != 5 else "ch5",
        "actuation": actuation_of(request.chapter),
        "biarticular": bool(request.biarticular),
        "springs": None if fixed[0] is None else {"kappa_bar": fixed[0], "r": fixed[1]},
        "wobbling_mass": request.wobbling_mass,
    }
    if request.biarticular and tuple(st.spring_rest) != (0.0, 0.0):
        # only when set: the model specs (and ids) of the gaits solved before stay valid
        model_spec["rest"] = {"phi_h0": float(st.spring_rest[0]),
                              "phi_k0": float(st.spring_rest[1])}
    spec = {
        "problem": "walk",
        "model": model_spec,
        "optimize_ba": bool(request.biarticular and fixed[0] is None),
        "settings": st.to_dict(),
        "ipopt": {"linear_solver": request.linear_solver, "tol": 1e-8},
        "warm_start": request.warm_start,
    }
    starts = _resolve_starts(request, spec["optimize_ba"],
                             continuation_request(request) is not None)
    if starts is not None:  # a single default start keeps the key out (and old ids valid)
        spec["starts"] = starts
    return spec, st


@functools.lru_cache(maxsize=16)
def _walking_solver(model_key: str, settings_key: str, optimize_ba: bool, linear_solver: str,
                    max_iter: int) -> Solver:
    """Build (once per structure) the NLP and IPOPT solver object of a walking problem."""
    import json

    model = build_model(json.loads(model_key))
    st = _settings_from_dict(json.loads(settings_key))
    problem = walking_problem(model, st, optimize_ba)
    return Solver(problem, SolverOptions(scheme=st.scheme, degree=st.degree,
                                         linear_solver=linear_solver, max_iter=max_iter))


def _settings_from_dict(d: dict[str, Any]) -> GaitSettings:
    d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return GaitSettings(**d)


def walking_solver(spec: dict[str, Any]) -> Solver:
    """The cached solver of a walking-gait spec (structure only: constants vary freely)."""
    import json

    st = dict(spec["settings"])
    # values passed as NLP constants do not change the structure
    st_key = {k: v for k, v in st.items() if k not in ("torque_limit", "step_length")}
    st_key.update(torque_limit=200.0, step_length=0.25)
    return _walking_solver(json.dumps(spec["model"], sort_keys=True),
                           json.dumps(st_key, sort_keys=True), spec["optimize_ba"],
                           spec["ipopt"]["linear_solver"], int(st["max_iter"]))


def _model_p(model: FiveLinkModel, result: Result, optimize_ba: bool) -> np.ndarray:
    p = np.array(model.p_default, dtype=float)
    if optimize_ba:
        p[0], p[1] = result.p[0], result.p[1]
    return p


def solve_walk(spec: dict[str, Any], library: Library | None = None,
               progress: ProgressFn | None = None, warm_start: str | None = None
               ) -> tuple[Result, FiveLinkModel, np.ndarray]:
    """Solve a walking-gait spec from one start (no caching).

    Parameters
    ----------
    spec : dict
        Canonical spec.
    library : Library, optional
        Where warm-start gaits are read.
    progress : callable, optional
        IPOPT iteration callback.
    warm_start : str, optional
        Gait id to start from (default: the spec's ``warm_start``; none: the default guess).

    Returns
    -------
    tuple
        The result, the model and the model parameter vector.
    """
    st = _settings_from_dict(spec["settings"])
    model = build_model(spec["model"])
    solver = walking_solver(spec)
    constants = {"torque_limit": st.torque_limit, "step_length": st.step_length}
    warm = None
    guess: Guess | None = None
    close = False
    source = warm_start or spec.get("warm_start")
    if source:
        if library is None:
            raise InputError("a warm start needs a library")
        source_entry = library.get(source)
        warm = result_from_entry(source_entry)
        if spec["optimize_ba"] and np.size(warm.p) != 2:
            # a gait without optimized springs: embedded with its own fixed springs, or a
            # nominal one with zero stiffness (either way a feasible point of this problem)
            guess = Guess(phases=Guess.from_result(warm).phases,
                          p=_embedded_springs(source_entry))
            warm, close = None, True
        elif not spec["optimize_ba"] and np.size(warm.p) != 0:
            # a gait with optimized springs seeding a problem without: keep the trajectory
            guess, warm = Guess(phases=Guess.from_result(warm).phases), None
    else:
        guess = default_walking_guess(model, st.step_length, st.step_time or 0.6)
        if spec["optimize_ba"]:
            guess = Guess(phases=guess.phases, p=[BA_GUESS["kappa_bar"], BA_GUESS["r"]])
    if st.criterion == "min-torque":
        result = _bisect_torque(solver, st, guess, warm, progress, close_start=close)
    else:
        result = solver.solve(guess=guess, constants=constants, warm_start=warm,
                              progress=progress, close_start=close)
    return result, model, _model_p(model, result, spec["optimize_ba"])


def _embedded_springs(entry: Entry) -> list[float]:
    """Spring parameters ``[kappa_bar, r]`` [Nm, -] that embed a gait without optimized
    springs in a problem with them: the gait's own fixed springs, or, for a nominal gait,
    :data:`NOMINAL_EMBED_KAPPA` (the lever ratio is then free: ``BA_GUESS``)."""
    if entry.spec["model"].get("biarticular"):
        p_model = entry.array("p_model")
        return [float(p_model[0]), float(p_model[1])]
    return [NOMINAL_EMBED_KAPPA, BA_GUESS["r"]]


def quality(entry_or_metrics: Entry | dict[str, Any], criterion: str) -> float:
    """Lower is better: the torque bound of a min-torque gait, else the objective."""
    if isinstance(entry_or_metrics, Entry):
        m, obj = entry_or_metrics.metrics, entry_or_metrics.solver.get("objective")
    else:
        m, obj = entry_or_metrics, entry_or_metrics.get("objective")
    value = m.get("torque_limit") if criterion == "min-torque" else obj
    return float(np.inf if value is None else value)


def solve_starts(spec: dict[str, Any], starts: dict[str, str | None], library: Library,
                 progress: ProgressFn | None = None, tags: list[str] | None = None) -> Entry:
    """Solve a spec from every start, verify each, keep the best ``ok`` one (issue 16).

    Parameters
    ----------
    spec : dict
        Canonical spec (its ``starts`` name the starts).
    starts : dict of str to (str or None)
        Start name -> warm-start gait id (``None``: the default guess).
    library : Library
        Where start gaits are read.
    progress : callable, optional
        IPOPT iteration callback.
    tags : list of str, optional
        Tags of the entry.

    Returns
    -------
    Entry
        The best successful and verified solve (lowest :func:`quality`), else the first
        start's; ``solver["starts"]`` records every start's outcome and ``solver["start"]``
        the one kept.
    """
    crit = spec["settings"]["criterion"]
    solved: list[tuple[str, Entry]] = []
    for name, source in starts.items():
        t0 = time.perf_counter()
        result, model, p_model = solve_walk(spec, library, progress, warm_start=source)
        entry = verify_gait(make_entry("walk", spec, result, model, p_model, tags=tags))
        entry.solver["t_total_s"] = time.perf_counter() - t0
        solved.append((name, entry))
    ok = [(n, e) for n, e in solved if e.status == "ok"]
    name, best = min(ok, key=lambda ne: quality(ne[1], crit)) if ok else solved[0]
    best.solver["start"] = name
    best.solver["starts"] = [
        {"start": n, "from": starts[n], "status": e.status, "ipopt": e.solver.get("status"),
         "quality": quality(e, crit) if e.status == "ok" else None,
         "objective": e.solver.get("objective"), "iterations": e.solver.get("iterations"),
         "iterations_total": e.solver.get("iterations_total"),
         "t_total_s": e.solver.get("t_total_s")}
        for n, e in solved]
    best.solver["t_total_s"] = sum(e.solver["t_total_s"] for _, e in solved)
    return best


def _bisect_torque(solver: Solver, st: GaitSettings, guess: Guess | None,
                   warm: Result | None, progress: ProgressFn | None,
                   resolution: float = 0.1, close_start: bool = False) -> Result:
    """Smallest torque bound with a feasible gait (section 4.2.3), by bisection.

    The thesis stepped the bound down by 0.1 Nm from 50 Nm until IPOPT failed; bisection
    reaches the same 0.1 Nm resolution in about log2(500) solves. Each trial is warm-started
    from the last feasible solution; the result is the solution at the smallest feasible bound
    (``constants["torque_limit"]``), or the failed solve at the starting bound.
    """
    hi = st.torque_limit
    trials: list[dict[str, Any]] = []

    def note(res: Result, bound: float) -> Result:
        trials.append({"torque_limit": bound, "success": bool(res.success),
                       "iterations": int(res.iterations), "t_solve_s": float(res.t_solve)})
        return res

    best = note(solver.solve(guess=guess, constants={"torque_limit": hi,
                                                     "step_length": st.step_length},
                             warm_start=warm, progress=progress, close_start=close_start), hi)
    lo = 0.0
    while best.success and hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        trial = note(solver.solve(constants={"torque_limit": mid,
                                             "step_length": st.step_length},
                                  warm_start=best, progress=progress), mid)
        if trial.success:
            best, hi = trial, mid
        else:
            lo = mid
    best.history = trials
    return best


def status_of(result: Result) -> str:
    """Library status of a solve: ``ok``, ``infeasible`` or ``failed``."""
    if result.success:
        return "ok"
    if "Infeasible" in result.status:
        return "infeasible"
    return "failed"


def verify_gait(entry: Entry) -> Entry:
    """Re-integrate a freshly solved gait (``verify --physics``'s check) before it is stored;
    a successful solve that fails it gets status ``inaccurate``
    (:func:`bipedcli.optimize.verified.verify_solved`)."""
    from bipedcli.optimize.gaits.reintegrate import problems_of, reintegration_errors
    from bipedcli.optimize.verified import verify_solved

    return verify_solved(entry, reintegration_errors, problems_of)


UNITS_NOTE = "q: rad (x_wm: m), qdot: rad/s (x_wm: m/s); u: Nm (u_wm: N)"


def make_entry(subkind: str, spec: dict[str, Any], result: Result, model: FiveLinkModel,
               p_model: np.ndarray, extra_metrics: dict[str, float] | None = None,
               tags: list[str] | None = None) -> Entry:
    """Turn a solve into a gait entry (arrays with units, metrics, solver statistics)."""
    t, x, u = dense(result)
    metrics: dict[str, Any] = gait_metrics(model, t, x, u, p_model)
    metrics.update(result.params)
    metrics["objective"] = result.objective
    metrics["max_violation"] = result.max_violation
    if "torque_limit" in result.constants:
        metrics["torque_limit"] = result.constants["torque_limit"]
    metrics.update(extra_metrics or {})
    x_units = ",".join(["rad" if n != "x_wm" else "m" for n in model.q_names]
                       + ["rad/s" if n != "x_wm" else "m/s" for n in model.q_names])
    u_units = ",".join("N" if n == "u_wm" else "Nm" for n in model.u_names)
    arrays = {name: (np.asarray(v), unit if isinstance(unit, str) else ",".join(unit))
              for name, (v, unit) in result.to_arrays({"x": x_units, "u": u_units}).items()}
    arrays = {k: (v, u_ if u_ else "1") for k, (v, u_) in arrays.items()}
    arrays["p"] = (np.asarray(result.p), "Nm,1" if result.param_names else "1")
    arrays["p_model"] = (np.asarray(p_model), "Nm,1,rad,rad,m")
    solver_info = {
        "status": result.status, "success": bool(result.success),
        "iterations": int(result.iterations), "objective": float(result.objective),
        "max_violation": float(result.max_violation), "t_build_s": float(result.t_build),
        "t_solve_s": float(result.t_solve), "violations": result.violations,
        "ipopt_stats": {k: v for k, v in result.stats.items()
                        if isinstance(v, (int, float, str, bool))},
    }
    if result.history:  # a sequence of solves (bisection): totals and every trial
        solver_info["trials"] = result.history
        solver_info["iterations_total"] = sum(t["iterations"] for t in result.history)
        solver_info["t_solve_total_s"] = sum(t["t_solve_s"] for t in result.history)
    meta = {
        "param_names": list(result.param_names), "constants": dict(result.constants),
        "degree": result.degree, "scheme": result.scheme,
        "phase_names": [ph.name for ph in result.phases],
        "q_names": list(model.q_names), "u_names": list(model.u_names),
        "p_model_names": list(model.p_names), "model": model.describe(p_model),
        "units": UNITS_NOTE, "solved_on": socket.gethostname(),
    }
    return Entry(kind="gait", subkind=subkind, spec=spec, status=status_of(result),
                 metrics=metrics, solver=solver_info, tags=list(tags or []), meta=meta,
                 arrays=arrays, versions={"ipopt": ipopt_version()})


@functools.lru_cache(maxsize=1)
def ipopt_version() -> str | None:
    """Version of the IPOPT library CasADi loads, e.g. ``"3.14.19"``.

    Asked from the library itself (``GetIpoptVersion`` of IPOPT's C interface, IPOPT >= 3.14,
    shipped next to CasADi in its wheels); ``None`` when that library cannot be found.
    """
    import ctypes
    import ctypes.util
    import os

    import casadi

    here = os.path.join(os.path.dirname(casadi.__file__), "libipopt.so")
    for path in (here, ctypes.util.find_library("ipopt")):
        if not path:
            continue
        try:
            lib = ctypes.CDLL(path)
            parts = [ctypes.c_int() for _ in range(3)]
            lib.GetIpoptVersion(*(ctypes.byref(x) for x in parts))
        except (OSError, AttributeError):
            continue
        return ".".join(str(x.value) for x in parts)
    return None


def optimize_walk(request: WalkRequest, library: Library, force: bool = False,
                  progress: ProgressFn | None = None, tags: list[str] | None = None
                  ) -> tuple[Entry, bool]:
    """Get a walking gait from the library or solve and store it.

    Parameters
    ----------
    request : WalkRequest
        What to solve.
    library : Library
        Where to look and store.
    force : bool
        Re-solve even when the gait is stored.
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
    if spec["warm_start"] == NEAREST:
        near = nearest_gait(spec, library)
        spec["warm_start"] = near.id if near is not None else None
    elif spec["warm_start"]:
        source = library.get(spec["warm_start"])
        _check_warm_source(spec, source)
        spec["warm_start"] = source.id  # full id in the spec
    if "starts" in spec and NEAREST in spec["starts"]:
        near = nearest_gait(spec, library)  # resolved now: the id is part of the spec
        spec["starts"] = [s for s in spec["starts"] if s != NEAREST] + (
            [f"{NEAREST}:{near.id}"] if near is not None else [])

    def compute() -> Entry:
        if "starts" not in spec:
            t0 = time.perf_counter()
            result, model, p_model = solve_walk(spec, library, progress)
            entry = verify_gait(make_entry("walk", spec, result, model, p_model, tags=tags))
            entry.solver["t_total_s"] = time.perf_counter() - t0
            return entry
        starts: dict[str, str | None] = {}
        skipped: dict[str, str] = {}
        for name in spec["starts"]:
            if name == "default":
                starts[name] = None
            elif name == "contained":
                twin, _ = optimize_walk(contained_request(request), library, progress=progress)
                # an inaccurate twin (re-integration) is still a solution of its NLP, so
                # still an almost feasible point of this one
                if twin.status in ("ok", INACCURATE):
                    starts[name] = twin.id
                else:
                    skipped[name] = f"contained problem {twin.id[:12]} is {twin.status}"
            elif name == "continuation":
                prev = continuation_request(request)
                assert prev is not None  # _resolve_starts admits the start only then
                before, _ = optimize_walk(prev, library, progress=progress)
                if before.status in ("ok", INACCURATE):
                    starts[name] = before.id
                else:
                    skipped[name] = (f"the problem under the previous readings "
                                     f"{before.id[:12]} is {before.status}")
            else:  # nearest:<id>
                starts[NEAREST] = name.split(":", 1)[1]
        entry = solve_starts(spec, starts, library, progress, tags)
        entry.solver["starts"] += [{"start": n, "skipped": why} for n, why in skipped.items()]
        return entry

    return library.get_or_compute("gait", "walk", spec, compute, force=force)


def contained_request(request: WalkRequest) -> WalkRequest:
    """The problem a request with optimized springs contains: the same one without springs
    (solved from its default start)."""
    return replace(request, biarticular=False, kappa_bar=None, r=None, warm_start=None,
                   starts=None)


def _check_warm_source(spec: dict[str, Any], source: Entry) -> None:
    """Reject a warm-start gait whose states or inputs differ from the problem's (up front,
    before the library is touched)."""
    if source.kind != "gait" or "model" not in source.spec:
        raise InputError(f"--warm-start {source.id[:12]} is a {source.kind}/{source.subkind} "
                         "entry, not a 5-link gait")
    a, b = source.spec["model"], spec["model"]
    key_a = (a.get("actuation"), a.get("wobbling_mass"))
    key_b = (b["actuation"], b["wobbling_mass"])
    if key_a != key_b:
        raise InputError(
            f"--warm-start {source.id[:12]}: its model (actuation {key_a[0]}, wobbling mass "
            f"{key_a[1]}) has other states/inputs than this problem's (actuation {key_b[0]}, "
            f"wobbling mass {key_b[1]})")


#: ``warm_start`` value asking for the nearest stored gait of the same problem family.
NEAREST = "nearest"


def _structure(spec: dict[str, Any]) -> tuple[Any, ...]:
    """What two walking specs must share for one to warm-start the other's NLP exactly."""
    st = spec["settings"]
    return (spec["problem"], json.dumps(spec["model"], sort_keys=True), spec["optimize_ba"],
            st["chapter"], st["criterion"], st["nodes"], st["degree"], st["scheme"])


def _settings_distance(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Sum of relative differences of the numeric settings (lists element-wise)."""
    def flat(v: Any) -> list[float]:
        if isinstance(v, bool) or v is None:
            return []
        if isinstance(v, (int, float)):
            return [float(v)]
        if isinstance(v, (list, tuple)):
            return [x for e in v for x in flat(e)]
        return []
    d = 0.0
    for key in sorted(set(a) | set(b)):
        va, vb = flat(a.get(key)), flat(b.get(key))
        if len(va) != len(vb):
            d += 1.0
            continue
        d += sum(abs(x - y) / max(abs(x), abs(y), 1e-9) for x, y in zip(va, vb, strict=True))
    return d


def nearest_gait(spec: dict[str, Any], library: Library) -> Entry | None:
    """The stored successful gait of the same problem family closest in its settings.

    Same family means the same NLP structure (model, optimized springs, chapter, criterion,
    grid, scheme), so its solution and multipliers warm-start IPOPT directly. Distance: the
    sum of relative differences of the numeric settings. ``None`` when there is none.
    """
    want = _structure(spec)
    best: tuple[float, str] | None = None
    for s in library.list(kind="gait", subkind="walk", status="ok"):
        if "settings" not in s.spec or _structure(s.spec) != want:
            continue
        d = _settings_distance(spec["settings"], s.spec["settings"])
        if best is None or (d, s.id) < best:
            best = (d, s.id)
    return None if best is None else library.get(best[1])


def continuation(request: WalkRequest, library: Library, key: str, values: list[str],
                 force: bool = False, progress: ProgressFn | None = None
                 ) -> list[tuple[Entry, bool]]:
    """Solve a family along one setting, each member warm-started from its predecessor.

    Parameters
    ----------
    request : WalkRequest
        The problem; its ``warm_start`` (if any) starts the first member.
    library : Library
        Where to look and store.
    key : str
        A ``--set`` setting name (``step_length``, ``torque_limit``, ``knee_st_max_deg``...).
    values : list of str
        The setting's values in order.
    force : bool
        Re-solve members even when stored.
    progress : callable, optional
        IPOPT iteration callback.

    Returns
    -------
    list of (Entry, bool)
        Every member (failed ones included) and whether it came from the cache. A failed
        member does not start the next one: the last success does.
    """
    out: list[tuple[Entry, bool]] = []
    warm = request.warm_start
    for value in values:
        member = replace(request, overrides={**request.overrides, key: value}, warm_start=warm)
        entry, hit = optimize_walk(member, library, force=force, progress=progress,
                                   tags=[f"family:{key}"])
        out.append((entry, hit))
        if entry.status == "ok":
            warm = entry.id
    return out


#: Stance-knee flexion bound of the stepping-down gait [rad]. With the walking bound of
#: 22.5 deg the hip cannot get low enough for the swing foot to reach -0.10 m (stance-leg
#: length >= 0.94 m, swing-leg reach <= 0.95 m with 0.48 m links), so the stepping-down
#: problem is geometrically infeasible as written; we relax the stance knee to 60 deg (a
#: documented deviation, overridable with ``--set knee_st_max_deg=...``). The swing knee
#: ends the walking gait at its 15 deg lower bound while still extending and cannot stop
#: instantly, so its lower bound is relaxed to 5 deg (``--set knee_sw_min_deg=...``).
STEPDOWN_KNEE_ST_MAX = 60.0 * 3.141592653589793 / 180.0
STEPDOWN_KNEE_SW_MIN = 5.0 * 3.141592653589793 / 180.0


def optimize_stepdown(from_id: str, library: Library, drop: float = 0.10,
                      force: bool = False, progress: ProgressFn | None = None,
                      overrides: dict[str, str] | None = None,
                      tags: list[str] | None = None) -> tuple[Entry, bool]:
    """Stepping-down gait continuing a chapter 6 walking gait (section 6.2.2).

    Parameters
    ----------
    from_id : str
        Walking gait id (prefix accepted).
    library : Library
        Where to look and store.
    drop : float
        Step-down height, m: the swing foot lands between ``-drop - 0.01`` and ``-drop``
        (thesis: 0.10 m).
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
    if not 0.0 < drop <= 0.3:
        raise InputError(f"drop {drop!r} m out of range; allowed: 0 < drop <= 0.3")
    walk = library.get(from_id)
    if walk.kind != "gait" or walk.subkind != "walk":
        raise InputError(f"gait {walk.id[:12]} is a {walk.kind}/{walk.subkind}, not a walking gait")
    if walk.status != "ok":
        raise InputError(f"walking gait {walk.id[:12]} has status {walk.status!r}, need 'ok'")
    wspec = walk.spec
    if wspec["settings"].get("chapter") != 6:
        raise InputError(f"gait {walk.id[:12]} is a chapter {wspec['settings'].get('chapter')} "
                         "gait; the stepping-down gait (section 6.2.2) continues a chapter 6 "
                         "walking gait")
    st = _settings_from_dict(wspec["settings"])
    st = replace(st, knee_st=(st.knee_st[0], max(st.knee_st[1], STEPDOWN_KNEE_ST_MAX)),
                 knee_sw=(min(st.knee_sw[0], STEPDOWN_KNEE_SW_MIN), st.knee_sw[1]))
    st = validate_settings(apply_overrides(st, dict(overrides or {})))
    spec = {
        "problem": "stepdown", "from": walk.id, "drop": [-drop - 0.01, -drop],
        "settings": st.to_dict(), "model": wspec["model"], "ipopt": wspec["ipopt"],
    }

    def compute() -> Entry:
        t0 = time.perf_counter()
        wres = result_from_entry(walk)
        p_model = walk.array("p_model")
        model_spec = dict(wspec["model"])
        if model_spec["biarticular"]:
            model_spec["springs"] = {"kappa_bar": float(p_model[0]), "r": float(p_model[1])}
        model = build_model(model_spec)
        x_start = wres.phases[0].xT
        problem = stepdown_problem(model, st, x_start, (-drop - 0.01, -drop))
        solver = Solver(problem, SolverOptions(scheme=st.scheme, degree=st.degree,
                                               linear_solver=wspec["ipopt"]["linear_solver"],
                                               max_iter=min(st.max_iter, 1000)))
        guess = default_stepdown_guess(model, x_start, st.step_length, -drop - 0.005)
        result = solver.solve(guess=guess, constants={"torque_limit": st.torque_limit,
                                                      "step_length": st.step_length},
                              progress=progress)
        entry = verify_gait(make_entry("stepdown", spec, result, model,
                                       np.asarray(model.p_default), tags=tags))
        entry.solver["t_total_s"] = time.perf_counter() - t0
        return entry

    return library.get_or_compute("gait", "stepdown", spec, compute, force=force)


__all__ = [
    "NEAREST",
    "STARTS",
    "WalkRequest",
    "build_model",
    "contained_request",
    "continuation",
    "continuation_request",
    "default_starts",
    "make_entry",
    "nearest_gait",
    "optimize_stepdown",
    "optimize_walk",
    "quality",
    "resolve",
    "solve_starts",
    "solve_walk",
    "walking_solver",
]

