"""Metrics of a SLIP-SL gait (thesis Figure 2.7), evaluated on dense samples.

All per step, SI units:

* ``step_length`` L (m): swing foot x at touch-down minus the stance foot;
* ``t_ss``, ``t_ds``, ``step_time`` = ``t_ss + t_ds`` (s); ``avg_speed`` = L / step_time (m/s;
  by eq. 2.26 the CoM advances by exactly L per step);
* ``cot``: ``(int |P_st| + |P_leg| + |P_foot| dt over single stance + int |P_st| + |P_sw| dt
  over double stance) / (m g L)``, the absolute power of every spring (force times the rate of
  its own deflection coordinate; see :mod:`bipedcli.optimize.slipsl.builder`), integrated with
  the trapezoidal rule on 2001 samples per phase of the collocation polynomials, independent
  of the solver's slack variables and quadrature;
* ``foot_term``: ``w / T1 * int (y_swFoot / h_obs)^2 dt`` (the second cost term);
* ``y_com_min``, ``y_com_max`` (m), ``swing_height_max`` (m);
* ``x_com_monotonic`` (bool): the CoM moves forward throughout (needed by the natural
  trajectories of section 3.2.1), ``xdot_com_min`` (m/s);
* ``energy_ss_change``, ``energy_ds_change`` (J): total energy change within each phase
  (zero for the passive model up to the discretisation error);
* the optimized parameters by name (``k0_ss`` ... ``theta0``).
"""

from __future__ import annotations

import numpy as np

from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.optimize import Result
from bipedcli.optimize.slipsl.settings import PARAM_NAMES, SlipslSettings
from bipedcli.optimize.slipsl.trajectory import model_params, step_length


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def slipsl_metrics(model: SLIPSLModel, result: Result, st: SlipslSettings,
                   samples: int = 2001) -> dict[str, float | bool]:
    """Metrics of one SLIP-SL step (see the module docstring).

    Parameters
    ----------
    model : SLIPSLModel
        The template.
    result : Result
        The gait.
    st : SlipslSettings
        Its settings (obstacle height and foot-term weight).
    samples : int
        Samples per phase.

    Returns
    -------
    dict
        Metric name to value.
    """
    p = model_params(result)
    L = step_length(result)
    ss, ds = result.phases
    t1 = np.linspace(ss.t0, ss.t0 + ss.T, samples)
    x1 = np.atleast_2d(ss.evaluate(t1))
    q, qd = x1[:, :4], x1[:, 4:]
    tau = np.atleast_2d(model.tau(q, 0.0, p=p))
    L_st = np.atleast_1d(model.stance_leg_length(q, 0.0, p=p)).reshape(-1)
    d = q[:, :2]
    L_st_dot = np.sum(d * qd[:, :2], axis=1) / L_st
    rates = np.column_stack([L_st_dot, qd[:, 2], qd[:, 3]])
    work_ss = _trapz(np.sum(np.abs(tau * rates), axis=1), t1)
    com1 = np.atleast_2d(model.com(q, p=p))
    comv1 = np.atleast_2d(model.com_velocity(q, qd, p=p))
    foot = np.atleast_2d(model.swing_foot(q, p=p))
    e1 = np.atleast_1d(model.energy(q, qd, 0.0, p=p)).reshape(-1)

    t2 = np.linspace(ds.t0, ds.t0 + ds.T, samples)
    z = np.atleast_2d(ds.evaluate(t2))
    feet = np.array([L, 0.0])
    i = {n: k for k, n in enumerate(PARAM_NAMES)}
    k0, L0 = p[i["k0_ds"]], p[i["L0_ds"]]
    work_ds = 0.0
    for xf in feet:
        dv = z[:, :2] - np.array([xf, 0.0])
        ln = np.linalg.norm(dv, axis=1)
        rate = np.sum(dv * z[:, 2:], axis=1) / ln
        work_ds += _trapz(np.abs(k0 * (L0 - ln) * rate), t2)
    e2 = np.atleast_1d(model.ds_energy(z[:, :2], z[:, 2:], feet, p=p)).reshape(-1)

    weight = model.mass * model.constants["g"]
    h = st.obstacle[2]
    xdot_com = np.concatenate([comv1[:, 0], z[:, 2]])
    y_com = np.concatenate([com1[:, 1], z[:, 1]])
    T = ss.T + ds.T
    out: dict[str, float | bool] = {
        "step_length": L,
        "t_ss": float(ss.T),
        "t_ds": float(ds.T),
        "step_time": float(T),
        "avg_speed": L / T,
        "cot": (work_ss + work_ds) / (weight * L),
        "foot_term": float(st.foot_weight) * _trapz((foot[:, 1] / h) ** 2, t1) / ss.T,
        "y_com_min": float(y_com.min()),
        "y_com_max": float(y_com.max()),
        "swing_height_max": float(foot[:, 1].max()),
        "xdot_com_min": float(xdot_com.min()),
        "x_com_monotonic": bool(xdot_com.min() > 0.0),
        "energy_ss_change": float(e1[-1] - e1[0]),
        "energy_ds_change": float(e2[-1] - e2[0]),
    }
    out.update({n: float(v) for n, v in zip(PARAM_NAMES, p, strict=True)})
    return out
