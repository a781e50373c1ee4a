"""Transcription-ready 5-link gait problems (thesis chapters 4, 5 and 6).

:func:`walking_problem` turns a :class:`~bipedcli.models.biped.FiveLinkModel` and
:class:`~bipedcli.optimize.gaits.settings.GaitSettings` into a one-phase periodic
:class:`~bipedcli.optimize.Problem` (single stance, instantaneous double stance through the
reset map, eq. 4.21); :func:`stepdown_problem` builds the chapter 6 stepping-down trajectory
that continues from a walking gait's final state (section 6.2.2).

State ``x = [q; qdot]``; dynamics are imposed implicitly, ``M(q) qddot = S u + tau(q, u) -
(C qdot + G)`` (eqs. 4.12 / 5.1 / 6.1), which avoids inverting M symbolically. Optimized
parameters are ``kappa_bar`` and ``r`` when the model has biarticular springs (eq. 4.22); the
spring set points and ``r_h`` stay at the model's values.

Power in the specific resistance (eq. 4.24) is each actuator's torque times the rate of its
own joint angle (relative joint velocity: knee and hip flexion rates, the stance shank's
absolute rate for the ankle), made smooth with positive/negative power slacks
``u_i w_i = s_i+ - s_i-``, ``s_i+-, >= 0``, whose sum is integrated.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from bipedcli.models.biped import FiveLinkModel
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
from bipedcli.optimize.gaits.settings import GaitSettings

#: Index of each joint torque's joint in ``m.fn.joint_angles`` (ankle, knee_st, hip_sw,
#: knee_sw, hip_st), by input name.
_JOINT_OF_INPUT = {"u_ankle": 0, "u_knee_st": 1, "u_hip_sw": 2, "u_knee_sw": 3, "u_hip_st": 4}


@dataclass
class GaitSymbols:
    """Symbols and model expressions shared by the gait problems."""

    model: FiveLinkModel
    n_q: int
    n_u: int
    x: ca.SX
    xdot: ca.SX
    u: ca.SX
    p: ca.SX
    c: ca.SX
    p_model: ca.SX
    joint_u: list[int]  # input indices that are joint torques
    joint_idx: list[int]  # their joint in joint_angles


def _symbols(model: FiveLinkModel, optimize_ba: bool, constant_names: tuple[str, ...]
             ) -> GaitSymbols:
    n_q, n_u = model.n_q, model.n_u
    x = ca.SX.sym("x", 2 * n_q)
    xdot = ca.SX.sym("xdot", 2 * n_q)
    u = ca.SX.sym("u", n_u)
    p = ca.SX.sym("p", 2 if optimize_ba else 0)
    c = ca.SX.sym("c", len(constant_names))
    pd = [float(v) for v in model.p_default]
    p_model = ca.vertcat(p[0], p[1], *pd[2:]) if optimize_ba else ca.DM(pd)
    joint_u = [i for i, n in enumerate(model.u_names) if n in _JOINT_OF_INPUT]
    joint_idx = [_JOINT_OF_INPUT[model.u_names[i]] for i in joint_u]
    return GaitSymbols(model, n_q, n_u, x, xdot, u, p, c, ca.SX(p_model), joint_u, joint_idx)


def _fn(name: str, s: GaitSymbols, args: tuple[str, ...], out: ca.SX) -> ca.Function:
    sym = {"x": s.x, "xdot": s.xdot, "u": s.u, "p": s.p, "c": s.c}
    return ca.Function(name, [sym[a] for a in args], [out])


def _pieces(s: GaitSymbols) -> dict[str, ca.SX]:
    """Model expressions in the problem's symbols."""
    f = s.model.fn
    q, qdot = s.x[: s.n_q], s.x[s.n_q:]
    pm = s.p_model
    phi = f.joint_angles(q, pm)
    phidot = ca.jtimes(phi, q, qdot)
    sw = f.swing_foot(q, pm)
    swdot = f.swing_foot_velocity(q, qdot, pm)
    alpha = f.alpha(q, pm)
    return {
        "q": q,
        "qdot": qdot,
        "phi": phi,
        "phidot": phidot,
        "sw": sw,
        "swdot": swdot,
        "alphadot": ca.jtimes(alpha, q, qdot),
        "comdot": f.com_velocity(q, qdot, pm),
    }


