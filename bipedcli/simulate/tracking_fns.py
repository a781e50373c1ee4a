"""The task-fl closed loop as one compiled Dormand–Prince step (reference, allocation, dynamics).

:class:`~bipedcli.simulate.tracking.TrackingLoop` evaluates its right-hand side in Python:
the template's reference at ``t`` (:class:`~bipedcli.simulate.tracking.SlipslReference`),
the torque allocation's QP and a compiled dynamics call. Here the same closed loop is one
CasADi expression of ``(t, x, S)``:

* the reference: the reference's tables as linear interpolants on the phase's normalized
  time (``SlipslReference._interp``'s lookup and formula; the normalized grid differs from
  the stored one by round-off), the step cycle (``floor(t / T)``), the swing foot held at
  the foothold after the template's touch-down, relative to the segment's stance foot;
* the torques: eq. 2.31 / 2.41 or the allocations' QPs solved by enumerating their active
  sets of one row (:mod:`bipedcli.control.qp_enum`; outputs ``ss_alloc``/``ds_alloc`` of
  :func:`bipedcli.control.task_fl.build_task_fl`);
* the dynamics of :func:`~bipedcli.control.task_fl.build_task_fl`.

``S = [k, x_st, P (task_fl.N_P), Q (task_fl.N_Q), reference data]``: the segment's template
step ``k`` and stance-foot position ``x_st`` [m], the controller's parameter vector (its
reference slots are ignored: the reference is computed from ``t``), the allocation settings
and the reference (:func:`reference_data`: its durations, step length, touch-down foot and
tables), so one compiled library serves every gait. Where an allocation needs two or more
active rows (or a relaxed level) the right-hand side is not a number (NaN), so are the step's
error norm and the guards, and the loop redoes that step (or guard evaluation) in Python
(``TrackingLoop._stepper`` in :mod:`bipedcli.simulate.tracking`).

:func:`step_functions` wraps it in :func:`bipedcli.simulate.dopri.dopri_step_function`: one C
call per Dormand–Prince attempt for ``RK45C`` (SciPy's RK45 step control,
:mod:`bipedcli.simulate.rk45c`); results agree with RK45 on the Python right-hand side to
round-off.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.control import task_fl

#: Entries of ``S`` before ``P``: template step k, stance-foot x [m].
N_SEG = 2
#: Scalars of the reference data (after ``P`` and ``Q`` in ``S``): T, T1, T2 [s], L [m], the
#: swing foot's x, y [m] and vertical velocity [m/s] at the template's touch-down.
N_REF_SCALARS = 7
#: Reference tables in ``S`` (each ``samples x 6``, row-major), in this order.
TABLES = ("com_ss", "com_ds", "foot")

_CACHE: dict[tuple, dict[str, Any]] = {}


def n_s(samples: int) -> int:
    """Length of ``S`` for a reference of ``samples`` samples per phase."""
    return N_SEG + task_fl.N_P + task_fl.N_Q + N_REF_SCALARS + len(TABLES) * 6 * samples


def reference_data(ref: Any) -> np.ndarray:
    """The reference part of ``S``: :data:`N_REF_SCALARS` scalars, then :data:`TABLES`."""
    td = ref.foot[-1]
    scalars = [ref.T, ref.T1, ref.T2, ref.L, td[0], td[1], td[3]]
    return np.concatenate([np.asarray(scalars, dtype=float)]
                          + [np.ascontiguousarray(getattr(ref, k)).ravel() for k in TABLES])


def _reference(t: ca.MX, k: ca.MX, x_st: ca.MX, R: ca.MX, samples: int) -> ca.MX:
    """``TrackingLoop.ref_vector`` as an expression: the 12 reference entries at ``t``.

    ``R`` is :func:`reference_data`. The tables are linear interpolants on the phase's
    normalized time (``tau / T1``, ``tau / T2``; grid ``linspace(0, 1, samples)``), which
    differs from ``SlipslReference._interp`` on the stored time grid by round-off only.
    """
    T, T1, T2, L, td0, td1, td3 = (R[i] for i in range(N_REF_SCALARS))
    size = 6 * samples
    # one interpolant, the table's values a parameter (the same grid for all three)
    fn = ca.interpolant(f"taskfl_ref_{samples}", "linear", [np.linspace(0.0, 1.0, samples)], 6)
    tab = {name: (fn, R[N_REF_SCALARS + i * size:N_REF_SCALARS + (i + 1) * size])
           for i, name in enumerate(TABLES)}
    j = ca.floor(t / T)
    tau = t - j * T
    ss, ds = tab["com_ss"], tab["com_ds"]
    com = ca.if_else(tau < T1, ss[0](tau / T1, ss[1]), ds[0]((tau - T1) / T2, ds[1]),
                     True)  # short-circuit: only the phase's table is read
    com = ca.vertcat(com[0] + j * L, com[1:])
    tau_k = t - k * T
    after = ca.vertcat(td0, td1 + td3 * (tau_k - T1), 0.0, td3, 0.0, 0.0)
    ft = tab["foot"]
    foot = ca.if_else(tau_k <= T1, ft[0](ca.fmax(tau_k, 0.0) / T1, ft[1]), after, True)
    foot = ca.vertcat(foot[0] + k * L, foot[1:])
    return ca.vertcat(com[0] - x_st, com[1:6], foot[0] - x_st, foot[1:6])


def _closed_loop(f: dict[str, Any], samples: int, mode: str, allocated: bool,
                 friction: bool) -> ca.Function:
    """``(t, x, S) -> (xdot, g)`` of mode ``ss``/``ds``: the right-hand side and the five
    guard values of ``<mode>_guard(_u)`` (both NaN where the allocation falls back)."""
    t, x, S = ca.MX.sym("t"), ca.MX.sym("x", 10), ca.MX.sym("S", n_s(samples))
    p_end = N_SEG + task_fl.N_P + task_fl.N_Q
    r = _reference(t, S[0], S[1], S[p_end:], samples)
    p0 = N_SEG + task_fl.N_REF
    P = ca.vertcat(r, S[p0:N_SEG + task_fl.N_P])
    if allocated:
        Q = S[N_SEG + task_fl.N_P:p_end]
        name = ("ds_alloc_friction" if friction else "ds_alloc") if mode == "ds" else "ss_alloc"
        u, ok = f[name].function(x, P, Q)
        good = ok > 0.5
        xdot = ca.if_else(good, f[f"{mode}_rhs_u"].function(x, P, u), math.nan)
        g = ca.if_else(good, f[f"{mode}_guard_u"].function(x, P, u), math.nan)
    else:
        xdot = f[f"{mode}_rhs"].function(x, P)
        g = f[f"{mode}_guard"].function(x, P)
    return ca.Function(f"taskfl_full_{mode}_{samples}", [t, x, S], [xdot, g],
                       ["t", "x", "S"], ["xdot", "g"])


def step_functions(fns: dict[str, Any], samples: int, allocated: dict[str, bool],
                   friction: bool) -> dict[str, dict[str, Any]]:
    """Compiled Dormand–Prince steps and guards of the closed loop in both modes (cached;
    one library).

    Parameters
    ----------
    fns : dict
        :func:`bipedcli.simulate.tracking.compiled`'s functions (their CasADi functions are
        composed here).
    samples : int
        Samples per phase of the reference's tables (they are part of ``S``: one library
        serves every gait).
    allocated : dict of str to bool
        Per mode (``ss``, ``ds``): its torques come from an allocation QP (``cop`` /
        ``contact``).
    friction : bool
        With the friction rows (double stance ``contact`` with a friction coefficient).

    Returns
    -------
    dict
        Per mode, ``step``: ``step(t, x, f, h, S, tol) -> (x_new, K, Q, err)`` of
        :func:`bipedcli.simulate.dopri.dopri_step_function`; ``guards``: ``(t, x, S) -> g``,
        the five values of ``<mode>_guard(_u)`` of
        :func:`~bipedcli.control.task_fl.build_task_fl` (NaN where the allocation falls
        back).
    """
    from bipedcli.codegen import compile_functions
    from bipedcli.simulate.dopri import dopri_step_function

    key = (id(fns), samples, allocated["ss"], allocated["ds"], friction)
    if key not in _CACHE:
        group = []
        for mode in ("ss", "ds"):
            loop = _closed_loop(fns, samples, mode, allocated[mode], friction)
            t, x, S = (ca.MX.sym(n, loop.sparsity_in(i)) for i, n in enumerate("txS"))
            xdot, g = loop(t, x, S)
            ins, names = [t, x, S], ["t", "x", "S"]
            rhs = ca.Function(f"{loop.name()}_rhs", ins, [xdot], names, ["xdot"])
            group += [dopri_step_function(rhs),
                      ca.Function(f"{loop.name()}_guards", ins, [g], names, ["g"])]
        comp = compile_functions(group)
        _CACHE[key] = {"ss": {"step": comp[0], "guards": comp[1]},
                       "ds": {"step": comp[2], "guards": comp[3]}}
    return _CACHE[key]


__all__ = ["N_REF_SCALARS", "N_SEG", "TABLES", "n_s", "reference_data", "step_functions"]
