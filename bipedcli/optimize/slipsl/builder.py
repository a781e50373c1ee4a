"""The two-phase SLIP-SL gait problem (thesis section 2.2, eq. 2.16).

Phase 0 is single stance, phase 1 double stance, both of free duration. One frame for the
whole step: the single stance foot is at ``x = 0``; the swing foot lands at ``x = L`` (the step
length) and becomes the leading (stance) foot of double stance, whose trailing foot is the old
stance foot at ``x = 0``.

* Phase 0 state ``x = [q; qdot]``, ``q = [x_M, y_M, theta, r]`` (m, m, rad, m); dynamics
  imposed implicitly, ``M(q) qddot + C + G - S tau = 0`` (eqs. 2.1-2.2).
* Phase 1 state ``x = [x_CoM, y_CoM, xdot_CoM, ydot_CoM]`` (m, m/s); ``m zddot = F_st + F_sw
  + m g`` (eqs. 2.3-2.6) with feet ``[L, 0]``.
* Optimized parameters ``p = [k0_ss, k0_ds, k_swLeg, k_swFoot, L0_ss, L0_ds, r0, theta0, L]``
  (the model's eight and the step length L, m), bounds of eq. 2.17; the initial conditions
  are the free first state of phase 0.
* Constants (NLP parameters, change without rebuilding): ``target`` (the step length, m, or
  the average speed, m/s, depending on the structure's target kind).

Constraints (each a named group in the violation report):

=========  ==============================================================================
eq. 2.18   ``L_st,ss <= L0_ss`` (phase 0); ``L_st,ds, L_sw,ds <= L0_ds`` (phase 1)
eq. 2.19   ``y_CoM`` within ``settings.y_com`` (both phases)
eq. 2.20   ``y_swFoot >= 0`` (phase 0)
eq. 2.21   ``((x_swFoot - d)/w)^2 + (y_swFoot/h)^2 >= 1`` (phase 0)
eq. 2.22   ``xdot_swFoot >= 0`` (phase 0)
eq. 2.23   ``yddot_CoM <= 0`` (phase 0, from the collocation polynomial's ``qddot``)
eq. 2.24   ``y_swFoot(0) = xdot_swFoot(0) = ydot_swFoot(0) = 0``, ``y_swFoot(T1) = 0``
eq. 2.25   ``x_swFoot(T1) - x_st = x_st - x_swFoot(0)`` and ``x_swFoot(T1) = L``
eq. 2.26   ``x_CoM(0) - x_st = x_CoM(T2) - L``: the main body's offset from its stance foot
           is the same at the start and end of the step (stated on the CoM: in double
           stance the model is a point mass at the CoM; with eqs. 2.24, 2.25, 2.27 this fixes
           the same start state as the lift-off map, see ``docs/slip-models.md``)
eq. 2.27   ``y_CoM(0) = y_CoM(T2)``, ``xdot_CoM(0) = xdot_CoM(T2)``, ``ydot_CoM(0) =
           ydot_CoM(T2)``
link       touch-down continuity: phase 1 starts at the CoM position and velocity of phase
           0's end (section 2.2, "at the stage transition")
eq. 2.28   ``L_sw,ds(T2) = L0_ds``
target     ``L = value`` (trajectory A) or ``L / (T1 + T2) = value`` (B, C, D)
=========  ==============================================================================

Cost (section 2.2 names the two terms, not their form; ours):

``J = CoT + w / T1 * int_0^T1 (y_swFoot / h_obs)^2 dt``

with ``CoT = (int_0^T1 (|P_st| + |P_leg| + |P_foot|) dt + int_0^T2 (|P_st| + |P_sw|) dt)
/ (m g L)``, the absolute power of every spring (force times the rate of its own
deflection coordinate) per weight and distance: the work actuators would have to do to
produce the template's spring forces, the quantity the thesis compares with the tracking
robot's CoT in section 2.4. ``|P|`` is made smooth with slacks ``P = s+ - s-``, ``s+-, >= 0``
(their sum is integrated). ``w = settings.foot_weight``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.optimize import (
    BoundaryConstraint,
    Duration,
    Dynamics,
    Integrand,
    Link,
    PathConstraint,
    Phase,
    Problem,
)
from bipedcli.optimize.slipsl.settings import PARAM_NAMES, SlipslSettings

#: Names of the optimized parameters ``p`` (model parameters, then the step length).
P_NAMES = (*PARAM_NAMES, "step_length")
#: Units of ``p``.
P_UNITS = ("N/m", "N/m", "Nm/rad", "N/m", "m", "m", "m", "rad", "m")
#: State names of the two phases.
SS_STATES = ("x_M", "y_M", "theta", "r", "dx_M", "dy_M", "dtheta", "dr")
DS_STATES = ("x_CoM", "y_CoM", "dx_CoM", "dy_CoM")
SS_UNITS = ("m", "m", "rad", "m", "m/s", "m/s", "rad/s", "m/s")
DS_UNITS = ("m", "m", "m/s", "m/s")
#: Spring power slacks per phase (positive parts, then negative parts).
SS_SPRINGS = ("stance", "swing_leg", "swing_foot")
DS_SPRINGS = ("stance", "swing")


def _model_p(p: ca.SX) -> ca.SX:
    return p[: len(PARAM_NAMES)]


def single_stance_pieces(model: SLIPSLModel, x: ca.SX, xdot: ca.SX, p: ca.SX
                         ) -> dict[str, ca.SX]:
    """Single stance expressions (stance foot at x = 0) used by the constraints and the cost.

    Parameters
    ----------
    model : SLIPSLModel
        The template.
    x, xdot : casadi.SX
        State ``[q; qdot]`` and its collocation derivative.
    p : casadi.SX
        Optimized parameters (:data:`P_NAMES`).

    Returns
    -------
    dict of str to casadi.SX
        ``residual`` (dynamics), ``com``, ``com_vel``, ``com_acc`` (m, m/s, m/s^2), ``foot``,
        ``foot_vel`` (m, m/s), ``L_st`` (m), ``power`` (W, three springs).
    """
    f = model.fn
    pm = _model_p(p)
    q, qdot, qddot = x[:4], x[4:], xdot[4:]
    Q = f.spring_force(q, 0.0, pm)
    res = ca.vertcat(xdot[:4] - qdot, f.mass_matrix(q, pm) @ qddot + f.bias(q, qdot, pm) - Q)
    tau = f.tau(q, 0.0, pm)
    L_st = f.stance_leg_length(q, 0.0, pm)
    # rates of the spring coordinates L_st, theta, r; spring power = tau_i * rate_i
    rates = ca.vertcat(ca.jtimes(L_st, q, qdot), qdot[2], qdot[3])
    return {
        "residual": res,
        "com": f.com(q, pm),
        "com_vel": f.com_velocity(q, qdot, pm),
        "com_acc": f.com_acceleration(q, qdot, qddot, pm),
        "foot": f.swing_foot(q, pm),
        "foot_vel": f.swing_foot_velocity(q, qdot, pm),
        "L_st": L_st,
        "power": tau * rates,
    }


def double_stance_pieces(model: SLIPSLModel, x: ca.SX, p: ca.SX) -> dict[str, ca.SX]:
    """Double stance expressions (feet at ``[L, 0]``).

    Returns
    -------
    dict of str to casadi.SX
        ``xdot`` (explicit dynamics), ``L`` (leg lengths ``[L_st, L_sw]``, m), ``power``
        (W, the two leg springs).
    """
    f = model.fn
    pm = _model_p(p)
    z, zdot = x[:2], x[2:]
    feet = ca.vertcat(p[len(PARAM_NAMES)], 0.0)
    lengths = f.ds_leg_lengths(z, feet, pm)
    k0, L0 = pm[PARAM_NAMES.index("k0_ds")], pm[PARAM_NAMES.index("L0_ds")]
    rates = ca.vertcat(ca.jtimes(lengths[0], z, zdot), ca.jtimes(lengths[1], z, zdot))
    power = k0 * (L0 - lengths) * rates
    return {"xdot": ca.vertcat(zdot, f.ds_forward_dynamics(z, zdot, feet, pm)), "L": lengths,
            "power": power}


def slipsl_problem(model: SLIPSLModel, st: SlipslSettings) -> Problem:
    """The periodic one-step SLIP-SL problem of section 2.2.

    Parameters
    ----------
    model : SLIPSLModel
        The template (Table 2.1 constants).
    st : SlipslSettings
        Constraint values (eqs. 2.17-2.28) and grid.

    Returns
    -------
    Problem
        Two phases of ``st.nodes`` elements each; parameters :data:`P_NAMES`; constant
        ``target`` (m or m/s, per ``st.target``).
    """
    inf = np.inf
    x = ca.SX.sym("x", 8)
    xd = ca.SX.sym("xdot", 8)
    p = ca.SX.sym("p", len(P_NAMES))
    ss = single_stance_pieces(model, x, xd, p)
    pm = _model_p(p)
    n_ss, n_ds = len(SS_SPRINGS), len(DS_SPRINGS)

    def fn(name: str, ins: list[ca.SX], out: ca.SX) -> ca.Function:
        return ca.Function(name, ins, [out])

    d_obs, w_obs, h_obs = st.obstacle
    zs = ca.SX.sym("s", 2 * n_ss)
    path_ss = [
        PathConstraint(fn("ss_spring_compression", [x, p], ss["L_st"] - pm[4]), ub=0.0,
                       args=("x", "p"), name="eq2.18 stance spring compressed"),
        PathConstraint(fn("ss_com_height", [x, p], ss["com"][1]), lb=st.y_com[0],
                       ub=st.y_com[1], args=("x", "p"), name="eq2.19 CoM height"),
        PathConstraint(fn("foot_above_ground", [x, p], ss["foot"][1]), lb=0.0,
                       args=("x", "p"), name="eq2.20 swing foot above ground"),
        PathConstraint(fn("obstacle", [x, p], ((ss["foot"][0] - d_obs) / w_obs) ** 2
                          + (ss["foot"][1] / h_obs) ** 2), lb=1.0,
                       args=("x", "p"), name="eq2.21 obstacle"),
        PathConstraint(fn("foot_forward", [x, p], ss["foot_vel"][0]), lb=st.swing_xdot_min,
                       args=("x", "p"), name="eq2.22 swing foot forward"),
        PathConstraint(fn("com_yddot", [x, xd, p], ss["com_acc"][1]), ub=st.com_yddot_max,
                       args=("x", "xdot", "p"), name="eq2.23 CoM not accelerating up"),
        PathConstraint(fn("ss_power_split", [x, xd, zs, p],
                          ss["power"] - (zs[:n_ss] - zs[n_ss:])), lb=0.0, ub=0.0,
                       args=("x", "xdot", "z", "p"), name="spring power split"),
    ]
    integrals_ss = {
        "abs_work": Integrand(fn("ss_abs_power", [zs], ca.sum1(zs)), args=("z",)),
        "foot_height2": Integrand(fn("foot_height2", [x, p], (ss["foot"][1] / h_obs) ** 2),
                                  args=("x", "p")),
    }
    phase_ss = Phase(
        nx=8, nu=0, n_intervals=st.nodes,
        dynamics=Dynamics.residual(fn("ss_dynamics", [x, xd, p], ss["residual"]),
                                   args=("x", "xdot", "p")),
        duration=Duration(lb=st.t_ss[0], ub=st.t_ss[1], guess=0.3),
        nz=2 * n_ss, z_lb=0.0,
        x_lb=[-2.0, 0.0, st.theta[0], st.r[0], -inf, -inf, -inf, -inf],
        x_ub=[2.0, 2.0, st.theta[1], st.r[1], inf, inf, inf, inf],
        path=path_ss, integrals=integrals_ss, name="single stance",
        state_names=list(SS_STATES),
        z_names=[f"P_{s}_{sgn}" for sgn in ("pos", "neg") for s in SS_SPRINGS],
    )

    z4 = ca.SX.sym("z", 4)
    ds = double_stance_pieces(model, z4, p)
    zd = ca.SX.sym("s", 2 * n_ds)
    path_ds = [
        PathConstraint(fn("ds_spring_compression", [z4, p], ds["L"] - pm[5]), ub=0.0,
                       args=("x", "p"), name="eq2.18 leg springs compressed"),
        PathConstraint(fn("ds_com_height", [z4], z4[1]), lb=st.y_com[0], ub=st.y_com[1],
                       args=("x",), name="eq2.19 CoM height"),
        PathConstraint(fn("ds_power_split", [z4, zd, p], ds["power"] - (zd[:n_ds] - zd[n_ds:])),
                       lb=0.0, ub=0.0, args=("x", "z", "p"), name="spring power split"),
    ]
    phase_ds = Phase(
        nx=4, nu=0, n_intervals=st.nodes,
        dynamics=Dynamics.explicit(fn("ds_dynamics", [z4, p], ds["xdot"]), args=("x", "p")),
        duration=Duration(lb=st.t_ds[0], ub=st.t_ds[1], guess=0.08),
        nz=2 * n_ds, z_lb=0.0,
        x_lb=[-2.0, 0.0, -inf, -inf], x_ub=[3.0, 2.0, inf, inf],
        path=path_ds,
        integrals={"abs_work": Integrand(fn("ds_abs_power", [zd], ca.sum1(zd)), args=("z",))},
        name="double stance", state_names=list(DS_STATES),
        z_names=[f"P_{s}_{sgn}" for sgn in ("pos", "neg") for s in DS_SPRINGS],
    )

    touchdown = fn("touchdown", [x, p], ca.vertcat(ss["com"], ss["com_vel"]))
    xs = ca.SX.sym("x", 8)
    sw = fn("swing_foot_state", [xs, p], ca.vertcat(
        model.fn.swing_foot(xs[:4], _model_p(p)),
        model.fn.swing_foot_velocity(xs[:4], xs[4:], _model_p(p))))
    com_state = fn("com_state", [xs, p], ca.vertcat(
        model.fn.com(xs[:4], _model_p(p)),
        model.fn.com_velocity(xs[:4], xs[4:], _model_p(p))))
    iL = len(PARAM_NAMES)

    def L_of(ep):
        return ep.p[iL]

    boundary = [
        BoundaryConstraint(lambda ep: sw(ep.x0[0], ep.p)[1:4], 0.0, 0.0,
                           name="eq2.24 swing foot at rest on the ground at lift-off"),
        BoundaryConstraint(lambda ep: sw(ep.xT[0], ep.p)[1], 0.0, 0.0,
                           name="eq2.24 swing foot on the ground at touch-down"),
        BoundaryConstraint(lambda ep: sw(ep.xT[0], ep.p)[0] + sw(ep.x0[0], ep.p)[0], 0.0, 0.0,
                           name="eq2.25 cyclic step length"),
        BoundaryConstraint(lambda ep: sw(ep.xT[0], ep.p)[0] - L_of(ep), 0.0, 0.0,
                           name="step length definition"),
        BoundaryConstraint(lambda ep: com_state(ep.x0[0], ep.p)[0] - (ep.xT[1][0] - L_of(ep)),
                           0.0, 0.0, name="eq2.26 cyclic main-body offset"),
        BoundaryConstraint(lambda ep: com_state(ep.x0[0], ep.p)[1:4] - ep.xT[1][1:4], 0.0, 0.0,
                           name="eq2.27 cyclic CoM height and velocity"),
        BoundaryConstraint(lambda ep: ca.norm_2(ep.xT[1][:2]) - ep.p[5], 0.0, 0.0,
                           name="eq2.28 trailing leg at free length at lift-off"),
    ]
    if st.target == "step_length":
        boundary.append(BoundaryConstraint(lambda ep: L_of(ep) - ep.const("target"), 0.0, 0.0,
                                           name="target step length"))
    else:
        boundary.append(BoundaryConstraint(
            lambda ep: L_of(ep) - ep.const("target") * (ep.T[0] + ep.T[1]), 0.0, 0.0,
            name="target average speed"))
    weight = model.mass * model.constants["g"]
    w_foot = float(st.foot_weight)

    def objective(ep):
        work = ep.integrals[0]["abs_work"] + ep.integrals[1]["abs_work"]
        cot = work / (weight * L_of(ep))
        return cot + w_foot * ep.integrals[0]["foot_height2"] / ep.T[0]

    p_lb, p_ub = st.param_bounds()
    return Problem(
        phases=[phase_ss, phase_ds], param_names=P_NAMES,
        p_lb=[*p_lb, st.step_length[0]], p_ub=[*p_ub, st.step_length[1]],
        constants={"target": float(st.value)},
        links=[Link(src=0, dst=1, reset=touchdown)],
        boundary=boundary, objective=objective, name=f"slipsl_{st.target}",
    )
