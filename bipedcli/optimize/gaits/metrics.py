"""Gait metrics from a collocation solution (thesis eqs. 4.24 / 6.18 and friends).

Definitions (all per step, SI units):

* ``step_time`` T [s], ``step_length`` L [m] (swing-foot x at touch-down),
  ``landing_height`` [m] (swing-foot y at touch-down: 0 on flat ground, -0.10 to -0.11 m for
  the stepping-down gait),
  ``avg_speed`` = L / T [m/s];
* ``sr`` (specific resistance, eq. 4.24) = ∫ Σ_i |u_i w_i| dt / (M g L), with ``w_i`` the
  rate of actuator i's own joint (relative knee/hip flexion rates; the ankle's is the stance
  shank's absolute rate);
* ``cot`` (mechanical cost of transport) = ∫ Σ_i max(u_i w_i, 0) dt / (M g L): positive work
  only, the usual definition for the SLIP-SL comparison of chapter 2;
* ``effort`` = ∫ u'u dt [N²m²s] (eq. 6.12), ``max_abs_u`` [Nm] over the joint torques;
* ``max_abs_link_rate`` / ``max_abs_joint_rate`` [rad/s]: largest absolute link rate
  (theta1..theta5 dot) and actuator joint rate (the two readings of eq. 4.17);
* ``zmp_min`` / ``zmp_max`` [m] for the fully actuated robot (eq. 4.18), over the dense
  samples (the NLP bounds the ZMP at the collocation points only, as eq. 4.14 states).

Integrals are evaluated on a dense time grid (the collocation polynomial for the state, the
element-wise constant input), not with the solver's own quadrature, so they are a check as well.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from bipedcli.models.biped import FiveLinkModel
from bipedcli.optimize.gaits.builder import _JOINT_OF_INPUT


def _joint_rates_fn(model: FiveLinkModel) -> ca.Function:
    q = ca.SX.sym("q", model.n_q)
    qdot = ca.SX.sym("qdot", model.n_q)
    p = ca.SX.sym("p", len(model.p_names))
    phi = model.fn.joint_angles(q, p)
    return ca.Function("joint_rates", [q, qdot, p], [ca.jtimes(phi, q, qdot)])


def gait_metrics(model: FiveLinkModel, t: np.ndarray, x: np.ndarray, u: np.ndarray,
                 p_model: np.ndarray, samples: int = 2001) -> dict[str, float]:
    """Metrics of one step from dense samples.

    Parameters
    ----------
    model : FiveLinkModel
        The robot.
    t : numpy.ndarray, shape (K,)
        Sample times, s (uniform, covering [0, T]).
    x : numpy.ndarray, shape (K, 2 n_q)
        States at the samples [rad, rad/s].
    u : numpy.ndarray, shape (K, n_u)
        Inputs at the samples [Nm, N].
    p_model : numpy.ndarray
        Model parameter vector (``model.p_names``).
    samples : int
        Unused (kept for signature stability of callers passing it).

    Returns
    -------
    dict of str to float
        See the module docstring.
    """
    n_q = model.n_q
    q, qdot = x[:, :n_q], x[:, n_q:]
    rates = np.asarray(_joint_rates_fn(model).map(len(t))(q.T, qdot.T, p_model)).T
    joint_u = [i for i, n in enumerate(model.u_names) if n in _JOINT_OF_INPUT]
    joint_idx = [_JOINT_OF_INPUT[model.u_names[i]] for i in joint_u]
    power = u[:, joint_u] * rates[:, joint_idx]
    T = float(t[-1] - t[0])
    sw_end = model.swing_foot(q[-1], p=p_model)
    L = float(sw_end[0])
    weight = model.mass * model.params["g"]
    abs_work = float(np.trapezoid(np.abs(power).sum(axis=1), t))
    pos_work = float(np.trapezoid(np.clip(power, 0.0, None).sum(axis=1), t))
    out = {
        "step_time": T,
        "step_length": L,
        "landing_height": float(sw_end[1]),
        "avg_speed": L / T if T > 0 else float("nan"),
        "sr": abs_work / (weight * L) if L > 0 else float("nan"),
        "cot": pos_work / (weight * L) if L > 0 else float("nan"),
        "effort": float(np.trapezoid((u[:, joint_u] ** 2).sum(axis=1), t)),
        "max_abs_u": float(np.max(np.abs(u[:, joint_u]))) if joint_u else 0.0,
        "max_abs_link_rate": float(np.max(np.abs(qdot[:, :5]))),
        "max_abs_joint_rate": float(np.max(np.abs(rates))),
    }
    if model.actuation == "full":
        zmp = np.asarray(model.zmp(q, qdot, u, p=p_model)).reshape(-1)
        out["zmp_min"] = float(zmp.min())
        out["zmp_max"] = float(zmp.max())
    return out