def _dynamics(s: GaitSymbols) -> Dynamics:
    f = s.model.fn
    q, qdot = s.x[: s.n_q], s.x[s.n_q:]
    pm = s.p_model
    qddot = s.xdot[s.n_q:]
    rhs = f.input_matrix(q, pm) @ s.u + f.spring_torque(q, s.u, pm) - f.bias(q, qdot, pm)
    res = ca.vertcat(s.xdot[: s.n_q] - qdot, f.mass_matrix(q, pm) @ qddot - rhs)
    return Dynamics.residual(_fn("implicit_dynamics", s, ("x", "xdot", "u", "p"), res))


def _reset_fn(s: GaitSymbols) -> ca.Function:
    q, qdot = s.x[: s.n_q], s.x[s.n_q:]
    q_plus, qdot_plus = s.model.fn.reset(q, qdot, s.p_model)
    return _fn("reset", s, ("x", "p"), ca.vertcat(q_plus, qdot_plus))


def _common_path(s: GaitSymbols, st: GaitSettings, e: dict[str, ca.SX],
                 swing_above_ground: bool, swing_forward: bool) -> list[PathConstraint]:
    """Path constraints shared by walking and stepping-down (chapters 4-6)."""
    inf = np.inf
    path = [
        PathConstraint(_fn("knees", s, ("x", "p"), ca.vertcat(e["phi"][1], e["phi"][3])),
                       lb=[st.knee_st[0], st.knee_sw[0]], ub=[st.knee_st[1], st.knee_sw[1]],
                       args=("x", "p"), name="knee flexion"),
        PathConstraint(_fn("torso", s, ("x", "p"), e["q"][4]), lb=st.torso[0],
                       ub=st.torso[1], args=("x", "p"), name="torso angle"),
        PathConstraint(_fn("joint_rates", s, ("x", "p"), _bounded_rates(st, e)),
                       lb=-st.joint_speed, ub=st.joint_speed, args=("x", "p"),
                       name="joint speed"),
    ]
    if st.torque_bounds == "constraint":  # else Phase.u_limits (see _torque_limits)
        joint_tau = s.u[s.joint_u]
        umax = s.c[0]  # constant "torque_limit"
        path.append(PathConstraint(
            _fn("torque", s, ("u", "c"), ca.vertcat(umax - joint_tau, umax + joint_tau)),
            lb=0.0, ub=inf, args=("u", "c"), name="torque limit"))
    d, w, h = st.obstacle
    ell = ((e["sw"][0] - d) / w) ** 2 + (e["sw"][1] / h) ** 2
    path.append(PathConstraint(_fn("obstacle", s, ("x", "p"), ell), lb=1.0, ub=inf,
                               args=("x", "p"), name="swing-foot obstacle"))
    if swing_above_ground:
        path.append(PathConstraint(_fn("swing_y", s, ("x", "p"), e["sw"][1]), lb=0.0, ub=inf,
                                   args=("x", "p"), name="swing foot above ground"))
    if swing_forward and st.swing_xdot_min is not None:
        path.append(PathConstraint(_fn("swing_xdot", s, ("x", "p"), e["swdot"][0]),
                                   lb=st.swing_xdot_min, ub=inf, args=("x", "p"),
                                   name="swing foot forward"))
    if st.com_xdot_min is not None:
        path.append(PathConstraint(_fn("com_xdot", s, ("x", "p"), e["comdot"][0]),
                                   lb=st.com_xdot_min, ub=inf, args=("x", "p"),
                                   name="CoM forward"))
    if st.alpha_dot_min is not None:
        path.append(PathConstraint(_fn("alpha_dot", s, ("x", "p"), e["alphadot"]),
                                   lb=st.alpha_dot_min, ub=inf, args=("x", "p"),
                                   name="alpha rate"))
    q, qdot, qddot = e["q"], e["qdot"], s.xdot[s.n_q:]
    if st.grf_y_min is not None:
        # unilateral contact: the ground can only push on the stance foot (not in the
        # thesis's list, but without it fast gaits "fly" between collocation points)
        fy = s.model.mass * (s.model.params["g"]
                             + s.model.fn.com_acceleration(q, qdot, qddot, s.p_model)[1])
        path.append(PathConstraint(_fn("grf_y", s, ("x", "xdot", "p"), fy), lb=st.grf_y_min,
                                   ub=inf, args=("x", "xdot", "p"), name="vertical GRF"))
    if st.zmp is not None and s.model.actuation == "full":
        zmp = _zmp_expr(s, q, qdot, qddot)
        path.append(PathConstraint(_fn("zmp", s, ("x", "xdot", "u", "p"), zmp),
                                   lb=st.zmp[0], ub=st.zmp[1], args=("x", "xdot", "u", "p"),
                                   name="ZMP in foot"))
    return path


