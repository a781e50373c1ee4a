"""Closed-loop simulation: the generic hybrid engine, terrains, pushes (thesis ch. 4 and 6).

``hybrid``  the engine (:class:`Simulator`, :func:`simulate`, :class:`Mode`,
            :class:`HybridSystem`, :class:`SimOptions`) on SciPy's ODE solvers;
``events``  :class:`Event` specs and :class:`EventRecord`;
``result``  :class:`SimResult`, :class:`SimStats`;
``dense``   cheap dense output / event root finding on SciPy's solvers (engine internals);
``terrain`` ground profiles (flat, sloped, rough of thesis 6.1.3, steps, CSV) and the
            soft-ground force of eq. 6.10;
``pushes``  :class:`Push` windows applied at the hip;
``walker``  the closed-loop 5-link robot on the engine (:class:`~bipedcli.simulate.walker.
            ClosedLoop`: controller + dynamics compiled into one call, touch-down/reset,
            falls, pushes, rigid or soft ground);
``runs``    run requests -> canonical spec -> cached ``run`` library entries with metrics
            (:func:`~bipedcli.simulate.runs.simulate_run`, used by ``bipedcli simulate``);
``run_types`` the registry of run types (walker ffpd/phase, task-fl, the robots on VSLIP-SL
            and with variable-stiffness springs, the templates): what each reads, and the one
            dispatch every caller goes through
            (:func:`~bipedcli.simulate.run_types.simulate_request`).
"""

from bipedcli.simulate.events import Event, EventRecord
from bipedcli.simulate.hybrid import METHODS, HybridSystem, Mode, SimOptions, Simulator, simulate
from bipedcli.simulate.pushes import Push, parse_pushes
from bipedcli.simulate.result import SimResult, SimStats
from bipedcli.simulate.terrain import (
    Terrain,
    flat,
    from_csv,
    from_spec,
    profile,
    rough,
    sloped,
    soft_ground_force,
    steps,
)

__all__ = [
    "METHODS",
    "Event",
    "EventRecord",
    "HybridSystem",
    "Mode",
    "Push",
    "SimOptions",
    "SimResult",
    "SimStats",
    "Simulator",
    "Terrain",
    "flat",
    "from_csv",
    "from_spec",
    "parse_pushes",
    "profile",
    "rough",
    "simulate",
    "sloped",
    "soft_ground_force",
    "steps",
]
