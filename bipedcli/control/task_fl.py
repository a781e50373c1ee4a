"""Task-space feedback linearization of the fully actuated 5-link robot (thesis section 2.3).

The robot (pinned model of :func:`bipedcli.models.five_link`, ``actuation="full"``, eq. 2.7
``M qddot + C qdot + G = S u``) tracks a SLIP-SL template: its centre of mass ``x_G``, its swing
foot ``xi`` and a constant trunk angle ``theta5``.

Single stance (eqs. 2.29-2.32)
    Task ``x_t,ss = [x_G, xi, theta5]`` (5), ``J_t,ss = d x_t,ss / dq`` (5x5), and

    ``u = S^-1 (M J_t,ss^-1 (xddot_d - Jdot_t,ss qdot) + C qdot + G)``             (2.31)

    with the desired task acceleration of eq. 2.32 (PD on CoM, swing-foot and trunk errors;
    the trunk uses ``K_P_T`` -- eq. 2.32 prints ``K_P_sw`` in its last row, a typo: Table 2.2
    lists ``K_P_T`` for the trunk and eq. 2.40 uses it).
Double stance (eqs. 2.33-2.41)
    Both feet on the ground (the rear foot pinned with the ankle actuator, the front foot a
    point contact). The hip velocity seen from either leg is the same (eq. 2.34), so
    ``qdot_st = J_hip,st^-1 J_hip,sw qdot_sw`` (2.35) and ``qdot = Gamma(q) qdot_a`` with
    ``qdot_a = [thetadot3, thetadot4, thetadot5]`` (2.36). The reduced model (2.37-2.38)
    ``M_a qddot_a + C_a qdot_a + G_a = u_a`` with ``M_a = Gamma^T M Gamma``,
    ``C_a qdot_a = Gamma^T (C qdot + M Gammadot qdot_a)``, ``G_a = Gamma^T G``,
    ``u_a = Gamma^T S u``; the task ``x_t,ds = [x_G, theta5]`` (2.33) has
    ``J_t,ds = J Gamma`` and

    ``u_a = M_a J_t,ds^-1 (xddot_d,ds - Jdot_t,ds qdot_a) + C_a qdot_a + G_a``       (2.39)

    with eq. 2.40's PD, then ``u = S^-1 W^-1 Gamma (Gamma^T W^-1 Gamma)^-1 u_a`` (2.41), the
    ``W``-weighted pseudo-inverse of ``Gamma^T`` (``W = I`` in the thesis; any positive
    diagonal here). ``Jdot_t,ds qdot_a = J Gammadot qdot_a + Jdot qdot``.
Double-stance allocation (what eq. 2.41 leaves open)
    Eq. 2.41 is the minimum of ``(S u)^T W (S u)`` over all ``u`` with ``Gamma^T S u = u_a``.
    That set is two-dimensional: ``u(lam) = u_m - B lam`` with ``lam`` the ground force on the
    foot without an ankle actuator, ``u_m = S^-1 (M qddot + C qdot + G)`` and
    ``B = S^-1 J_c^T`` (output ``ds_family``); all members give the same motion and differ
    only in how the weight is shared between the feet and in the ankle torque, hence in the
    CoP. Two choices are offered:

    * ``weighting``: W weights the generalized forces ``S u`` (eq. 2.41 as printed,
      ``generalized``) or the joint torques ``u`` (``joint``, i.e. ``W -> S^-T W S^-1``).
      In the absolute angles used here ``(S u)_1 = u_ankle + u_knee_st``, so with
      ``generalized`` a large stance-knee torque is balanced by an opposite ankle torque;
      the thesis's remark that W "can be used to penalize ... the ankle torque" fits
      ``joint``.
    * :func:`contact_allocation`: the same cost minimized subject to both feet pressing on
      the ground, the CoP inside the ankle-actuated foot and ``|u| <= u_max`` (a 2-variable
      QP, :func:`qp_small`); eq. 2.41 whenever it already satisfies them.

Feed-forward
    Eq. 2.32/2.40 contain no reference acceleration. ``feedforward=True`` adds the template's
    acceleration to the desired task acceleration (computed-torque form); the thesis form is
    ``feedforward=False`` (the default).

Conventions: :mod:`bipedcli.models.conventions` (absolute angles from the upward vertical), so
the thesis's upright trunk ``theta5,des = pi`` (measured in its own convention) is
``theta5 = 0`` here. Everything is relative to the stance (rear, in double stance) foot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.models.chain import spd_solve

#: Order of the gains in vectors and in ``--gains a,b,c,d,e,f``.
GAIN_NAMES = ("KP_G", "KD_G", "KP_sw", "KD_sw", "KP_T", "KD_T")
#: Table 2.2 (also ``[ch2.fivelink_tracking].gains`` in thesis_results.toml).
TABLE_2_2 = {"KP_G": 54.0, "KD_G": 9.0, "KP_sw": 82.0, "KD_sw": 8.0, "KP_T": 36.0, "KD_T": 4.0}
GAIN_SETS = {"table-2.2": TABLE_2_2}
#: Reference vector layout (relative to the stance foot): CoM pos, vel, acc; swing foot
#: pos, vel, acc (m, m/s, m/s^2).
REF_NAMES = ("x_G", "y_G", "vx_G", "vy_G", "ax_G", "ay_G",
             "x_sw", "y_sw", "vx_sw", "vy_sw", "ax_sw", "ay_sw")
N_REF = len(REF_NAMES)
#: Flat parameter vector ``P``: reference (12), gains (6), theta5_des, feedforward flag,
#: torque limit, diagonal of W (5), weighting flag (0 generalized forces, 1 joint torques).
P_LAYOUT = {"ref": slice(0, 12), "gains": slice(12, 18), "theta5": slice(18, 19),
            "ff": slice(19, 20), "u_max": slice(20, 21), "w": slice(21, 26),
            "weighting": slice(26, 27)}
N_P = 27
#: Allocation settings vector ``Q`` of the compiled allocations: CoP interval from the ankle
#: heel, toe [m] (margins applied), least normal force [N], torque limit [Nm], friction
#: coefficient (read by ``ds_alloc_friction`` only), task weights of ``cop`` (5).
Q_LAYOUT = {"heel": 0, "toe": 1, "f_min": 2, "u_max": 3, "mu": 4, "task_weights": slice(5, 10)}
N_Q = 10
#: Largest active set the compiled allocations try (:func:`bipedcli.control.qp_enum.
#: enumerate_qp`): single rows cover the shipped trajectory-A walk entirely; pairs of rows
#: (needed on some gaits) cost 5-10x the C code and minutes of compilation, so a QP with
#: two active rows is solved in Python (:func:`qp_small`).
MAX_ACTIVE = 1
#: What the diagonal W of eq. 2.41 weights: ``generalized`` -- the generalized forces
#: ``S u`` (eq. 2.41 as printed); ``joint`` -- the joint torques ``u`` (eq. 2.41 with the
#: full matrix ``S^-T diag(w) S^-1`` in place of ``W``).
WEIGHTINGS = ("generalized", "joint")


@dataclass(frozen=True)
class TaskFLGains:
    """PD gains of eqs. 2.32 and 2.40 (1/s^2 for K_P, 1/s for K_D).

    Attributes
    ----------
    values : tuple of float
        ``KP_G, KD_G, KP_sw, KD_sw, KP_T, KD_T``.
    label : str
        ``table-2.2`` or ``custom``.
    """

    values: tuple[float, ...]
    label: str

    def as_dict(self) -> dict[str, float]:
        """Gains by name."""
        return dict(zip(GAIN_NAMES, self.values, strict=True))


def parse_gains(text: str | None) -> TaskFLGains:
    """Parse ``--gains`` for task-fl: None/``table-2.2`` or six comma-separated numbers.

    Raises
    ------
    InputError
        Anything else, or a gain that is negative or not finite.
    """
    if text is None or text == "" or text in GAIN_SETS:
        name = text or "table-2.2"
        g = GAIN_SETS[name]
        return TaskFLGains(tuple(float(g[k]) for k in GAIN_NAMES), name)
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != len(GAIN_NAMES) or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise InputError(f"--gains {text!r} for task-fl: use table-2.2 or six numbers >= 0 "
                         f"{','.join(GAIN_NAMES)}")
    return TaskFLGains(vals, "custom")


def parse_weights(text: str | None) -> tuple[float, ...]:
    """Parse the diagonal of W (eq. 2.41): None = identity, or five numbers > 0.

    Raises
    ------
    InputError
        Not five positive finite numbers.
    """
    if text is None or text == "":
        return (1.0,) * 5
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 5 or not all(math.isfinite(v) and v > 0 for v in vals):
        raise InputError(f"--weights {text!r}: W of eq. 2.41 is diagonal; give five numbers > 0 "
                         "(ankle, knee_st, hip_sw, knee_sw, hip_st)")
    return vals


def check_model(model: FiveLinkModel) -> None:
    """The controller needs the pinned, fully actuated robot without springs."""
    if (model.actuation != "full" or model.floating_base or model.has_springs
            or model.wobbling_mass is not None or model.n_q != 5):
        raise InputError(f"task-fl needs the pinned, fully actuated 5-link robot; got {model!r}")


def _pd(kp: ca.SX, kd: ca.SX, e: ca.SX, ed: ca.SX) -> ca.SX:
    return kp * e + kd * ed


def build_task_fl(model: FiveLinkModel) -> dict[str, ca.Function]:
    """CasADi functions of the closed loop in both phases.

    Parameters
    ----------
    model : FiveLinkModel
        Pinned, fully actuated robot (e.g. ``five_link("table_2_3")``).

    Returns
    -------
    dict of str to casadi.Function
        ``ss_rhs(x, P) -> xdot`` and ``ds_rhs(x, P) -> xdot`` (x = [q; qdot], rad, rad/s);
        ``ds_rhs_u``/``ds_aux_u``/``ds_guard_u(x, P, u_raw)``: the double-stance closed loop
        for given unsaturated torques (the contact allocation);
        ``ds_family(x, P) -> (u_pinv, u_m, B, F_tot, W_u)``: eq. 2.41's torques, the family
        ``u_m - B lam`` of module docstring, the total ground force ``m (a_G + g)`` [N] of
        the commanded motion and the cost matrix on ``u``;
        ``ss_inverse(x, a_t) -> (u, cop, R)``: single-stance inverse dynamics of eq. 2.31
        for a task acceleration ``a_t`` (no PD, no saturation);
        ``ss_aux``/``ds_aux(x, P) -> (u, u_raw, err, cop, R_st, lam, com, foot)``: applied and
        unsaturated torques [Nm], task errors (CoM x, y [m], swing foot x, y [m], trunk [rad];
        swing foot 0 in double stance), centre of pressure of the ankle-actuated foot
        relative to its ankle [m], ground force on that foot [N], on the front foot in double
        stance [N] (0 in single stance), CoM and swing foot relative to the stance foot [m].
        ``ss_alloc``/``ds_alloc``/``ds_alloc_friction(x, P, Q) -> (u, ok)``: the torques of
        :func:`cop_allocation` / :func:`contact_allocation` (without / with the friction
        rows) at their first level ("all constraints") in generated code, ``ok = 0`` when
        that needs two or more active rows or is infeasible (the caller then runs the
        Python allocation); ``Q`` is laid out by :data:`Q_LAYOUT`.
        ``P`` is laid out by :data:`P_LAYOUT`.
    """
    check_model(model)
    n = 5
    p = ca.DM(model.p_default)
    x = ca.SX.sym("x", 2 * n)
    P = ca.SX.sym("P", N_P)
    q, qd = x[:n], x[n:]
    r = P[P_LAYOUT["ref"]]
    kpg, kdg, kps, kds, kpt, kdt = (P[P_LAYOUT["gains"].start + i] for i in range(6))
    th5d = P[P_LAYOUT["theta5"].start]
    ff = P[P_LAYOUT["ff"].start]
    u_max = P[P_LAYOUT["u_max"].start]
    w = P[P_LAYOUT["w"]]

    M = model.fn.mass_matrix(q, p)
    h = model.fn.bias(q, qd, p)  # C qdot + G
    S = model.fn.input_matrix(q, p)
    pts = model.fn.points(q, p)
    hip, foot = pts[:, 2], pts[:, 4]
    com = model.fn.com(q, p)
    mass = model.mass
    g = model.params["g"]

    def jac_drift(task: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        J = ca.jacobian(task, q)
        v = ca.mtimes(J, qd)
        return J, v, ca.jtimes(v, q, qd)

    # ---------------- single stance, eqs. 2.29-2.32
    xt = ca.vertcat(com, foot, q[4])
    J_ss, v_ss, drift_ss = jac_drift(xt)
    e_ss = ca.vertcat(r[0] - com[0], r[1] - com[1], r[6] - foot[0], r[7] - foot[1],
                      th5d - q[4])
    ed_ss = ca.vertcat(r[2] - v_ss[0], r[3] - v_ss[1], r[8] - v_ss[2], r[9] - v_ss[3],
                       -v_ss[4])
    a_ff = ca.vertcat(r[4], r[5], r[10], r[11], 0)
    kp = ca.vertcat(kpg, kpg, kps, kps, kpt)
    kd = ca.vertcat(kdg, kdg, kds, kds, kdt)
    xdd_d = ff * a_ff + _pd(kp, kd, e_ss, ed_ss)  # eq. 2.32
    qdd_d = ca.solve(J_ss, xdd_d - drift_ss)
    u_raw_ss = ca.solve(S, ca.mtimes(M, qdd_d) + h)  # eq. 2.31
    u_ss = ca.fmin(ca.fmax(u_raw_ss, -u_max), u_max)
    qdd_ss = spd_solve(M, ca.mtimes(S, u_ss) - h)  # eq. 2.7
    acom_ss = model.fn.com_acceleration(q, qd, qdd_ss, p)
    R_ss = mass * (acom_ss + ca.vertcat(0, g))  # ground force on the stance foot
    cop_ss = -u_ss[0] / R_ss[1]  # flat-foot moment balance about the ankle (biped.zmp)

    # perfect tracking: the torques, CoP and ground force a given task acceleration needs
    a_t = ca.SX.sym("a_t", n)
    qdd_id = ca.solve(J_ss, a_t - drift_ss)
    u_id = ca.solve(S, ca.mtimes(M, qdd_id) + h)
    R_id = mass * (model.fn.com_acceleration(q, qd, qdd_id, p) + ca.vertcat(0, g))
    ss_inverse = ca.Function("taskfl_ss_inverse", [x, a_t], [u_id, -u_id[0] / R_id[1], R_id],
                             ["x", "a_t"], ["u", "cop", "R"])

    # ---------------- double stance, eqs. 2.33-2.41
    J_hip_st = ca.jacobian(hip, q[0:2])
    J_hip_sw = -ca.jacobian(foot, q[2:4])  # hip = foot + l3 e(th3) + l4 e(th4)
    top = ca.solve(J_hip_st, J_hip_sw)  # eq. 2.35
    Gam = ca.vertcat(ca.horzcat(top, ca.SX.zeros(2, 1)),
                     ca.horzcat(ca.SX.eye(2), ca.SX.zeros(2, 1)),
                     ca.horzcat(ca.SX.zeros(1, 2), ca.SX.ones(1, 1)))  # eq. 2.36
    qa = qd[2:5]
    gdot_qa = ca.jtimes(ca.mtimes(Gam, qa), q, qd)  # Gammadot qdot_a
    M_a = ca.mtimes([Gam.T, M, Gam])  # eq. 2.38
    Ch_a = ca.mtimes(Gam.T, h + ca.mtimes(M, gdot_qa))  # C_a qdot_a + G_a
    xt_ds = ca.vertcat(com, q[4])
    J_t, v_ds, drift_t = jac_drift(xt_ds)
    J_tds = ca.mtimes(J_t, Gam)
    drift_ds = ca.mtimes(J_t, gdot_qa) + drift_t  # Jdot_t,ds qdot_a
    e_ds = ca.vertcat(r[0] - com[0], r[1] - com[1], th5d - q[4])
    ed_ds = ca.vertcat(r[2] - v_ds[0], r[3] - v_ds[1], -v_ds[2])
    xdd_dds = (ff * ca.vertcat(r[4], r[5], 0)
               + _pd(ca.vertcat(kpg, kpg, kpt), ca.vertcat(kdg, kdg, kdt), e_ds, ed_ds))
    u_a = ca.mtimes(M_a, ca.solve(J_tds, xdd_dds - drift_ds)) + Ch_a  # eq. 2.39
    Winv = ca.diag(1.0 / w)
    wj = P[P_LAYOUT["weighting"].start]  # 1: W weights the joint torques
    pinv = ca.mtimes([Winv, Gam, ca.inv(ca.mtimes([Gam.T, Winv, Gam]))])  # (Gamma^T)^+W
    u_gen = ca.solve(S, ca.mtimes(pinv, u_a))  # eq. 2.41, W on the generalized forces S u
    # eq. 2.41 with W = S^-T diag(w) S^-1: minimizes u^T diag(w) u subject to
    # Gamma^T S u = u_a, i.e. W weights the joint torques themselves
    A = ca.mtimes(Gam.T, S)
    u_joint = ca.mtimes([Winv, A.T, ca.solve(ca.mtimes([A, Winv, A.T]), u_a)])
    u_raw_ds = wj * u_joint + (1 - wj) * u_gen  # eq. 2.41
    # The same motion (eq. 2.39's qddot_a) with any ground force lam on the unpinned foot:
    # u(lam) = u_m - B lam, u_m = S^-1 (M qddot + C qdot + G), B = S^-1 J_c^T (every u with
    # Gamma^T S u = u_a, since J_c Gamma = 0); eq. 2.41 is the member minimizing u^T W_u u.
    qdd_task = ca.mtimes(Gam, ca.solve(J_tds, xdd_dds - drift_ds)) + gdot_qa
    J_c = ca.jacobian(foot, q)
    u_m = ca.solve(S, ca.mtimes(M, qdd_task) + h)
    B = ca.solve(S, J_c.T)
    F_tot = mass * (model.fn.com_acceleration(q, qd, qdd_task, p) + ca.vertcat(0, g))
    W_u = wj * ca.diag(w) + (1 - wj) * ca.mtimes([S.T, ca.diag(w), S])
    # closed loop for given (unsaturated) double-stance torques
    u_in = ca.SX.sym("u_in", n)
    u_in_sat = ca.fmin(ca.fmax(u_in, -u_max), u_max)
    qdd_u, lam_u = model.fn.double_stance(q, qd, u_in_sat, p)  # eqs. 2.12-2.15
    R_u = mass * (model.fn.com_acceleration(q, qd, qdd_u, p) + ca.vertcat(0, g)) - lam_u
    cop_u = -u_in_sat[0] / R_u[1]  # pinned (ankle-actuated) foot's share and its CoP
    err_ds = ca.vertcat(e_ds[0], e_ds[1], 0, 0, e_ds[2])
    insu, namesu = [x, P, u_in], ["x", "P", "u_in"]
    ds_rhs_u = ca.Function("taskfl_ds_rhs_u", insu, [ca.vertcat(qd, qdd_u)], namesu, ["xdot"])
    ds_aux_u = ca.Function("taskfl_ds_aux_u", insu,
                           [u_in_sat, u_in, err_ds, cop_u, R_u, lam_u, com, foot], namesu,
                           ["u", "u_raw", "err", "cop", "R_st", "lam", "com", "foot"])
    ds_guard_u = ca.Function("taskfl_ds_guard_u", insu,
                             [ca.vertcat(foot[1], hip[1], q[4], R_u[1], lam_u[1])], namesu,
                             ["g"])

    # single stance for given (unsaturated) torques (the CoP-constrained allocation): the task
    # acceleration is affine in u, a_t = A_ss u + c_ss (A_ss = J M^-1 S, c_ss = Jdot qdot -
    # J M^-1 h), and eq. 2.31 is the u with a_t = xddot_d
    Minv_S = spd_solve(M, S)
    A_ss = ca.mtimes(J_ss, Minv_S)
    c_ss = drift_ss - ca.mtimes(J_ss, spd_solve(M, h))
    qdd_ss_u = spd_solve(M, ca.mtimes(S, u_in_sat) - h)
    R_ss_u = mass * (model.fn.com_acceleration(q, qd, qdd_ss_u, p) + ca.vertcat(0, g))
    cop_ss_u = -u_in_sat[0] / R_ss_u[1]
    ss_rhs_u = ca.Function("taskfl_ss_rhs_u", insu, [ca.vertcat(qd, qdd_ss_u)], namesu,
                           ["xdot"])
    ss_aux_u = ca.Function("taskfl_ss_aux_u", insu,
                           [u_in_sat, u_in, e_ss, cop_ss_u, R_ss_u, ca.SX.zeros(2), com, foot],
                           namesu, ["u", "u_raw", "err", "cop", "R_st", "lam", "com", "foot"])
    ss_guard_u = ca.Function("taskfl_ss_guard_u", insu,
                             [ca.vertcat(foot[1], hip[1], q[4], R_ss_u[1], 1.0)], namesu, ["g"])

    alloc = _compiled_allocations(x, P, (u_raw_ss, A_ss, c_ss, xdd_d), (u_m, B, F_tot, W_u),
                                  mass, g)
    ins, names = [x, P], ["x", "P"]
    aux_out = ["u", "u_raw", "err", "cop", "R_st", "lam", "com", "foot"]
    fns = {
        "ss_rhs": ca.Function("taskfl_ss_rhs", ins, [ca.vertcat(qd, qdd_ss)], names, ["xdot"]),
        "ds_rhs": ca.Function("taskfl_ds_rhs", ins, [ds_rhs_u(x, P, u_raw_ds)], names,
                              ["xdot"]),
        "ss_aux": ca.Function("taskfl_ss_aux", ins,
                              [u_ss, u_raw_ss, e_ss, cop_ss, R_ss, ca.SX.zeros(2), com, foot],
                              names, aux_out),
        "ds_aux": ca.Function("taskfl_ds_aux", ins, list(ds_aux_u(x, P, u_raw_ds)), names,
                              aux_out),
        # guards: [swing foot y, hip y, theta5, ankle-actuated foot's normal force, the other
        # foot's normal force (double stance; 1 in single stance)]
        "ss_guard": ca.Function("taskfl_ss_guard", ins,
                                [ca.vertcat(foot[1], hip[1], q[4], R_ss[1], 1.0)], names, ["g"]),
        "ds_guard": ca.Function("taskfl_ds_guard", ins, [ds_guard_u(x, P, u_raw_ds)], names,
                                ["g"]),
        "ds_rhs_u": ds_rhs_u,
        "ds_aux_u": ds_aux_u,
        "ds_guard_u": ds_guard_u,
        "ds_family": ca.Function("taskfl_ds_family", ins, [u_raw_ds, u_m, B, F_tot, W_u],
                                 names, ["u_pinv", "u_m", "B", "F_tot", "W_u"]),
        "ss_rhs_u": ss_rhs_u,
        "ss_aux_u": ss_aux_u,
        "ss_guard_u": ss_guard_u,
        "ss_family": ca.Function("taskfl_ss_family", ins, [u_raw_ss, A_ss, c_ss, xdd_d],
                                 names, ["u_fl", "A", "c", "xdd_d"]),
        "ss_inverse": ss_inverse,
        **alloc,
        "gamma": ca.Function("taskfl_gamma", [q], [Gam], ["q"], ["Gamma"]),
        "task_ss": ca.Function("taskfl_task_ss", [q], [xt, J_ss], ["q"], ["x_t", "J_t"]),
    }
    return fns


def _compiled_allocations(x: ca.SX, P: ca.SX, ss_fam: tuple[ca.SX, ...],
                          ds_fam: tuple[ca.SX, ...], mass: float, g: float
                          ) -> dict[str, ca.Function]:
    """``ss_alloc``, ``ds_alloc``, ``ds_alloc_friction`` of :func:`build_task_fl`.

    The QPs of :func:`cop_allocation` and :func:`contact_allocation` at their first level,
    with the same rows, solved by :func:`bipedcli.control.qp_enum.enumerate_qp` with at most
    :data:`MAX_ACTIVE` active rows (``ok = 0`` beyond: the Python allocation takes over).
    """
    from bipedcli.control.qp_enum import enumerate_qp

    Q = ca.SX.sym("Q", N_Q)
    heel, toe, f_min, u_max, mu = (Q[Q_LAYOUT[k]] for k in ("heel", "toe", "f_min", "u_max",
                                                             "mu"))
    tw = Q[Q_LAYOUT["task_weights"]]
    eye5 = ca.SX.eye(5)
    # single stance, cop_allocation: min |A u + c - xdd_d|^2_W over u
    u_fl, A, c, xdd_d = ss_fam
    WA = ca.mtimes(ca.diag(tw), A)
    a_y, c_y = mass * A[1, :], mass * (c[1] + g)  # R_y = a_y u + c_y
    e0 = eye5[0, :]
    G_ss = ca.vertcat(-a_y, -e0 - toe * a_y, e0 + heel * a_y, eye5, -eye5)
    h_ss = ca.vertcat(c_y - f_min, toe * c_y, -heel * c_y, u_max * ca.SX.ones(10))
    u_ss, ok_ss = enumerate_qp(ca.mtimes(A.T, WA), ca.mtimes(WA.T, c - xdd_d), G_ss, h_ss,
                               z0=u_fl, max_active=MAX_ACTIVE)
    # double stance, contact_allocation: u = u_m - B lam, min u^T W_u u over lam
    u_m, B, F, W_u = ds_fam
    H = ca.mtimes([B.T, W_u, B])
    gl = -ca.mtimes([B.T, W_u, u_m])
    b0 = B[0, :]
    rows_n = (ca.vertcat(ca.horzcat(0, -1), ca.horzcat(0, 1)), ca.vertcat(-f_min, F[1] - f_min))
    rows_f = (ca.vertcat(ca.horzcat(1, -mu), ca.horzcat(-1, -mu), ca.horzcat(-1, mu),
                         ca.horzcat(1, mu)),
              ca.vertcat(0, 0, mu * F[1] - F[0], mu * F[1] + F[0]))
    rows_c = (ca.vertcat(ca.horzcat(-b0[0], -b0[1] - heel), ca.horzcat(b0[0], b0[1] + toe)),
              ca.vertcat(-u_m[0] - heel * F[1], u_m[0] + toe * F[1]))
    rows_u = (ca.vertcat(-B, B), ca.vertcat(u_max - u_m, u_max + u_m))
    ins, names = [x, P, Q], ["x", "P", "Q"]
    out = {"ss_alloc": ca.Function("taskfl_ss_alloc", ins, [u_ss, ok_ss], names, ["u", "ok"])}
    for name, parts in (("ds_alloc", (rows_n, rows_c, rows_u)),
                        ("ds_alloc_friction", (rows_n, rows_f, rows_c, rows_u))):
        G_ds = ca.vertcat(*(r[0] for r in parts))
        h_ds = ca.vertcat(*(r[1] for r in parts))
        lam, ok = enumerate_qp(H, gl, G_ds, h_ds, max_active=MAX_ACTIVE)
        out[name] = ca.Function(f"taskfl_{name}", ins, [u_m - ca.mtimes(B, lam), ok], names,
                                ["u", "ok"])
    return out


#: Outcome codes of :func:`contact_allocation`, most constrained first.
ALLOCATION_STATUS = ("all constraints", "torque limits dropped", "CoP dropped",
                     "friction dropped", "eq. 2.41 (infeasible)")


def contact_allocation(u_m: np.ndarray, B: np.ndarray, F_tot: np.ndarray, W_u: np.ndarray,
                       heel: float, toe: float, u_max: float, f_min: float = 0.0,
                       friction: float | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Double-stance torques of eq. 2.41's family that respect the feet's contact.

    Every torque vector producing the motion of eq. 2.39 is ``u = u_m - B lam`` with ``lam``
    [N] the ground force on the unpinned (point-contact) foot (see :func:`build_task_fl`,
    output ``ds_family``); eq. 2.41 is the member minimizing ``u^T W_u u``. This picks the
    member minimizing the same cost subject to

    * both feet pressing on the ground: ``lam_y >= f_min`` and ``R_y >= f_min``, with
      ``R = F_tot - lam`` the pinned (ankle-actuated) foot's ground force;
    * the CoP of the ankle-actuated flat foot inside it: ``heel <= -u_ankle / R_y <= toe``
      (the moment balance of :func:`build_task_fl`; m from the ankle);
    * ``|u_i| <= u_max``;
    * optionally, both ground forces inside the friction cone ``|F_x| <= friction F_y``.

    If no member satisfies all of these, the torque limits are dropped first (the applied
    torques are then saturated as usual), then the CoP limits, then the friction cone, then
    everything (eq. 2.41).

    Parameters
    ----------
    u_m : numpy.ndarray, shape (5,)
        Torques with ``lam = 0`` [Nm].
    B : numpy.ndarray, shape (5, 2)
        ``S^-1 J_c^T`` [m].
    F_tot : numpy.ndarray, shape (2,)
        Total ground force the motion needs, ``m (a_CoM + g)`` [N].
    W_u : numpy.ndarray, shape (5, 5)
        Weight on the joint torques (``S^T W S`` for the thesis's W on ``S u``).
    heel, toe : float
        Allowed CoP interval from the ankle [m] (heel < 0 < toe).
    u_max : float
        Torque limit [Nm].
    f_min : float
        Least normal force on either foot [N].
    friction : float, optional
        Friction coefficient of both feet (None: no limit on the tangential forces).

    Returns
    -------
    u : numpy.ndarray, shape (5,)
        Torques [Nm] (not saturated).
    lam : numpy.ndarray, shape (2,)
        Ground force on the unpinned foot they imply [N].
    status : int
        Index into :data:`ALLOCATION_STATUS`.
    """
    u_m, B, F = np.asarray(u_m, float), np.asarray(B, float), np.asarray(F_tot, float)
    H = B.T @ W_u @ B
    H = 0.5 * (H + H.T)
    g = -B.T @ W_u @ u_m
    rows_n = ([[0.0, -1.0], [0.0, 1.0]], [-f_min, F[1] - f_min])
    if friction is None:
        rows_f: tuple[list, list] = ([], [])
    else:  # |lam_x| <= mu lam_y and |F_x - lam_x| <= mu (F_y - lam_y)
        mu = float(friction)
        rows_f = ([[1.0, -mu], [-1.0, -mu], [-1.0, mu], [1.0, mu]],
                  [0.0, 0.0, mu * F[1] - F[0], mu * F[1] + F[0]])
    b0 = B[0]
    rows_c = ([[-b0[0], -b0[1] - heel], [b0[0], b0[1] + toe]],
              [-u_m[0] - heel * F[1], u_m[0] + toe * F[1]])
    rows_u = (np.vstack([-B, B]), np.concatenate([u_max - u_m, u_max + u_m]))
    levels = (
        (rows_n, rows_f, rows_c, rows_u),
        (rows_n, rows_f, rows_c),
        (rows_n, rows_f),
        (rows_n,),
    )
    for status, parts in enumerate(levels):
        if status == 3 and friction is None:
            continue  # the same problem as level 2
        G = np.vstack([np.asarray(r[0], float).reshape(-1, 2) for r in parts])
        hh = np.concatenate([np.asarray(r[1], float).reshape(-1) for r in parts])
        z = qp_small(H, g, G, hh)
        if z is not None:
            return u_m - B @ z, z, status
    z = np.linalg.solve(H, -g)
    return u_m - B @ z, z, len(levels)


