"""The closed-loop step-to-step map of a 5-link gait under its controller.

``StepMap(z)`` starts the walker of :mod:`bipedcli.simulate.walker` just after a touch-down in
the post-impact state ``z = [q; qdot]`` (pinned coordinates, stance foot at the origin, flat
rigid ground, no pushes), lets it walk one step and returns the post-impact state of the next
touch-down (``None`` if it falls first). Its fixed point is the closed-loop periodic gait and
the eigenvalues of its Jacobian are the gait's Floquet multipliers. The map of any other
section of the same orbit (e.g. vertical leg orientation) is conjugate to this one and has the
same non-zero multipliers; the touch-down section is used for the analysis because the
controllers restart there (time since impact, alpha remapping), so the next step depends on
the mechanical state alone.

Section coordinates of the thesis for plots (Figs. 2.12, 4.9) come from the run's recorded
``vlo`` events (:func:`vlo_points_from_events`):
at each vertical-leg-orientation crossing (x_CoM = x of the stance foot, moving forward),
``theta_P = atan2(ydot_CoM, xdot_CoM)`` [rad], ``y_CoM`` [m] and the total energy ``E`` [J].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Sections understood by ``bipedcli poincare --section`` (plus ``alpha=<rad>``).
SECTIONS = ("touchdown", "vlo")


def parse_alpha_section(section: str) -> float | None:
    """The alpha value [rad] of an ``alpha=<rad>`` section, or None for a named section."""
    if not section.startswith("alpha="):
        return None
    try:
        value = float(section.split("=", 1)[1])
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and -1.0 < value < 1.0):
        from bipedcli.errors import InputError

        raise InputError(f"--section {section!r}: alpha must be a number in (-1, 1) rad")
    return value


def alpha_points(model: Any, p_model: NDArray[np.float64], t: NDArray[np.float64],
                 x: NDArray[np.float64], alpha: float) -> list[dict[str, Any]]:
    """Section points where the virtual stance-leg angle crosses ``alpha`` [rad] upward.

    Located between the run's output samples by linear interpolation of the sampled state
    (1 kHz output), within a step (not across an impact).
    """
    n = model.n_q
    a = np.array([float(np.asarray(model.fn.alpha(xi[:n], p_model)).reshape(-1)[0])
                  for xi in x]) - alpha
    out = []
    for i in range(len(t) - 1):
        if a[i] < 0.0 <= a[i + 1] and abs(x[i + 1, 0] - x[i, 0]) < 0.5:
            w = -a[i] / (a[i + 1] - a[i])
            xs = (1 - w) * x[i] + w * x[i + 1]
            out.append(section_coordinates(model, p_model, xs, (1 - w) * t[i] + w * t[i + 1]))
    return out


@dataclass(frozen=True)
class MapSpec:
    """Picklable recipe of a step map (a worker process rebuilds the map from it).

    Attributes
    ----------
    request : RunRequest
        The closed loop (gait, controller, gains, integrator); terrain, pushes and duration
        are replaced by flat ground, none and one step.
    library : str or None
        User library folder (the shipped library is always visible).
    method : str
        Integrator of the map (default DOP853).
    tol : float
        Its rtol = atol (default 1e-10, no step limit): the map must be smooth well below
        the finite-difference step for the Jacobian and the Newton search (at the simulation
        default of 1e-5 the map is noisy at about 1e-6).
    """

    request: Any
    library: str | None
    method: str = "DOP853"
    tol: float = 1e-10

    def build(self) -> StepMap:
        """The step map (compiled functions come from the disk cache in a new process)."""
        from bipedcli.simulate.runs import prepare
        from bipedcli.store import open_library

        lib = open_library(Path(self.library) if self.library else None)
        req = replace(self.request, terrain="flat", delta=0.0, pushes=(), steps=1,
                      duration=10.0, method=self.method, rtol=self.tol, atol=self.tol,
                      max_step=math.inf)
        return StepMap(prepare(req, lib))


class StepMap:
    """Touch-down to touch-down map of a prepared closed loop (see the module docstring).

    Parameters
    ----------
    prep : Prepared
        A validated run request (:func:`bipedcli.simulate.runs.prepare`).
    """

    def __init__(self, prep: Any) -> None:
        from bipedcli.simulate.terrain import flat
        from bipedcli.simulate.walker import ClosedLoop

        self.prep = prep
        self.loop = ClosedLoop(prep.model, prep.p_model, prep.controller, flat(),
                               options=prep.options, limits=prep.request.limits,
                               torque_limit=prep.request.torque_limit)
        self.calls = 0

    @property
    def z0(self) -> NDArray[np.float64]:
        """The gait's own initial post-impact state (the open-loop optimum's)."""
        return np.asarray(self.loop.initial_state(), dtype=float)

    def __call__(self, z: NDArray[np.float64]) -> NDArray[np.float64] | None:
        self.calls += 1
        wr = self.loop.run(10.0, steps=1, x0=np.asarray(z, dtype=float))
        for rec in wr.sim.events:
            if rec.name == "touchdown" and rec.x_plus is not None:
                return np.asarray(rec.x_plus, dtype=float).copy()
        return None


def section_coordinates(model: Any, p_model: NDArray[np.float64], xs: NDArray[np.float64],
                        t: float) -> dict[str, Any]:
    """Thesis section coordinates of one state: theta_P [rad], y_CoM [m], total energy [J]."""
    n = model.n_q
    q, qd = xs[:n], xs[n:]
    c = np.asarray(model.fn.com(q, p_model)).reshape(-1)
    cd = np.asarray(model.fn.com_velocity(q, qd, p_model)).reshape(-1)
    energy = float(np.asarray(model.fn.kinetic_energy(q, qd, p_model)).reshape(-1)[0]
                   + np.asarray(model.fn.potential_energy(q, p_model)).reshape(-1)[0])
    return {"t": float(t), "theta_p": float(math.atan2(cd[1], cd[0])), "y_com": float(c[1]),
            "energy": energy, "state": np.asarray(xs, dtype=float).tolist()}


def vlo_points_from_events(model: Any, p_model: NDArray[np.float64],
                           events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Section points from a run's recorded ``vlo`` events (located by the engine's root
    finding on the dense output, section event of :class:`~bipedcli.simulate.walker.ClosedLoop`)."""
    return [section_coordinates(model, p_model, np.asarray(e["state"], dtype=float), e["t"])
            for e in events if e.get("kind") == "vlo"]


