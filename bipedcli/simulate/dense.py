"""Cheap dense output and event root finding on SciPy's ODE solvers (for the hybrid engine).

The fast paths evaluate the same interpolating polynomials as SciPy's ``RkDenseOutput`` and
``LsodaDenseOutput`` without their wrappers (a few microseconds instead of tens per call);
``tests/test_hybrid_engine.py`` checks the engine against ``solve_ivp`` to 1e-12.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # SciPy is imported on use (reading a cached run back needs none of it)
    from scipy.integrate import OdeSolver

_EPS = np.finfo(float).eps


class RkDense:
    """Dense output of an explicit RK45/RK23 step, evaluated without SciPy's wrappers.

    Same polynomial as ``scipy.integrate._ivp.rk.RkDenseOutput`` (y_old + h Q p(x)), a few
    times cheaper to build and call for the one or two points per step the engine needs.
    """

    __slots__ = ("Q", "h", "n", "t_old", "y_old")

    def __init__(self, t_old: float, h: float, y_old: NDArray[np.float64],
                 Q: NDArray[np.float64]) -> None:
        self.t_old, self.h, self.y_old, self.Q = t_old, h, y_old, Q
        self.n = Q.shape[1]

    @classmethod
    def from_solver(cls, solver: OdeSolver) -> RkDense:
        """The last step of a SciPy RK45/RK23 solver (``Q = K^T P``)."""
        return cls(solver.t_old, solver.t - solver.t_old, solver.y_old,  # type: ignore[attr-defined]
                   solver.K.T.dot(solver.P))  # type: ignore[attr-defined]

    def __call__(self, t: float | NDArray[np.float64]) -> NDArray[np.float64]:
        # bit for bit the arithmetic of SciPy's RkDenseOutput (same products, same order):
        # event times on a graze depend on the last digit
        if type(t) is float or np.ndim(t) == 0:  # the root finder's scalar calls: hot path
            x = (t - self.t_old) / self.h
            if self.n == 4:  # RK45: p = (x, x^2, x^3, x^4), each the previous times x
                x2 = x * x
                x3 = x2 * x
                return self.y_old + self.h * self.Q.dot(np.array((x, x2, x3, x3 * x)))
            p = [x]
            for _ in range(self.n - 1):
                p.append(p[-1] * x)
            return self.y_old + self.h * self.Q.dot(p)
        x = (t - self.t_old) / self.h
        p2 = np.cumprod(np.broadcast_to(x, (self.n, x.size)), axis=0)
        return self.y_old[:, None] + self.h * self.Q.dot(p2)


class _NordsieckDense:
    """LSODA's dense output (Nordsieck history ``yh``) evaluated without SciPy's wrappers."""

    __slots__ = ("h", "order", "t", "yh")

    def __init__(self, t: float, h: float, yh: NDArray[np.float64]) -> None:
        self.t, self.h, self.yh = t, h, yh
        self.order = yh.shape[1]

    def __call__(self, t: float | NDArray[np.float64]) -> NDArray[np.float64]:
        x = (t - self.t) / self.h
        if np.ndim(t) == 0:
            p = [1.0]
            for _ in range(self.order - 1):
                p.append(p[-1] * x)
            return self.yh.dot(p)
        p2 = np.ones((self.order, x.size))
        p2[1:] = x
        return self.yh.dot(np.cumprod(p2, axis=0))


def _lsoda_dense(solver: OdeSolver) -> _NordsieckDense:
    """The Nordsieck array of LSODA's last step, as ``LSODA._dense_output_impl`` builds it."""
    integ = solver._lsoda_solver._integrator  # type: ignore[attr-defined]
    iwork, rwork = integ.iwork, integ.rwork
    order, h, n = int(iwork[13]), float(rwork[11]), solver.n
    yh = np.reshape(rwork[20 : 20 + (order + 1) * n], (n, order + 1), order="F").copy()
    if iwork[14] < order:
        yh[:, -1] *= (h / rwork[10]) ** order
    return _NordsieckDense(solver.t, h, yh)


@functools.cache
def _scipy_solvers() -> tuple[type, type, type]:
    """SciPy's RK45, RK23 and LSODA classes (imported on first use)."""
    from scipy.integrate import LSODA, RK23, RK45

    return RK45, RK23, LSODA


def dense_output(solver: OdeSolver) -> Callable[[Any], NDArray[np.float64]]:
    """Dense output of the last step (fast paths for RK45/RK23 and LSODA).

    The fast paths evaluate the same interpolating polynomials as SciPy (checked against
    ``solve_ivp`` in the tests); any other solver, or a SciPy whose internals moved, uses
    ``solver.dense_output()`` (for ``RK45C`` that is already the cheap one: its stepper
    returns the dense-output matrix with the step).
    """
    RK45, RK23, LSODA = _scipy_solvers()
    kind = type(solver)
    if kind is RK45 or kind is RK23:
        return RkDense.from_solver(solver)
    if kind is LSODA:
        try:
            return _lsoda_dense(solver)
        except (AttributeError, IndexError, TypeError):
            pass
    return solver.dense_output()


def root(
    gvec: Callable[[float, NDArray[np.float64]], NDArray[np.float64]],
    sol: Callable[[float], NDArray[np.float64]],
    i: int,
    a: float,
    b: float,
) -> float:
    """Time in [a, b] where guard ``i`` crosses zero on the dense output (as ``solve_ivp``)."""
    from scipy.optimize import brentq

    return float(brentq(lambda s: gvec(s, sol(s))[i], a, b, xtol=4 * _EPS, rtol=4 * _EPS))


def root_scalar(
    g: Callable[[float, NDArray[np.float64]], float],
    sol: Callable[[float], NDArray[np.float64]],
    a: float,
    b: float,
) -> float:
    """Time in [a, b] where a scalar guard ``g(t, x)`` crosses zero on the dense output."""
    from scipy.optimize import brentq

    return float(brentq(lambda s: g(s, sol(s)), a, b, xtol=4 * _EPS, rtol=4 * _EPS))
