"""Chapter 7 controllers: joint tracking and variable-stiffness biarticular springs.

The robot is the underactuated 5-link biped of Table 7.1 with variable-stiffness biarticular
springs, ``five_link(preset="table_2_3", actuation="under", biarticular={"kappa": 75e3,
"r": 2.0}, variable_stiffness=True)``: four joint torques ``u = [u_knee_st, u_hip_sw,
u_knee_sw, u_hip_st]`` [Nm] (eq. 7.3) and two stiffness inputs ``u_ba = [u_ba_st, u_ba_sw]``
[N/m] (eq. 7.4), spring stiffness ``kappa + u_ba`` (eq. 7.6).

Trajectory tracking (section 7.2.1)
    The outputs are the four actuated joint angles ``phi_a = T q`` (knee and hip flexions,
    docs/conventions.md): the thesis's ``T`` "maps the generalized coordinates to the
    actuated ones", and its eq. 7.6 gives the unactuated coordinate no spring torque, so its
    ``theta2..theta5`` are the actuated joints. ``y = T (q* - q)`` (eq. 7.20),
    ``v = Kp y + Kd ydot`` (eq. 7.19).

    * Single stance, eq. 7.18: ``u = (T M^-1 S)^-1 (v + T M^-1 (H - tau(u_ba)))``, so that
      ``T qddot = v`` whatever the springs do.
    * Double stance, eq. 7.21: ``u = v`` (PD torques, the gains read as Nm/rad and Nm s/rad).
      Not in the thesis (``ds_control``, :data:`DS_CONTROLS`): ``pd-gravity``
      ``u = v + g u_g`` with ``S u_g + J_c^T lam_g = G`` and ``lam_g`` along the rear leg
      (foot -> CoM); ``fl``: ``u`` minimizes ``|T qddot - v|`` under eqs. 7.15-7.17 with the
      spring torques compensated (the 4 outputs have 3 degrees of freedom), the internal
      force fixed by the rear foot's force along the rear leg; ``u = g u_fl + (1 - g) v``.
      ``g`` = ``P[P_LAYOUT["g_scale"]]`` (1 unless faded in).

    Torques are clipped to ``[-u_max, u_max]`` after the control law; the plant sees the
    clipped torque. A push ``F`` [N] at the hip enters the plant only (``J_hip^T F``).

Plant
    Single stance ``M qddot + H = S u + tau(u_ba) + J_hip^T F`` (eq. 7.1, stance foot pinned);
    double stance with the second ("swing", after relabelling the rear) foot held by
    ``J_c qddot + Jdot_c qdot = 0`` and its force ``lam`` (eqs. 7.14-7.17).

Variable stiffness controller (section 7.2.3)
    Potential-energy ratios ``p_i = PE_i^var / PE_i^nom`` of the VSLIP-SL springs
    (eqs. 7.26-7.35) and ``u_i = C p_i kappa`` (eq. 7.36), see :func:`energy_ratios_ss`,
    :func:`energy_ratios_ds`, :func:`stiffness_inputs` and docs/vsba.md for the reading of
    eq. 7.36 (``law``) and the guard of ``p`` where ``PE_nom -> 0``.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.models.chain import spd_solve

#: Eq. 7.37 gains (same for every actuated joint): Nm/rad and Nm s/rad in double stance
#: (``u = v``), 1/s^2 and 1/s in single stance (``T qddot = v``).
KP = 1000.0
KD = 75.0
#: Eq. 7.36 reduction constant and Table 7.1 spring: kappa [N/m], lever ratio r [-].
C_REDUCTION = 0.5
KAPPA = 75e3
LEVER_RATIO = 2.0
#: Readings of eq. 7.36 (docs/vsba.md): ``deviation``: ``u = C (p - 1) kappa`` (no change
#: at p = 1); ``literal``: ``u = C p kappa`` as printed.
STIFFNESS_LAWS = ("deviation", "literal")
#: Physical stiffness range of each variable-stiffness spring (docs/vsba.md, "Physical
#: stiffness"): ``0 <= kappa + u_ba <= STIFFNESS_MAX_RATIO * kappa``. Not in the thesis
#: (eq. 7.36 is unbounded); a stiffness is never negative, and the upper bound is the range
#: symmetric about the nominal spring (room for the same stiffening as softening), a modest
#: range for a variable-ratio-lever actuator (AwAS-II, Jafari et al., IEEE/ASME Trans.
#: Mechatronics 19(1), 2014: from zero up to a maximum set by its spring and lever).
STIFFNESS_MAX_RATIO = 2.0
#: Default regularization of the energy ratio, J: ``p = (PE_var + eps) / (PE_nom + eps)``.
PE_EPS = 1e-3
#: Double stance tracking laws (docs/vsba.md, "Double stance control"; only ``pd`` is in the
#: thesis): ``pd`` eq. 7.21 as written (``u = v``); ``pd-gravity``: ``u = v + u_g`` with
#: ``u_g`` the static holding torques of gravity in the closed chain (ground forces along
#: the legs, foot -> CoM, as the template's; springs not compensated); ``fl``: eq. 7.18's
#: feedback linearization with the constrained dynamics of eqs. 7.15-7.17 (least squares on
#: the 4 outputs of the 3-DOF chain; rear foot force along the rear leg).
DS_CONTROLS = ("pd", "pd-gravity", "fl")

#: Flat parameter vector of the closed-loop functions (``g_scale``: weight of the double
#: stance compensation of ``pd-gravity`` / ``fl``, 1 by default).
P_LAYOUT = {"q_ref": slice(0, 5), "qd_ref": slice(5, 10), "kp": slice(10, 11),
            "kd": slice(11, 12), "u_max": slice(12, 13), "u_ba": slice(13, 15),
            "push": slice(15, 17), "g_scale": slice(17, 18), "u_qp": slice(18, 22)}
N_P = 22


def robot(kappa: float = KAPPA, r: float = LEVER_RATIO) -> FiveLinkModel:
    """The Table 7.1 robot with variable-stiffness biarticular springs.

    Parameters
    ----------
    kappa : float
        Nominal spring stiffness, N/m (Table 7.1: 75 N/mm).
    r : float
        Lever ratio ``r_h / r_k`` (Table 7.1: 2). The hip lever arm ``r_h`` keeps its
        package default (0.02 m, bipedcli.models.biarticular), so ``r_k = 0.01 m``.

    Returns
    -------
    FiveLinkModel
    """
    from bipedcli.models import five_link

    return five_link(preset="table_2_3", actuation="under",
                     biarticular={"kappa": float(kappa), "r": float(r)},
                     variable_stiffness=True)


def check_model(model: FiveLinkModel) -> None:
    """The chapter 7 controller needs the pinned, underactuated robot with variable springs.

    Raises
    ------
    InputError
        Any other variant.
    """
    if (model.actuation != "under" or not model.variable_stiffness or model.floating_base
            or model.wobbling_mass is not None or model.n_q != 5 or model.n_u != 6):
        raise InputError("the vs-ba controller needs the pinned, underactuated 5-link robot "
                         f"with variable-stiffness biarticular springs; got {model!r}")


def build_vsba(model: FiveLinkModel, ds_control: str = "pd", contact: bool = False
               ) -> dict[str, ca.Function]:
    """CasADi functions of the closed loop in both phases (eqs. 7.1, 7.15-7.21).

    Parameters
    ----------
    model : FiveLinkModel
        See :func:`check_model`.
    ds_control : {"pd", "pd-gravity", "fl"}
        Double stance law (:data:`DS_CONTROLS`).
    contact : bool
        Contact-respecting torques (not in the thesis): in each phase the law's torques
        wherever they keep the feet loaded and within the torque limit, else the closest
        torques that do (:func:`contact_torques`). The torques are then an input,
        ``P["u_qp"]``, and ``ss_qp``/``ds_qp(x, P) -> (H, g, Fy_u, Fy_0, u_law)`` give the QP:
        cost ``0.5 u^T H u + g^T u`` (single stance and ``fl``: the feedback linearization's
        least squares; ``pd``/``pd-gravity``: ``|u - u_law|^2 / 2``) and the vertical ground
        forces ``Fy_u u + Fy_0`` [N] of the feet on the ground (the controller's model: the
        springs known, a push not).

    Returns
    -------
    dict of str to casadi.Function
        ``ss(x, P)`` and ``ds(x, P)`` -> ``(xdot, u, u_raw, tau, R_st, lam, guard, y)``:
        state derivative (``x = [q; qdot]``, rad, rad/s), applied and unsaturated joint
        torques [Nm] (4), spring generalized forces ``tau(u_ba)`` [Nm] (5), ground force on
        the stance foot [N] (2), on the second foot (2; zero in single stance), guards
        ``[swing foot y (m), hip y (m), theta5 (rad)]`` and the tracking error ``y`` [rad]
        (4, eq. 7.20). ``P`` is laid out by :data:`P_LAYOUT`.
    """
    check_model(model)
    if ds_control not in DS_CONTROLS:
        raise InputError(f"double stance control {ds_control!r} unknown; allowed: "
                         f"{', '.join(DS_CONTROLS)}")
    p = ca.DM(model.p_default)
    x = ca.SX.sym("x", 10)
    P = ca.SX.sym("P", N_P)
    q, qd = x[:5], x[5:]
    q_r, qd_r = P[P_LAYOUT["q_ref"]], P[P_LAYOUT["qd_ref"]]
    kp, kd = P[P_LAYOUT["kp"].start], P[P_LAYOUT["kd"].start]
    u_max = P[P_LAYOUT["u_max"].start]
    u_ba = P[P_LAYOUT["u_ba"]]
    F = P[P_LAYOUT["push"]]
    g_scale = P[P_LAYOUT["g_scale"].start]  # weight of the ``pd-gravity`` compensation

    M = model.fn.mass_matrix(q, p)
    H = model.fn.bias(q, qd, p)  # C qdot + G
    S = model.fn.input_matrix(q, p)[:, :4]  # the torque columns (stiffness columns are 0)
    u_full = ca.vertcat(ca.SX.zeros(4), u_ba)
    tau = model.fn.spring_torque(q, u_full, p)  # eq. 7.6
    T = ca.jacobian(model.fn.joint_angles(q, p)[1:5], q)  # actuated joint angles (= S^T)
    pts = model.fn.points(q, p)
    hip, foot = pts[:, 2], pts[:, 4]
    Q_push = ca.mtimes(ca.jacobian(hip, q).T, F)
    Jc = ca.jacobian(foot, q)
    Jcdq = ca.jtimes(ca.mtimes(Jc, qd), q, qd)
    Jcom = ca.jacobian(model.fn.com(q, p), q)
    mass, g = model.mass, model.params["g"]

    def ground(qdd: ca.SX, lam: ca.SX) -> ca.SX:
        acom = ca.mtimes(Jcom, qdd) + ca.jtimes(ca.mtimes(Jcom, qd), q, qd)
        return mass * (acom + ca.vertcat(0, g)) - F - lam

    y = ca.mtimes(T, q_r - q)  # eq. 7.20 on the actuated joints
    ydot = ca.mtimes(T, qd_r - qd)
    v = kp * y + kd * ydot  # eq. 7.19

    u_s = ca.SX.sym("u_s", 4)  # torques of the contact QPs
    u_qp = P[P_LAYOUT["u_qp"]]

    def vertical(qdd_u: ca.SX, lam_u: ca.SX | None) -> tuple[ca.SX, ca.SX]:
        """Vertical ground forces affine in u_s: (d/du, value at u = 0), no push."""
        acom = ca.mtimes(Jcom, qdd_u) + ca.jtimes(ca.mtimes(Jcom, qd), q, qd)
        total = mass * (acom[1] + g)
        fy = total if lam_u is None else ca.vertcat(lam_u[1], total - lam_u[1])
        return ca.jacobian(fy, u_s), ca.substitute(fy, u_s, ca.SX.zeros(4))

    # ---- single stance, eq. 7.18 (spring torques compensated)
    MiS = spd_solve(M, S)
    Mi_h = spd_solve(M, H - tau)
    A_ss = ca.mtimes(T, MiS)
    b_ss = v + ca.mtimes(T, Mi_h)
    u_law_ss = ca.solve(A_ss, b_ss)
    u_raw_ss = u_law_ss
    qp_fns: dict[str, ca.Function] = {}
    ins, names = [x, P], ["x", "P"]
    qp_names = ["H", "g", "Fy_u", "Fy_0", "u_law"]
    if contact:  # least |T qdd - v| with the stance foot loaded
        Fy_u, Fy_0 = vertical(ca.mtimes(MiS, u_s) - Mi_h, None)
        qp_fns["ss_qp"] = ca.Function("vsba_ss_qp", ins, [
            ca.mtimes(A_ss.T, A_ss), -ca.mtimes(A_ss.T, b_ss), Fy_u, Fy_0, u_law_ss],
            names, qp_names)
        u_raw_ss = u_qp
    u_ss = ca.fmin(ca.fmax(u_raw_ss, -u_max), u_max)
    qdd_ss = spd_solve(M, ca.mtimes(S, u_ss) + tau - H + Q_push)  # eq. 7.1 + push
    R_ss = ground(qdd_ss, ca.SX.zeros(2))

    # ---- double stance, eqs. 7.15-7.17, 7.21
    MiJt = spd_solve(M, Jc.T)
    if ds_control == "pd":
        u_raw_ds = v  # eq. 7.21
    elif ds_control == "pd-gravity":
        # static holding torques S u_g + Jc^T lam = G with the rear foot's force along the
        # rear leg (foot -> CoM), as the template's springs: both ground forces point at the
        # CoM, which fixes the internal squeeze between the feet
        G = model.fn.bias(q, ca.SX.zeros(5), p)
        d_rear = model.fn.com(q, p) - foot
        A = ca.horzcat(S, ca.mtimes(Jc.T, d_rear))
        u_raw_ds = v + g_scale * ca.solve(A, G)[:4]
    # constrained dynamics qdd = a_u u + a_0, lam = l_u u + l_0 (eqs. 7.15-7.17, springs
    # compensated as in eq. 7.18)
    Mi_b = spd_solve(M, tau - H)
    W = ca.solve(ca.mtimes(Jc, MiJt), ca.SX.eye(2))
    l_u = -ca.mtimes(W, ca.mtimes(Jc, MiS))
    l_0 = -ca.mtimes(W, ca.mtimes(Jc, Mi_b) + Jcdq)
    a_u = MiS + ca.mtimes(MiJt, l_u)
    a_0 = Mi_b + ca.mtimes(MiJt, l_0)
    if ds_control == "fl":
        # minimize |T qdd - v|^2 (4 outputs, 3 degrees of freedom); the remaining internal
        # force between the feet (no effect on the motion) is fixed by the rear foot's force
        # along the rear leg (foot -> CoM)
        B = ca.mtimes(T, a_u)
        r_v = v - ca.mtimes(T, a_0)
        d_rear = model.fn.com(q, p) - foot
        n_rear = ca.vertcat(-d_rear[1], d_rear[0])  # normal to the rear leg
        c_u = ca.mtimes(n_rear.T, l_u)
        # both terms can vanish together (the constraint only fixes the internal force), so
        # the weighted normal equations give the constrained least squares exactly for any
        # weight; w2 balances the two terms' scales (an SPD system, better conditioned than
        # the KKT system)
        BtB = ca.mtimes(B.T, B)
        w2 = ca.trace(BtB) / ca.mtimes(c_u, c_u.T)
        u_fl = spd_solve(BtB + w2 * ca.mtimes(c_u.T, c_u),
                         ca.mtimes(B.T, r_v) - w2 * c_u.T * ca.mtimes(n_rear.T, l_0))
        u_raw_ds = g_scale * u_fl + (1 - g_scale) * v  # faded in from eq. 7.21 (g_scale)
    if contact:  # the law's torques wherever both feet stay loaded
        Fy_u, Fy_0 = vertical(ca.mtimes(a_u, u_s) + a_0, ca.mtimes(l_u, u_s) + l_0)
        if ds_control == "fl":  # its least squares (same normal equations; not faded)
            H_ds = BtB + w2 * ca.mtimes(c_u.T, c_u)
            g_ds = -(ca.mtimes(B.T, r_v) - w2 * c_u.T * ca.mtimes(n_rear.T, l_0))
            u_law_ds = u_fl
        else:  # pd, pd-gravity: the closest torques to the law's
            H_ds, g_ds, u_law_ds = ca.SX.eye(4), -u_raw_ds, u_raw_ds
        # u_law is the QP's unconstrained minimum (contact_torques starts from it)
        qp_fns["ds_qp"] = ca.Function("vsba_ds_qp", ins, [H_ds, g_ds, Fy_u, Fy_0, u_law_ds],
                                      names, qp_names)
        u_raw_ds = u_qp
    u_ds = ca.fmin(ca.fmax(u_raw_ds, -u_max), u_max)
    Minv_rhs = spd_solve(M, ca.mtimes(S, u_ds) + tau - H + Q_push)
    lam = -ca.solve(ca.mtimes(Jc, MiJt), ca.mtimes(Jc, Minv_rhs) + Jcdq)  # eq. 7.17
    qdd_ds = Minv_rhs + ca.mtimes(MiJt, lam)  # eq. 7.15
    R_ds = ground(qdd_ds, lam)

    # ---- both feet on the ground under the single stance law (controller already in single
    # stance, the rear foot still pressed: docs/vsba.md, "Lift-off"; eq. 7.18 unconstrained)
    u_ss_f = ca.fmin(ca.fmax(u_law_ss, -u_max), u_max)
    Minv_rhs_f = spd_solve(M, ca.mtimes(S, u_ss_f) + tau - H + Q_push)
    lam_f = -ca.solve(ca.mtimes(Jc, MiJt), ca.mtimes(Jc, Minv_rhs_f) + Jcdq)
    qdd_f = Minv_rhs_f + ca.mtimes(MiJt, lam_f)
    R_f = ground(qdd_f, lam_f)

    guard = ca.vertcat(foot[1], hip[1], q[4])
    outs = ["xdot", "u", "u_raw", "tau", "R_st", "lam", "guard", "y"]
    return {
        **qp_fns,
        "ss": ca.Function("vsba_ss", ins, [ca.vertcat(qd, qdd_ss), u_ss, u_raw_ss, tau, R_ss,
                                           ca.SX.zeros(2), guard, y], names, outs),
        "ds": ca.Function("vsba_ds", ins, [ca.vertcat(qd, qdd_ds), u_ds, u_raw_ds, tau, R_ds,
                                           lam, guard, y], names, outs),
        "ds_fl": ca.Function("vsba_ds_fl", ins, [ca.vertcat(qd, qdd_f), u_ss_f, u_law_ss,
                                                 tau, R_f, lam_f, guard, y], names, outs),
    }


def contact_torques(H: NDArray[np.float64], g: NDArray[np.float64],
                    Fy_u: NDArray[np.float64], Fy_0: NDArray[np.float64],
                    u_law: NDArray[np.float64], u_max: float, f_min: float
                    ) -> tuple[NDArray[np.float64], int]:
    """Torques of a phase's law that keep its feet loaded (``build_vsba(contact=True)``).

    Minimizes ``0.5 u^T H u + g^T u`` (outputs ``ss_qp``/``ds_qp`` of :func:`build_vsba`)
    subject to the vertical ground forces ``Fy_u u + Fy_0 >= f_min`` [N] and ``|u| <= u_max``
    [Nm]; it is the law's ``u_law`` (the cost's unconstrained minimum) whenever that satisfies
    them. If they are inconsistent the torque limits are dropped, then everything (``u_law``).

    Returns
    -------
    u : numpy.ndarray, shape (4,)
        Torques [Nm] (not saturated).
    level : int
        0 all constraints, 1 torque limits dropped, 2 the law's torques.
    """
    from bipedcli.control.task_fl import qp_small

    u_law = np.asarray(u_law, float).reshape(-1)  # the unconstrained minimum of the cost
    Fy_u = np.asarray(Fy_u, float).reshape(-1, 4)
    n_f = Fy_u.shape[0]
    G = np.vstack([-Fy_u, _BOX4])
    h = np.concatenate([np.asarray(Fy_0, float).reshape(-1) - f_min, np.full(8, float(u_max))])
    H, g = np.asarray(H, float).reshape(4, 4), np.asarray(g, float).reshape(-1)
    for level, n_rows in enumerate((G.shape[0], n_f)):  # all rows; without the torque box
        u = qp_small(H, g, G[:n_rows], h[:n_rows], z0=u_law)
        if u is not None:
            return u, level
    return u_law, 2


#: Rows of ``|u| <= u_max`` for the four joint torques, ``[I; -I] u <= u_max``.
_BOX4 = np.vstack([np.eye(4), -np.eye(4)])


def pack_p(kp: float = KP, kd: float = KD, u_max: float = 200.0) -> NDArray[np.float64]:
    """The flat parameter vector (references, stiffness inputs and push zero).

    Parameters
    ----------
    kp, kd : float
        Joint gains (eq. 7.37).
    u_max : float
        Torque limit, Nm.
    """
    P = np.zeros(N_P)
    P[P_LAYOUT["kp"]] = kp
    P[P_LAYOUT["kd"]] = kd
    P[P_LAYOUT["u_max"]] = u_max
    P[P_LAYOUT["g_scale"]] = 1.0
    return P


# ---------------------------------------------------------------------- stiffness controller
def _ratio(pe_var: float, pe_nom: float, eps: float) -> float:
    """Eq. 7.35 with the guard ``(PE_var + eps) / (PE_nom + eps)`` (-> 1 as PE -> 0)."""
    return (pe_var + eps) / (pe_nom + eps)


def _p(template: Any, p_t: NDArray[np.float64], name: str) -> float:
    return float(p_t[list(template.p_names).index(name)])


def energy_ratios_ss(template: Any, p_t: NDArray[np.float64], qbar: NDArray[np.float64],
                     u_ss: NDArray[np.float64], eps: float = PE_EPS
                     ) -> tuple[float, float, dict[str, float]]:
    """Single stance energy ratios ``p_st, p_sw`` (eqs. 7.27-7.28, 7.31-7.32, 7.35).

    Parameters
    ----------
    template : SLIPSLModel
        The VSLIP-SL (for its parameter names).
    p_t : numpy.ndarray
        Template parameters (the gait's ``p_model``).
    qbar : numpy.ndarray, shape (4,)
        Encoded template configuration ``[x_M, y_M, theta, r]`` (m, m, rad, m), stance foot
        at ``x = 0``.
    u_ss : numpy.ndarray, shape (3,)
        VSLIP-SL stiffness response ``[u1 (N/m), u2 (N*m/rad), u3 (N/m)]`` (eq. 3.14).
    eps : float
        Guard of the ratio, J.

    Returns
    -------
    p_st, p_sw : float
        Ratios (1 = nominal).
    pe : dict
        ``pe_st_nom, pe_st_var, pe_sw_nom, pe_sw_var`` (J).
    """
    k_st, k_leg, k_foot = (_p(template, p_t, n) for n in ("k0_ss", "k_swLeg", "k_swFoot"))
    dl = _p(template, p_t, "L0_ss") - math.hypot(float(qbar[0]), float(qbar[1]))
    dth = _p(template, p_t, "theta0") - float(qbar[2])
    dr = _p(template, p_t, "r0") - float(qbar[3])
    pe = {"pe_st_nom": 0.5 * k_st * dl**2,  # eq. 7.27
          "pe_st_var": 0.5 * (k_st + u_ss[0]) * dl**2,  # eq. 7.31
          "pe_sw_nom": 0.5 * k_leg * dth**2 + 0.5 * k_foot * dr**2,  # eq. 7.28
          "pe_sw_var": 0.5 * (k_leg + u_ss[1]) * dth**2 + 0.5 * (k_foot + u_ss[2]) * dr**2}
    return (_ratio(pe["pe_st_var"], pe["pe_st_nom"], eps),
            _ratio(pe["pe_sw_var"], pe["pe_sw_nom"], eps), pe)


def energy_ratios_ds(template: Any, p_t: NDArray[np.float64], com: NDArray[np.float64],
                     feet: NDArray[np.float64], u_ds: NDArray[np.float64],
                     eps: float = PE_EPS) -> tuple[float, float, dict[str, float]]:
    """Double stance energy ratios (eqs. 7.29-7.30, 7.33-7.35).

    Parameters
    ----------
    template : SLIPSLModel
        The VSLIP-SL.
    p_t : numpy.ndarray
        Template parameters.
    com : numpy.ndarray, shape (2,)
        CoM (m), in the frame of ``feet``.
    feet : numpy.ndarray, shape (2,)
        ``[x_lead, x_trail]`` (m): the robot's stance (front) and swing (rear) foot.
    u_ds : numpy.ndarray, shape (2,)
        VSLIP-SL response ``[u4 (leading leg), u5 (trailing leg)]`` (N/m, eq. 3.19).
    eps : float
        Guard of the ratio, J.

    Returns
    -------
    p_st, p_sw : float
        Leading (stance) and trailing (swing) leg ratios.
    pe : dict
        Energies (J).
    """
    k = _p(template, p_t, "k0_ds")
    L0 = _p(template, p_t, "L0_ds")
    dl_st = L0 - math.hypot(float(com[0] - feet[0]), float(com[1]))
    dl_sw = L0 - math.hypot(float(com[0] - feet[1]), float(com[1]))
    pe = {"pe_st_nom": 0.5 * k * dl_st**2, "pe_st_var": 0.5 * (k + u_ds[0]) * dl_st**2,
          "pe_sw_nom": 0.5 * k * dl_sw**2, "pe_sw_var": 0.5 * (k + u_ds[1]) * dl_sw**2}
    return (_ratio(pe["pe_st_var"], pe["pe_st_nom"], eps),
            _ratio(pe["pe_sw_var"], pe["pe_sw_nom"], eps), pe)


def stiffness_inputs(p_st: float, p_sw: float, law: str = "deviation",
                     c: float = C_REDUCTION, kappa: float = KAPPA,
                     k_max: float | None = None) -> NDArray[np.float64]:
    """Biarticular stiffness inputs ``u_ba = [u_st, u_sw]`` [N/m] (eq. 7.36).

    Parameters
    ----------
    p_st, p_sw : float
        Energy ratios (eq. 7.35).
    law : {"deviation", "literal"}
        ``deviation``: ``u_i = C (p_i - 1) kappa`` (the stiffness changes with the template's
        effort and is ``kappa`` at ``p = 1``); ``literal``: ``u_i = C p_i kappa`` as printed.
    c : float
        Reduction constant C.
    kappa : float
        Nominal spring stiffness, N/m.
    k_max : float, optional
        Largest stiffness ``kappa + u_i`` the actuator can give, N/m (default
        ``STIFFNESS_MAX_RATIO * kappa``; ``inf``: unbounded above).

    Returns
    -------
    numpy.ndarray, shape (2,)
        Clipped so that the spring stiffness stays physical, ``0 <= kappa + u_i <= k_max``.
    """
    if law not in STIFFNESS_LAWS:
        raise InputError(f"stiffness law {law!r} unknown; allowed: {', '.join(STIFFNESS_LAWS)}")
    p = np.array([p_st, p_sw], dtype=float)
    u = c * (p - 1.0) * kappa if law == "deviation" else c * p * kappa
    k_hi = STIFFNESS_MAX_RATIO * kappa if k_max is None else float(k_max)
    if not k_hi >= 0:
        raise InputError(f"largest spring stiffness {k_max!r} N/m must be >= 0")
    return np.clip(u, -kappa, k_hi - kappa)


__all__ = ["C_REDUCTION", "DS_CONTROLS", "KAPPA", "KD", "KP", "LEVER_RATIO", "N_P", "PE_EPS",
           "P_LAYOUT", "STIFFNESS_LAWS", "STIFFNESS_MAX_RATIO", "build_vsba", "check_model",
           "energy_ratios_ds", "energy_ratios_ss", "pack_p", "robot", "stiffness_inputs"]
