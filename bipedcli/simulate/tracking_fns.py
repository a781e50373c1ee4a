"""The task-fl closed loop as one compiled Dormand–Prince step (reference, allocation, dynamics).

:class:`~bipedcli.simulate.tracking.TrackingLoop` evaluates its right-hand side in Python:
the template's reference at ``t`` (:class:`~bipedcli.simulate.tracking.SlipslReference`),
the torque allocation's QP and a compiled dynamics call. Here the same closed loop is one
CasADi expression of ``(t, x, S)``:

* the reference: the reference's tables as linear interpolants (the same lookup and the
  same interpolation formula as ``SlipslReference._interp``), the step cycle (``floor(t /
  T)``), the swing foot held at the foothold after the template's touch-down, relative to
  the segment's stance foot;
* the torques: eq. 2.31 / 2.41 or the allocations' QPs solved by enumerating active sets of
  at most two rows (:mod:`bipedcli.control.qp_enum`; outputs ``ss_alloc``/``ds_alloc`` of
  :func:`bipedcli.control.task_fl.build_task_fl`);
* the dynamics of :func:`~bipedcli.control.task_fl.build_task_fl`.

``S = [k, x_st, P (task_fl.N_P), Q (task_fl.N_Q)]``: the segment's template step ``k`` and
stance-foot position ``x_st`` [m], the controller's parameter vector (its reference slots are
ignored: the reference is computed from ``t``) and the allocation settings. Where an
allocation needs more than two active rows (or a relaxed level) the right-hand side is not a
number (NaN), so are the step's error norm and the guards, and the loop redoes that step
(or guard evaluation) in Python
(:meth:`TrackingLoop._stepper <bipedcli.simulate.tracking.TrackingLoop>`).

:func:`step_functions` wraps it in :func:`bipedcli.simulate.dopri.dopri_step_function`: one C
call per Dormand–Prince attempt for ``RK45C`` (SciPy's RK45 step control,
:mod:`bipedcli.simulate.rk45c`); results agree with RK45 on the Python right-hand side to
round-off.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.control import task_fl

#: Entries of ``S`` before ``P``: template step k, stance-foot x [m].
N_SEG = 2
N_S = N_SEG + task_fl.N_P + task_fl.N_Q

_CACHE: dict[tuple, dict[str, Any]] = {}


def _reference(ref: Any, t: ca.MX, k: ca.MX, x_st: ca.MX, tag: str) -> ca.MX:
    """``TrackingLoop.ref_vector`` as an expression: the 12 reference entries at ``t``."""
    tabs = {name: ca.interpolant(f"taskfl_ref_{name}_{tag}", "linear", [grid],
                                 np.ascontiguousarray(tab).ravel())
            for name, grid, tab in (("com_ss", ref.t_ss, ref.com_ss),
                                    ("com_ds", ref.t_ds, ref.com_ds),
                                    ("foot", ref.t_ss, ref.foot))}
    T, T1, L = float(ref.T), float(ref.T1), float(ref.L)
    j = ca.floor(t / T)
    tau = t - j * T
    com = ca.if_else(tau < T1, tabs["com_ss"](tau), tabs["com_ds"](tau - T1))
    com = ca.vertcat(com[0] + j * L, com[1:])
    tau_k = t - k * T
    td = ref.foot[-1]
    after = ca.vertcat(float(td[0]), float(td[1]) + float(td[3]) * (tau_k - T1), 0.0,
                       float(td[3]), 0.0, 0.0)
    foot = ca.if_else(tau_k <= T1, tabs["foot"](ca.fmax(tau_k, 0.0)), after)
    foot = ca.vertcat(foot[0] + k * L, foot[1:])
    return ca.vertcat(com[0] - x_st, com[1:6], foot[0] - x_st, foot[1:6])


def _closed_loop(f: dict[str, Any], ref: Any, mode: str, allocated: bool, friction: bool,
                 tag: str) -> ca.Function:
    """``(t, x, S) -> (xdot, g)`` of mode ``ss``/``ds``: the right-hand side and the five
    guard values of ``<mode>_guard(_u)`` (both NaN where the allocation falls back)."""
    t, x, S = ca.MX.sym("t"), ca.MX.sym("x", 10), ca.MX.sym("S", N_S)
    r = _reference(ref, t, S[0], S[1], tag)
    p0 = N_SEG + task_fl.N_REF
    P = ca.vertcat(r, S[p0:N_SEG + task_fl.N_P])
    if allocated:
        Q = S[N_SEG + task_fl.N_P:]
        name = ("ds_alloc_friction" if friction else "ds_alloc") if mode == "ds" else "ss_alloc"
        u, ok = f[name].function(x, P, Q)
        good = ok > 0.5
        xdot = ca.if_else(good, f[f"{mode}_rhs_u"].function(x, P, u), math.nan)
        g = ca.if_else(good, f[f"{mode}_guard_u"].function(x, P, u), math.nan)
    else:
        xdot = f[f"{mode}_rhs"].function(x, P)
        g = f[f"{mode}_guard"].function(x, P)
    return ca.Function(f"taskfl_full_{mode}_{tag}", [t, x, S], [xdot, g], ["t", "x", "S"],
                       ["xdot", "g"])


def step_functions(fns: dict[str, Any], ref: Any, allocated: dict[str, bool],
                   friction: bool) -> dict[str, dict[str, Any]]:
    """Compiled Dormand–Prince steps and guards of the closed loop in both modes (cached;
    one library).

    Parameters
    ----------
    fns : dict
        :func:`bipedcli.simulate.tracking.compiled`'s functions (their CasADi functions are
        composed here).
    ref : SlipslReference
        The template (its tables are compiled in).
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

    data = np.concatenate([ref.com_ss.ravel(), ref.com_ds.ravel(), ref.foot.ravel(), ref.t_ss,
                           ref.t_ds, [ref.T, ref.T1, ref.L]])
    tag = hashlib.sha256(data.tobytes()).hexdigest()[:12]
    key = (id(fns), tag, allocated["ss"], allocated["ds"], friction)
    if key not in _CACHE:
        group = []
        for mode in ("ss", "ds"):
            loop = _closed_loop(fns, ref, mode, allocated[mode], friction, tag)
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


__all__ = ["N_S", "N_SEG", "step_functions"]
