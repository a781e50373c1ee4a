"""What ``bipedcli tune`` minimizes: gain vectors, their bounds, the criterion and the fall penalty.

The thesis tunes its controllers by particle swarm optimization: the ten FF+PD gains of
Table 4.3 with the specific resistance SR as criterion (section 4.4: "we tuned them using a
simple particle swarm optimization [12] algorithm with SR as the criterion function to be
minimized") and the six task-space gains of Table 2.2 (section 2.4, criterion not named beyond
"improved walking efficiency"). Here a point of the search is a gain vector inside a box; its
value is the criterion of one closed-loop run (:func:`bipedcli.simulate.runs.simulate_run`,
so every evaluation is an ordinary cached ``run`` entry).

Gain vectors (units as in the controllers)
------------------------------------------
``ffpd`` (eq. 4.26)
    ``Kp1..Kp5`` [Nm/rad], ``Kd1..Kd5`` [Nm s/rad], per generalized coordinate (the order
    of Table 4.3). Default box: Kp in [0, 1000], Kd in [0, 100] (both thesis sets inside).
``phase`` (eq. 6.16)
    ``Kp`` [1/s^2], ``Kd`` [1/s]. Default box: [0, 20000] x [0, 500] (9700, 220 inside).
``task-fl`` (eqs. 2.32, 2.40)
    ``KP_G, KD_G, KP_sw, KD_sw, KP_T, KD_T`` (1/s^2, 1/s). Default box: KP in [0, 200],
    KD in [0, 40] (Table 2.2 inside).

Criteria (minimized)
--------------------
``sr``
    The run's specific resistance (eqs. 4.24 / 6.18), the thesis's chapter 4 criterion.
``cot``
    Cost of transport (positive work only).
``tracking``
    The run's ``tracking_rms`` (ffpd: link angles [rad]; phase: eq. 6.17 outputs [rad];
    task-fl: the task errors, m and rad mixed as stored).
``task-goal`` (task-fl only)
    The worst ratio of the run's three task errors to issue 16's tracking goal,
    ``max(com_rms / 0.010 m, swing_rms / 0.030 m, trunk_rms / 0.020 rad)`` (:data:`TASK_GOAL`):
    at most 1 when all three are met, and unlike ``tracking`` it does not trade metres of CoM
    error for metres of swing-foot error one to one. The goal also asks for the CoP inside the
    foot: a walking run with the ankle-actuated foot's CoP outside it in any sample
    (``cop_violation``) gets ``COP_PENALTY`` added (a reading: every run that keeps the foot
    ranks first, and among the others the tracking still orders them).
``delta-bar``
    Minus the mean over ``terrain_seeds`` of the largest rough-terrain amplitude walked
    (section 6.4.3's delta-bar [m], searched by bisection on ``k * resolution`` as in
    :mod:`bipedcli.analysis.sweep`); ffpd and phase only. One evaluation is a flat run plus
    about ``log2(delta_max / resolution)`` rough runs per seed.

Fall penalty (a reading; the thesis does not say how PSO treated falls)
-----------------------------------------------------------------------
A run that falls (or whose criterion is not finite, e.g. no forward distance) is an
infeasible point with value ``FALL_PENALTY + (duration - t_fall)`` [s]: worse than every
walking point (criteria are far below ``FALL_PENALTY`` = 1000), and a later fall better than
an earlier one, so a swarm with no walking particle still moves towards walking. A run whose
integration failed gets ``FALL_PENALTY + duration``. PSO and CMA-ES only compare values, so
the size of the penalty does not matter, only this order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError

CONTROLLERS = ("ffpd", "phase", "task-fl")
CRITERIA = ("sr", "cot", "tracking", "task-goal", "delta-bar")
#: Issue 16's task-fl tracking goal: RMS bounds of the CoM [m], swing foot [m], trunk [rad].
TASK_GOAL = {"com_rms": 0.010, "swing_rms": 0.030, "trunk_rms": 0.020}
#: Added to ``task-goal`` for a walking run whose CoP leaves the foot (below FALL_PENALTY).
COP_PENALTY = 100.0
#: Per-task metrics of a task-fl run recorded in a tune's history (m, m, rad, fraction).
TASK_METRICS = ("com_rms", "swing_rms", "trunk_rms", "cop_violation_fraction")
#: Value of an infeasible point below which every walking criterion lies (see module doc).
FALL_PENALTY = 1000.0
#: Outcome codes of the history (as in ``bipedcli.analysis.sweep``).
WALKED, FELL, FAILED = 1, 0, -1


@dataclass(frozen=True)
class GainSpace:
    """The box of gains searched for one controller.

    Attributes
    ----------
    controller : str
        ``ffpd``, ``phase`` or ``task-fl``.
    names : tuple of str
        Gain names in vector order.
    units : tuple of str
        Unit of each gain.
    lower, upper : tuple of float
        Bounds of each gain (same units).
    """

    controller: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @property
    def dim(self) -> int:
        """Number of gains."""
        return len(self.names)

    def to_gains(self, z: np.ndarray) -> np.ndarray:
        """Gains of a point ``z`` of the unit box (clipped to it), rounded to 6 digits.

        The optimizers work on ``[0, 1]^dim`` (one scale for gains of very different
        sizes); the gains are ``lower + z (upper - lower)``. Rounding to 6 significant
        digits keeps run ids and ``--gains`` strings short; the rounded value is the one
        simulated and recorded.
        """
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        g = lo + np.clip(np.asarray(z, dtype=float), 0.0, 1.0) * (hi - lo)
        return np.array([float(f"{v:.6g}") for v in np.clip(g, lo, hi)])

    def gains_text(self, gains: np.ndarray) -> str:
        """The ``simulate --gains`` string of a gain vector (every controller's own syntax)."""
        return ",".join(f"{float(v):.6g}" for v in gains)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (part of the tune's key)."""
        return {"names": list(self.names), "units": list(self.units),
                "lower": list(self.lower), "upper": list(self.upper)}


_SPACES: dict[str, tuple[tuple[str, ...], tuple[str, ...], dict[str, tuple[float, float]]]] = {
    "ffpd": (tuple(f"Kp{i}" for i in range(1, 6)) + tuple(f"Kd{i}" for i in range(1, 6)),
             ("Nm/rad",) * 5 + ("Nm s/rad",) * 5,
             {"Kp": (0.0, 1000.0), "Kd": (0.0, 100.0)}),
    "phase": (("Kp", "Kd"), ("1/s^2", "1/s"), {"Kp": (0.0, 20000.0), "Kd": (0.0, 500.0)}),
    "task-fl": (("KP_G", "KD_G", "KP_sw", "KD_sw", "KP_T", "KD_T"),
                ("1/s^2", "1/s") * 3, {"KP": (0.0, 200.0), "KD": (0.0, 40.0)}),
}


def _group(name: str) -> str:
    """``Kp3 -> Kp``, ``KD_sw -> KD``, ``Kp -> Kp``."""
    return name.rstrip("0123456789").split("_")[0]


def gain_space(controller: str, bounds: str | None = None) -> GainSpace:
    """The gain box of a controller, with ``--bounds`` overrides.

    Parameters
    ----------
    controller : str
        ``ffpd``, ``phase`` or ``task-fl``.
    bounds : str, optional
        ``NAME=LO:HI,...``: NAME a gain (``Kp3``, ``KD_sw``) or a group (``Kp``, ``Kd`` for
        ffpd and phase; ``KP``, ``KD`` for task-fl); a gain's own entry wins over its
        group's. Bounds in the gain's unit, ``0 <= LO < HI``, finite.

    Returns
    -------
    GainSpace

    Raises
    ------
    InputError
        An unknown controller or gain name, malformed or empty bounds.
    """
    if controller not in _SPACES:
        raise InputError(f"--controller {controller!r} cannot be tuned; allowed: "
                         f"{', '.join(CONTROLLERS)}")
    names, units, defaults = _SPACES[controller]
    box = {n: defaults[_group(n)] for n in names}
    if bounds:
        groups = sorted(set(defaults))
        given: dict[str, tuple[float, float]] = {}
        for item in str(bounds).split(","):
            key, sep, rng = item.strip().partition("=")
            lo_s, sep2, hi_s = rng.partition(":")
            try:
                lo, hi = float(lo_s), float(hi_s)
            except ValueError:
                lo = hi = math.nan
            if not (sep and sep2) or not (math.isfinite(lo) and math.isfinite(hi)):
                raise InputError(f"--bounds item {item.strip()!r} must be NAME=LO:HI "
                                 "(e.g. Kp=0:1000)")
            if key not in names and key not in groups:
                raise InputError(f"--bounds name {key!r} unknown for {controller}; allowed: "
                                 f"{', '.join(groups + list(names))}")
            if not 0.0 <= lo < hi:
                raise InputError(f"--bounds {key}={lo_s}:{hi_s}: need 0 <= LO < HI")
            given[key] = (lo, hi)
        for n in names:  # group first, then the gain's own entry
            box[n] = given.get(n, given.get(_group(n), box[n]))
    return GainSpace(controller, names, units, tuple(box[n][0] for n in names),
                     tuple(box[n][1] for n in names))


@dataclass(frozen=True)
class Criterion:
    """What one evaluation measures.

    Attributes
    ----------
    name : str
        One of :data:`CRITERIA`.
    terrain_seeds : tuple of int
        ``delta-bar`` only: rough-terrain seeds.
    delta_max, resolution : float
        ``delta-bar`` only: largest amplitude searched and grid spacing [m].
    """

    name: str = "sr"
    terrain_seeds: tuple[int, ...] = (0,)
    delta_max: float = 0.05
    resolution: float = 0.002

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (part of the tune's key)."""
        d: dict[str, Any] = {"name": self.name, "fall_penalty": FALL_PENALTY}
        if self.name == "task-goal":
            d.update(goal=dict(TASK_GOAL), cop_penalty=COP_PENALTY)
        if self.name == "delta-bar":
            d.update(terrain_seeds=list(self.terrain_seeds), delta_max=self.delta_max,
                     resolution=self.resolution, search="bisect")
        return d


def make_criterion(name: str, controller: str, terrain_seeds: str = "0",
                   delta_max: float = 0.05, resolution: float = 0.002) -> Criterion:
    """Validate ``--criterion`` (and the delta-bar options) for a controller.

    Raises
    ------
    InputError
        An unknown criterion, delta-bar with task-fl, bad seeds or amplitudes.
    """
    if name not in CRITERIA:
        raise InputError(f"--criterion {name!r} unknown; allowed: {', '.join(CRITERIA)}")
    if name == "task-goal" and controller != "task-fl":
        raise InputError("--criterion task-goal: only with --controller task-fl (issue 16's "
                         "CoM, swing-foot and trunk goal)")
    if name != "delta-bar":
        return Criterion(name)
    if controller == "task-fl":
        raise InputError("--criterion delta-bar: only with --controller ffpd or phase "
                         "(rough terrain of section 6.1.3)")
    from bipedcli.ranges import parse_values
    from bipedcli.simulate.terrain import DELTA_MAX

    seeds = parse_values(str(terrain_seeds), "--terrain-seeds", str(terrain_seeds),
                         default_step=1.0)
    if not seeds or not all(s >= 0 and s == int(s) for s in seeds):
        raise InputError(f"--terrain-seeds {terrain_seeds!r}: integers >= 0")
    if not (math.isfinite(delta_max) and 0.0 < delta_max <= DELTA_MAX):
        raise InputError(f"--delta-max {delta_max!r} m: allowed 0 < delta-max <= {DELTA_MAX}")
    if not (math.isfinite(resolution) and 0.0 < resolution <= delta_max):
        raise InputError(f"--resolution {resolution!r} m: allowed 0 < resolution <= "
                         "--delta-max")
    return Criterion(name, tuple(int(s) for s in seeds), float(delta_max), float(resolution))


def penalty(outcome: int, fall_time: float | None, duration: float) -> float:
    """Value of an infeasible point (module docstring): falls ordered by their time [s]."""
    if outcome == FAILED or fall_time is None or not math.isfinite(fall_time):
        return FALL_PENALTY + duration
    return FALL_PENALTY + max(0.0, duration - float(fall_time))


def task_goal(metrics: dict[str, Any]) -> float:
    """The ``task-goal`` criterion of a walking task-fl run's metrics (module docstring).

    Returns
    -------
    float
        ``max_k rms_k / goal_k`` [-], plus :data:`COP_PENALTY` if the CoP left the foot; NaN
        when a task error is missing (e.g. no single-stance sample for the swing foot).
    """
    vals = [metrics.get(k) for k in TASK_GOAL]
    if any(v is None or not math.isfinite(float(v)) for v in vals):
        return math.nan
    worst = max(float(v) / TASK_GOAL[k] for k, v in zip(TASK_GOAL, vals, strict=True))
    return worst + (COP_PENALTY if metrics.get("cop_violation") else 0.0)


def _outcome(status: str) -> int:
    return {"ok": WALKED, "fell": FELL}.get(status, FAILED)


_METRIC = {"sr": "sr", "cot": "cot", "tracking": "tracking_rms"}


def evaluate(args: tuple[str, Any, str, Criterion, bool]) -> dict[str, Any]:
    """One evaluation (runs anywhere: opens the library by its path).

    Parameters
    ----------
    args : tuple
        ``(library root, base RunRequest, gains text, criterion, keep_runs)``. With
        ``keep_runs`` every run is stored (a killed tune resumes from them); without,
        stored runs are still read back.

    Returns
    -------
    dict
        ``value`` (criterion or penalty), ``outcome`` (1 walked, 0 fell, -1 failed),
        ``fall_time`` [s] or None, ``run`` (id of the flat run), ``sr``, ``avg_speed``,
        ``runs`` simulated and ``cached`` read back, ``delta_bar`` [m] (delta-bar only),
        ``cpu_s`` CPU time of this evaluation in its process [s]; task-fl also
        :data:`TASK_METRICS` (None unless the run walked).
    """
    root, base, gains, crit, keep_runs = args
    import time

    from bipedcli.analysis.pushmap import point_library
    from bipedcli.analysis.sweep import bisect_search
    from bipedcli.simulate.runs import simulate_run
    from bipedcli.store import open_library

    c0 = time.process_time()
    lib = point_library(open_library(Path(root)), keep_runs)
    counts: dict[str, Any] = {"runs": 0, "cached": 0}

    def run(req: Any) -> Any:
        entry, cached = simulate_run(req, lib)
        counts["cached" if cached else "runs"] += 1
        return entry

    req = replace(base, gains=gains)
    entry = run(req)
    m = entry.metrics
    outcome = _outcome(entry.status)
    fall_time = m.get("fall_time") if outcome == FELL else None
    out: dict[str, Any] = {"run": entry.id, "outcome": outcome, "fall_time": fall_time,
                           "sr": m.get("sr"), "avg_speed": m.get("avg_speed"),
                           "delta_bar": None}
    if base.controller == "task-fl":  # the tasks one by one (the trade-off of docs/tune.md)
        out.update({k: (m.get(k) if outcome == WALKED else None) for k in TASK_METRICS})
    if outcome != WALKED:
        value = penalty(outcome, fall_time, float(base.duration))
    elif crit.name == "delta-bar":
        n = math.floor(crit.delta_max / crit.resolution + 1e-9)
        found = []
        for seed in crit.terrain_seeds:
            def walks(k: int, seed: int = seed) -> bool:
                r = run(replace(req, terrain="rough", delta=round(k * crit.resolution, 12),
                                seed=seed))
                return r.status == "ok"
            found.append(bisect_search(walks, n) * crit.resolution)
        out["delta_bar"] = float(np.mean(found))
        value = -out["delta_bar"]
    else:
        v = task_goal(m) if crit.name == "task-goal" else m.get(_METRIC[crit.name])
        value = float(v) if v is not None and math.isfinite(float(v)) else math.nan
        if not math.isfinite(value):  # walked without moving forward: infeasible
            value = penalty(FELL, float(base.duration), float(base.duration))
    out["value"] = float(value)
    counts["cpu_s"] = time.process_time() - c0
    return {**out, **counts}


__all__ = ["CONTROLLERS", "COP_PENALTY", "CRITERIA", "FAILED", "FALL_PENALTY", "FELL",
           "TASK_GOAL", "TASK_METRICS", "WALKED", "Criterion", "GainSpace", "evaluate",
           "gain_space", "make_criterion", "penalty", "task_goal"]
