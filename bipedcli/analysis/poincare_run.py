"""``bipedcli poincare``: a closed-loop gait's return map, fixed point and Floquet multipliers.

Flow: a run entry (or a gait plus controller, simulated on demand and cached as a run) gives
the section points of its steps (vertical leg orientation, thesis coordinates theta_P, y_CoM,
E; or the post-impact states with ``--section touchdown``) and their distance to the last one.
The closed loop of the run, rebuilt on flat rigid ground without pushes, gives the
touch-down step map (:mod:`bipedcli.analysis.gait_map`); from the gait's initial state it is
iterated over a few transient steps, then its fixed point, Jacobian and multipliers are
computed (:mod:`bipedcli.analysis.poincare`). The result is a ``poincare`` library entry,
cached by its spec.
"""

from __future__ import annotations

import math
import socket
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bipedcli.analysis.gait_map import MapSpec
from bipedcli.analysis.poincare import (
    basin_probe,
    convergence,
    find_fixed_point,
    iterate,
    restricted_multiplier,
    stability,
)
from bipedcli.analysis.sections import (
    SECTIONS,
    alpha_points,
    parse_alpha_section,
    vlo_points,
    vlo_points_from_events,
)
from bipedcli.errors import InputError, JobFailedError
from bipedcli.store import Entry, Library

#: Bumped by hand when the analysis would give other numbers for the same spec.
ANALYSIS_VERSION = 2


@dataclass(frozen=True)
class PoincareRequest:
    """What to analyse and how.

    Attributes
    ----------
    run : RunRequest
        The closed loop (its gait, controller, gains, integrator; terrain and pushes of the
        listed run only).
    section : str
        ``vlo`` (vertical leg orientation, default), ``touchdown`` or ``alpha=<rad>`` (the
        virtual stance-leg angle crossing a value): the section whose points are listed.
        The fixed point and multipliers always use the touch-down map.
    transient : int
        Map iterations from the gait's initial state before the Newton search.
    h : float
        Relative finite-difference step of the Jacobian (halved for the refinement check).
    tol : float
        Fixed-point tolerance on ``max |P(z) - z|`` (rad, rad/s).
    marginal_tol : float
        Moduli within this of 1 are ``marginal``.
    perturb : int
        Basin-probe samples (0: no probe).
    scale : float
        Relative basin-probe perturbation size.
    probe_steps : int
        Steps per probe sample.
    seed : int
        Probe seed.
    map_method : str
        Integrator of the step map.
    map_tol : float
        Its rtol = atol.
    zero_dynamics : bool
        Also the multiplier of the map restricted to the hybrid zero dynamics
        (:func:`~bipedcli.analysis.poincare.restricted_multiplier`; phase controller only).
    """

    run: Any
    section: str = "vlo"
    transient: int = 3
    h: float = 1e-4
    tol: float = 1e-9
    marginal_tol: float = 1e-3
    perturb: int = 0
    scale: float = 0.01
    probe_steps: int = 10
    seed: int = 0
    map_method: str = "DOP853"
    map_tol: float = 1e-10
    zero_dynamics: bool = False

    def validate(self) -> None:
        """Raise :class:`InputError` naming the first bad value."""
        if self.section not in SECTIONS and parse_alpha_section(self.section) is None:
            raise InputError(f"--section {self.section!r} unknown; allowed: "
                             f"{', '.join(SECTIONS)}, alpha=<rad>")
        validate_map_settings(self.transient, self.h, self.tol, self.map_tol)
        if not 0 <= self.perturb <= 10000:
            raise InputError(f"--perturb {self.perturb!r} out of range; allowed 0-10000")
        if self.perturb and not 0 < self.scale <= 1:
            raise InputError(f"--scale {self.scale!r} out of range; allowed 0 < scale <= 1")
        if self.zero_dynamics and self.run is not None and self.run.controller != "phase":
            raise InputError("--zero-dynamics needs the phase controller (virtual constraints "
                             f"in alpha); got --controller {self.run.controller}")
        if not 1 <= self.probe_steps <= 200:
            raise InputError(f"--probe-steps {self.probe_steps!r} out of range; allowed 1-200")


def validate_map_settings(transient: int, h: float, tol: float, map_tol: float) -> None:
    """The settings every return-map analysis shares (walker and template).

    Raises
    ------
    InputError
        Naming the first bad value and its allowed range.
    """
    if not 0 < h < 0.1:
        raise InputError(f"--h {h!r} out of range; allowed 0 < h < 0.1")
    if not 0 < tol < 1e-3:
        raise InputError(f"--tol {tol!r} out of range; allowed 0 < tol < 1e-3")
    if not 0 <= transient <= 100:
        raise InputError(f"--transient {transient!r} out of range; allowed 0-100")
    if not 1e-13 <= map_tol <= 1e-4:
        raise InputError(f"--map-tol {map_tol!r} out of range; allowed 1e-13 to 1e-4")