def _bounded_rates(st: GaitSettings, e: dict[str, ca.SX]) -> ca.SX:
    """The rates eq. 4.17 bounds: absolute link rates theta1..theta5 dot, or the actuators'
    joint rates (:attr:`GaitSettings.rate_bound`), rad/s."""
    return e["qdot"][:5] if st.rate_bound == "absolute" else e["phidot"]


def _zmp_expr(s: GaitSymbols, q: ca.SX, qdot: ca.SX, qddot: ca.SX) -> ca.SX:
    """ZMP x from the ankle torque and the vertical GRF, using the collocated qddot.

    The vertical ground reaction is ``F_y = m (g + yddot_CoM)``; the ZMP of a flat foot under
    a pinned ankle at the origin is ``x_zmp = -u_ankle / F_y`` (the foot pushes back on the
    shank with the ankle torque). Using the collocation polynomial's qddot keeps the
    expression free of M^-1.
    """
    f = s.model.fn
    pm = s.p_model
    acc = f.com_acceleration(q, qdot, qddot, pm)
    g = s.model.params["g"]
    fy = s.model.mass * (g + acc[1])
    u_ankle = s.u[s.model.u_names.index("u_ankle")]
    return -u_ankle / fy


def _power_slacks(s: GaitSymbols, e: dict[str, ca.SX], z: ca.SX) -> ca.SX:
    """Residual ``u_i w_i - (s_i+ - s_i-)`` of the positive/negative power split."""
    n = len(s.joint_u)
    power = s.u[s.joint_u] * e["phidot"][s.joint_idx]
    return power - (z[:n] - z[n:])


def _torque_limits(s: GaitSymbols, st: GaitSettings) -> dict[int, str]:
    """``|u_i| <= torque_limit`` as input-variable bounds (``torque_bounds = "variable"``)."""
    return {i: "torque_limit" for i in s.joint_u} if st.torque_bounds == "variable" else {}


def constant_names() -> tuple[str, ...]:
    """NLP parameters of every gait problem (values change without rebuilding)."""
    return ("torque_limit", "step_length")


