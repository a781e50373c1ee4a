"""Compiled closed-loop functions of :mod:`bipedcli.simulate.walker` (one C call each).

``build_functions(model, controller, soft)`` builds, compiles (:mod:`bipedcli.codegen`) and
caches the right-hand side (controller law + saturation + dynamics + push), the per-sample
outputs and the guard geometry of a model and controller *structure*; everything that varies
(model parameters, push force, active reference segment, gains, step data, soft-ground
constants, the controller's own model parameters) is in the flat parameter vector ``P`` laid
out by :func:`p_layout`. The plant reads the model parameters ``P[lay["p"]]``, the
controller's law (and phase) ``P[lay["p_ctrl"]]``: the same values unless the controller's
model keeps the springs the gait was optimized with while the robot's were replaced
(:data:`bipedcli.control.phase.CONTROLLER_SPRINGS`).
``step_function(rhs)`` compiles, on first use, the one-call Dormand–Prince step of that
right-hand side (:mod:`bipedcli.simulate.dopri`) for ``SimOptions(method="RK45C")``.
"""

from __future__ import annotations

import hashlib
from typing import Any

import casadi as ca

from bipedcli.codegen import CompiledFunction, compile_functions
from bipedcli.control.base import Controller, lagrange_eval
from bipedcli.models import five_link
from bipedcli.models.biped import FiveLinkModel
from bipedcli.models.chain import spd_solve
from bipedcli.simulate.dopri import dopri_step_function

_N_FIXED = 12  # p (5), w (2), t_imp, remap (3), u_max
#: Version of the ``P`` layout in the functions' cache key (2: ``p_ctrl`` added).
_LAYOUT = 2


_CACHE: dict[tuple[Any, ...], tuple[CompiledFunction, ...]] = {}
_STEP_CACHE: dict[str, CompiledFunction] = {}
_MODEL_FN_CACHE: dict[tuple[str, str], CompiledFunction] = {}


def p_layout(model: FiveLinkModel, ctrl: Controller, soft: bool = False,
             knee_stop: bool = False) -> dict[str, slice]:
    """Slices of the flat parameter vector ``P`` (``soft``: plus k, d, ground height;
    ``knee_stop``: plus the stop's stiffness, damping and angle; last, ``p_ctrl``: the model
    parameters the controller's law uses, same names as ``p``)."""
    K = ctrl.table.K
    nr = 2 * model.n_q
    off = _N_FIXED
    lay = {"p": slice(0, 5), "w": slice(5, 7), "t_imp": slice(7, 8), "remap": slice(8, 11),
           "u_max": slice(11, 12), "s": slice(off, off + K)}
    off += K
    lay["r"] = slice(off, off + K * nr)
    off += K * nr
    lay["u_ff"] = slice(off, off + model.n_u)
    off += model.n_u
    lay["gains"] = slice(off, off + ctrl.n_gain)
    off += ctrl.n_gain
    if soft:  # k [N/m], d [N s/m], ground height [m], damping off the ground (0 | 1)
        lay["ground"] = slice(off, off + 4)
        off += 4
    if knee_stop:  # stiffness [Nm/rad], damping [Nm s/rad], stop angle (knee flexion) [rad]
        lay["knee_stop"] = slice(off, off + 3)
        off += 3
    lay["p_ctrl"] = slice(off, off + 5)  # kappa_bar, r, phi_h0, phi_k0, r_h of the law
    off += 5
    lay["n"] = slice(0, off)
    return lay


def knee_stop_torque(model: FiveLinkModel, q: ca.SX, qd: ca.SX, p: ca.SX, k: ca.SX,
                     c: ca.SX, phi_min: ca.SX) -> ca.SX:
    """Generalized force [Nm] of a mechanical stop on each knee (a stiff unilateral
    spring-damper, :class:`~bipedcli.simulate.walker.FallLimits` ``knee_stop``).

    Below the stop angle ``phi_min`` [rad] of knee flexion the joint feels
    ``max(0, k (phi_min - phi) - c phi_dot)`` [Nm] towards flexion (it pushes, never pulls),
    mapped to the link angles by the joint-angle Jacobian; zero above it.
    """
    phi = model.fn.joint_angles(q, p)
    J = ca.jacobian(phi, q)
    phid = ca.mtimes(J, qd)
    tau = ca.SX.zeros(phi.shape[0])
    for j in (1, 3):  # stance and swing knee flexion (docs/conventions.md)
        pen = phi_min - phi[j]
        tau[j] = ca.if_else(pen > 0, ca.fmax(0, k * pen - c * phid[j]), 0)
    return ca.mtimes(J.T, tau)


