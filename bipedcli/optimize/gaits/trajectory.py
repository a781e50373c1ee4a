"""A stored gait as a trajectory: rebuild the collocation solution from a library entry.

Gait entries store, per phase, the node times ``t``, states ``x``, element inputs ``u``,
element boundaries ``t_grid``, collocation times ``t_z`` and algebraic variables ``z``, the
Lagrange node values ``x_coeff`` with the normalised nodes ``tau``, and the duration ``T``
(see :meth:`bipedcli.optimize.Result.to_arrays`). From them :func:`result_from_entry` rebuilds
an :class:`~bipedcli.optimize.Result` whose ``evaluate`` gives the state between points
exactly as the optimizer saw it — used for warm starts, for stepping-down gaits that start
where a walking gait ends, and for re-integration checks.
"""

from __future__ import annotations

import numpy as np

from bipedcli.optimize import PhaseResult, Result
from bipedcli.store import Entry


def result_from_entry(entry: Entry) -> Result:
    """Rebuild the optimizer's :class:`~bipedcli.optimize.Result` from a gait entry.

    Parameters
    ----------
    entry : Entry
        A gait entry written by :mod:`bipedcli.optimize.gaits.runner`.

    Returns
    -------
    Result
        With trajectories, parameters and the raw NLP vectors (for same-structure warm starts).
    """
    names = set(entry.arrays)
    phases = []
    k = 0
    tau = entry.array("tau")
    while f"phases/{k}/x" in names:
        a = {leaf: entry.array(f"phases/{k}/{leaf}")
             for leaf in ("t", "x", "u", "t_grid", "t_z", "z", "x_coeff", "T", "t0")}
        phases.append(PhaseResult(
            name=str(entry.meta.get("phase_names", [""] * (k + 1))[k]),
            t0=float(a["t0"]), T=float(a["T"]), n_intervals=int(a["u"].shape[0]),
            t=a["t"], x=a["x"], u=a["u"], t_grid=a["t_grid"], t_z=a["t_z"], z=a["z"],
            x_coeff=a["x_coeff"], tau=tau,
        ))
        k += 1
    s = entry.solver
    return Result(
        status=str(s.get("status", "")), success=bool(s.get("success", False)),
        iterations=int(s.get("iterations", 0)), objective=float(s.get("objective", np.nan)),
        max_violation=float(s.get("max_violation", np.nan)), violations={},
        t_build=0.0, t_solve=0.0, phases=phases, p=entry.array("p"),
        param_names=tuple(entry.meta.get("param_names", ())),
        constants=dict(entry.meta.get("constants", {})),
        scheme=str(entry.spec.get("scheme", entry.meta.get("scheme", "legendre"))),
        degree=int(entry.meta.get("degree", tau.size - 1)),
        w=entry.array("w"), lam_x=entry.array("lam_x"), lam_g=entry.array("lam_g"),
    )


def dense(result: Result, phase: int = 0, samples: int = 2001
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform samples ``(t, x, u)`` of one phase of a solution.

    Parameters
    ----------
    result : Result
        A solution.
    phase : int
        Phase index.
    samples : int
        Number of samples including both ends.

    Returns
    -------
    tuple of numpy.ndarray
        Times [s], states and inputs at the samples.
    """
    ph = result.phases[phase]
    t = np.linspace(ph.t0, ph.t0 + ph.T, samples)
    x = ph.evaluate(t)
    u = ph.input_at(np.minimum(t, ph.t0 + ph.T * (1.0 - 1e-12)))
    return t, np.atleast_2d(x), np.atleast_2d(u)