def walking_problem(model: FiveLinkModel, st: GaitSettings, optimize_ba: bool) -> Problem:
    """The periodic one-step walking problem of chapters 4-6.

    Parameters
    ----------
    model : FiveLinkModel
        Pinned 5-link model (any actuation, with or without springs / wobbling mass).
    st : GaitSettings
        Constraint settings (see :func:`~bipedcli.optimize.gaits.settings.settings_for`).
    optimize_ba : bool
        Optimize ``kappa_bar`` [Nm] and ``r`` [-] with the trajectory (model must have springs).

    Returns
    -------
    Problem
        One phase of ``st.nodes`` elements; constants ``torque_limit`` [Nm] and
        ``step_length`` [m].
    """
    cn = constant_names()
    s = _symbols(model, optimize_ba, cn)
    e = _pieces(s)
    n_j = len(s.joint_u)
    use_sr = st.criterion == "min-sr"
    nz = 2 * n_j if use_sr else 0
    z = ca.SX.sym("z", nz)
    path = _common_path(s, st, e, swing_above_ground=True, swing_forward=True)
    integrals = {
        "effort": Integrand(_fn("uu", s, ("u",), ca.sumsqr(s.u[s.joint_u])), args=("u",)),
    }
    if use_sr:
        split = ca.Function("power_split", [s.x, s.u, z, s.p], [_power_slacks(s, e, z)])
        path.append(PathConstraint(split, lb=0.0, ub=0.0, args=("x", "u", "z", "p"),
                                   name="power split"))
        integrals["abs_work"] = Integrand(ca.Function("abs_power", [z], [ca.sum1(z)]),
                                          args=("z",))
    x_lb = np.full(2 * s.n_q, -np.inf)
    x_ub = np.full(2 * s.n_q, np.inf)
    if "x_wm" in model.q_names:
        i = model.q_names.index("x_wm")
        x_lb[i], x_ub[i] = 0.0, model.params["l5"]  # eq. 5.25
    duration = (Duration(fixed=st.step_time) if st.step_time is not None
                else Duration(lb=st.t_bounds[0], ub=st.t_bounds[1], guess=0.6))
    phase = Phase(
        nx=2 * s.n_q, nu=s.n_u, n_intervals=st.nodes, dynamics=_dynamics(s),
        duration=duration, nz=nz, z_lb=0.0 if nz else None, x_lb=x_lb, x_ub=x_ub,
        u_limits=_torque_limits(s, st), path=path, integrals=integrals, name="single stance",
        state_names=[*model.q_names, *(f"d{n}" for n in model.q_names)],
        input_names=list(model.u_names),
        z_names=[*(f"p_pos_{i}" for i in range(n_j)), *(f"p_neg_{i}" for i in range(n_j))]
        if nz else None,
    )
    sw_fn = ca.Function("swing_end", [s.x, s.p], [e["sw"], e["swdot"]])
    boundary = [
        BoundaryConstraint(lambda ep: sw_fn(ep.xT[0], ep.p)[0][1], 0.0, 0.0,
                           name="touch-down on the ground"),
        BoundaryConstraint(lambda ep: sw_fn(ep.xT[0], ep.p)[0][0] - ep.const("step_length"),
                           0.0, 0.0, name="step length"),
    ]
    # The path constraints hold at the collocation points, which are interior (Legendre);
    # the knee bounds are also imposed at both ends, so a stepping-down gait that starts at
    # x(T) starts feasible.
    knees = ca.Function("knees_end", [s.x, s.p], [ca.vertcat(e["phi"][1], e["phi"][3])])
    knee_lb = [st.knee_st[0], st.knee_sw[0]]
    knee_ub = [st.knee_st[1], st.knee_sw[1]]
    boundary += [
        BoundaryConstraint(lambda ep: knees(ep.x0[0], ep.p), knee_lb, knee_ub,
                           name="knee flexion at lift-off"),
        BoundaryConstraint(lambda ep: knees(ep.xT[0], ep.p), knee_lb, knee_ub,
                           name="knee flexion at touch-down"),
    ]
    if st.end_ydot_max is not None:
        boundary.append(BoundaryConstraint(lambda ep: sw_fn(ep.xT[0], ep.p)[1][1], -np.inf,
                                           st.end_ydot_max, name="touch-down ydot"))
    if st.end_xdot_max is not None:
        boundary.append(BoundaryConstraint(lambda ep: sw_fn(ep.xT[0], ep.p)[1][0], -np.inf,
                                           st.end_xdot_max, name="touch-down xdot"))
    weight = model.mass * model.params["g"]

    def objective(ep):
        if st.criterion == "min-sr":
            return ep.integrals[0]["abs_work"] / (weight * ep.const("step_length"))  # eq. 4.24
        if st.criterion == "max-speed":
            return ep.T[0]  # eq. 5.17: fixed step length, minimal T
        return ep.integrals[0]["effort"]  # eq. 6.12 (and regularised min-torque feasibility)

    pnames = ("kappa_bar", "r") if optimize_ba else ()
    p0 = [float(model.p_default[0]), float(model.p_default[1])] if optimize_ba else None
    return Problem(
        phases=[phase], param_names=pnames,
        p_lb=[st.kappa_bar[0], st.r[0]] if optimize_ba else None,
        p_ub=[st.kappa_bar[1], st.r[1]] if optimize_ba else None,
        p_guess=p0,
        constants={"torque_limit": st.torque_limit, "step_length": st.step_length},
        links=[Link(src=0, dst=0, reset=_reset_fn(s))],
        boundary=boundary, objective=objective, name=f"walk_ch{st.chapter}",
    )