@dataclass(frozen=True)
class OrbitResult:
    """Fixed point and multipliers of a return map, as entry parts (:func:`orbit`).

    Attributes
    ----------
    z : numpy.ndarray
        The fixed point.
    arrays : dict
        ``fixed_point``, ``jacobian``, ``multipliers`` ([re, im] rows), ``moduli``.
    metrics : dict
        ``max_modulus``, ``margin``, ``fixed_point_residual``, ``refinement``.
    solver : dict
        ``verdict``, ``refined``, ``newton``, ``iterations``.
    verdict : str
        ``stable``, ``unstable`` or ``marginal``.
    """

    z: np.ndarray
    arrays: dict[str, tuple[np.ndarray, str]]
    metrics: dict[str, Any]
    solver: dict[str, Any]
    verdict: str


def orbit(P: Any, z_start: np.ndarray, tol: float, h: float, marginal_tol: float,
          state_units: str, progress: Any = None) -> OrbitResult:
    """Newton search for the fixed point of ``P`` from ``z_start``, then its multipliers.

    Raises
    ------
    JobFailedError
        The map failed (the gait fell) or the search did not converge.
    """
    if progress:
        progress("fixed point")
    fp = find_fixed_point(P, z_start, tol=tol)
    if progress:
        progress("Floquet multipliers")
    st = stability(P, fp.z, h=h, marginal_tol=marginal_tol)
    arrays = {"fixed_point": (fp.z, state_units), "jacobian": (st.jacobian, "1"),
              "multipliers": (np.column_stack([st.multipliers.real, st.multipliers.imag]), "1"),
              "moduli": (st.moduli, "1")}
    metrics = {"max_modulus": float(st.moduli.max()), "margin": st.margin,
               "fixed_point_residual": fp.residual, "refinement": st.refinement}
    solver = {"verdict": st.verdict, "refined": st.refined, "newton": fp.method,
              "iterations": fp.iterations}
    return OrbitResult(fp.z, arrays, metrics, solver, st.verdict)


def section_points(run: Entry, model: Any, p_model: np.ndarray, section: str
                   ) -> tuple[np.ndarray, list[str], str]:
    """Section points of a stored run: (points, coordinate names, unit string).

    ``vlo``: theta_P [rad], y_CoM [m], E [J] per crossing; ``touchdown``: the post-impact
    state at each touch-down (the run's sampled state just after it).
    """
    t, x = run.array("t"), run.array("x")
    alpha = parse_alpha_section(section)
    if alpha is not None:
        pts = alpha_points(model, p_model, t, x, alpha)
        arr = np.array([[p["theta_p"], p["y_com"], p["energy"]] for p in pts]).reshape(-1, 3)
        return arr, ["theta_p", "y_com", "energy"], "rad,m,J"
    if section == "vlo":
        events = run.meta.get("events", [])
        if any(e.get("kind") == "vlo" for e in events):
            pts = vlo_points_from_events(model, p_model, events)
        else:  # runs stored before the section event existed
            pts = vlo_points(model, p_model, t, x)
        arr = np.array([[p["theta_p"], p["y_com"], p["energy"]] for p in pts]).reshape(-1, 3)
        return arr, ["theta_p", "y_com", "energy"], "rad,m,J"
    tds = run.array("touchdowns") if "touchdowns" in run.arrays else np.zeros((0, 3))
    rows = []
    for t_td in tds[:, 0]:
        i = int(np.searchsorted(t, t_td, side="right"))
        if i < len(t):
            rows.append(x[i])
    n = model.n_q
    arr = np.array(rows).reshape(-1, 2 * n)
    return arr, [*model.q_names, *(f"{q}_dot" for q in model.q_names)], \
        ",".join(["rad"] * n + ["rad/s"] * n)


def analysis_key(req: PoincareRequest, run_id: str) -> tuple[str, str, dict[str, Any]]:
    """``(kind, subkind, spec)`` of the analysis of run ``run_id`` under ``req``.

    Known before anything is simulated when ``run_id`` is (e.g. from
    :func:`bipedcli.analysis.pushmap.base_key`), so a caller can check the key first.
    """
    spec = {
        "run": run_id, "section": req.section, "transient": req.transient,
        "h": req.h, "tol": req.tol, "marginal_tol": req.marginal_tol, "perturb": req.perturb,
        "scale": req.scale if req.perturb else None,
        "probe_steps": req.probe_steps if req.perturb else None,
        "seed": req.seed if req.perturb else None, "analysis_version": ANALYSIS_VERSION,
        "map_integrator": {"method": req.map_method, "rtol": req.map_tol, "atol": req.map_tol},
        "zero_dynamics": req.zero_dynamics,
    }
    return "poincare", _subkind(req.section), spec