def qp_small(H: np.ndarray, g: np.ndarray, G: np.ndarray, h: np.ndarray,
             tol: float = 1e-9, z0: np.ndarray | None = None) -> np.ndarray | None:
    """Minimize ``0.5 z^T H z + g^T z`` subject to ``G z <= h`` (H SPD, small and dense).

    Exact (a finite active-set method): with ``H = L L^T`` and ``w = L^T (z - z0)``, ``z0 =
    -H^-1 g`` the unconstrained minimum, the problem is the least-distance program ``min
    |w|`` s.t. ``G L^-T w <= h - G z0``, which Lawson and Hanson (Solving Least Squares
    Problems, ch. 23) reduce to one non-negative least-squares problem
    (:func:`scipy.optimize.nnls`). Constraint rows are scaled to unit norm first. ``z0``, the
    unconstrained minimum when the caller already has it, saves a solve.

    Returns
    -------
    numpy.ndarray or None
        The minimizer, or None if the constraints are inconsistent.
    """
    from scipy.optimize import nnls

    z0 = -np.linalg.solve(H, g) if z0 is None else np.asarray(z0, float).reshape(-1)
    slack = h - G @ z0
    if np.all(slack >= -tol * (1.0 + np.abs(h))):
        return z0
    L = np.linalg.cholesky(H)
    Gt = np.linalg.solve(L, G.T).T  # G L^-T
    norm = np.linalg.norm(Gt, axis=1)
    keep = norm > 1e-14
    if not np.all(keep):  # rows with no z dependence: consistent or not, by their slack
        if np.any(slack[~keep] < -tol * (1.0 + np.abs(h[~keep]))):
            return None
        Gt, slack, norm = Gt[keep], slack[keep], norm[keep]
    Gt, slack = Gt / norm[:, None], slack / norm
    # LDP  min |w|  s.t.  (-Gt) w >= -slack:  NNLS on E = [(-Gt)^T; (-slack)^T], f = e_{n+1}
    n = Gt.shape[1]
    E = np.vstack([-Gt.T, -slack[None, :]])
    f = np.zeros(n + 1)
    f[n] = 1.0
    y, _ = nnls(E, f, maxiter=50 * E.shape[1])
    r = E @ y - f
    if abs(r[n]) < 1e-12:
        return None  # the constraints are inconsistent
    w = -r[:n] / r[n]
    if np.any(Gt @ w - slack > 1e-7 * (1.0 + np.abs(slack))):
        return None
    z = z0 + np.linalg.solve(L.T, w)
    # polish: the equality-constrained minimum on the active set (the LDP's w carries the
    # rounding of 1 / r[n]); kept if it is feasible with multipliers >= 0
    act = np.flatnonzero(keep)[Gt @ w - slack > -1e-6 * (1.0 + np.abs(slack))]
    if 0 < act.size <= G.shape[1]:
        Ga, n_z = G[act], G.shape[1]
        K = np.zeros((n_z + act.size, n_z + act.size))
        K[:n_z, :n_z], K[:n_z, n_z:], K[n_z:, :n_z] = H, Ga.T, Ga
        try:
            sol = np.linalg.solve(K, np.concatenate([-g, h[act]]))
        except np.linalg.LinAlgError:
            return z
        zp, mu = sol[:n_z], sol[n_z:]
        if (np.all(G @ zp - h <= tol * (1.0 + np.abs(h)))
                and np.all(mu >= -1e-9 * (1.0 + np.abs(mu).max()))):
            return zp
    return z