def build_functions(model: FiveLinkModel, ctrl: Controller, soft: bool = False,
                    knee_stop: bool = False) -> tuple[CompiledFunction, ...]:
    """Compiled ``rhs``, ``aux`` and ``geom`` of a model and controller structure (cached).

    ``rhs(t, x, P) -> xdot``; ``aux(t, x, P) -> (u, s, e, points, u_raw, contact)``;
    ``geom(t, x, P) -> [s, points (2x6 column-major), theta5, knee_st, knee_sw]``. Points are
    relative to the stance foot.

    With ``soft=True`` the state is the floating-base one (eq. 6.7, ``x = [x_st, y_st,
    theta; velocities]``) on soft ground (eqs. 6.8-6.10): ``P`` ends with ``k`` [N/m], ``d``
    [N s/m] and the ground height under the stance foot [m]; the controller sees the link
    angles only (it is the rigid-ground controller, walking blind); ``contact`` is the
    penetration [m] and the ground force ``(lambda_x, lambda_y)`` [N].

    With ``knee_stop=True`` both knees have a mechanical stop (:func:`knee_stop_torque`;
    its constants are in ``P``); without it the functions are exactly the stop-free ones.

    The controller's law and phase read the model parameters ``P[lay["p_ctrl"]]``, the
    dynamics ``P[lay["p"]]`` (:func:`p_layout`).
    """
    K = ctrl.table.K
    key = (repr(model.variant), tuple(sorted(model.params.items())), type(ctrl).__name__, K,
           ctrl.n_gain, soft, getattr(ctrl, "velocity", "stored"),
           getattr(ctrl, "outputs", "torso"), knee_stop, _LAYOUT)
    if key in _CACHE:
        return _CACHE[key]
    n = model.n_q
    lay = p_layout(model, ctrl, soft, knee_stop)
    t = ca.SX.sym("t")
    nb = 2 if soft else 0
    x = ca.SX.sym("x", 2 * (n + nb))
    P = ca.SX.sym("P", lay["n"].stop)
    qf, qdf = x[: n + nb], x[n + nb:]
    q, qd = qf[nb:], qdf[nb:]
    p = P[lay["p"]]  # the robot's (plant's) model parameters
    p_c = P[lay["p_ctrl"]]  # the controller's
    w = P[lay["w"]]
    nr = 2 * n
    s_pts = [P[lay["s"].start + j] for j in range(K)]
    r0 = lay["r"].start
    r_pts = [P[r0 + j * nr: r0 + (j + 1) * nr] for j in range(K)]
    s = ctrl.phase_expr(model, t, q, p_c, P[lay["t_imp"]][0], P[lay["remap"]])
    ref = lagrange_eval(s, s_pts, r_pts)
    if getattr(ctrl, "velocity", "stored") == "consistent":  # PhaseController.VELOCITY_REFS
        ref = ctrl.consistent_reference(s, q, qd, s_pts, r_pts)
    u_raw, e = ctrl.law(model, q, qd, p_c, ref, P[lay["u_ff"]], P[lay["gains"]])
    u_max = P[lay["u_max"]][0]
    u = ca.fmin(ca.fmax(u_raw, -u_max), u_max)
    pts = model.fn.points(q, p)  # relative to the stance foot
    phi = model.fn.joint_angles(q, p)
    if not soft:
        J_hip = ca.jacobian(pts[:, 2], q)
        M = model.fn.mass_matrix(q, p)
        rhs_f = (ca.mtimes(model.fn.input_matrix(q, p), u) + model.fn.spring_torque(q, u, p)
                 - model.fn.bias(q, qd, p) + ca.mtimes(J_hip.T, w))
        if knee_stop:
            rhs_f += knee_stop_torque(model, q, qd, p, *(P[lay["knee_stop"]][i]
                                                        for i in range(3)))
        qdd = spd_solve(M, rhs_f)
        contact = ca.SX.zeros(3)
    else:
        fm = floating_twin(model)
        k_g, d_g, y_g, d_air = (P[lay["ground"].start + i] for i in range(4))
        pts_f = fm.fn.points(qf, p)
        J_hip = ca.jacobian(pts_f[:, 2], qf)
        M = fm.fn.mass_matrix(qf, p)
        f0 = (ca.mtimes(fm.fn.input_matrix(qf, p), u) + fm.fn.spring_torque(qf, u, p)
              - fm.fn.bias(qf, qdf, p) + ca.mtimes(J_hip.T, w))
        if knee_stop:
            f0 += ca.vertcat(ca.SX.zeros(nb), knee_stop_torque(
                model, q, qd, p, *(P[lay["knee_stop"]][i] for i in range(3))))
        lam_y = fm.fn.ground_force(qf, qdf, k_g, d_g, y_g, p)  # eq. 6.10 (gated)
        # d_air = 1: eq. 6.10's damping term also with the foot off the ground (as printed;
        # bipedcli.simulate.terrain.SOFT_DAMPING)
        lam_y -= d_air * ca.if_else(y_g - qf[1] > 0, 0, d_g * qdf[1])
        f0[1] += lam_y
        a0 = spd_solve(M, f0)
        ex = spd_solve(M, ca.SX(ca.DM.eye(n + nb)[:, 0]))
        lam_x = -a0[0] / ex[0]  # eq. 6.8/6.9: lambda_x keeps the stance foot from slipping
        qdd = a0 + lam_x * ex
        contact = ca.vertcat(y_g - qf[1], lam_x, lam_y)
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:10]
    tag = f"{ctrl.name}{K}{'s' if soft else ''}{'k' if knee_stop else ''}_{digest}"
    rhs = ca.Function(f"walker_rhs_{tag}", [t, x, P], [ca.vertcat(qdf, qdd)],
                      ["t", "x", "P"], ["xdot"])
    aux = ca.Function(f"walker_aux_{tag}", [t, x, P],
                      [u, s, e, ca.vec(pts), u_raw, contact], ["t", "x", "P"],
                      ["u", "s", "e", "points", "u_raw", "contact"])
    geom = ca.Function(f"walker_geom_{tag}", [t, x, P],
                       [ca.vertcat(s, ca.vec(pts), q[4], phi[1], phi[3])], ["t", "x", "P"],
                       ["g"])
    fns = tuple(compile_functions([rhs, aux, geom]))
    _CACHE[key] = fns
    return fns


