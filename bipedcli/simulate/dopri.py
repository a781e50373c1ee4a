"""One Dormand–Prince 5(4) step as one CasADi function (compiled to C by the caller).

:func:`dopri_step_function` turns a right-hand side ``rhs(t, x, P) -> xdot`` (a
:class:`casadi.Function`, ``P`` any parameter vector) into

``step(t, x, f, h, P, tol) -> (x_new, K, Q, err)``

with the Butcher tableau, error estimator and dense-output matrix of SciPy's ``RK45``:

* ``t`` [s], ``x`` the state, ``f = rhs(t, x, P)`` (first-same-as-last: the previous step's
  last stage), ``h`` the step [s], ``tol = (rtol, atol)``;
* ``x_new`` the 5th-order solution at ``t + h``;
* ``K`` the 7 stages, an ``n x 7`` matrix whose column-major nonzeros are SciPy's ``K``
  array of shape ``(7, n)`` in C order (the last column is ``rhs(t + h, x_new, P)``);
* ``Q = K^T P_dense`` (``n x 4``), so the dense output is ``x + h Q [s, s^2, s^3, s^4]``
  with ``s = (t' - t) / h``, as ``scipy.integrate._ivp.rk.RkDenseOutput``;
* ``err`` SciPy's scaled RMS error norm ``||h K^T E / (atol + max(|x|, |x_new|) rtol)||``.

The step-size control that uses it lives in :mod:`bipedcli.simulate.rk45c`. The arithmetic
is SciPy's, the order of the floating-point operations is the C compiler's: results agree
with ``RK45`` to round-off, not bit for bit.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import casadi as ca
import numpy as np

N_STAGES = 6  # plus the first-same-as-last stage: K has 7 rows


class Tableau(NamedTuple):
    """SciPy RK45 (Dormand–Prince 5(4)) coefficients: nodes ``C``, stage matrix ``A``,
    weights ``B``, error weights ``E`` and dense-output matrix ``P``."""

    C: np.ndarray
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    P: np.ndarray


@functools.cache
def tableau() -> Tableau:
    """The coefficients, taken from SciPy's ``RK45`` so both can never disagree (SciPy is
    imported here, on first use: reading a cached run back needs no integrator)."""
    from scipy.integrate import RK45

    tb = Tableau(*(np.asarray(getattr(RK45, k), dtype=float) for k in "CABEP"))
    assert tb.C.size == N_STAGES
    return tb


def _combo(weights: np.ndarray, ks: list[ca.MX]) -> ca.MX:
    """``sum_j weights[j] ks[j]`` skipping zero weights."""
    terms = [float(w) * k for w, k in zip(weights, ks, strict=False) if w != 0.0]
    out = terms[0]
    for term in terms[1:]:
        out = out + term
    return out


def dopri_step_function(rhs: ca.Function, name: str | None = None) -> ca.Function:
    """The Dormand–Prince 5(4) step of ``rhs`` (see the module docstring).

    Parameters
    ----------
    rhs : casadi.Function
        ``rhs(t, x, P) -> xdot``: three dense column inputs (t scalar [s]), one output of the
        size of ``x``.
    name : str, optional
        Name of the new function (its C entry point); default ``rhs.name() + "_dp5"``.

    Returns
    -------
    casadi.Function
        ``step(t, x, f, h, P, tol) -> (x_new, K, Q, err)``; ``rhs`` is called as a
        sub-function (generated once in C), 6 times per step.

    Raises
    ------
    ValueError
        If ``rhs`` does not have the ``(t, x, P) -> xdot`` shape.
    """
    if rhs.n_in() != 3 or rhs.n_out() != 1 or rhs.size1_in(0) * rhs.size2_in(0) != 1:
        raise ValueError(f"rhs {rhs.name()!r} must be (t, x, P) -> xdot with a scalar t")
    n = rhs.size1_in(1)
    if rhs.size_in(1) != (n, 1) or rhs.size_out(0) != (n, 1):
        raise ValueError(f"rhs {rhs.name()!r}: x and xdot must be column vectors of one size")
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", n)
    f = ca.MX.sym("f", n)
    h = ca.MX.sym("h")
    P = ca.MX.sym("P", rhs.size_in(2))
    tol = ca.MX.sym("tol", 2)
    tb = tableau()
    ks = [f]
    for s in range(1, N_STAGES):
        dy = _combo(tb.A[s, :s], ks) * h
        ks.append(rhs(t + float(tb.C[s]) * h, x + dy, P))
    x_new = x + h * _combo(tb.B, ks)
    ks.append(rhs(t + h, x_new, P))
    K = ca.horzcat(*ks)
    Q = ca.mtimes(K, ca.DM(tb.P))
    err = _combo(tb.E, ks) * h
    scale = tol[1] + ca.fmax(ca.fabs(x), ca.fabs(x_new)) * tol[0]
    err_norm = ca.sqrt(ca.sumsqr(err / scale) / n)
    return ca.Function(
        name or f"{rhs.name()}_dp5",
        [t, x, f, h, P, tol],
        [x_new, K, Q, err_norm],
        ["t", "x", "f", "h", "P", "tol"],
        ["x_new", "K", "Q", "err"],
    )