#: Rows of ``|u| <= u_max`` for five torques, ``[I; -I] u <= u_max``.
_BOX5 = np.vstack([np.eye(5), -np.eye(5)])
#: Outcome codes of :func:`cop_allocation`, most constrained first.
SS_ALLOCATION_STATUS = ("all constraints", "torque limits dropped", "eq. 2.31 (infeasible)")


def cop_allocation(u_fl: np.ndarray, A: np.ndarray, c: np.ndarray, xdd_d: np.ndarray,
                   task_weights: np.ndarray, heel: float, toe: float, u_max: float,
                   mass: float, g: float, f_min: float = 0.0
                   ) -> tuple[np.ndarray, int]:
    """Single-stance torques closest to eq. 2.31's task accelerations with the CoP in the foot.

    In single stance the task acceleration is affine in the torques, ``a_t = A u + c``
    (output ``ss_family`` of :func:`build_task_fl`), and eq. 2.31 is the ``u`` with ``a_t =
    xddot_d`` (eq. 2.32): five tasks fix all five torques and nothing keeps the CoP in the
    foot. This picks the ``u`` minimizing ``(a_t - xddot_d)^T W_t (a_t - xddot_d)`` subject to

    * the stance foot pressing on the ground, ``R_y = m (a_t[1] + g) >= f_min`` (task row 1 is
      the CoM's vertical acceleration; a pinned foot carries the whole ground force);
    * its CoP inside it, ``heel <= -u_ankle / R_y <= toe`` (the flat foot's moment balance);
    * ``|u_i| <= u_max``.

    It is eq. 2.31 whenever eq. 2.31 satisfies these; otherwise the task errors are shared
    according to ``W_t``. If the constraints are inconsistent the torque limits are dropped
    (the applied torques are then saturated as usual), then everything (eq. 2.31).

    Parameters
    ----------
    u_fl : numpy.ndarray, shape (5,)
        Eq. 2.31's torques [Nm].
    A : numpy.ndarray, shape (5, 5)
        ``J_t,ss M^-1 S`` [task units per Nm s^2].
    c : numpy.ndarray, shape (5,)
        Task acceleration with ``u = 0`` (m/s^2, rad/s^2).
    xdd_d : numpy.ndarray, shape (5,)
        Desired task acceleration, eq. 2.32 (m/s^2, rad/s^2).
    task_weights : numpy.ndarray, shape (5,)
        Diagonal of ``W_t`` for CoM x, y, swing foot x, y, trunk (> 0).
    heel, toe : float
        Allowed CoP interval from the ankle [m] (heel < 0 < toe).
    u_max : float
        Torque limit [Nm].
    mass, g : float
        Robot mass [kg], gravity [m/s^2].
    f_min : float
        Least normal force [N].

    Returns
    -------
    u : numpy.ndarray, shape (5,)
        Torques [Nm] (not saturated).
    status : int
        Index into :data:`SS_ALLOCATION_STATUS`.
    """
    A, c, xdd_d = (np.asarray(v, float) for v in (A, c, xdd_d))
    u_fl = np.asarray(u_fl, float).reshape(-1)
    WA = A * np.asarray(task_weights, float)[:, None]
    H = A.T @ WA
    H = 0.5 * (H + H.T)
    gq = WA.T @ (c - xdd_d)
    a_y, c_y = mass * A[1], mass * (c[1] + g)  # R_y = a_y u + c_y
    e0 = np.zeros(5)
    e0[0] = 1.0
    rows_c = (np.vstack([-a_y, -e0 - toe * a_y, e0 + heel * a_y]),
              np.array([c_y - f_min, toe * c_y, -heel * c_y]))
    G = np.vstack([rows_c[0], _BOX5])
    hh = np.concatenate([rows_c[1], np.full(10, float(u_max))])
    for status, n_rows in enumerate((G.shape[0], 3)):  # all rows; without the torque box
        u = qp_small(H, gq, G[:n_rows], hh[:n_rows], z0=u_fl)  # u_fl: unconstrained minimum
        if u is not None:
            return u, status
    return u_fl, 2


