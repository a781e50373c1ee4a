"""Physics check of stored 5-link gaits: re-integrate the stored inputs with SciPy.

A gait entry is re-simulated with its stored element-wise constant inputs (``solve_ivp``,
DOP853, rtol = atol = 1e-10, restarted at every element boundary where the input jumps) on the
model rebuilt from the entry's spec with the stored model parameters. Two errors are
reported, in the state's units (rad and rad/s):

``element_error``
    Each element integrated from the collocation state at its start; the largest difference
    to the collocation polynomial at the element's end. This checks the stored solution
    against the physics, element by element (the collocation discretisation error), and is
    what :data:`TOLERANCE` applies to.
``open_loop_error``
    The whole step integrated open loop from the initial state; the difference at the end of
    the step. Reported, not checked: the uncontrolled walker is unstable, so any defect grows
    along the step (measured on the chapter 6 gait: about x2.5 per element, 1e-6 defects
    growing to O(1) over 24 elements), which says more about the walker than the solution.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from bipedcli.store import Entry, register_check

#: Pass/fail tolerance of the element-wise re-integration error, rad and rad/s. Measured on
#: the shipped reference gaits (degree 3): chapter 6 (N = 24) 2e-9 to 1e-5, chapter 5
#: (N = 12) up to 2e-4, chapter 4 (N = 12, steps up to 0.8 s, so 67 ms elements) up to
#: 5.3e-4 — the collocation discretisation error of the thesis's grids. A finer grid
#: (``--nodes``) shrinks it.
TOLERANCE = 1e-3


def reintegration_errors(entry: Entry) -> dict[str, float]:
    """Element-wise and open-loop re-integration errors of a gait entry.

    Parameters
    ----------
    entry : Entry
        A ``gait`` entry of subkind ``walk`` or ``stepdown``.

    Returns
    -------
    dict of str to float
        ``element_error`` and ``open_loop_error`` [rad, rad/s].
    """
    from bipedcli.codegen import compile_function
    from bipedcli.optimize.gaits.model_spec import build_model
    from bipedcli.optimize.gaits.trajectory import result_from_entry

    model_spec = dict(entry.spec["model"])
    p_model = np.asarray(entry.array("p_model"), dtype=float)
    if model_spec["biarticular"]:
        model_spec["springs"] = {"kappa_bar": float(p_model[0]), "r": float(p_model[1])}
    model = build_model(model_spec)
    ode = compile_function(model.fn.ode)
    phase = result_from_entry(entry).phases[0]

    def integrate(k: int, x0: np.ndarray) -> np.ndarray:
        uk = np.asarray(phase.u[k], dtype=float)
        sol = solve_ivp(lambda _t, y: ode(y, uk, p_model), (phase.t_grid[k], phase.t_grid[k + 1]),
                        x0, method="DOP853", rtol=1e-10, atol=1e-10)
        if not sol.success:
            raise RuntimeError(f"re-integration failed in element {k}: {sol.message}")
        return sol.y[:, -1]

    element_error = 0.0
    x = phase.evaluate(phase.t_grid[0])
    for k in range(phase.n_intervals):
        x_end = phase.x_coeff[k + 1, 0] if k + 1 < phase.n_intervals else phase.x[-1]
        local = integrate(k, phase.x_coeff[k, 0])
        element_error = max(element_error, float(np.max(np.abs(local - x_end))))
        x = integrate(k, x)
    return {"element_error": element_error,
            "open_loop_error": float(np.max(np.abs(x - phase.x[-1])))}


def check_reintegration(entry: Entry) -> list[str]:
    """``verify --physics`` check: the element-wise re-integration error is below tolerance."""
    if entry.subkind not in ("walk", "stepdown") or entry.status != "ok":
        return []
    if "phases/0/u" not in entry.arrays:
        return ["gait has no stored inputs to re-integrate"]
    return problems_of(reintegration_errors(entry))


def problems_of(errors: dict[str, float]) -> list[str]:
    """The verdict on :func:`reintegration_errors`: one message per failed tolerance."""
    err = errors["element_error"]
    if not err < TOLERANCE:
        return [f"re-integration error {err:.3g} exceeds {TOLERANCE:g} (rad, rad/s) "
                "in at least one element"]
    return []


register_check("gait", check_reintegration, name="reintegration", physics=True)