def stepdown_problem(model: FiveLinkModel, st: GaitSettings, x_start: np.ndarray,
                     drop: tuple[float, float]) -> Problem:
    """The stepping-down trajectory of section 6.2.2.

    Parameters
    ----------
    model : FiveLinkModel
        The walking gait's model, springs at the walking gait's optimized values.
    st : GaitSettings
        The walking gait's settings (common constraints).
    x_start : numpy.ndarray
        Walking gait's final (pre-impact) state ``x(T)`` [rad, rad/s].
    drop : tuple of float
        Bounds on the final swing-foot height, m (thesis: -0.11 to -0.10).

    Returns
    -------
    Problem
        One phase starting at ``x_start``; constants as :func:`walking_problem`.
    """
    s = _symbols(model, False, constant_names())
    e = _pieces(s)
    path = _common_path(s, st, e, swing_above_ground=False, swing_forward=False)
    path.append(PathConstraint(_fn("swing_y_low", s, ("x", "p"), e["sw"][1]), lb=drop[0],
                               ub=np.inf, args=("x", "p"), name="swing foot above drop"))
    x0 = np.asarray(x_start, dtype=float)
    phase = Phase(
        nx=2 * s.n_q, nu=s.n_u, n_intervals=st.nodes, dynamics=_dynamics(s),
        duration=Duration(lb=0.05, ub=st.t_bounds[1], guess=0.3), x0_lb=x0, x0_ub=x0,
        u_limits=_torque_limits(s, st), path=path,
        integrals={"effort": Integrand(_fn("uu", s, ("u",), ca.sumsqr(s.u[s.joint_u])),
                                       args=("u",))},
        name="stepping down",
        state_names=[*model.q_names, *(f"d{n}" for n in model.q_names)],
        input_names=list(model.u_names),
    )
    sw_fn = ca.Function("swing_end", [s.x], [e["sw"], e["swdot"]])
    boundary = [
        BoundaryConstraint(lambda ep: sw_fn(ep.xT[0])[0][1], drop[0], drop[1],
                           name="landing height"),
        BoundaryConstraint(lambda ep: sw_fn(ep.xT[0])[0][0] - ep.const("step_length"), 0.0,
                           0.0, name="step length"),
        BoundaryConstraint(lambda ep: sw_fn(ep.xT[0])[1][1], -np.inf,
                           st.end_ydot_max if st.end_ydot_max is not None else -0.2,
                           name="landing ydot"),
        BoundaryConstraint(lambda ep: sw_fn(ep.xT[0])[1][0], -np.inf,
                           st.end_xdot_max if st.end_xdot_max is not None else 0.0,
                           name="landing xdot"),
    ]
    return Problem(
        phases=[phase],
        constants={"torque_limit": st.torque_limit, "step_length": st.step_length},
        boundary=boundary, objective=lambda ep: ep.integrals[0]["effort"],
        name=f"stepdown_ch{st.chapter}",
    )