def vlo_points(model: Any, p_model: NDArray[np.float64], t: NDArray[np.float64],
               x: NDArray[np.float64]) -> list[dict[str, float]]:
    """Section points at vertical leg orientation from a sampled run (pinned coordinates).

    Fallback for runs stored without ``vlo`` events: crossings of ``x_CoM - x_stance = 0``
    upward are located between output samples by linear interpolation of the sampled state.

    Parameters
    ----------
    model : FiveLinkModel
        The run's model.
    p_model : ndarray
        Model parameters.
    t : ndarray, shape (n,)
        Sample times [s].
    x : ndarray, shape (n, 2 n_q)
        Sampled states ``[q; qdot]`` relative to the current stance foot.

    Returns
    -------
    list of dict
        ``{"t" [s], "theta_p" [rad], "y_com" [m], "energy" [J], "state": list}`` per crossing.
    """
    n = model.n_q
    com = np.array([np.asarray(model.fn.com(xi[:n], p_model)).reshape(-1) for xi in x])
    g = com[:, 0]
    out: list[dict[str, float]] = []
    for i in range(len(t) - 1):
        if g[i] < 0.0 <= g[i + 1] and abs(x[i + 1, 0] - x[i, 0]) < 0.5:  # not across an impact
            a = -g[i] / (g[i + 1] - g[i])
            xs = (1 - a) * x[i] + a * x[i + 1]
            out.append(section_coordinates(model, p_model, xs, (1 - a) * t[i] + a * t[i + 1]))
    return out
