"""Joint-tracking feedback linearization of the fully actuated 5-link robot (section 3.2.2).

The robot (pinned model, ``five_link(preset="table_3_2", actuation="full")``, eq. 3.3
``M qddot + H = S u``) tracks joint references ``q*, qdot*, qddot*`` produced by the
encoder-decoder (:mod:`bipedcli.control.encdec`) from the VSLIP-SL template.

Single stance (eqs. 3.21-3.22)
    ``u = S^-1 (M qddot_ss* + H)`` with
    ``qddot_ss*_i = qddot*_i + K_pi (q*_i - q_i) + K_di (qdot*_i - qdot_i)``, ``i = 1..5``.
Double stance (eqs. 3.23-3.28)
    Both feet on the ground: the rear (stance) foot pinned, the front foot held by the contact
    constraint. ``qdot = Gamma(q) qdot_a``, ``qdot_a = [thetadot3, thetadot4, thetadot5]``
    (eq. 3.24, ``Gamma`` from the two hip Jacobians, eq. 3.23); reduced model
    ``M_a qddot_a + H_a = u_a`` with ``M_a = Gamma^T M Gamma``,
    ``H_a = Gamma^T (M Gammadot qdot_a + H)``, ``u_a = Gamma^T S u`` (eq. 3.25);
    ``u_a = M_a qddot_ds* + H_a`` (eq. 3.26; the thesis prints the ``+`` as a blank) with
    eq. 3.27 on joints 3, 4, 5 using their own gains ``K_p3..5, K_d3..5`` (eq. 3.27 prints
    un-indexed ``K_p, K_d``; we read them as the joints' Table 3.3 gains), and
    ``u = S^-1 (Gamma^T)^+W u_a`` (eq. 3.28), ``(Gamma^T)^+W = W^-1 Gamma (Gamma^T W^-1
    Gamma)^-1``; ``W = I`` in the thesis.

Saturation: every torque is clipped to ``[-u_max, u_max]`` (the thesis: ±200 Nm) *after* the
control law; the plant sees the clipped torque. A push ``F = (fx, fy)`` [N] at the hip enters
the plant only (generalized force ``J_hip^T F``), not the control law.

Both phases integrate the plant with the contact handled explicitly (single stance: pinned
stance foot; double stance: plus the front-foot constraint ``J_c qddot + Jdot_c qdot = 0``
with multiplier ``lam``, the ground force on the front foot), so the push also appears in
the double-stance constraint force.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.models.chain import spd_solve

#: Table 3.3 joint gains (1/s^2, 1/s), joint order theta1..theta5 (also
#: ``[ch3].gains`` in thesis_results.toml).
TABLE_3_3_KP = (835.0, 370.0, 445.0, 550.0, 375.0)
TABLE_3_3_KD = (100.0, 60.0, 110.0, 310.0, 140.0)
#: Flat parameter vector layout: q*, qdot*, qddot* (rad, rad/s, rad/s^2), Kp, Kd, u_max [Nm],
#: diagonal of W, hip push force [N].
P_LAYOUT = {"q_ref": slice(0, 5), "qd_ref": slice(5, 10), "qdd_ref": slice(10, 15),
            "kp": slice(15, 20), "kd": slice(20, 25), "u_max": slice(25, 26),
            "w": slice(26, 31), "push": slice(31, 33)}
N_P = 33


def check_model(model: FiveLinkModel) -> None:
    """The controller needs the pinned, fully actuated 5-link robot without springs.

    Raises
    ------
    InputError
        Any other model variant.
    """
    if (model.actuation != "full" or model.floating_base or model.has_springs
            or model.wobbling_mass is not None or model.n_q != 5):
        raise InputError("joint-tracking FL needs the pinned, fully actuated 5-link robot; "
                         f"got {model!r}")


def build_joint_fl(model: FiveLinkModel) -> dict[str, ca.Function]:
    """CasADi functions of the closed loop in both phases.

    Parameters
    ----------
    model : FiveLinkModel
        Pinned, fully actuated robot (Table 3.2).

    Returns
    -------
    dict of str to casadi.Function
        ``ss(x, P)`` and ``ds(x, P)`` -> ``(xdot, u, u_raw, R_st, lam, zmp, guard)``:
        state derivative (x = [q; qdot], rad, rad/s), applied and unsaturated torques [Nm]
        (``u_names`` order), ground force on the stance (rear) foot [N], on the front foot [N]
        (0 in single stance), centre of pressure of the stance foot relative to its ankle
        ``-u_ankle / R_y`` [m], and guards ``[swing foot y, hip y, theta5]`` (m, m, rad).
        ``P`` is laid out by :data:`P_LAYOUT`.
    """
    check_model(model)
    p = ca.DM(model.p_default)
    x = ca.SX.sym("x", 10)
    P = ca.SX.sym("P", N_P)
    q, qd = x[:5], x[5:]
    q_r, qd_r, qdd_r = P[P_LAYOUT["q_ref"]], P[P_LAYOUT["qd_ref"]], P[P_LAYOUT["qdd_ref"]]
    kp, kd = P[P_LAYOUT["kp"]], P[P_LAYOUT["kd"]]
    u_max = P[P_LAYOUT["u_max"].start]
    w = P[P_LAYOUT["w"]]
    F = P[P_LAYOUT["push"]]

    M = model.fn.mass_matrix(q, p)
    H = model.fn.bias(q, qd, p)  # C qdot + G
    S = model.fn.input_matrix(q, p)
    pts = model.fn.points(q, p)
    hip, foot = pts[:, 2], pts[:, 4]
    J_hip = ca.jacobian(hip, q)
    Q_push = ca.mtimes(J_hip.T, F)
    Jc = ca.jacobian(foot, q)
    Jcdq = ca.jtimes(ca.mtimes(Jc, qd), q, qd)
    mass = model.mass
    g = model.params["g"]
    Jcom = ca.jacobian(model.fn.com(q, p), q)

    def ground(qdd: ca.SX, lam: ca.SX) -> ca.SX:
        acom = ca.mtimes(Jcom, qdd) + ca.jtimes(ca.mtimes(Jcom, qd), q, qd)
        return mass * (acom + ca.vertcat(0, g)) - F - lam

    # ---------------- single stance, eqs. 3.21-3.22
    qdd_d = qdd_r + kp * (q_r - q) + kd * (qd_r - qd)  # eq. 3.22
    u_raw_ss = ca.solve(S, ca.mtimes(M, qdd_d) + H)  # eq. 3.21
    u_ss = ca.fmin(ca.fmax(u_raw_ss, -u_max), u_max)
    qdd_ss = spd_solve(M, ca.mtimes(S, u_ss) - H + Q_push)  # eq. 3.3 + push
    R_ss = ground(qdd_ss, ca.SX.zeros(2))

    # ---------------- double stance, eqs. 3.23-3.28
    J_hip_st = ca.jacobian(hip, q[0:2])
    J_hip_sw = -ca.jacobian(foot, q[2:4])  # hip = foot + l3 e(th3) + l4 e(th4)
    top = ca.solve(J_hip_st, J_hip_sw)  # eq. 3.23
    Gam = ca.vertcat(ca.horzcat(top, ca.SX.zeros(2, 1)),
                     ca.horzcat(ca.SX.eye(2), ca.SX.zeros(2, 1)),
                     ca.horzcat(ca.SX.zeros(1, 2), ca.SX.ones(1, 1)))  # eq. 3.24
    qa = qd[2:5]
    gdot_qa = ca.jtimes(ca.mtimes(Gam, qa), q, qd)  # Gammadot qdot_a
    M_a = ca.mtimes([Gam.T, M, Gam])  # eq. 3.25
    H_a = ca.mtimes(Gam.T, ca.mtimes(M, gdot_qa) + H)
    qdd_a_d = (qdd_r[2:5] + kp[2:5] * (q_r[2:5] - q[2:5])
               + kd[2:5] * (qd_r[2:5] - qd[2:5]))  # eq. 3.27
    u_a = ca.mtimes(M_a, qdd_a_d) + H_a  # eq. 3.26
    Winv = ca.diag(1.0 / w)
    pinv = ca.mtimes([Winv, Gam, ca.inv(ca.mtimes([Gam.T, Winv, Gam]))])  # (Gamma^T)^+W
    u_raw_ds = ca.solve(S, ca.mtimes(pinv, u_a))  # eq. 3.28
    u_ds = ca.fmin(ca.fmax(u_raw_ds, -u_max), u_max)
    rhs = ca.mtimes(S, u_ds) - H + Q_push
    Minv_rhs = spd_solve(M, rhs)
    MiJt = spd_solve(M, Jc.T)
    lam = -ca.solve(ca.mtimes(Jc, MiJt), ca.mtimes(Jc, Minv_rhs) + Jcdq)  # front foot force
    qdd_ds = Minv_rhs + ca.mtimes(MiJt, lam)
    R_ds = ground(qdd_ds, lam)

    ins, names = [x, P], ["x", "P"]
    outs = ["xdot", "u", "u_raw", "R_st", "lam", "zmp", "guard"]
    guard = ca.vertcat(foot[1], hip[1], q[4])
    return {
        "ss": ca.Function("jointfl_ss", ins,
                          [ca.vertcat(qd, qdd_ss), u_ss, u_raw_ss, R_ss, ca.SX.zeros(2),
                           -u_ss[0] / R_ss[1], guard], names, outs),
        "ds": ca.Function("jointfl_ds", ins,
                          [ca.vertcat(qd, qdd_ds), u_ds, u_raw_ds, R_ds, lam,
                           -u_ds[0] / R_ds[1], guard], names, outs),
    }


def pack_p(kp: Any = TABLE_3_3_KP, kd: Any = TABLE_3_3_KD, u_max: float = 200.0,
           weights: Any = (1.0,) * 5) -> np.ndarray:
    """The flat parameter vector (references and push zero; :data:`P_LAYOUT`).

    Parameters
    ----------
    kp, kd : array_like, shape (5,)
        Joint gains (1/s^2, 1/s), Table 3.3 by default.
    u_max : float
        Torque limit [Nm].
    weights : array_like, shape (5,)
        Diagonal of W in eq. 3.28 (> 0).
    """
    P = np.zeros(N_P)
    P[P_LAYOUT["kp"]] = kp
    P[P_LAYOUT["kd"]] = kd
    P[P_LAYOUT["u_max"]] = u_max
    P[P_LAYOUT["w"]] = weights
    return P


__all__ = ["N_P", "P_LAYOUT", "TABLE_3_3_KD", "TABLE_3_3_KP", "build_joint_fl", "check_model",
           "pack_p"]
