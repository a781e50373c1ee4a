"""``RK45C``: SciPy's RK45 step-size control around a one-call Dormand–Prince step.

:class:`RK45C` is a drop-in for ``scipy.integrate.RK45`` inside the hybrid engine
(:mod:`bipedcli.simulate.hybrid`, ``SimOptions(method="RK45C")``): same tableau, same
initial-step selection, same accept/reject rule and step-size factors (SAFETY 0.9, factors in
[0.2, 10], no growth right after a rejection), same ``status``/``t``/``y``/``t_old``/
``nfev`` attributes. What differs is who computes a step attempt: a *stepper*
``step(t, x, f, h) -> (x_new, K, Q, err)`` that returns the new state, the 7 stages, the
dense-output matrix and the scaled error norm together. With a compiled stepper
(:func:`bipedcli.simulate.dopri.dopri_step_function`) one attempt is one C call instead of
six right-hand-side calls plus SciPy's NumPy bookkeeping; :func:`numpy_stepper` is the
fallback built on any right-hand side (SciPy's own arithmetic).

Results agree with ``RK45`` to round-off (``tests/test_rk45c.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.simulate.dense import RkDense
from bipedcli.simulate.dopri import N_STAGES, tableau

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / 5.0  # error estimator of order 4
TOO_SMALL_STEP = "Required step size is less than spacing between numbers."

Vector = NDArray[np.float64]
#: ``step(t, x, f, h) -> (x_new, K (7, n), Q (4, n) = (K^T P)^T, error_norm)``; the arrays
#: may be the stepper's own buffers, overwritten by the next call.
Stepper = Callable[[float, Vector, Vector, float], tuple[Vector, Vector, Vector, float]]


def _rms(v: Vector) -> float:
    return float(np.linalg.norm(v)) / v.size**0.5


def numpy_stepper(fun: Callable[[float, Vector], Vector], rtol: float, atol: float) -> Stepper:
    """A :data:`Stepper` on a Python right-hand side, with SciPy's ``rk_step`` arithmetic.

    Parameters
    ----------
    fun : callable
        ``fun(t, x) -> xdot`` (t [s]).
    rtol, atol : float
        Tolerances of the error norm.

    Returns
    -------
    callable
        The stepper (6 calls of ``fun`` per attempt).
    """

    tb = tableau()

    def step(t: float, y: Vector, f: Vector, h: float) -> tuple[Vector, Vector, Vector, float]:
        K = np.empty((N_STAGES + 1, y.size))
        K[0] = f
        for s in range(1, N_STAGES):
            dy = np.dot(K[:s].T, tb.A[s, :s]) * h
            K[s] = fun(t + tb.C[s] * h, y + dy)
        y_new = y + h * np.dot(K[:-1].T, tb.B)
        K[-1] = fun(t + h, y_new)
        scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
        err = _rms(np.dot(K.T, tb.E) * h / scale)
        return y_new, K, K.T.dot(tb.P).T, err

    return step


def select_initial_step(
    fun: Callable[[float, Vector], Vector],
    t0: float,
    y0: Vector,
    t_bound: float,
    max_step: float,
    f0: Vector,
    rtol: float,
    atol: float,
) -> float:
    """SciPy's empirical first step (Hairer, Nørsett & Wanner, Sec. II.4), order 4 [s]."""
    interval = abs(t_bound - t0)
    if y0.size == 0:
        return math.inf
    if interval == 0.0:
        return 0.0
    scale = atol + np.abs(y0) * rtol
    d0 = _rms(y0 / scale)
    d1 = _rms(f0 / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = fun(t0 + h0, y0 + h0 * f0)
    d2 = _rms((f1 - f0) / scale) / h0
    tiny = d1 <= 1e-15 and d2 <= 1e-15
    h1 = max(1e-6, h0 * 1e-3) if tiny else (0.01 / max(d1, d2)) ** (1 / 5)
    return min(100 * h0, h1, interval, max_step)


class RK45C:
    """Explicit Dormand–Prince 5(4) with SciPy ``RK45``'s step control, one stepper call per
    attempt (forward in time only).

    Parameters
    ----------
    fun : callable
        ``fun(t, x) -> xdot``; called once at the start (first-same-as-last stage) and once
        more when the first step is selected automatically.
    t0 : float
        Initial time [s].
    y0 : array_like
        Initial state.
    t_bound : float
        End of the integration [s] (> t0).
    stepper : callable
        A :data:`Stepper` (``None``: :func:`numpy_stepper` on ``fun``).
    rtol, atol : float
        Tolerances (scalars; the stepper must use the same).
    max_step : float
        Largest step [s].
    first_step : float, optional
        First step [s]; None selects it as SciPy does.
    """

    def __init__(
        self,
        fun: Callable[[float, Vector], Vector],
        t0: float,
        y0: Any,
        t_bound: float,
        *,
        stepper: Stepper | None = None,
        rtol: float = 1e-3,
        atol: float = 1e-6,
        max_step: float = math.inf,
        first_step: float | None = None,
    ) -> None:
        self.t = float(t0)
        self.y = np.array(y0, dtype=float)
        self.n = self.y.size
        self.t_bound = float(t_bound)
        if not self.t_bound > self.t:
            raise ValueError("RK45C integrates forward only: t_bound must exceed t0")
        self.rtol, self.atol = float(rtol), float(atol)
        self.max_step = float(max_step)
        self._stepper = stepper if stepper is not None else numpy_stepper(fun, rtol, atol)
        self.status = "running"
        self.t_old: float | None = None
        self.y_old: Vector | None = None
        self.nfev = 1
        self.njev = 0
        self.nlu = 0
        self.f = np.array(fun(self.t, self.y), dtype=float)
        if first_step is None:
            self.nfev += 1
            self.h_abs = select_initial_step(
                fun, self.t, self.y, self.t_bound, self.max_step, self.f, self.rtol, self.atol
            )
        else:
            if not 0 < first_step <= self.t_bound - self.t:
                raise ValueError("first_step must be in (0, t_bound - t0]")
            self.h_abs = float(first_step)
        self._Qt: Vector | None = None
        self._h = 0.0

    def step(self) -> str | None:
        """Advance one accepted step (as ``OdeSolver.step``).

        Returns
        -------
        str or None
            A message when the step failed (``status == "failed"``).
        """
        if self.status != "running":
            raise RuntimeError("attempt to step on a failed or finished solver")
        t = self.t
        if self.n == 0 or t == self.t_bound:
            self.t_old, self.t, self.status = t, self.t_bound, "finished"
            return None
        y, t_bound, stepper = self.y, self.t_bound, self._stepper
        min_step = 10 * abs(math.nextafter(t, math.inf) - t)
        h_abs = self.h_abs
        if h_abs > self.max_step:
            h_abs = self.max_step
        elif h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                self.status = "failed"
                return TOO_SMALL_STEP
            t_new = t + h_abs
            if t_new - t_bound > 0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            y_new, K, Qt, err = stepper(t, y, self.f, h)
            self.nfev += N_STAGES
            if err < 1:
                factor = MAX_FACTOR if err == 0 else min(MAX_FACTOR, SAFETY * err**_ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(MIN_FACTOR, SAFETY * err**_ERROR_EXPONENT)
            rejected = True
        self.y_old = y
        self.t_old = t
        self.t = t_new
        self.y = y_new.copy()
        self.f = K[-1].copy()
        self.h_abs = h_abs
        self._Qt, self._h = Qt, h
        if self.t - t_bound >= 0:
            self.status = "finished"
        return None

    def dense_output(self) -> RkDense:
        """Interpolant of the last step (the stepper's buffer is copied: valid after the next
        :meth:`step` too)."""
        if self._Qt is None or self.t_old is None or self.y_old is None:
            raise RuntimeError("dense output needs at least one step")
        return RkDense(self.t_old, self._h, self.y_old, self._Qt.T.copy())