def pack_p(ref: np.ndarray, gains: TaskFLGains, theta5_des: float, feedforward: bool,
           u_max: float, weights: tuple[float, ...],
           weighting: str = "generalized") -> np.ndarray:
    """The flat parameter vector ``P`` (:data:`P_LAYOUT`).

    Parameters
    ----------
    ref : numpy.ndarray, shape (12,)
        Reference, :data:`REF_NAMES` (m, m/s, m/s^2, relative to the stance foot).
    gains : TaskFLGains
        Eqs. 2.32/2.40.
    theta5_des : float
        Trunk reference [rad].
    feedforward : bool
        Add the template's accelerations.
    u_max : float
        Torque limit [Nm].
    weights : tuple of float
        Diagonal of W (eq. 2.41), five numbers > 0.
    weighting : {"generalized", "joint"}
        What W weights (:data:`WEIGHTINGS`).
    """
    if weighting not in WEIGHTINGS:
        raise InputError(f"weighting {weighting!r}: use one of {', '.join(WEIGHTINGS)}")
    P = np.zeros(N_P)
    P[P_LAYOUT["ref"]] = ref
    P[P_LAYOUT["gains"]] = gains.values
    P[P_LAYOUT["theta5"]] = theta5_des
    P[P_LAYOUT["ff"]] = 1.0 if feedforward else 0.0
    P[P_LAYOUT["u_max"]] = u_max
    P[P_LAYOUT["w"]] = weights
    P[P_LAYOUT["weighting"]] = 1.0 if weighting == "joint" else 0.0
    return P


def describe(gains: TaskFLGains, theta5_des: float, feedforward: bool,
             weights: tuple[float, ...]) -> dict[str, Any]:
    """Canonical JSON-able controller spec (part of the run's cache key)."""
    return {"name": "task-fl", "gains": gains.label, **gains.as_dict(),
            "theta5_des": float(theta5_des), "feedforward": bool(feedforward),
            "W_diag": [float(v) for v in weights]}


__all__ = [
    "ALLOCATION_STATUS",
    "GAIN_NAMES",
    "GAIN_SETS",
    "N_P",
    "N_Q",
    "P_LAYOUT",
    "Q_LAYOUT",
    "REF_NAMES",
    "SS_ALLOCATION_STATUS",
    "TABLE_2_2",
    "WEIGHTINGS",
    "TaskFLGains",
    "build_task_fl",
    "check_model",
    "contact_allocation",
    "cop_allocation",
    "describe",
    "pack_p",
    "parse_gains",
    "parse_weights",
    "qp_small",
]