def analyse(req: PoincareRequest, library: Library, run_entry: Entry, force: bool = False,
            workers: int = 1, progress: Any = None) -> tuple[Entry, bool]:
    """Analyse the closed loop of ``run_entry`` (see the module docstring); cached by spec.

    Parameters
    ----------
    req : PoincareRequest
        Settings.
    library : Library
        Where the run and gait are read and the analysis stored.
    run_entry : Entry
        The run whose section points are listed.
    force : bool
        Recompute even when stored.
    workers : int
        Local processes for the basin probe (not part of the spec: results are identical).
    progress : callable, optional
        ``progress(message)`` for long stages.

    Returns
    -------
    tuple of (Entry, bool)
        The poincare entry and whether it came from the cache.
    """
    from bipedcli.simulate.runs import gait_model

    req.validate()
    kind, subkind, spec = analysis_key(req, run_entry.id)

    def compute() -> Entry:
        t0 = time.perf_counter()
        walk = library.get(run_entry.spec["gait"])
        model, p_model = gait_model(walk)
        pts, names, units = section_points(run_entry, model, p_model, req.section)
        # relative distance to the last point: the coordinates have different units
        ref = np.maximum(np.abs(pts[-1]), 1e-3) if len(pts) else 1.0
        dist = np.asarray(convergence(list(pts / ref)), dtype=float)
        mapspec = MapSpec(req.run, str(library.user.root), req.map_method, req.map_tol)
        P = mapspec.build()
        if progress:
            progress("transient steps")
        path = iterate(P, P.z0, req.transient)
        meta: dict[str, Any] = {"section_names": names, "host": socket.gethostname(),
                                "map_section": "touchdown"}
        arrays: dict[str, tuple[np.ndarray, str]] = {
            "section_points": (pts, units), "distance_to_last": (dist, "1"),
        }
        if len(path) < req.transient + 1:
            meta["failure"] = f"the walker fell within {len(path)} transient steps"
            return poincare_entry(spec, "failed", {}, {"reason": meta["failure"]}, meta, arrays)
        n = model.n_q
        try:
            orb = orbit(P, path[-1], req.tol, req.h, req.marginal_tol,
                        ",".join(["rad"] * n + ["rad/s"] * n), progress)
        except JobFailedError as exc:  # a failed analysis is stored and reported, not raised
            meta["failure"] = str(exc)
            return poincare_entry(spec, "failed", {}, {"reason": str(exc)}, meta, arrays)
        arrays.update(orb.arrays)
        metrics: dict[str, Any] = {
            **orb.metrics, "section_points": len(pts),
            "last_distance": float(dist[-2]) if len(dist) > 1 else None,
        }
        metrics["verdict"] = orb.verdict
        metrics["section_converged"] = bool(len(dist) > 1 and dist[-2] < 1e-3)
        if req.zero_dynamics:
            zd, zd_ref = restricted_multiplier(P, orb.z, model.n_q, h=req.h)
            metrics["zero_dynamics_multiplier"] = zd
            metrics["zero_dynamics_refinement"] = zd_ref
        solver = {**orb.solver, "map_calls": P.calls}
        if req.perturb:
            if progress:
                progress(f"basin probe ({req.perturb} samples)")
            probe = basin_probe(mapspec.build, orb.z, req.perturb, req.scale,
                                steps=req.probe_steps, tol=1e-3, seed=req.seed,
                                workers=workers)
            metrics["basin_fraction"] = probe.fraction
            arrays["probe_distance"] = (np.asarray(probe.final_distance), "1")
        solver["t_total_s"] = time.perf_counter() - t0
        return poincare_entry(spec, "ok", metrics, solver, meta, arrays)

    return library.get_or_compute(kind, subkind, spec, compute, force=force)


def _subkind(section: str) -> str:
    return "alpha" if section.startswith("alpha=") else section


def poincare_entry(spec: dict[str, Any], status: str, metrics: dict[str, Any],
                   solver: dict[str, Any], meta: dict[str, Any],
                   arrays: dict[str, tuple[np.ndarray, str]], subkind: str | None = None
                   ) -> Entry:
    """A ``poincare`` entry; subkind from the listed section unless given."""
    return Entry(kind="poincare", subkind=subkind or _subkind(spec["section"]), spec=spec,
                 status=status, metrics=metrics, solver=solver, meta=meta, arrays=arrays)


def run_request_of(run: Entry) -> Any:
    """The :class:`~bipedcli.simulate.runs.RunRequest` that reproduces a stored run's loop."""
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.walker import limits_from_spec

    s = run.spec
    c = s["controller"]
    integ = s.get("integrator", {})
    if s.get("ground", {}).get("kind", "rigid") != "rigid":
        raise InputError(f"run {run.id[:12]} is on soft ground; the Poincaré analysis needs "
                         "the rigid-ground touch-down map")
    return RunRequest(
        gait=s["gait"], controller=c["name"], gains=c.get("gains"),
        interpolation=c.get("interpolation", "linear"),
        stepdown=c.get("stepdown") or "none",
        method=integ.get("method"), rtol=integ.get("rtol"), atol=integ.get("atol"),
        max_step=math.inf if integ.get("max_step", 0) is None else integ.get("max_step"),
        torque_limit=s.get("torque_limit", 200.0), limits=limits_from_spec(s.get("limits")),
        velocity_ref=c.get("velocity", "stored"),
        springs=(float(s["springs"]["r"]), float(s["springs"]["kappa_bar"]))
        if "springs" in s else None,
        controller_springs=c.get("springs", "plant"),
        phase_outputs=c.get("outputs", "torso"),
    )
