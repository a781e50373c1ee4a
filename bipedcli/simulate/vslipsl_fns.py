"""The robot on VSLIP-SL's control period in generated code (issue 18).

:func:`tick_functions` builds, for a :class:`bipedcli.simulate.vslipsl_robot.RobotLoop`, one
CasADi function per contact mode that does what the loop's Python does in a control period
without events: ``RobotLoop.references`` (encoder, VSLIP-SL controller, natural trajectory,
decoder, landing and torso corrections), the values ``record`` stores, the Runge-Kutta steps
(:func:`bipedcli.simulate.sampled_fns.rk4_substeps`) and the guard and foot forces after
each. Inputs: :func:`bipedcli.simulate.sampled_fns.symbols` with ``warm = [qbar_prev (4),
q_prev (5)]``. Outputs (in order): ``ref`` (15), ``qbar`` (4), ``q`` (5), ``u_t`` (3: single
stance ``u1..u3``, double stance ``u4, u5, 0``; N/m, N*m/rad), ``ok`` (both solvers followed
the Python path), ``r_dec`` (m), ``its`` (encoder, decoder iterations), the aux outputs at
``t0`` (``u, u_raw, R, lam, zmp, guard``), ``refs0`` (the references at ``t0``, blend
included), ``com``, ``foot`` (m), ``xs`` (``10 substeps``), ``ts`` (s), and at the
``substeps + 1`` boundaries ``g`` (the guard, m or 1), ``R1`` and ``lam1`` (N).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from bipedcli.control import encdec_fns as ef
from bipedcli.control import joint_fl
from bipedcli.simulate import sampled_fns as sf

SS, DS = 0, 1


def _P_of(Pbase: Any, ref: Any, t: Any, t_k: Any, blend: Any, w: Any) -> Any:
    """``RobotLoop._set_P``."""
    q = ref[0:5] + ref[5:10] * (t - t_k)
    v = ref[5:10]
    a = ref[10:15]
    active, (h, h1, h2, g, g1, g2) = sf.quintic_fade(t - blend[1], blend)
    e_q, e_v = blend[3:8], blend[8:13]
    q = ca.if_else(active, q + (e_q * h + e_v * g), q)
    v = ca.if_else(active, v + (e_q * h1 + e_v * g1), v)
    a = ca.if_else(active, a + (e_q * h2 + e_v * g2), a)
    lay = joint_fl.P_LAYOUT
    return ca.vertcat(q, v, a, Pbase[lay["kp"].start:lay["push"].start], w)


def _torso(loop: Any, gs: ef.GaitSymbols, q_s: Any, qdd_s: Any) -> Any:
    J = ca.reshape(loop._jac.function(q_s), 4, 5)
    n = ca.vertcat(ca.solve(J[:, :4], -J[:, 4]), 1.0)  # J n = 0, n[4] = 1
    qdd_s = ca.if_else(gs.extra["torso_consistent"] > 0.5, qdd_s - qdd_s[4] * n, qdd_s)
    return ca.if_else(gs.extra["template_response"] > 0.5, qdd_s, ca.DM.zeros(5))  # 3.35


#: Loop constants and settings in the gait vector
#: (:class:`bipedcli.control.encdec_fns.GaitSymbols`), so that one library serves them all:
#: the natural touch-down speed (m/s), the settings ``landing_speed`` (m/s),
#: ``template_response``, ``torso_acc == "consistent"``, the lift-off rule in effect (index
#: in :data:`LIFTOFF_CODES`) and ``L0_ds`` (m).
EXTRA = ("vx_td", "landing_speed", "template_response", "torso_consistent", "liftoff",
         "L0_ds")
#: Codes of ``RobotLoop.liftoff_rule`` in the gait vector.
LIFTOFF_CODES = ("template", "force", "first")


def gait_symbols(loop: Any) -> ef.GaitSymbols:
    """The gait vector's symbols for ``loop``'s reference."""
    return ef.GaitSymbols(loop.ref, EXTRA)


def gait_values(loop: Any) -> Any:
    """The gait vector of ``loop`` (:func:`gait_symbols`' order)."""
    s = loop.s
    return gait_symbols(loop).values(loop.ref, {
        "vx_td": loop._vx_td, "landing_speed": s.landing_speed,
        "template_response": float(s.template_response),
        "torso_consistent": float(s.torso_acc == "consistent"),
        "liftoff": float(LIFTOFF_CODES.index(loop.liftoff_rule)), "L0_ds": loop.L0_ds})


def control_ss(loop: Any, gs: ef.GaitSymbols) -> ca.Function:
    """``RobotLoop.references`` in single stance: ``(x, warm, gait) -> (ref, qbar, q, u, ok,
    r, its)``."""
    ed = loop.ed
    x = ca.SX.sym("x", 10)
    warm = ca.SX.sym("warm", 9)
    q, qd = x[:5], x[5:]
    qbar, qbd, ok_e, its_e = ef.encode(ed, gs.p, q, qd, warm[:4])  # eqs. 3.29-3.30
    nat, val, ok_p = ef.path_point(gs.ss, qbar[0])
    rho = ef.reference_jet(gs, "ss", qbar[0], val)
    u = loop.ctrl.fns["ss"](ca.vertcat(qbar, qbd), rho, gs.p)[0]  # eq. 3.14
    pos, vel = ef.template_kin(ed, gs.p, nat[:4], nat[4:], ca.DM.zeros(3))[0:2]
    acc = ef.template_kin(ed, gs.p, qbar, qbd, u)[3]
    q_s, qd_s, qdd_s, ok_d, r, its_d = ef.decode_targets(ed, pos, vel, acc, warm[4:])
    late = qbar[0] - gs.ss.hi
    tau = late / gs.extra["vx_td"]
    A = ca.vertcat(ca.reshape(loop._jac.function(q_s), 4, 5), ca.DM([[0, 0, 0, 0, 1]]))
    v = gs.extra["landing_speed"]
    lower = ca.logic_and(late > 0, v > 0)
    q_l = q_s + ca.solve(A, ca.vertcat(0.0, 0.0, 0.0, -v * tau, 0.0))
    qd_l = qd_s + ca.solve(A, ca.vertcat(0.0, 0.0, 0.0, -v, 0.0))
    q_s = ca.if_else(lower, q_l, q_s)
    qd_s = ca.if_else(lower, qd_l, qd_s)
    qdd_s = _torso(loop, gs, q_s, qdd_s)
    return ca.Function("vslipsl_ctrl_ss", [x, warm, gs.sym], [
        ca.vertcat(q_s, qd_s, qdd_s), qbar, q_s, u, ok_e * ok_d * ok_p, r,
        ca.vertcat(its_e, its_d)])


def control_ds(loop: Any, gs: ef.GaitSymbols) -> ca.Function:
    """``RobotLoop.references`` in double stance: ``(x, warm, gait) -> (ref, qbar (zeros),
    q, [u, 0], ok, r, its)``."""
    ed, model = loop.ed, loop.model
    x = ca.SX.sym("x", 10)
    warm = ca.SX.sym("warm", 9)
    q, qd = x[:5], x[5:]
    com, foot = loop._kin.function(x)
    vcom = model.fn.com_velocity(q, qd, model.p_default)
    feet = ca.vertcat(foot[0], 0.0)
    nat, val, ok_p = ef.path_point(gs.ds, com[0])
    rho = ef.reference_jet(gs, "ds", com[0], val)
    u = loop.ctrl.fns["ds"](ca.vertcat(com, vcom), rho, feet, gs.p)[0]  # eq. 3.19
    a = ef.ds_acc(ed, gs.p, com, vcom, u, feet)
    pos = ca.vertcat(nat[:2], foot)
    vel = ca.vertcat(nat[2:], 0.0, 0.0)
    acc = ca.vertcat(a, 0.0, 0.0)
    q_s, qd_s, qdd_s, ok_d, r, its_d = ef.decode_targets(ed, pos, vel, acc, warm[4:])
    qdd_s = _torso(loop, gs, q_s, qdd_s)
    return ca.Function("vslipsl_ctrl_ds", [x, warm, gs.sym], [
        ca.vertcat(q_s, qd_s, qdd_s), ca.DM.zeros(4), q_s, ca.vertcat(u, 0.0), ok_d * ok_p,
        r, ca.vertcat(0, its_d)])


def tick_function(loop: Any, mode: int) -> ca.Function:
    """The fused control period of ``loop`` in ``mode`` (module docstring)."""
    s = loop.s
    nsub = int(s.substeps)
    h = s.dt_control / nsub
    gs = gait_symbols(loop)
    x, t0, t_end, warm, Pbase, blend, w_mid, w_b = sf.symbols(9, joint_fl.N_P, nsub)
    gait = ca.MX.sym("gait", gs.sym.numel())
    ctrl = control_ss(loop, gs) if mode == SS else control_ds(loop, gs)
    ref, qbar, q_s, u_t, ok, r, its = ctrl(x, warm, gait)

    def P_of(t: Any, w: Any) -> Any:
        return _P_of(Pbase, ref, t, t0, blend, w)

    rhs = (loop._rhs_ss if mode == SS else loop._rhs_ds).function
    aux = (loop._aux_ss if mode == SS else loop._aux_ds).function
    kin = loop._kin.function
    weight = loop.model.mass * loop.model.params["g"]
    g, R1, lam1, auxs = [], [], [], []

    def at_boundary(i: int, xi: Any, ti: Any) -> Any:
        vals = aux(xi, P_of(ti, w_b[2 * i:2 * i + 2]))
        auxs.append(vals)
        R1.append(vals[3][1])
        lam1.append(vals[4][1])
        com, foot = kin(xi)
        if mode == SS:
            g.append(foot[1])
        else:
            g_leg = gait[gs.extra_at["L0_ds"]] - ca.hypot(com[0], com[1])
            g_force = vals[3][1] / weight
            rule = gait[gs.extra_at["liftoff"]]
            g.append(ca.if_else(rule == 0, g_leg,
                                ca.if_else(rule == 1, g_force, ca.fmin(g_leg, g_force))))
        return vals[0]

    xs, ts = sf.rk4_substeps(rhs, P_of, x, t0, t_end, h, nsub, w_mid, at_boundary)
    at_boundary(nsub, xs[-1], ts[-1])
    aux0 = auxs[0]
    com0, foot0 = kin(x)
    refs0 = P_of(t0, w_b[0:2])[0:15]
    outs = [ref, qbar, q_s, u_t, ok, r, its, *aux0[1:7], refs0, com0, foot0, ca.vertcat(*xs),
            ca.vertcat(*ts), ca.vertcat(*g), ca.vertcat(*R1), ca.vertcat(*lam1)]
    return ca.Function(f"vslipsl_tick_{'ss' if mode == SS else 'ds'}",
                       [x, t0, t_end, warm, Pbase, blend, w_mid, w_b, gait], outs)


def tick_functions(loop: Any) -> tuple[list[Any], list[slice], list[slice], dict[str, Any]]:
    """Both modes' fused functions, packed (:func:`bipedcli.simulate.sampled_fns.packed`)
    and compiled (:func:`bipedcli.codegen.compile_functions`), with the input and output
    layouts (the same for both modes) and the encoder-decoder's compiled solvers
    (:func:`bipedcli.control.encdec_fns.machines`, for the periods run in Python)."""
    from bipedcli.codegen import compile_functions

    (f_ss, ins, outs), (f_ds, _, _) = (sf.packed(tick_function(loop, m)) for m in (SS, DS))
    fns = compile_functions([f_ss, f_ds, *ef.machines(loop.ed)], opt="-O3")
    return fns[:2], ins, outs, dict(zip(("encode", "decode"), fns[2:], strict=True))


__all__ = ["control_ds", "control_ss", "tick_function", "tick_functions"]