def step_function(rhs: CompiledFunction) -> CompiledFunction:
    """Compiled Dormand–Prince 5(4) step of a compiled ``rhs(t, x, P)`` (cached by name).

    Parameters
    ----------
    rhs : CompiledFunction
        A right-hand side of :func:`build_functions`.

    Returns
    -------
    CompiledFunction
        ``step(t, x, f, h, P, tol) -> (x_new, K, Q, err)`` of
        :func:`bipedcli.simulate.dopri.dopri_step_function`.
    """
    if rhs.name not in _STEP_CACHE:
        _STEP_CACHE[rhs.name] = compile_functions([dopri_step_function(rhs.function)])[0]
    return _STEP_CACHE[rhs.name]


def floating_twin(model: FiveLinkModel) -> FiveLinkModel:
    """The floating-base variant (eq. 6.7) of a pinned model, same parameters."""
    v = model.variant
    rigid = {k: val for k, val in model.params.items() if k in _RIGID_KEYS}
    return five_link(preset=v["preset"], actuation=v["actuation"], biarticular=v["biarticular"],
                     variable_stiffness=v["variable_stiffness"], wobbling_mass=v["wobbling_mass"],
                     floating_base=True, **rigid)


_RIGID_KEYS = (*(f"{a}{i}" for a in ("l", "m", "I") for i in range(1, 6)), "g")


def _model_tag(model: FiveLinkModel) -> str:
    return hashlib.sha256(repr(model).encode()).hexdigest()[:10]


def vlo_function(model: FiveLinkModel) -> CompiledFunction:
    """Compiled ``(x, p) -> x_CoM - x_stance`` [m] of the pinned model (cached in memory
    and on disk)."""
    key = (repr(model), "vlo")
    if key not in _MODEL_FN_CACHE:
        x = ca.SX.sym("x", 2 * model.n_q)
        p = ca.SX.sym("p", len(model.p_names))
        com = model.fn.com(x[:model.n_q], p)
        f = ca.Function(f"walker_vlo_{_model_tag(model)}", [x, p], [com[0]], ["x", "p"],
                        ["vlo"])
        _MODEL_FN_CACHE[key] = compile_functions([f])[0]
    return _MODEL_FN_CACHE[key]


def model_function(model: FiveLinkModel, name: str) -> CompiledFunction:
    """Compiled copy of the model function ``model.fn.<name>`` (``reset``: the impact map
    of eq. 3.8; ``alpha``: the stance-leg angle [rad]), cached in memory and on disk.

    The touch-downs of a run evaluate these a few times per step; through CasADi's
    interpreter they cost about 0.1 ms per call, in C a few microseconds. Same inputs and
    outputs as ``model.fn.<name>`` (arrays instead of DMs).
    """
    key = (repr(model), name)
    if key not in _MODEL_FN_CACHE:
        fn = getattr(model.fn, name)
        ins = fn.sx_in()
        f = ca.Function(f"walker_{name}_{_model_tag(model)}", ins, fn.call(ins),
                        fn.name_in(), fn.name_out())
        _MODEL_FN_CACHE[key] = compile_functions([f])[0]
    return _MODEL_FN_CACHE[key]
