"""Description of a multi-phase optimal-control problem (no CasADi graph is built here).

A :class:`Problem` is a list of :class:`Phase` objects plus global optimized parameters ``p``,
fixed NLP parameters ``c`` ("constants": values that may change between solves without
rebuilding the NLP, e.g. a target step length or a torque bound), phase links (reset maps and
periodicity), boundary constraints on phase endpoints and an objective.

Functions evaluated at collocation points are CasADi ``Function`` objects whose inputs are
named by an ``args`` tuple drawn from :data:`ARG_KINDS`:

``x``     state at the point
``xdot``  time derivative of the collocation polynomial at the point (1/s units of x)
``u``     input of the element (piecewise constant over each element)
``z``     algebraic variables of the point (per collocation point, e.g. power slacks)
``p``     global optimized parameters
``c``     constants (NLP parameters)
``t``     absolute time of the point in the phase-local clock, s
``T``     duration of the phase, s

Endpoint expressions (objective, boundary constraints) are plain Python callables that take an
:class:`Endpoints` object of symbols and return a CasADi expression; they are called once when
the NLP is built.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError

#: Names a point function may list in its ``args``.
ARG_KINDS = ("x", "xdot", "u", "z", "p", "c", "t", "T")


def _vec(value: Any, n: int, default: float, what: str) -> np.ndarray:
    """Broadcast a bound/guess to a float vector of length ``n``."""
    if value is None:
        return np.full(n, default, dtype=float)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise InputError(f"{what} has {arr.size} entries, expected {n}")
    return arr.copy()


def _check_args(args: Sequence[str], what: str) -> tuple[str, ...]:
    args = tuple(args)
    for a in args:
        if a not in ARG_KINDS:
            raise InputError(f"{what}: unknown argument kind {a!r}; allowed {', '.join(ARG_KINDS)}")
    return args


@dataclass(frozen=True)
class Dynamics:
    """Phase dynamics, explicit ``xdot = f(...)`` or implicit ``F(...) = 0``.

    Parameters
    ----------
    fn : casadi.Function
        Explicit: returns ``xdot`` (nx). Implicit: returns a residual of size nx, e.g.
        ``[xdot_q - qdot; M(q) xdot_qdot - rhs(q, qdot, u, p)]`` which avoids inverting M.
    implicit : bool
        Whether ``fn`` is a residual.
    args : tuple of str, optional
        Input kinds of ``fn``; default ``("x", "u", "p")`` (explicit) or
        ``("x", "xdot", "u", "p")`` (implicit).
    """

    fn: ca.Function
    implicit: bool = False
    args: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        default = ("x", "xdot", "u", "p") if self.implicit else ("x", "u", "p")
        object.__setattr__(self, "args", _check_args(self.args or default, "dynamics"))
        if self.implicit and "xdot" not in self.args:
            raise InputError("implicit dynamics must take 'xdot' among its args")

    @classmethod
    def explicit(cls, fn: ca.Function, args: Sequence[str] | None = None) -> Dynamics:
        """Explicit ODE ``xdot = fn(*args)``."""
        return cls(fn=fn, implicit=False, args=tuple(args) if args else None)

    @classmethod
    def residual(cls, fn: ca.Function, args: Sequence[str] | None = None) -> Dynamics:
        """Implicit ODE ``fn(*args) = 0`` (default args ``x, xdot, u, p``)."""
        return cls(fn=fn, implicit=True, args=tuple(args) if args else None)


@dataclass(frozen=True)
class PathConstraint:
    """``lb <= fn(*args) <= ub`` at every collocation point of a phase.

    Parameters
    ----------
    fn : casadi.Function
        One output of size m.
    lb, ub : float or array_like, optional
        Bounds (broadcast to m); ``-inf``/``inf`` (the defaults) make a bound one-sided.
    args : tuple of str
        Input kinds of ``fn`` (default ``x, u, p``).
    name : str
        Label used in violation reports.
    """

    fn: ca.Function
    lb: Any = -np.inf
    ub: Any = np.inf
    args: tuple[str, ...] = ("x", "u", "p")
    name: str = "path"

    def __post_init__(self) -> None:
        object.__setattr__(self, "args", _check_args(self.args, f"path constraint {self.name}"))


@dataclass(frozen=True)
class Integrand:
    """A scalar integrand ``L(*args)`` integrated over a phase with the collocation quadrature.

    Parameters
    ----------
    fn : casadi.Function
        Scalar output.
    args : tuple of str
        Input kinds of ``fn`` (default ``x, u, p``).
    """

    fn: ca.Function
    args: tuple[str, ...] = ("x", "u", "p")

    def __post_init__(self) -> None:
        object.__setattr__(self, "args", _check_args(self.args, "integrand"))


@dataclass(frozen=True)
class Duration:
    """Phase duration: fixed (``fixed`` given) or free in ``[lb, ub]``.

    Parameters
    ----------
    fixed : float, optional
        Fixed duration, s.
    lb, ub : float
        Bounds of a free duration, s; ``lb`` must be > 0.
    guess : float, optional
        Initial guess, s (default: ``fixed``, else the midpoint of finite bounds, else ``lb``
        times 2 or 1 s).
    """

    fixed: float | None = None
    lb: float = 1e-3
    ub: float = np.inf
    guess: float | None = None

    def __post_init__(self) -> None:
        if self.fixed is not None:
            if not self.fixed > 0:
                raise InputError(f"fixed phase duration {self.fixed!r} s must be > 0")
            return
        if not self.lb > 0:
            raise InputError(f"duration lower bound {self.lb!r} s must be > 0")
        if not self.ub >= self.lb:
            raise InputError(f"duration bounds [{self.lb}, {self.ub}] s are empty")

    @property
    def is_free(self) -> bool:
        """Whether the duration is a decision variable."""
        return self.fixed is None

    def bounds(self) -> tuple[float, float]:
        """``(lb, ub)`` in s (equal when fixed)."""
        if self.fixed is not None:
            return float(self.fixed), float(self.fixed)
        return float(self.lb), float(self.ub)

    def initial(self) -> float:
        """Initial guess in s."""
        if self.guess is not None:
            return float(self.guess)
        if self.fixed is not None:
            return float(self.fixed)
        if np.isfinite(self.ub):
            return 0.5 * (self.lb + self.ub)
        return max(2.0 * self.lb, 1.0)


@dataclass
class Phase:
    """One phase: dynamics on ``n_intervals`` finite elements with bounds and path constraints.

    Parameters
    ----------
    nx, nu : int
        State and input dimensions (``nu`` may be 0).
    n_intervals : int
        Number of finite elements N (>= 1).
    dynamics : Dynamics
        Explicit or implicit dynamics.
    duration : Duration
        Fixed or free phase duration.
    nz : int
        Algebraic variables per collocation point (0 for none).
    x_lb, x_ub, u_lb, u_ub, z_lb, z_ub : array_like, optional
        Bounds applied at every point (caller's units); default unbounded.
    x0_lb, x0_ub, xT_lb, xT_ub : array_like, optional
        Extra bounds on the phase's first and last state (intersected with ``x_lb/x_ub``).
    u_limits : mapping of int to str, optional
        Symmetric input bounds given by NLP constants: ``{i: "name"}`` means
        ``|u_i| <= c["name"]``. They are variable bounds (not constraint rows), set from the
        constants at every solve, so changing the constant needs no rebuild; intersected with
        ``u_lb/u_ub``.
    path : sequence of PathConstraint
        Constraints at every collocation point.
    integrals : mapping of str to Integrand
        Named integrals available to the objective and boundary constraints.
    name : str
        Label for reports.
    state_names, input_names, z_names : sequence of str, optional
        Names for storage and plots.
    """

    nx: int
    nu: int
    n_intervals: int
    dynamics: Dynamics
    duration: Duration = field(default_factory=lambda: Duration(fixed=1.0))
    nz: int = 0
    x_lb: Any = None
    x_ub: Any = None
    u_lb: Any = None
    u_ub: Any = None
    z_lb: Any = None
    z_ub: Any = None
    x0_lb: Any = None
    x0_ub: Any = None
    xT_lb: Any = None  # noqa: N815 (maths name)
    xT_ub: Any = None  # noqa: N815
    u_limits: Mapping[int, str] = field(default_factory=dict)
    path: Sequence[PathConstraint] = ()
    integrals: Mapping[str, Integrand] = field(default_factory=dict)
    name: str = ""
    state_names: Sequence[str] | None = None
    input_names: Sequence[str] | None = None
    z_names: Sequence[str] | None = None

    def __post_init__(self) -> None:
        n = self.n_intervals
        if isinstance(n, bool) or int(n) != n or int(n) < 1:
            raise InputError(f"number of intervals N = {n!r} must be an integer >= 1")
        self.n_intervals = int(n)
        for label, v in (("nx", self.nx), ("nu", self.nu), ("nz", self.nz)):
            if int(v) != v or v < 0 or (label == "nx" and v < 1):
                raise InputError(f"phase {self.name!r}: {label} = {v!r} is not a valid size")
        inf = np.inf
        self.x_lb = _vec(self.x_lb, self.nx, -inf, "x_lb")
        self.x_ub = _vec(self.x_ub, self.nx, inf, "x_ub")
        self.u_lb = _vec(self.u_lb, self.nu, -inf, "u_lb")
        self.u_ub = _vec(self.u_ub, self.nu, inf, "u_ub")
        self.z_lb = _vec(self.z_lb, self.nz, -inf, "z_lb")
        self.z_ub = _vec(self.z_ub, self.nz, inf, "z_ub")
        self.x0_lb = np.maximum(_vec(self.x0_lb, self.nx, -inf, "x0_lb"), self.x_lb)
        self.x0_ub = np.minimum(_vec(self.x0_ub, self.nx, inf, "x0_ub"), self.x_ub)
        self.xT_lb = np.maximum(_vec(self.xT_lb, self.nx, -inf, "xT_lb"), self.x_lb)
        self.xT_ub = np.minimum(_vec(self.xT_ub, self.nx, inf, "xT_ub"), self.x_ub)
        self.u_limits = {int(i): str(c) for i, c in dict(self.u_limits).items()}
        bad = [i for i in self.u_limits if not 0 <= i < self.nu]
        if bad:
            raise InputError(f"phase {self.name!r}: u_limits index {bad[0]} outside "
                             f"0..{self.nu - 1}")
        self.path = tuple(self.path)
        self.integrals = dict(self.integrals)


@dataclass(frozen=True)
class Link:
    """``x0[dst][idx] = reset(xT[src], ...)[idx]``: phase linking or periodicity.

    Parameters
    ----------
    src, dst : int
        Source and destination phase indices (``src = last, dst = 0`` is periodicity).
    reset : casadi.Function, optional
        Reset map (e.g. impact + relabelling); identity when omitted.
    indices : sequence of int, optional
        Which components of the destination state are constrained (all by default), e.g. all
        but the horizontal position for a periodic walking gait.
    args : tuple of str
        Input kinds of ``reset`` from ``x`` (the source end state), ``p``, ``c``.
    """

    src: int
    dst: int
    reset: ca.Function | None = None
    indices: Sequence[int] | None = None
    args: tuple[str, ...] = ("x", "p")

    def __post_init__(self) -> None:
        for a in self.args:
            if a not in ("x", "p", "c"):
                raise InputError(f"reset map argument {a!r} not allowed: use x, p, c")


@dataclass
class Endpoints:
    """Symbols available to endpoint expressions (objective, boundary constraints).

    Attributes
    ----------
    x0, xT : list of casadi symbols
        First and last state of each phase.
    T : list of casadi expressions
        Duration of each phase, s.
    integrals : list of dict of str to casadi expression
        Each phase's named integrals.
    p : casadi symbol
        Global optimized parameters.
    c : casadi symbol
        Constants (NLP parameters).
    """

    x0: list[Any]
    xT: list[Any]  # noqa: N815
    T: list[Any]
    integrals: list[dict[str, Any]]
    p: Any
    c: Any

    def const(self, name: str) -> Any:
        """Constant by name (set by the solver to the problem's constant names)."""
        return self.c[self._cnames.index(name)]

    def param(self, name: str) -> Any:
        """Optimized parameter by name."""
        return self.p[self._pnames.index(name)]

    _cnames: tuple[str, ...] = ()
    _pnames: tuple[str, ...] = ()


@dataclass(frozen=True)
class BoundaryConstraint:
    """``lb <= expr(endpoints) <= ub`` built once from endpoint symbols.

    Parameters
    ----------
    expr : callable
        ``expr(ep: Endpoints) -> casadi expression`` (vector of size m).
    lb, ub : float or array_like
        Bounds (broadcast to m); equal bounds make an equality.
    name : str
        Label used in violation reports.
    """

    expr: Callable[[Endpoints], Any]
    lb: Any = 0.0
    ub: Any = 0.0
    name: str = "boundary"


@dataclass
class Problem:
    """A multi-phase optimal-control problem.

    Parameters
    ----------
    phases : sequence of Phase
        Phases in time order.
    param_names : sequence of str
        Names of the global optimized parameters ``p``.
    p_lb, p_ub, p_guess : array_like, optional
        Bounds and initial guess of ``p`` (caller's units).
    constants : mapping of str to float
        Names and default values of the NLP parameters ``c``.
    links : sequence of Link
        Phase linking and periodicity constraints.
    boundary : sequence of BoundaryConstraint
        General endpoint constraints.
    objective : callable, optional
        ``objective(ep: Endpoints) -> scalar``; default: the sum of all phases' integrals.
    name : str
        Label for reports.
    """

    phases: Sequence[Phase]
    param_names: Sequence[str] = ()
    p_lb: Any = None
    p_ub: Any = None
    p_guess: Any = None
    constants: Mapping[str, float] = field(default_factory=dict)
    links: Sequence[Link] = ()
    boundary: Sequence[BoundaryConstraint] = ()
    objective: Callable[[Endpoints], Any] | None = None
    name: str = "problem"

    def __post_init__(self) -> None:
        self.phases = tuple(self.phases)
        if not self.phases:
            raise InputError("a problem needs at least one phase")
        self.param_names = tuple(self.param_names)
        n_p = len(self.param_names)
        self.p_lb = _vec(self.p_lb, n_p, -np.inf, "p_lb")
        self.p_ub = _vec(self.p_ub, n_p, np.inf, "p_ub")
        if self.p_guess is None:
            lo = np.where(np.isfinite(self.p_lb), self.p_lb, np.nan)
            hi = np.where(np.isfinite(self.p_ub), self.p_ub, np.nan)
            mid = np.where(np.isnan(lo), np.where(np.isnan(hi), 0.0, hi), np.where(
                np.isnan(hi), lo, 0.5 * (lo + hi)))
            self.p_guess = mid
        self.p_guess = _vec(self.p_guess, n_p, 0.0, "p_guess")
        self.constants = {str(k): float(v) for k, v in dict(self.constants).items()}
        self.links = tuple(self.links)
        self.boundary = tuple(self.boundary)
        for ph in self.phases:
            unknown = sorted(set(ph.u_limits.values()) - set(self.constants))
            if unknown:
                allowed = ", ".join(self.constants) or "none"
                raise InputError(f"phase {ph.name!r}: u_limits constant {unknown[0]!r} "
                                 f"unknown; allowed: {allowed}")
        n_ph = len(self.phases)
        for link in self.links:
            if not (0 <= link.src < n_ph and 0 <= link.dst < n_ph):
                raise InputError(
                    f"link {link.src}->{link.dst} names a phase outside 0..{n_ph - 1}"
                )

    @property
    def n_params(self) -> int:
        """Number of optimized global parameters."""
        return len(self.param_names)

    @property
    def constant_names(self) -> tuple[str, ...]:
        """Names of the NLP parameters, in vector order."""
        return tuple(self.constants)

    def constant_vector(self, values: Mapping[str, float] | Sequence[float] | None = None
                        ) -> np.ndarray:
        """Constant values as a vector, defaults overridden by ``values``.

        Parameters
        ----------
        values : mapping or sequence of float, optional
            By name (unknown names raise) or a full vector in :attr:`constant_names` order.

        Returns
        -------
        numpy.ndarray
            Vector of the NLP parameter values.
        """
        names = self.constant_names
        vec = np.array([self.constants[n] for n in names], dtype=float)
        if values is None:
            return vec
        if isinstance(values, Mapping):
            for k, v in values.items():
                if k not in self.constants:
                    allowed = ", ".join(names) or "none"
                    raise InputError(f"unknown constant {k!r}: allowed {allowed}")
                vec[names.index(k)] = float(v)
            return vec
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.size != vec.size:
            raise InputError(f"constant vector has {arr.size} entries, expected {vec.size}")
        return arr
