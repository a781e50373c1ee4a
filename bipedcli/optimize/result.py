"""The result of one solve: status, statistics, trajectories and the collocation polynomials."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bipedcli.errors import InputError
from bipedcli.optimize.collocation import lagrange_basis


@dataclass
class PhaseResult:
    """Trajectory of one phase (absolute times: phase k starts at the sum of earlier durations).

    Attributes
    ----------
    name : str
        Phase label.
    t0 : float
        Start time of the phase, s.
    T : float
        Duration, s.
    n_intervals : int
        Number of finite elements N.
    t : numpy.ndarray, shape (N (d + 1) + 1,)
        Times of all points, element by element ``tau_0..tau_d``, then the phase end, s.
    x : numpy.ndarray, shape (len(t), nx)
        States at those points.
    u : numpy.ndarray, shape (N, nu)
        Element inputs (piecewise constant on ``[t_grid[k], t_grid[k + 1])``).
    t_grid : numpy.ndarray, shape (N + 1,)
        Element boundaries, s.
    t_z : numpy.ndarray, shape (N d,)
        Times of the collocation points, s.
    z : numpy.ndarray, shape (N d, nz)
        Algebraic variables at the collocation points.
    x_coeff : numpy.ndarray, shape (N, d + 1, nx)
        Node values of the state polynomial on each element (Lagrange coefficients on
        ``tau``); with :attr:`tau` they define ``x(t)`` everywhere.
    tau : numpy.ndarray, shape (d + 1,)
        Normalised node times of an element (dimensionless).
    integrals : dict of str to float
        The phase's named integrals at the solution.
    """

    name: str
    t0: float
    T: float
    n_intervals: int
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    t_grid: np.ndarray
    t_z: np.ndarray
    z: np.ndarray
    x_coeff: np.ndarray
    tau: np.ndarray
    integrals: dict[str, float] = field(default_factory=dict)

    @property
    def x0(self) -> np.ndarray:
        """First state of the phase."""
        return self.x[0]

    @property
    def xT(self) -> np.ndarray:
        """Last state of the phase."""
        return self.x[-1]

    def element_of(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Element index and normalised time inside it for absolute times ``t`` (s)."""
        h = self.T / self.n_intervals
        rel = (np.asarray(t, dtype=float).reshape(-1) - self.t0) / h
        e = np.clip(np.floor(rel).astype(int), 0, self.n_intervals - 1)
        return e, rel - e

    def evaluate(self, t: float | np.ndarray) -> np.ndarray:
        """State from the collocation polynomial at absolute times ``t`` (s).

        Parameters
        ----------
        t : float or array_like
            Times, s; values outside the phase are extrapolated from the first/last element.

        Returns
        -------
        numpy.ndarray, shape (nx,) for a scalar ``t`` else (len(t), nx)
        """
        scalar = np.ndim(t) == 0
        e, s = self.element_of(t)
        out = np.empty((e.size, self.x_coeff.shape[2]))
        for i in range(e.size):
            out[i] = lagrange_basis(self.tau, np.array([s[i]]))[0] @ self.x_coeff[e[i]]
        return out[0] if scalar else out

    def input_at(self, t: float | np.ndarray) -> np.ndarray:
        """Piecewise-constant input at absolute times ``t`` (s); shape as :meth:`evaluate`."""
        scalar = np.ndim(t) == 0
        e, _ = self.element_of(t)
        out = self.u[e]
        return out[0] if scalar else out


