"""IPOPT solves of a transcribed problem: one cached solver object, warm starts, progress.

:class:`Solver` transcribes a problem and creates the ``nlpsol`` object ONCE; every
:meth:`Solver.solve` (different constants, guesses, warm starts) and every
:meth:`Solver.continuation` step reuses it. Warm starts with multipliers use a second solver
object (IPOPT's ``warm_start_init_point`` is a construction-time option), built lazily on the
first warm start and reused afterwards (``multipliers=False`` warm-starts the primal
values only, with the cold solver object).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError
from bipedcli.optimize.guess import Guess, build_initial
from bipedcli.optimize.problem import Problem
from bipedcli.optimize.result import PhaseResult, Result
from bipedcli.optimize.transcribe import NLP, transcribe
from bipedcli.store.interrupts import Held, held_interrupt

#: IPOPT linear solvers available in the casadi wheels.
LINEAR_SOLVERS = ("mumps", "spral")
#: HSL solvers: they need libhsl, which is not installed (ma97 even crashes at exit).
HSL_SOLVERS = ("ma27", "ma57", "ma77", "ma86", "ma97")

#: ``progress(iteration, objective, inf_pr, inf_du)``
ProgressCallback = Callable[[int, float, float, float], Any]


def validate_linear_solver(name: str) -> str:
    """Return a usable IPOPT linear solver name or raise :class:`InputError`.

    Parameters
    ----------
    name : str
        ``"mumps"`` or ``"spral"``.

    Returns
    -------
    str
        The lower-case name.
    """
    low = str(name).strip().lower()
    if low in HSL_SOLVERS:
        raise InputError(
            f"linear solver {name!r} needs libhsl, which is not available: "
            f"use one of {', '.join(LINEAR_SOLVERS)}"
        )
    if low not in LINEAR_SOLVERS:
        raise InputError(f"unknown linear solver {name!r}: allowed {', '.join(LINEAR_SOLVERS)}")
    return low


@dataclass(frozen=True)
class SolverOptions:
    """Construction options of a :class:`Solver` (changing them means rebuilding).

    Attributes
    ----------
    scheme : str
        ``"legendre"`` or ``"radau"``.
    degree : int
        Collocation degree d.
    mode : str
        ``"blocks"`` (default: one SX graph with the Jacobian and Hessian assembled from
        per-element derivative blocks), ``"sx"`` (one SX graph, CasADi AD on all of it: same
        iterates, slower build), ``"map"`` (one SX function per element mapped in MX: fast
        build, slower iterations) or ``"mx"`` (call nodes); see
        :func:`~bipedcli.optimize.transcribe.transcribe` and ``bench/bench_collocation.py``.
    expand : bool, optional
        Pass ``expand`` to ``nlpsol`` (turns an MX NLP into SX). Default: True for ``"mx"``,
        False for ``"map"`` (expanding would undo the map), irrelevant for ``"sx"``.
    parallel : int
        Threads evaluating the mapped elements (``"map"`` mode), 1 = serial.
    linear_solver : str
        ``"mumps"`` or ``"spral"``.
    max_iter : int
        IPOPT iteration limit.
    tol : float
        IPOPT convergence tolerance.
    acceptable_tol : float
        IPOPT acceptable tolerance.
    constr_viol_tol : float
        IPOPT constraint violation tolerance.
    print_level : int
        IPOPT print level (0 = silent).
    warm_mu_init : float
        Initial barrier parameter of warm-started solves.
    ipopt : dict
        Further IPOPT options (names without the ``ipopt.`` prefix).
    """

    scheme: str = "legendre"
    degree: int = 3
    mode: str = "blocks"
    expand: bool | None = None
    parallel: int = 1
    linear_solver: str = "mumps"
    max_iter: int = 1000
    tol: float = 1e-8
    acceptable_tol: float = 1e-6
    constr_viol_tol: float = 1e-8
    print_level: int = 0
    warm_mu_init: float = 1e-4
    ipopt: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "linear_solver", validate_linear_solver(self.linear_solver))
        if int(self.max_iter) < 0:
            raise InputError(f"max_iter {self.max_iter!r} must be >= 0")
        for key in self.ipopt:
            if key == "linear_solver":
                validate_linear_solver(self.ipopt[key])

    def nlpsol_options(self, warm: bool = False) -> dict[str, Any]:
        """The option dict for ``casadi.nlpsol``."""
        expand = self.mode == "mx" if self.expand is None else bool(self.expand)
        opts: dict[str, Any] = {
            "expand": expand,
            "print_time": False,
            "ipopt.print_level": int(self.print_level),
            "ipopt.sb": "yes",
            "ipopt.linear_solver": self.linear_solver,
            "ipopt.max_iter": int(self.max_iter),
            "ipopt.tol": float(self.tol),
            "ipopt.acceptable_tol": float(self.acceptable_tol),
            "ipopt.constr_viol_tol": float(self.constr_viol_tol),
        }
        for k, v in self.ipopt.items():
            opts[f"ipopt.{k}"] = v
        if warm:
            opts.update({
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": float(self.warm_mu_init),
                "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_bound_frac": 1e-9,
                "ipopt.warm_start_slack_bound_push": 1e-9,
                "ipopt.warm_start_slack_bound_frac": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9,
            })
        return opts


class _Iteration(ca.Callback):
    """IPOPT ``iteration_callback`` forwarding (iter, obj, inf_pr, inf_du) to a Python slot."""

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": np_, "lam_p": np_}
        self.target: ProgressCallback | None = None
        self.solver: ca.Function | None = None
        self.error: BaseException | None = None
        self.held: Held | None = None
        self.construct("iteration", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        return ca.Sparsity.dense(self._sizes.get(name, 0), 1)

    def eval(self, arg: list[Any]) -> list[Any]:
        if self.held is not None and self.held.pending:
            return [1]  # Ctrl-C: stop IPOPT now; Solver.solve raises KeyboardInterrupt
        if self.target is None or self.solver is None:
            return [0]
        try:
            it = self.solver.stats().get("iterations", {})
            obj = it.get("obj", [float(arg[1])])
            self.target(len(obj) - 1, float(obj[-1]), float(it.get("inf_pr", [np.nan])[-1]),
                        float(it.get("inf_du", [np.nan])[-1]))
        except BaseException as exc:  # re-raised after the solve (stops IPOPT cleanly)
            self.error = exc
            return [1]
        return [0]


class Solver:
    """A problem transcribed once with a cached IPOPT solver object.

    Parameters
    ----------
    problem : Problem
        The problem.
    options : SolverOptions, optional
        Scheme, degree, IPOPT options.
    **overrides
        Shortcut for fields of :class:`SolverOptions` (``degree=4, max_iter=200``).

    Attributes
    ----------
    nlp : NLP
        The transcription.
    nlpsol : casadi.Function
        The cold-start solver object (the same object across every solve).
    t_build : float
        Wall time spent building the NLP and solver, s.

    Examples
    --------
    >>> solver = Solver(problem, degree=3)                      # doctest: +SKIP
    >>> res = solver.solve(constants={"step_length": 0.25})     # doctest: +SKIP
    >>> res2 = solver.solve(constants={"step_length": 0.3}, warm_start=res)  # doctest: +SKIP
    """

    def __init__(self, problem: Problem, options: SolverOptions | None = None,
                 **overrides: Any) -> None:
        opts = options or SolverOptions()
        if overrides:
            unknown = set(overrides) - set(SolverOptions.__dataclass_fields__)
            if unknown:
                raise InputError(f"unknown solver option(s) {sorted(unknown)}")
            opts = replace(opts, **overrides)
        self.problem = problem
        self.options = opts
        t0 = time.perf_counter()
        self.nlp: NLP = transcribe(problem, opts.scheme, opts.degree, opts.mode,
                                   opts.parallel)
        self._cb = _Iteration(self.nlp.n_w, self.nlp.n_g, len(problem.constants))
        self.nlpsol = self._make(warm=False)
        self._warm: ca.Function | None = None
        self.t_build = time.perf_counter() - t0
        self._build_pending = self.t_build

    def _make(self, warm: bool) -> ca.Function:
        opts = self.options.nlpsol_options(warm=warm)
        opts["iteration_callback"] = self._cb
        opts.update(self.nlp.derivatives)  # "blocks" mode: hand-assembled jac_g / hess_lag
        return ca.nlpsol(f"{self.problem.name}_{'warm' if warm else 'cold'}", "ipopt",
                         self.nlp.nlp, opts)

    @property
    def warm_nlpsol(self) -> ca.Function:
        """The warm-start solver object (built on first use, then reused)."""
        if self._warm is None:
            t0 = time.perf_counter()
            self._warm = self._make(warm=True)
            dt = time.perf_counter() - t0
            self.t_build += dt
            self._build_pending += dt
        return self._warm

    def initial_guess(self, guess: Guess | None = None,
                      constants: Mapping[str, float] | Sequence[float] | None = None
                      ) -> np.ndarray:
        """Initial decision vector for a guess (see :mod:`bipedcli.optimize.guess`)."""
        return build_initial(self.problem, self.nlp, guess,
                             self.problem.constant_vector(constants))

    def solve(self, guess: Guess | None = None,
              constants: Mapping[str, float] | Sequence[float] | None = None,
              warm_start: Result | None = None,
              progress: ProgressCallback | None = None,
              multipliers: bool = True, close_start: bool = False) -> Result:
        """Solve once; never raises for a failed or infeasible solve (check ``success``).

        Parameters
        ----------
        guess : Guess, optional
            Initial guess (ignored when ``warm_start`` is given).
        constants : mapping or sequence of float, optional
            NLP parameter values (defaults from the problem).
        warm_start : Result, optional
            A previous result of THIS solver's structure: its primal solution is the start
            point (and, with ``multipliers``, its multipliers with IPOPT's warm-start options).
            A result of a different grid is re-interpolated as a primal guess instead.
        progress : callable, optional
            ``progress(iteration, objective, inf_pr, inf_du)`` after every IPOPT iteration.
            An exception raised in it stops IPOPT and is re-raised here.
        multipliers : bool
            Also pass the multipliers of ``warm_start`` and use the warm-start solver object
            (``warm_start_init_point``, ``mu_init = warm_mu_init``; built on first use). On
            the 5-link-sized benchmark this halved the iterations of a primal-only warm
            start (6 vs 11); on a pendulum swing-up it was about even.
        close_start : bool
            Start from ``guess`` with the warm-start solver object and zero multipliers, so
            IPOPT does not push the start point into the interior of its bounds (a cold
            start moves it by up to 1 % of each bound range). For a guess that is already a
            near-optimal feasible point, e.g. a nominal optimum embedded in the BA problem.

        Returns
        -------
        Result
            Status, statistics, trajectories.
        """
        cvec = self.problem.constant_vector(constants)
        lbx, ubx = self.nlp.bounds(cvec)
        args: dict[str, Any] = {"lbx": lbx, "ubx": ubx,
                                "lbg": self.nlp.lbg, "ubg": self.nlp.ubg, "p": cvec}
        solver = self.nlpsol
        if warm_start is not None and warm_start.w.size == self.nlp.n_w \
                and warm_start.lam_g.size == self.nlp.n_g:
            args["x0"] = np.clip(warm_start.w, lbx, ubx)
            if multipliers:
                args["lam_x0"] = warm_start.lam_x
                args["lam_g0"] = warm_start.lam_g
                solver = self.warm_nlpsol
        elif warm_start is not None:
            args["x0"] = self.initial_guess(Guess.from_result(warm_start), cvec)
        else:
            args["x0"] = self.initial_guess(guess, cvec)
            if close_start:
                args["lam_x0"] = np.zeros(self.nlp.n_w)
                args["lam_g0"] = np.zeros(self.nlp.n_g)
                solver = self.warm_nlpsol
        self._cb.target = progress
        self._cb.solver = solver
        self._cb.error = None
        t0 = time.perf_counter()
        try:
            # Ctrl-C only sets a flag inside IPOPT (a KeyboardInterrupt raised in its
            # callback came back as a solver status, and a "failed" gait was stored); the
            # callback stops IPOPT and held_interrupt raises KeyboardInterrupt after it, before
            # any result exists (the CLI exits 130).
            with held_interrupt() as held:
                self._cb.held = held
                sol = solver(**args)
        finally:
            self._cb.target = None
            self._cb.held = None
        t_solve = time.perf_counter() - t0
        if self._cb.error is not None:
            err, self._cb.error = self._cb.error, None
            raise err
        t_build, self._build_pending = self._build_pending, 0.0
        return self._result(solver, sol, cvec, t_build, t_solve)

    def continuation(self, name: str, values: Iterable[float], guess: Guess | None = None,
                     first: Result | None = None, progress: ProgressCallback | None = None,
                     constants: Mapping[str, float] | None = None,
                     stop_on_failure: bool = False,
                     multipliers: bool = True,
                     on_step: Callable[[float, Result], Any] | None = None) -> list[Result]:
        """Solve along one constant, each step warm-started from the previous success.

        Parameters
        ----------
        name : str
            The constant varied.
        values : iterable of float
            Its values, in order.
        guess : Guess, optional
            Guess of the first step (when ``first`` is None).
        first : Result, optional
            Warm start of the first step.
        progress : callable, optional
            Per-iteration progress (see :meth:`solve`).
        constants : mapping, optional
            Values of the other constants.
        stop_on_failure : bool
            Stop at the first failed step (else continue from the last success).
        multipliers : bool
            Warm-start the multipliers too (see :meth:`solve`).
        on_step : callable, optional
            ``on_step(value, result)`` after each step.

        Returns
        -------
        list of Result
            One per value solved.
        """
        if name not in self.problem.constants:
            allowed = ", ".join(self.problem.constant_names) or "none"
            raise InputError(f"unknown constant {name!r} for continuation: allowed {allowed}")
        base = dict(constants or {})
        prev = first
        out: list[Result] = []
        for v in values:
            base[name] = float(v)
            res = self.solve(guess=guess, constants=base, warm_start=prev, progress=progress,
                             multipliers=multipliers)
            out.append(res)
            if on_step is not None:
                on_step(float(v), res)
            if res.success:
                prev = res
            elif stop_on_failure:
                break
        return out

    def _result(self, solver: ca.Function, sol: dict[str, Any], cvec: np.ndarray,
                t_build: float, t_solve: float) -> Result:
        st = solver.stats()
        nlp = self.nlp
        w = np.asarray(sol["x"]).reshape(-1)
        g = np.asarray(sol["g"]).reshape(-1)
        viol_g = np.maximum(np.maximum(nlp.lbg - g, g - nlp.ubg), 0.0) if g.size else g
        lbx, ubx = nlp.bounds(cvec)
        viol_x = np.maximum(np.maximum(lbx - w, w - ubx), 0.0)
        violations = {grp: float(viol_g[idx].max()) if idx.size else 0.0
                      for grp, idx in nlp.g_groups.items()}
        violations["bounds"] = float(viol_x.max()) if viol_x.size else 0.0
        max_v = max(violations.values()) if violations else 0.0
        sums = np.asarray(nlp.integrals(w, cvec)).reshape(-1)
        int_map = dict(zip(nlp.integral_names, sums.tolist(), strict=True))
        phases: list[PhaseResult] = []
        t_start = 0.0
        col = nlp.scheme
        for k, (ph, idx) in enumerate(zip(self.problem.phases, nlp.phases, strict=True)):
            T = float(w[idx.T]) if idx.T is not None else idx.T_fixed
            N, d = ph.n_intervals, col.degree
            h = T / N
            coeff = np.empty((N, d + 1, ph.nx))
            coeff[:, 0] = w[idx.x_start[:N]]
            coeff[:, 1:] = w[idx.x_col]
            x = np.concatenate([coeff.reshape(N * (d + 1), ph.nx), w[idx.x_start[N]][None]])
            t_grid = t_start + h * np.arange(N + 1)
            t = np.concatenate([(t_grid[:N, None] + h * col.tau[None, :]).reshape(-1),
                                t_grid[N:]])
            t_z = (t_grid[:N, None] + h * col.tau[None, 1:]).reshape(-1)
            phases.append(PhaseResult(
                name=ph.name or f"phase{k}", t0=t_start, T=T, n_intervals=N, t=t, x=x,
                u=w[idx.u].reshape(N, ph.nu), t_grid=t_grid, t_z=t_z,
                z=w[idx.z].reshape(N * d, ph.nz), x_coeff=coeff, tau=np.array(col.tau),
                integrals={nm: int_map[f"phase{k}/{nm}"] for nm in ph.integrals},
            ))
            t_start += T
        keep = ("return_status", "success", "iter_count", "unified_return_status",
                "t_wall_total", "n_call_nlp_f", "n_call_nlp_hess_l")
        return Result(
            status=str(st.get("return_status", "unknown")),
            success=bool(st.get("success", False)),
            iterations=int(st.get("iter_count", 0)),
            objective=float(sol["f"]),
            max_violation=max_v,
            violations=violations,
            t_build=t_build,
            t_solve=t_solve,
            phases=phases,
            p=w[nlp.ip].copy(),
            param_names=tuple(self.problem.param_names),
            constants=dict(zip(self.problem.constant_names, cvec.tolist(), strict=True)),
            scheme=col.scheme,
            degree=col.degree,
            w=w,
            lam_x=np.asarray(sol["lam_x"]).reshape(-1),
            lam_g=np.asarray(sol["lam_g"]).reshape(-1),
            stats={k: st[k] for k in keep if k in st},
        )


def solve(problem: Problem, guess: Guess | None = None,
          constants: Mapping[str, float] | None = None,
          progress: ProgressCallback | None = None, **options: Any) -> Result:
    """Build a :class:`Solver` and solve once (convenience for one-off problems).

    Parameters
    ----------
    problem : Problem
        The problem.
    guess : Guess, optional
        Initial guess.
    constants : mapping, optional
        NLP parameter values.
    progress : callable, optional
        Per-iteration progress callback.
    **options
        Fields of :class:`SolverOptions`.

    Returns
    -------
    Result
        The solve's result (``t_build`` includes the construction).
    """
    return Solver(problem, **options).solve(guess=guess, constants=constants, progress=progress)


_SOLVERS: dict[Hashable, Solver] = {}


def cached_solver(key: Hashable, build: Callable[[], Solver], max_size: int = 16) -> Solver:
    """One :class:`Solver` per problem structure for the life of the process.

    Parameters
    ----------
    key : hashable
        Everything that changes the NLP structure (problem family, model variant, N, d,
        scheme, solver options) but NOT the constants, which are passed to each solve.
    build : callable
        ``build() -> Solver``, called on a miss.
    max_size : int
        Oldest entries are dropped beyond this many solvers.

    Returns
    -------
    Solver
        The cached (or newly built) solver.
    """
    solver = _SOLVERS.get(key)
    if solver is None:
        solver = build()
        _SOLVERS[key] = solver
        while len(_SOLVERS) > max_size:
            _SOLVERS.pop(next(iter(_SOLVERS)))
    return solver
