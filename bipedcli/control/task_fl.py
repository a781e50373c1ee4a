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
#: torque limit, diagonal of W (5).
P_LAYOUT = {"ref": slice(0, 12), "gains": slice(12, 18), "theta5": slice(18, 19),
            "ff": slice(19, 20), "u_max": slice(20, 21), "w": slice(21, 26)}
N_P = 26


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
        ``ss_aux``/``ds_aux(x, P) -> (u, u_raw, err, cop, R_st, lam, com, foot)``: applied and
        unsaturated torques [Nm], task errors (CoM x, y [m], swing foot x, y [m], trunk [rad];
        swing foot 0 in double stance), centre of pressure of the ankle-actuated foot
        relative to its ankle [m], ground force on that foot [N], on the front foot in double
        stance [N] (0 in single stance), CoM and swing foot relative to the stance foot [m].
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
    pinv = ca.mtimes([Winv, Gam, ca.inv(ca.mtimes([Gam.T, Winv, Gam]))])  # (Gamma^T)^+W
    u_raw_ds = ca.solve(S, ca.mtimes(pinv, u_a))  # eq. 2.41
    u_ds = ca.fmin(ca.fmax(u_raw_ds, -u_max), u_max)
    qdd_ds, lam = model.fn.double_stance(q, qd, u_ds, p)  # eqs. 2.12-2.15
    acom_ds = model.fn.com_acceleration(q, qd, qdd_ds, p)
    R_ds = mass * (acom_ds + ca.vertcat(0, g)) - lam  # rear (ankle) foot's share
    cop_ds = -u_ds[0] / R_ds[1]
    err_ds = ca.vertcat(e_ds[0], e_ds[1], 0, 0, e_ds[2])

    ins, names = [x, P], ["x", "P"]
    aux_out = ["u", "u_raw", "err", "cop", "R_st", "lam", "com", "foot"]
    fns = {
        "ss_rhs": ca.Function("taskfl_ss_rhs", ins, [ca.vertcat(qd, qdd_ss)], names, ["xdot"]),
        "ds_rhs": ca.Function("taskfl_ds_rhs", ins, [ca.vertcat(qd, qdd_ds)], names, ["xdot"]),
        "ss_aux": ca.Function("taskfl_ss_aux", ins,
                              [u_ss, u_raw_ss, e_ss, cop_ss, R_ss, ca.SX.zeros(2), com, foot],
                              names, aux_out),
        "ds_aux": ca.Function("taskfl_ds_aux", ins,
                              [u_ds, u_raw_ds, err_ds, cop_ds, R_ds, lam, com, foot],
                              names, aux_out),
        # guards: [swing foot y, hip y, theta5, stance-foot normal force, front-foot normal]
        "ss_guard": ca.Function("taskfl_ss_guard", ins,
                                [ca.vertcat(foot[1], hip[1], q[4], R_ss[1], 1.0)], names, ["g"]),
        "ds_guard": ca.Function("taskfl_ds_guard", ins,
                                [ca.vertcat(foot[1], hip[1], q[4], R_ds[1], lam[1])], names,
                                ["g"]),
        "gamma": ca.Function("taskfl_gamma", [q], [Gam], ["q"], ["Gamma"]),
        "task_ss": ca.Function("taskfl_task_ss", [q], [xt, J_ss], ["q"], ["x_t", "J_t"]),
    }
    return fns


def pack_p(ref: np.ndarray, gains: TaskFLGains, theta5_des: float, feedforward: bool,
           u_max: float, weights: tuple[float, ...]) -> np.ndarray:
    """The flat parameter vector ``P`` (:data:`P_LAYOUT`)."""
    P = np.zeros(N_P)
    P[P_LAYOUT["ref"]] = ref
    P[P_LAYOUT["gains"]] = gains.values
    P[P_LAYOUT["theta5"]] = theta5_des
    P[P_LAYOUT["ff"]] = 1.0 if feedforward else 0.0
    P[P_LAYOUT["u_max"]] = u_max
    P[P_LAYOUT["w"]] = weights
    return P


def describe(gains: TaskFLGains, theta5_des: float, feedforward: bool,
             weights: tuple[float, ...]) -> dict[str, Any]:
    """Canonical JSON-able controller spec (part of the run's cache key)."""
    return {"name": "task-fl", "gains": gains.label, **gains.as_dict(),
            "theta5_des": float(theta5_des), "feedforward": bool(feedforward),
            "W_diag": [float(v) for v in weights]}


__all__ = [
    "GAIN_NAMES",
    "GAIN_SETS",
    "N_P",
    "P_LAYOUT",
    "REF_NAMES",
    "TABLE_2_2",
    "TaskFLGains",
    "build_task_fl",
    "check_model",
    "describe",
    "pack_p",
    "parse_gains",
    "parse_weights",
]