@dataclass
class Result:
    """Everything one IPOPT solve produced.

    Attributes
    ----------
    status : str
        IPOPT ``return_status`` (e.g. ``"Solve_Succeeded"``).
    success : bool
        IPOPT's success flag (optimal or solved to acceptable level).
    iterations : int
        IPOPT iterations.
    objective : float
        Objective value (caller's units).
    max_violation : float
        Largest violation of any constraint or variable bound, computed from ``g``, ``w`` and
        their bounds (caller's units, mixed).
    violations : dict of str to float
        Largest violation per constraint group (``"phase0/dynamics"``, ``"link0"``, ...).
    t_build : float
        Wall time to build the NLP and the solver object, s (0 when the solver was reused).
    t_solve : float
        Wall time of this IPOPT call, s.
    phases : list of PhaseResult
        Per-phase trajectories.
    p : numpy.ndarray
        Optimized global parameters.
    param_names : tuple of str
        Their names.
    constants : dict of str to float
        The NLP parameter values of this solve.
    scheme : str
        Collocation scheme.
    degree : int
        Collocation degree.
    w, lam_x, lam_g : numpy.ndarray
        Primal solution and multipliers (for warm starts of the same structure).
    stats : dict
        Selected IPOPT statistics.
    history : list of dict
        The solves that led to this one, in order, when it is the outcome of a sequence (the
        min-torque bisection's trials: ``torque_limit`` [Nm], ``success``, ``iterations``,
        ``t_solve_s``); empty for a single solve.
    """

    status: str
    success: bool
    iterations: int
    objective: float
    max_violation: float
    violations: dict[str, float]
    t_build: float
    t_solve: float
    phases: list[PhaseResult]
    p: np.ndarray
    param_names: tuple[str, ...]
    constants: dict[str, float]
    scheme: str
    degree: int
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)

    @property
    def params(self) -> dict[str, float]:
        """Optimized parameters by name."""
        return {n: float(v) for n, v in zip(self.param_names, self.p, strict=True)}

    @property
    def durations(self) -> list[float]:
        """Phase durations, s."""
        return [ph.T for ph in self.phases]

    @property
    def wall_time(self) -> float:
        """Construction plus solve wall time, s."""
        return self.t_build + self.t_solve

    def evaluate(self, phase: int, t: float | np.ndarray) -> np.ndarray:
        """State of phase ``phase`` at absolute times ``t`` (s) from the collocation polynomial.

        Parameters
        ----------
        phase : int
            Phase index.
        t : float or array_like
            Absolute times, s.

        Returns
        -------
        numpy.ndarray
            ``(nx,)`` for scalar ``t``, else ``(len(t), nx)``.
        """
        if not 0 <= phase < len(self.phases):
            raise InputError(f"phase {phase} out of range 0..{len(self.phases) - 1}")
        return self.phases[phase].evaluate(t)

    def summary(self) -> dict[str, Any]:
        """Scalars for a status line or ``--json`` output."""
        return {
            "status": self.status,
            "success": self.success,
            "iterations": self.iterations,
            "objective": self.objective,
            "max_violation": self.max_violation,
            "t_build_s": self.t_build,
            "t_solve_s": self.t_solve,
            "durations_s": self.durations,
            "params": self.params,
            "constants": dict(self.constants),
        }

    def to_arrays(self, units: Mapping[str, str | Sequence[str]] | None = None
                  ) -> dict[str, tuple[np.ndarray, str | list[str]]]:
        """Arrays for storage, named like ``phases/0/x``, each with a unit.

        Parameters
        ----------
        units : mapping, optional
            Units by array name; a key may be a full name (``"phases/1/x"``) or a leaf
            (``"x"``, ``"u"``, ``"z"``, ``"p"``) applied to all phases. A value is one unit
            string or a list with one unit per column. Times are always in s.

        Returns
        -------
        dict of str to (numpy.ndarray, unit)
            ``phases/k/{t, x, u, t_grid, t_z, z, x_coeff, T, t0}``,
            ``phases/k/integrals/{name}``, ``tau``, ``p``, ``w``, ``lam_x``, ``lam_g``.
        """
        units = dict(units or {})
        fixed = {"t": "s", "t_grid": "s", "t_z": "s", "T": "s", "t0": "s", "tau": "1"}

        def unit(name: str, leaf: str) -> str | list[str]:
            if name in units:
                return _unit_value(units[name])
            if leaf in fixed:
                return fixed[leaf]
            if leaf == "x_coeff":
                return _unit_value(units.get(name.replace("x_coeff", "x"), units.get("x", "")))
            return _unit_value(units.get(leaf, ""))

        out: dict[str, tuple[np.ndarray, str | list[str]]] = {}
        for k, ph in enumerate(self.phases):
            for leaf in ("t", "x", "u", "t_grid", "t_z", "z", "x_coeff"):
                name = f"phases/{k}/{leaf}"
                out[name] = (np.asarray(getattr(ph, leaf)), unit(name, leaf))
            out[f"phases/{k}/T"] = (np.asarray(ph.T), "s")
            for nm, v in ph.integrals.items():
                key = f"phases/{k}/integrals/{nm}"
                out[key] = (np.asarray(v), _unit_value(units.get(key, units.get(nm, ""))))
            out[f"phases/{k}/t0"] = (np.asarray(ph.t0), "s")
        out["tau"] = (np.asarray(self.phases[0].tau), "1")
        out["p"] = (np.asarray(self.p), unit("p", "p"))
        for leaf in ("w", "lam_x", "lam_g"):
            out[leaf] = (np.asarray(getattr(self, leaf)), "")
        return out


def _unit_value(v: str | Sequence[str]) -> str | list[str]:
    return v if isinstance(v, str) else [str(x) for x in v]
