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

The section coordinates of the thesis (Figs. 2.12, 4.9) are in :mod:`bipedcli.analysis.sections`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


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


