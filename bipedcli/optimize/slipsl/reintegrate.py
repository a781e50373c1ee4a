"""Physics check of stored SLIP-SL gaits: re-integrate the passive model with SciPy.

The SLIP-SL is passive (no inputs, section 2.1.2), so a stored gait is fully determined by its
parameters and initial state. With ``solve_ivp`` (DOP853, rtol = atol = 1e-11) on the model's
own right-hand sides (eqs. 2.1-2.6, rebuilt from Table 2.1 with the stored parameters):

``element_error``
    Each collocation element of both phases integrated from the stored polynomial's value at
    its start; the largest difference to the polynomial at the element's end (m, rad, m/s,
    rad/s). This is the collocation discretisation error; :data:`TOLERANCE` applies to it.
``open_loop_error``
    The whole step integrated open loop: single stance from the stored initial state for the
    stored ``T1``, the touch-down map (CoM position and velocity), double stance for ``T2``;
    the largest difference of the single stance end state and of the double stance end state
    to the stored ones. Reported, and checked against :data:`OPEN_LOOP_TOLERANCE`.
``touchdown_time_error``, ``liftoff_time_error``
    Event times of the open-loop run (swing foot height falling through 0 after
    ``0.5 T1``; trailing leg reaching ``L0_ds``) minus the stored ``T1`` and ``T1 + T2``, s
    (``nan`` when the event does not occur within 1.5 times the stored phase).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from bipedcli.store import Entry, register_check

#: Element-wise re-integration tolerance (m, rad, m/s, rad/s). Measured on trajectories A-D
#: (N = 10, d = 3): 1.1e-7 to 1.6e-6 element-wise, 1.9e-7 to 2.9e-6 open loop (see
#: docs/slipsl.md); the coarse N = 6 test gait stays below 1e-3 as well.
TOLERANCE = 1e-3
#: Open-loop whole-step tolerance (same units).
OPEN_LOOP_TOLERANCE = 1e-2

_RTOL = 1e-11


def reintegration_errors(entry: Entry) -> dict[str, float]:
    """Element-wise and open-loop re-integration errors of a ``gait/slipsl`` entry.

    Parameters
    ----------
    entry : Entry
        The stored gait.

    Returns
    -------
    dict of str to float
        See the module docstring.
    """
    from bipedcli.models import slipsl
    from bipedcli.optimize.slipsl.trajectory import model_params, result_from_entry, step_length

    model = slipsl()
    res = result_from_entry(entry)
    p = model_params(res)
    L = step_length(res)
    feet = np.array([L, 0.0])
    rhs_ss = model.fn.rhs
    rhs_ds = model.fn.ds_rhs if hasattr(model.fn, "ds_rhs") else None

    def f_ss(_t: float, y: np.ndarray) -> np.ndarray:
        return np.asarray(rhs_ss(y, 0.0, p)).reshape(-1)

    def f_ds(_t: float, y: np.ndarray) -> np.ndarray:
        if rhs_ds is not None:
            return np.asarray(rhs_ds(y, feet, p)).reshape(-1)
        acc = np.asarray(model.fn.ds_forward_dynamics(y[:2], y[2:], feet, p)).reshape(-1)
        return np.concatenate([y[2:], acc])

    def run(f, t0: float, t1: float, y0: np.ndarray, events=None):
        sol = solve_ivp(f, (t0, t1), np.asarray(y0, dtype=float), method="DOP853",
                        rtol=_RTOL, atol=_RTOL, events=events)
        if not sol.success:
            raise RuntimeError(f"re-integration failed: {sol.message}")
        return sol

    element_error = 0.0
    for ph, f in zip(res.phases, (f_ss, f_ds), strict=True):
        for k in range(ph.n_intervals):
            x_end = ph.x_coeff[k + 1, 0] if k + 1 < ph.n_intervals else ph.x[-1]
            y = run(f, ph.t_grid[k], ph.t_grid[k + 1], ph.x_coeff[k, 0]).y[:, -1]
            element_error = max(element_error, float(np.max(np.abs(y - x_end))))

    ss, ds = res.phases
    y_ss = run(f_ss, ss.t0, ss.t0 + ss.T, ss.x[0]).y[:, -1]
    err_ss = float(np.max(np.abs(y_ss - ss.x[-1])))
    z0, zd0, _ = model.touchdown(y_ss[:4], y_ss[4:], 0.0, p=p)
    y_ds = run(f_ds, ds.t0, ds.t0 + ds.T, np.concatenate([z0, zd0])).y[:, -1]
    err_ds = float(np.max(np.abs(y_ds - ds.x[-1])))

    def td(_t: float, y: np.ndarray) -> float:
        return float(np.asarray(model.fn.swing_foot(y[:4], p))[1, 0])

    td.terminal, td.direction = True, -1  # type: ignore[attr-defined]
    t_mid = ss.t0 + 0.5 * ss.T
    y_mid = run(f_ss, ss.t0, t_mid, ss.x[0]).y[:, -1]
    ev = run(f_ss, t_mid, ss.t0 + 1.5 * ss.T, y_mid, events=td)
    td_err = float(ev.t_events[0][0] - (ss.t0 + ss.T)) if ev.t_events[0].size else np.nan

    def lo(_t: float, y: np.ndarray) -> float:
        return float(np.hypot(y[0], y[1]) - p[5])

    lo.terminal, lo.direction = True, 1  # type: ignore[attr-defined]
    ev2 = run(f_ds, ds.t0, ds.t0 + 1.5 * ds.T, np.concatenate([z0, zd0]), events=lo)
    lo_err = float(ev2.t_events[0][0] - (ds.t0 + ds.T)) if ev2.t_events[0].size else np.nan
    return {"element_error": element_error, "open_loop_error": max(err_ss, err_ds),
            "touchdown_time_error": td_err, "liftoff_time_error": lo_err}


def check_reintegration(entry: Entry) -> list[str]:
    """``library verify --physics`` check of ``gait/slipsl`` entries with status ``ok``."""
    if entry.subkind != "slipsl" or entry.status != "ok":
        return []
    if "phases/1/x" not in entry.arrays:
        return ["slipsl gait has no stored double stance phase to re-integrate"]
    return problems_of(reintegration_errors(entry))


def problems_of(err: dict[str, float]) -> list[str]:
    """The verdict on :func:`reintegration_errors`: one message per failed tolerance."""
    problems = []
    if not err["element_error"] < TOLERANCE:
        problems.append(f"re-integration error {err['element_error']:.3g} exceeds "
                        f"{TOLERANCE:g} (m, rad, m/s, rad/s) in at least one element")
    if not err["open_loop_error"] < OPEN_LOOP_TOLERANCE:
        problems.append(f"open-loop re-integration of the step differs by "
                        f"{err['open_loop_error']:.3g} (tolerance {OPEN_LOOP_TOLERANCE:g})")
    return problems


register_check("gait", check_reintegration, name="slipsl-reintegration", physics=True)
