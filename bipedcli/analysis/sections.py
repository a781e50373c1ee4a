"""Poincaré sections of the 5-link gait: where a sampled or simulated run crosses them.

Section coordinates of the thesis (Figs. 2.12, 4.9): at each vertical-leg-orientation crossing
(x_CoM = x of the stance foot, moving forward) ``theta_P = atan2(ydot_CoM, xdot_CoM)`` [rad],
``y_CoM`` [m] and the total energy ``E`` [J]; the same coordinates at a crossing of the virtual
stance-leg angle (``alpha=<rad>`` sections). Geometry only: no simulation, so every run type
(the walker, task-fl tracking) can locate its section points without importing the others.
"""

from __future__ import annotations

import math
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
