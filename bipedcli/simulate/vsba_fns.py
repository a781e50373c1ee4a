"""The chapter 7 robot's (vs-ba) control period in generated code (issue 18).

As :mod:`bipedcli.simulate.vslipsl_fns` for :class:`bipedcli.simulate.vsba_robot.VSBALoop`
without contact limits: one CasADi function per (controller phase, plant phase) -
``(SS, "ss")``, ``(SS, "ds_fl")``, ``(DS, "ds")`` - doing ``VSBALoop.control`` (encoder,
VSLIP-SL controller, natural trajectory, decoder, energy ratios, stiffness inputs), the values
``record`` stores, the Runge-Kutta steps and the guard and stance-foot force after each.
Inputs: :func:`bipedcli.simulate.sampled_fns.symbols` with ``warm = [qbar_prev (4), q_prev
(5)]``. Outputs (in order): ``ref`` (10), ``qbar`` (4), ``q`` (5), ``u_t`` (3: ``u1..u3``
or ``u4, u5, 0``), ``ok``, ``r_dec`` (m), ``its`` (2), ``u_ba`` (2, N/m), ``ratios`` (2),
the aux outputs at ``t0`` (``u, u_raw, tau, R, lam, guard, y``), ``com``, ``foot`` (m),
``xs`` (``10 substeps``), ``ts`` (s), and at the ``substeps + 1`` boundaries ``g`` (the
guard: swing foot height, m, or the rear foot's vertical force, N) and ``R_y`` (N), and
``lifted`` (``VSBALoop.template_lifted`` at ``t0``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from bipedcli.control import encdec_fns as ef
from bipedcli.control import vs_ba
from bipedcli.simulate import sampled_fns as sf

SS, DS = 0, 1
#: The fused functions' (controller phase, plant phase) combinations.
COMBOS = ((SS, "ss"), (SS, "ds_fl"), (DS, "ds"))


def _P_of(gravity_fade: Any, Pbase: Any, ref: Any, u_ba: Any, t: Any, t_k: Any,
          blend: Any, w: Any) -> Any:
    """``VSBALoop._set_P`` (``gravity_fade``: the setting, 1 or 0)."""
    q = ref[0:5] + ref[5:10] * (t - t_k)
    v = ref[5:10]
    active, (h, h1, _, g, g1, _) = sf.quintic_fade(t - blend[1], blend)
    e_q, e_v = blend[3:8], blend[8:13]
    q = ca.if_else(active, q + (e_q * h + e_v * g), q)
    v = ca.if_else(active, v + (e_q * h1 + e_v * g1), v)
    g_scale = ca.if_else(ca.logic_and(active, gravity_fade > 0.5), 1.0 - h, 1.0)
    lay = vs_ba.P_LAYOUT
    return ca.vertcat(q, v, Pbase[lay["kp"].start:lay["u_ba"].start], u_ba, w, g_scale,
                      Pbase[lay["u_qp"]])


def _stiffness(gs: ef.GaitSymbols, p_st: Any, p_sw: Any) -> Any:
    """:func:`bipedcli.control.vs_ba.stiffness_inputs` (eq. 7.36); zero without stiffness
    control."""
    e = gs.extra
    c, kappa = e["c"], e["kappa"]
    p = ca.vertcat(p_st, p_sw)
    u = ca.if_else(e["law_deviation"] > 0.5, c * (p - 1.0) * kappa, c * p * kappa)
    u = ca.fmin(ca.fmax(u, -kappa), e["stiffness_max"] - kappa)
    return ca.if_else(e["stiffness_control"] > 0.5, u, ca.DM.zeros(2))


def _par(loop: Any, gs: ef.GaitSymbols, name: str) -> Any:
    """A template parameter of the gait (symbolic)."""
    return gs.p[list(loop.template.p_names).index(name)]


#: Settings in the gait vector (:class:`bipedcli.control.encdec_fns.GaitSymbols`), so that
#: one library serves them all: ``stiffness_control``, ``law == "deviation"``, ``c``,
#: ``kappa`` (N/m), ``stiffness_max`` (N/m; inf: unbounded), ``pe_eps`` (J),
#: ``gravity_fade``.
EXTRA = ("stiffness_control", "law_deviation", "c", "kappa", "stiffness_max", "pe_eps",
         "gravity_fade")


def gait_symbols(loop: Any) -> ef.GaitSymbols:
    """The gait vector's symbols for ``loop``'s reference and settings."""
    return ef.GaitSymbols(loop.ref, EXTRA)


def gait_values(loop: Any) -> Any:
    """The gait vector of ``loop`` (:func:`gait_symbols`' order)."""
    s = loop.s
    return gait_symbols(loop).values(loop.ref, {
        "stiffness_control": float(s.stiffness_control),
        "law_deviation": float(s.law == "deviation"), "c": s.c, "kappa": s.kappa,
        "stiffness_max": float(s.stiffness_max), "pe_eps": s.pe_eps,
        "gravity_fade": float(s.gravity_fade)})


def _ratio(var: Any, nom: Any, eps: float) -> Any:
    return (var + eps) / (nom + eps)


def control_ss(loop: Any, gs: ef.GaitSymbols) -> ca.Function:
    """``VSBALoop.control`` in single stance: ``(x, warm, gait) -> (ref, qbar, q, u, ok, r,
    its, u_ba, ratios)``."""
    ed = loop.ed
    x = ca.SX.sym("x", 10)
    warm = ca.SX.sym("warm", 9)
    qbar, qbd, ok_e, its_e = ef.encode(ed, gs.p, x[:5], x[5:], warm[:4])  # eqs. 7.22-7.23
    nat, val, ok_p = ef.path_point(gs.ss, qbar[0])
    rho = ef.reference_jet(gs, "ss", qbar[0], val)
    u = loop.ctrl.fns["ss"](ca.vertcat(qbar, qbd), rho, gs.p)[0]  # eq. 3.14
    pos, vel = ef.template_kin(ed, gs.p, nat[:4], nat[4:], ca.DM.zeros(3))[0:2]
    q_s, qd_s, _, ok_d, r, its_d = ef.decode_targets(ed, pos, vel, None, warm[4:])
    eps = gs.extra["pe_eps"]
    k_st, k_leg, k_foot = (_par(loop, gs, n) for n in ("k0_ss", "k_swLeg", "k_swFoot"))
    dl = _par(loop, gs, "L0_ss") - ca.hypot(qbar[0], qbar[1])
    dth = _par(loop, gs, "theta0") - qbar[2]
    dr = _par(loop, gs, "r0") - qbar[3]
    p_st = _ratio(0.5 * (k_st + u[0]) * dl**2, 0.5 * k_st * dl**2, eps)  # eqs. 7.27-7.35
    p_sw = _ratio(0.5 * (k_leg + u[1]) * dth**2 + 0.5 * (k_foot + u[2]) * dr**2,
                  0.5 * k_leg * dth**2 + 0.5 * k_foot * dr**2, eps)
    return ca.Function("vsba_ctrl_ss", [x, warm, gs.sym], [
        ca.vertcat(q_s, qd_s), qbar, q_s, u, ok_e * ok_d * ok_p, r,
        ca.vertcat(its_e, its_d), _stiffness(gs, p_st, p_sw), ca.vertcat(p_st, p_sw)])


def control_ds(loop: Any, gs: ef.GaitSymbols) -> ca.Function:
    """``VSBALoop.control`` in double stance: ``(x, warm, gait) -> (ref, qbar (zeros), q,
    [u, 0], ok, r, its, u_ba, ratios)``."""
    ed = loop.ed
    x = ca.SX.sym("x", 10)
    warm = ca.SX.sym("warm", 9)
    com, foot, vcom = loop._kin.function(x)
    x_rear = foot[0]
    z0 = com[0] - x_rear
    nat, val, ok_p = ef.path_point(gs.ds, z0)
    rho = ef.reference_jet(gs, "ds", z0, val)
    u = loop.ctrl.fns["ds"](ca.vertcat(z0, com[1], vcom), rho, ca.vertcat(0.0 - x_rear, 0.0),
                            gs.p)[0]  # eq. 3.19
    pos = ca.vertcat(nat[0] + x_rear, nat[1] + 0.0, x_rear, 0.0)
    vel = ca.vertcat(nat[2:], 0.0, 0.0)
    q_s, qd_s, _, ok_d, r, its_d = ef.decode_targets(ed, pos, vel, None, warm[4:])
    eps = gs.extra["pe_eps"]
    k, L0 = _par(loop, gs, "k0_ds"), _par(loop, gs, "L0_ds")
    dl_st = L0 - ca.hypot(com[0] - 0.0, com[1])
    dl_sw = L0 - ca.hypot(com[0] - x_rear, com[1])
    p_st = _ratio(0.5 * (k + u[0]) * dl_st**2, 0.5 * k * dl_st**2, eps)  # eqs. 7.29-7.35
    p_sw = _ratio(0.5 * (k + u[1]) * dl_sw**2, 0.5 * k * dl_sw**2, eps)
    return ca.Function("vsba_ctrl_ds", [x, warm, gs.sym], [
        ca.vertcat(q_s, qd_s), ca.DM.zeros(4), q_s, ca.vertcat(u, 0.0), ok_d * ok_p, r,
        ca.vertcat(0, its_d), _stiffness(gs, p_st, p_sw), ca.vertcat(p_st, p_sw)])


def tick_function(loop: Any, cmode: int, phase: str, ctrl: ca.Function,
                  gs: ef.GaitSymbols) -> ca.Function:
    """The fused control period of ``loop`` (module docstring) with the control instant
    ``ctrl`` (:func:`control_ss` or :func:`control_ds`, shared between the phases so that
    its code is generated once)."""
    s = loop.s
    nsub = int(s.substeps)
    h = s.dt_control / nsub
    x, t0, t_end, warm, Pbase, blend, w_mid, w_b = sf.symbols(9, vs_ba.N_P, nsub)
    gait = ca.MX.sym("gait", ctrl.numel_in(2))
    ref, qbar, q_s, u_t, ok, r, its, u_ba, ratios = ctrl(x, warm, gait)

    def P_of(t: Any, w: Any) -> Any:
        return _P_of(gait[gs.extra_at["gravity_fade"]], Pbase, ref, u_ba, t, t0, blend, w)

    rhs, aux, kin = loop._rhs[phase].function, loop._aux[phase].function, loop._kin.function
    g, R_y, auxs = [], [], []

    def at_boundary(i: int, xi: Any, ti: Any) -> Any:
        P = P_of(ti, w_b[2 * i:2 * i + 2])
        vals = aux(xi, P)
        auxs.append(vals)
        R_y.append(vals[4][1])
        g.append(kin(xi)[1][1] if phase == "ss" else loop._lam[phase].function(xi, P))
        return vals[0]

    xs, ts = sf.rk4_substeps(rhs, P_of, x, t0, t_end, h, nsub, w_mid, at_boundary)
    at_boundary(nsub, xs[-1], ts[-1])
    aux0 = auxs[0]
    com0, foot0, _ = kin(x)
    L0_ds = gait[list(loop.template.p_names).index("L0_ds")]  # the gait vector starts with p
    lifted = ca.hypot(com0[0] - foot0[0], com0[1] - foot0[1]) >= L0_ds
    outs = [ref, qbar, q_s, u_t, ok, r, its, u_ba, ratios, *aux0[1:8], com0, foot0,
            ca.vertcat(*xs), ca.vertcat(*ts), ca.vertcat(*g), ca.vertcat(*R_y), lifted]
    return ca.Function(f"vsba_tick_{phase}",
                       [x, t0, t_end, warm, Pbase, blend, w_mid, w_b, gait], outs)


def tick_functions(loop: Any) -> tuple[dict[str, Any], list[slice], list[slice],
                                        dict[str, Any]]:
    """The fused functions by plant phase, packed and compiled, with their input and output
    layouts (the same for all) and the encoder-decoder's compiled solvers
    (:func:`bipedcli.control.encdec_fns.machines`, for the periods run in Python)."""
    from bipedcli.codegen import compile_functions

    gs = gait_symbols(loop)
    ctrl = {SS: control_ss(loop, gs), DS: control_ds(loop, gs)}
    packed = [sf.packed(tick_function(loop, c, ph, ctrl[c], gs)) for c, ph in COMBOS]
    fns = compile_functions([*(p[0] for p in packed), *ef.machines(loop.ed)], opt="-O3")
    return ({ph: fn for (_, ph), fn in zip(COMBOS, fns, strict=False)}, packed[0][1],
            packed[0][2], dict(zip(("encode", "decode"), fns[len(COMBOS):], strict=True)))


__all__ = ["COMBOS", "control_ds", "control_ss", "tick_function", "tick_functions"]
