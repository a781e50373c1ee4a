"""Generated-code pieces shared by the sampled robot-on-template loops (issue 18).

A control period of :class:`bipedcli.simulate.sampled.SampledLoop` - the control instant,
the values its record needs, the ``substeps`` Runge-Kutta steps (:func:`rk4_substeps`) and
the guard and foot-force values after each - becomes one compiled call
(:mod:`bipedcli.simulate.vslipsl_fns`, :mod:`bipedcli.simulate.vsba_fns`). The loops replay the
Python decisions on the returned values and fall back to their Python code for the rest of a
period whenever something happens in it (an event, a fall, a solver the unrolled iterations
could not follow).

Inputs of every fused tick function: ``x`` (10), ``t0``, ``t_end`` (s), ``warm`` (the
solvers' warm starts), ``Pbase`` (the loop's parameter vector), ``blend`` (:data:`N_BLEND`:
``[on, t_switch, T, e_q (5), e_v (5)]``), ``w_mid`` (``2 substeps``: push force at each
step's midpoint, N), ``w_b`` (``2 (substeps + 1)``: at the step boundaries, N) and ``gait``
(:class:`bipedcli.control.encdec_fns.GaitSymbols`: the gait's numbers).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.simulate.pushes import Push, total_force

#: Length of the blend input ``[on, t_switch, T, e_q (5), e_v (5)]``.
N_BLEND = 13
_NO_BLEND = np.zeros(N_BLEND)


class _NoPush(dict):
    """Zero push inputs by number of steps (read only)."""

    def __missing__(self, nsub: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        self[nsub] = (np.zeros(2 * nsub), np.zeros(2 * (nsub + 1)))
        return self[nsub]


_NO_PUSH = _NoPush()


def quintic_fade(tau: ca.SX, blend: ca.SX) -> tuple[ca.SX, tuple[ca.SX, ...]]:
    """:func:`bipedcli.simulate.sampled.quintic_fade` of ``tau = t - t_switch`` [s].

    Returns
    -------
    active : casadi.SX
        1 where the Python function returns a tuple (blend on, ``T > 0``, ``0 <= tau/T < 1``).
    values : tuple of casadi.SX
        ``(h, h', h'', g, g', g'')`` (meaningless where not active).
    """
    T = blend[2]
    sg = tau / T
    active = ca.logic_and(ca.logic_and(blend[0] > 0.5, T > 0),
                          ca.logic_and(sg >= 0.0, sg < 1.0))
    s2, s3 = sg * sg, sg * sg * sg
    h = 1 - 10 * s3 + 15 * s3 * sg - 6 * s3 * s2
    h1 = (-30 * s2 + 60 * s3 - 30 * s2 * s2) / T
    h2 = (-60 * sg + 180 * s2 - 120 * s3) / T**2
    g = T * (sg - 6 * s3 + 8 * s3 * sg - 3 * s3 * s2)
    g1 = 1 - 18 * s2 + 32 * s3 - 15 * s2 * s2
    g2 = (-36 * sg + 96 * s2 - 60 * s3) / T
    return active, (h, h1, h2, g, g1, g2)


def rk4_substeps(rhs: Callable[[Any, Any], Any], P_of: Callable[[Any, Any], Any],
                 x: Any, t0: Any, t_end: Any, h: float, nsub: int, w_mid: Any,
                 at_start: Callable[[int, Any, Any], Any]) -> tuple[list[Any], list[Any]]:
    """``SampledLoop._rk4`` for the steps of one control period, as the loops take them.

    Parameters
    ----------
    rhs : callable
        ``rhs(x, P) -> xdot``.
    P_of : callable
        ``P_of(t, w) -> P`` (the loop's ``_set_P``).
    x, t0, t_end : casadi.MX
        State at ``t0`` and the period's end, s.
    h : float
        Nominal step, s.
    nsub : int
        Steps.
    w_mid : casadi.MX
        Push force at each step's midpoint (``2 nsub``), N.
    at_start : callable
        ``at_start(i, x_i, t_i) -> xdot``: the right-hand side at the start of step ``i``
        as the loop evaluates it for its guards anyway (the aux functions' first output),
        used as the first stage; valid when the push force at the step's start equals the
        one at its midpoint (the caller checks).

    Returns
    -------
    xs, ts : list
        State and time after each step (the loops' ``step = min(h, t_end - t)``).
    """
    xs, ts = [], []
    t = t0
    for i in range(nsub):
        step = ca.fmin(h, t_end - t)
        w = w_mid[2 * i:2 * i + 2]

        def F(tt: Any, xx: Any, w: Any = w) -> Any:
            return rhs(xx, P_of(tt, w))

        k1 = at_start(i, x, t)
        k2 = F(t + 0.5 * step, x + 0.5 * step * k1)
        k3 = F(t + 0.5 * step, x + 0.5 * step * k2)
        k4 = F(t + step, x + step * k3)
        x = x + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = t + step
        xs.append(x)
        ts.append(t)
    return xs, ts


def blend_input(blend: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None,
                T: float) -> NDArray[np.float64]:
    """The ``blend`` input from a loop's ``_blend`` (None: off) and its duration ``T`` [s]."""
    if blend is None:
        return _NO_BLEND
    t_s, e_q, e_v = blend
    return np.concatenate([[1.0, t_s, T], e_q, e_v])


def push_inputs(pushes: tuple[Push, ...], t0: float, t_end: float, h: float, nsub: int
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``w_mid`` and ``w_b`` of a period (push forces at the loops' step midpoints and
    boundaries, N), for the steps :func:`rk4_substeps` takes from ``t0`` to ``t_end`` [s].

    Returns None where a step's start and midpoint forces differ (a push edge in it): the
    fused period is not valid there (:func:`rk4_substeps`' first stage), the loops run the
    period in Python.
    """
    if not pushes or all(t_end < p.t0 or t0 >= p.t1 for p in pushes):
        return _NO_PUSH[nsub]  # no push window meets [t0, t_end] (windows are [t0, t1))
    w_mid: list[NDArray[np.float64]] = []
    w_b = [total_force(pushes, t0)]
    t = t0
    for _ in range(nsub):
        step = min(h, t_end - t)
        w_mid.append(total_force(pushes, t + 0.5 * step))
        t = t + step
        w_b.append(total_force(pushes, t))
    if any(not np.array_equal(m, b) for m, b in zip(w_mid, w_b, strict=False)):
        return None
    return np.concatenate(w_mid), np.concatenate(w_b)


def fill_inputs(loop: Any, single_stance: bool, x: NDArray[np.float64], t: float,
                t_end: float, pushes: tuple[Push, ...]) -> bool:
    """Write one fused period's inputs into ``loop._fin`` (the robot on VSLIP-SL and vs-ba
    share the layout: state, control instant and period end [s], the encoder's warm starts,
    the reference blend, the push forces per RK4 substep [N]).

    Returns
    -------
    bool
        False when a push edge falls within a substep (the Python code runs the period).
    """
    buf, at, ed, s = loop._fin, loop._fin_at, loop.ed, loop.s
    buf[at[0]] = x
    buf[at[1].start] = t
    buf[at[2].start] = t_end
    if single_stance:
        buf[at[3].start:at[3].start + 4] = ed._qbar_prev
    buf[at[3].start + 4:at[3].stop] = ed._q_prev
    if loop._blend is not loop._blend_in[0]:  # a new blend (set at phase switches)
        loop._blend_in = (loop._blend, blend_input(loop._blend, s.switch_blend))
        buf[at[5]] = loop._blend_in[1]
    if pushes:
        w = push_inputs(pushes, t, t_end, s.dt_control / s.substeps, int(s.substeps))
        if w is None:
            return False
        buf[at[6]], buf[at[7]] = w  # (zeros outside the push windows)
    return True


def fused_key(loop: Any, baked: tuple = ()) -> tuple:
    """What a loop's fused functions depend on: the model, the control period and steps,
    the ``baked`` settings and the sizes of the gait's reference (its numbers and the other
    settings are inputs, so one library serves every gait of those sizes)."""
    ref = loop.ref
    return (type(loop).__name__, repr(loop.model.variant),
            tuple(sorted(loop.model.params.items())), loop.s.dt_control, loop.s.substeps,
            baked, len(ref.p), ref.ss_path.c.shape, ref.ds_path.c.shape, ref.derivatives,
            loop.ed.tol)


def packed(fn: ca.Function) -> tuple[ca.Function, list[slice], list[slice]]:
    """``fn`` with its inputs and outputs each stacked into one vector (one argument to copy
    in and one out per call: the wrapper's per-argument cost is most of a period's Python).

    Returns
    -------
    function : casadi.Function
        ``(in) -> (out)``, named as ``fn``.
    ins, outs : list of slice
        Where each of ``fn``'s inputs and outputs sits in ``in`` and ``out``.
    """
    def layout(sizes: list[int]) -> list[slice]:
        off, out = 0, []
        for n in sizes:
            out.append(slice(off, off + n))
            off += n
        return out

    ins = layout([fn.numel_in(i) for i in range(fn.n_in())])
    outs = layout([fn.numel_out(i) for i in range(fn.n_out())])
    v = ca.MX.sym("in", ins[-1].stop)
    args = [ca.reshape(v[sl], fn.size_in(i)) for i, sl in enumerate(ins)]
    res = fn(*args)
    res = res if isinstance(res, (list, tuple)) else [res]
    return (ca.Function(fn.name(), [v], [ca.vertcat(*[ca.vec(ca.densify(r)) for r in res])]),
            ins, outs)


def symbols(n_warm: int, n_p: int, nsub: int) -> list[ca.MX]:
    """The fused tick function's inputs (module docstring)."""
    return [ca.MX.sym("x", 10), ca.MX.sym("t0"), ca.MX.sym("t_end"), ca.MX.sym("warm", n_warm),
            ca.MX.sym("Pbase", n_p), ca.MX.sym("blend", N_BLEND),
            ca.MX.sym("w_mid", 2 * nsub), ca.MX.sym("w_b", 2 * (nsub + 1))]


__all__ = ["N_BLEND", "blend_input", "fill_inputs", "fused_key", "packed", "push_inputs",
           "quintic_fade", "rk4_substeps", "symbols"]
