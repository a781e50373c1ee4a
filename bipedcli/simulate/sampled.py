"""What the sampled robot-on-template loops share (thesis chapters 3 and 7).

The Table 3.2 robot on VSLIP-SL (:mod:`bipedcli.simulate.vslipsl_robot`) and the chapter 7
robot (:mod:`bipedcli.simulate.vsba_robot`) hold their references between 1 kHz control
instants, integrate with the classical fourth-order Runge-Kutta method and locate touch-down
and lift-off by bisection on the step. :class:`SampledLoop` holds that machinery;
:func:`quintic_fade` the fade-outs of the reference blend after a phase switch;
:func:`check_request` the validation both apply to a run request, :class:`Prepared` and
:func:`run_entry` the validated request and the run entry built from it.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.errors import InputError
from bipedcli.simulate.pushes import Push, parse_pushes, total_force
from bipedcli.simulate.validate import check_run_length, check_torque_limit
from bipedcli.store import Entry

#: Bisection tolerance of an event time, s.
EVENT_TOL = 1e-9


def check_request(req: Any, library: Any, controller: str) -> tuple[Any, tuple[Push, ...]]:
    """Validate a run request for a robot-on-template controller; return its gait and pushes.

    Parameters
    ----------
    req : RunRequest
        The request.
    library : Library
        Where the gait is looked up.
    controller : str
        ``vslipsl`` or ``vs-ba`` (for the messages).

    Returns
    -------
    tuple
        The ``gait/slipsl`` entry and the parsed pushes.

    Raises
    ------
    InputError
        Bad values, not a SLIP-SL gait, a failed gait (options of other run types were
        refused by :func:`bipedcli.simulate.run_types.simulate_request`).
    NotFoundError
        Unknown gait.
    """
    from bipedcli.simulate.gaits import find_gait

    check_run_length(req.duration)
    check_torque_limit(req.torque_limit)
    pushes = parse_pushes(req.pushes)
    gait = find_gait(library, req.gait)
    if gait.subkind != "slipsl":
        raise InputError(f"gait {gait.id[:12]} is a {gait.subkind} gait; --controller "
                         f"{controller} walks on a SLIP-SL gait (e.g. slipsl-A)")
    if gait.status != "ok":
        raise InputError(f"gait {gait.id[:12]} has status {gait.status!r}; need 'ok'")
    return gait, pushes


def encdec_timing_metrics(timing: dict[str, dict[str, float]]) -> dict[str, float]:
    """Run metrics of the encoder-decoder's timing (``EncoderDecoder.timing()``): calls, mean
    and max seconds per encode and per decode (section 3.3.2 reports them)."""
    return {f"{op}_{k}": timing[op][k] for op in ("encode", "decode")
            for k in ("calls", "mean_s", "max_s")}


def quintic_fade(t: float, T: float) -> tuple[float, float, float, float, float, float] | None:
    """Fade-outs on ``[0, T]`` and their first two time derivatives.

    ``h`` goes from 1 to 0 with zero slope and curvature at both ends; ``g`` from 0 to 0 with
    slope 1 at the start, 0 at the end. Adding ``e_q h + e_v g`` to a position reference (and
    the derivatives to its velocity and acceleration) makes it start at the robot's position
    ``e_q`` and velocity ``e_v`` away and return to the reference by ``T``.

    Parameters
    ----------
    t : float
        Time since the switch, s.
    T : float
        Blend duration, s.

    Returns
    -------
    tuple of float or None
        ``(h, h', h'', g, g', g'')`` [1, 1/s, 1/s^2, s, 1, 1/s]; None outside ``[0, T)`` or for
        ``T <= 0`` (no blend).
    """
    if T <= 0:
        return None
    sg = t / T
    if not 0.0 <= sg < 1.0:
        return None
    s2, s3 = sg * sg, sg * sg * sg
    h = 1 - 10 * s3 + 15 * s3 * sg - 6 * s3 * s2
    h1 = (-30 * s2 + 60 * s3 - 30 * s2 * s2) / T
    h2 = (-60 * sg + 180 * s2 - 120 * s3) / T**2
    g = T * (sg - 6 * s3 + 8 * s3 * sg - 3 * s3 * s2)
    g1 = 1 - 18 * s2 + 32 * s3 - 15 * s2 * s2
    g2 = (-36 * sg + 96 * s2 - 60 * s3) / T
    return h, h1, h2, g, g1, g2


#: ``progress(t, duration)`` [s, s] of a simulation.
Progress = Callable[[float, float], Any]
#: Control instants (1 kHz) between two progress reports of a sampled loop (0.1 s).
PROGRESS_TICKS = 100


class SampledLoop:
    """RK4 steps and event location for a loop whose subclass provides

    * ``_rhs_of(key)``: the compiled right-hand side ``(x, P) -> xdot`` of a mode ``key``;
    * ``_set_P(t, push)``: the parameter vector ``P`` at time ``t`` [s] with the push force
      ``push`` [N] (references held between control instants, blends);
    * ``_event_fn(key, t, x, pushes)``: the guard of mode ``key``; the event is where it falls
      through zero.
    """

    def _rhs_of(self, key: Any) -> Any:  # pragma: no cover - provided by the loops
        raise NotImplementedError

    def _set_P(self, t: float, push: NDArray[np.float64]) -> NDArray[np.float64]:
        raise NotImplementedError  # pragma: no cover - provided by the loops

    def _event_fn(self, key: Any, t: float, x: NDArray[np.float64],
                  pushes: tuple[Push, ...]) -> float:  # pragma: no cover - provided
        raise NotImplementedError

    def _rk4(self, key: Any, t: float, x: NDArray[np.float64], h: float,
             pushes: tuple[Push, ...]) -> NDArray[np.float64]:
        """One classical Runge-Kutta step of ``h`` [s] in mode ``key`` (push at mid-step)."""
        f = self._rhs_of(key)
        w = total_force(pushes, t + 0.5 * h) if pushes else np.zeros(2)

        def F(tt: float, xx: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(f.fast(xx, self._set_P(tt, w))).reshape(-1).copy()

        k1 = F(t, x)
        k2 = F(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = F(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = F(t + h, x + h * k3)
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _locate(self, key: Any, t: float, x: NDArray[np.float64], h: float,
                pushes: tuple[Push, ...]) -> tuple[float, NDArray[np.float64]]:
        """Time into the step [s] and state where mode ``key``'s guard crosses zero.

        The guard is positive at ``t`` and not positive at ``t + h``; bisection to
        :data:`EVENT_TOL`, re-integrating from ``x`` for every trial.
        """
        lo, hi = 0.0, h
        while hi - lo > EVENT_TOL:
            mid = 0.5 * (lo + hi)
            if self._event_fn(key, t + mid, self._rk4(key, t, x, mid, pushes), pushes) > 0:
                lo = mid
            else:
                hi = mid
        return hi, self._rk4(key, t, x, hi, pushes)


@dataclass
class Prepared:
    """A validated robot-on-template run request.

    Attributes
    ----------
    spec : dict
        Canonical run spec (the cache key).
    gait : Entry
        The ``gait/slipsl`` entry walked on.
    settings : Any
        The loop's settings (``RobotSettings`` or ``VSBASettings``).
    pushes : tuple of Push
        Pushes at the hip.
    """

    spec: dict[str, Any]
    gait: Entry
    settings: Any
    pushes: tuple[Push, ...] = field(default_factory=tuple)


def run_entry(prep: Prepared, make_loop: Callable[[Any, Any], Any],
              metrics_of: Callable[[Any, Any], dict[str, Any]],
              arrays_of: Callable[[Any], dict[str, tuple[np.ndarray, str]]],
              subkind: str, n_u: int, units: str,
              progress: Progress | None = None) -> Entry:
    """Simulate a prepared request and build its ``run/<subkind>`` entry.

    Parameters
    ----------
    prep : Prepared
        The validated request.
    make_loop : callable
        ``make_loop(reference, settings)`` -> the loop (``RobotLoop``, ``VSBALoop``).
    metrics_of, arrays_of : callable
        ``metrics_of(loop, run)`` -> metrics; ``arrays_of(run)`` -> datasets with units.
    subkind : str
        Run subkind.
    n_u : int
        Number of stored torque columns (the model's first ``n_u`` input names).
    units : str
        The ``meta.units`` note.
    progress : callable, optional
        ``progress(t, duration)`` [s, s] every :data:`PROGRESS_TICKS` control instants.
    """
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry

    t0 = time.perf_counter()
    loop = make_loop(NaturalReference(result_from_entry(prep.gait)), prep.settings)
    run = loop.run(float(prep.spec["duration"]), prep.pushes, progress=progress)
    metrics = metrics_of(loop, run)
    metrics["reference_cot"] = prep.gait.metrics.get("cot")
    metrics["reference_avg_speed"] = prep.gait.metrics.get("avg_speed")
    status = "ok" if run.walked else "fell"
    solver = {"outcome": "completed" if run.walked else "stopped", "reason": run.fall,
              "sim_wall_time_s": run.wall_time, "sim_cpu_time_s": run.cpu_time,
              "t_total_s": time.perf_counter() - t0, "timing": run.timing}
    meta = {"events": run.events, "q_names": list(loop.model.q_names),
            "u_names": list(loop.model.u_names[:n_u]), "model": repr(loop.model),
            "gait_tags": prep.gait.tags, "units": units, "run_on": socket.gethostname()}
    return Entry(kind="run", subkind=subkind, spec=prep.spec, status=status, metrics=metrics,
                 solver=solver, meta=meta, arrays=arrays_of(run))
