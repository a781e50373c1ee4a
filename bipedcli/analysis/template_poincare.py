"""Poincaré analysis of a SLIP-SL template gait: its lift-off return map under SLIP-SL or VSLIP-SL.

``bipedcli poincare <slipsl-gait> --model slipsl|vslipsl``. The map is lift-off to lift-off
of the template itself (:class:`~bipedcli.simulate.template.TemplateLoop`, no robot): ``z =
[x_M, y_M, theta, r, xdot_M, ydot_M, thetadot, rdot]`` at the start of single stance, the
stance foot at ``x = 0``, then single stance, touch-down, double stance and the next lift-off
(a touch-down with the trailing leg already at free length goes straight to single stance).
Its fixed point is the closed-loop periodic gait — for the constant-stiffness SLIP-SL the
stored natural trajectory itself — and the eigenvalues of its Jacobian are the gait's Floquet
multipliers (:mod:`bipedcli.analysis.poincare`). Section 3.3.1's claim (the constant-stiffness
SLIP-SL falls after a push, VSLIP-SL recovers) as numbers: is the passive gait stable, and
how fast does the stiffness controller bring the template back?

The lift-off state is constrained (the swing leg starts where the trailing leg left the
ground), so several multipliers are zero. The map is integrated with DOP853 at rtol = atol =
1e-10 without a step limit (the simulation default, RK45 with a 1 ms step limit, would make
the finite differences noisy). The VSLIP-SL references are interpolated from the stored
natural trajectory, so that map is only piecewise smooth: the multipliers at the step ``h``
and ``h / 2`` agree to about 1e-3 (``refinement``, reported).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.analysis.poincare import convergence, iterate
from bipedcli.analysis.poincare_run import orbit, poincare_entry, validate_map_settings
from bipedcli.errors import InputError, JobFailedError
from bipedcli.store import Entry, Library

#: Bumped by hand when the analysis would give other numbers for the same spec.
ANALYSIS_VERSION = 1
#: Entry subkind of these analyses.
SUBKIND = "template-liftoff"
#: Section coordinates and their units.
STATE_NAMES = ("x_M", "y_M", "theta", "r", "x_M_dot", "y_M_dot", "theta_dot", "r_dot")
STATE_UNITS = "m,m,rad,m,m/s,m/s,rad/s,m/s"


@dataclass(frozen=True)
class TemplatePoincareRequest:
    """What to analyse and how (SI units).

    Attributes
    ----------
    gait : str
        A SLIP-SL gait: id prefix or reference name.
    model : str
        ``slipsl`` (constant stiffness) or ``vslipsl`` (the section 3.2.1 controller).
    transient : int
        Map iterations from the gait's lift-off state before the Newton search (also the
        listed section points).
    h : float
        Relative finite-difference step of the Jacobian.
    tol : float
        Fixed-point tolerance (max norm of ``P(z) - z``).
    marginal_tol : float
        Verdict band around modulus 1.
    map_method : str
        Integrator of the map.
    map_tol : float
        Its rtol = atol.
    """

    gait: str
    model: str = "vslipsl"
    transient: int = 3
    h: float = 1e-4
    tol: float = 1e-9
    marginal_tol: float = 1e-3
    map_method: str = "DOP853"
    map_tol: float = 1e-10

    def validate(self) -> None:
        """Refuse bad values (one line, exit 2)."""
        from bipedcli.simulate.template import TEMPLATE_MODELS

        if self.model not in TEMPLATE_MODELS:
            raise InputError(f"--model {self.model!r} unknown for a SLIP-SL gait; allowed: "
                             f"{', '.join(TEMPLATE_MODELS)}")
        validate_map_settings(self.transient, self.h, self.tol, self.map_tol)


class TemplateStepMap:
    """Lift-off to lift-off map of a template gait (see the module docstring).

    Parameters
    ----------
    gait : Entry
        A ``gait/slipsl`` entry.
    model : str
        ``slipsl`` or ``vslipsl``.
    method : str
        Integrator.
    tol : float
        Its rtol = atol.
    """

    def __init__(self, gait: Entry, model: str, method: str = "DOP853", tol: float = 1e-10
                 ) -> None:
        from bipedcli.control.vslipsl import NaturalReference
        from bipedcli.optimize.slipsl.trajectory import result_from_entry
        from bipedcli.simulate.hybrid import SimOptions
        from bipedcli.simulate.template import TemplateLoop

        ref = NaturalReference(result_from_entry(gait))
        self.horizon = 3.0 * (ref.T_ss + ref.T_ds)  # one step, with room
        # the map reads the lift-off state only: no output samples within the step (the
        # samples do not change the steps, but each one is a dense output, for DOP853 three
        # more right-hand-side calls)
        self.loop = TemplateLoop(ref, model, options=SimOptions(
            method=method, rtol=tol, atol=tol, max_step=math.inf, output_dt=self.horizon))
        self.calls = 0

    @property
    def z0(self) -> NDArray[np.float64]:
        """The gait's own lift-off state (its natural trajectory's)."""
        return np.asarray(self.loop.initial_state()[:8], dtype=float)

    def __call__(self, z: NDArray[np.float64]) -> NDArray[np.float64] | None:
        self.calls += 1
        y = np.zeros(self.loop.initial_state().size)
        y[:8] = z
        found: dict[str, NDArray[np.float64]] = {}

        def at_liftoff(rec: Any) -> str | None:
            if rec.kind == "transition" and rec.mode_after == "ss" and rec.x_plus is not None:
                found["x"] = np.array(rec.x_plus, dtype=float)
                return "__liftoff__"
            return None

        sim = self.loop.simulator()
        base, sim.system.on_event = sim.system.on_event, at_liftoff
        try:
            sim.run("ss", y, self.horizon)
        finally:
            sim.system.on_event = base
        if "x" not in found:
            return None  # the template fell (or never lifted off) within the horizon
        x = found["x"]
        out = x[:8].copy()
        out[0] -= x[8]  # relative to the new stance foot
        return out


def analyse_template(req: TemplatePoincareRequest, library: Library, force: bool = False,
                     progress: Any = None) -> tuple[Entry, bool]:
    """Fixed point and Floquet multipliers of a template gait's lift-off map (cached).

    Parameters
    ----------
    req : TemplatePoincareRequest
        Settings.
    library : Library
        Where the gait is read and the analysis stored.
    force : bool
        Recompute even when stored.
    progress : callable, optional
        ``progress(message)`` per stage.

    Returns
    -------
    tuple of (Entry, bool)
        The ``poincare/template-liftoff`` entry and whether it came from the cache.
    """
    from bipedcli.simulate.gaits import find_gait

    req.validate()
    gait = find_gait(library, req.gait)
    if (gait.kind, gait.subkind) != ("gait", "slipsl"):
        raise InputError(f"entry {gait.id[:12]} is a {gait.kind}/{gait.subkind}; --model "
                         "analyses SLIP-SL gaits (optimize slipsl)")
    spec = {"gait": gait.id, "model": req.model, "section": "liftoff",
            "transient": req.transient, "h": req.h, "tol": req.tol,
            "marginal_tol": req.marginal_tol, "analysis_version": ANALYSIS_VERSION,
            "map_integrator": {"method": req.map_method, "rtol": req.map_tol,
                               "atol": req.map_tol}}

    def compute() -> Entry:
        t0 = time.perf_counter()
        P = TemplateStepMap(gait, req.model, req.map_method, req.map_tol)
        if progress:
            progress("transient steps")
        path = iterate(P, P.z0, req.transient)
        pts = np.array(path).reshape(-1, 8)
        ref = np.maximum(np.abs(pts[-1]), 1e-3)
        dist = np.asarray(convergence(list(pts / ref)), dtype=float)
        arrays: dict[str, tuple[np.ndarray, str]] = {
            "section_points": (pts, STATE_UNITS), "distance_to_last": (dist, "1")}
        meta: dict[str, Any] = {"section_names": list(STATE_NAMES), "map_section": "liftoff"}
        if len(path) < req.transient + 1:
            meta["failure"] = f"the template fell within {len(path)} transient steps"
            return poincare_entry(spec, "failed", {}, {"reason": meta["failure"]}, meta, arrays,
                          SUBKIND)
        try:
            orb = orbit(P, path[-1], req.tol, req.h, req.marginal_tol, STATE_UNITS, progress)
        except JobFailedError as exc:  # a failed analysis is stored and reported
            meta["failure"] = str(exc)
            return poincare_entry(spec, "failed", {}, {"reason": str(exc)}, meta, arrays, SUBKIND)
        arrays.update(orb.arrays)
        metrics = {"verdict": orb.verdict, **orb.metrics,
                   "fixed_point_offset": float(np.abs(orb.z - P.z0).max()),
                   "section_points": len(pts)}
        solver = {**orb.solver, "map_calls": P.calls, "t_total_s": time.perf_counter() - t0}
        return poincare_entry(spec, "ok", metrics, solver, meta, arrays, SUBKIND)

    return library.get_or_compute("poincare", SUBKIND, spec, compute, force=force)
