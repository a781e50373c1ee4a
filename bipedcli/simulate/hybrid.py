"""Generic hybrid-system simulator: modes with smooth dynamics, guards, resets, pushes.

The engine knows nothing about bipeds. A :class:`HybridSystem` is a set of :class:`Mode` s,
each with a continuous right-hand side ``rhs(t, x, w) -> xdot`` and a list of
:class:`~bipedcli.simulate.events.Event` s; ``w`` is the sum of the active push forces
(fx, fy) [N], constant over every integration segment.

Integration uses SciPy's ODE solvers (``RK45``, ``DOP853``, ``Radau``, ``LSODA``, ... the
classes behind ``scipy.integrate.solve_ivp``), or ``RK45C`` (:mod:`bipedcli.simulate.rk45c`:
RK45's steps and step-size control with each step attempt one call of the mode's
``stepper``, compiled C for the walker; equal to RK45 to round-off), stepped directly by the
engine's own loop,
which does what ``solve_ivp`` does (same solver, same steps, same ``brentq`` root finding on
the dense output, same crossing rules) plus what a hybrid system needs:

* all guards of a mode are one vector call per step (``Mode.guards``), not one call each;
* integration is split at push-window edges, extra breakpoints, the end time and each mode's
  ``max_dwell`` deadline, so the right-hand side is smooth within each segment;
* transitions apply a reset and restart the solver in the new mode; a listener
  (``HybridSystem.on_event``, e.g. the controller) is told of every event and may stop the run;
* Zeno protection: two transitions less than ``min_dwell`` apart fail the run clearly;
* output at a fixed rate from the dense output, and counters of steps and calls.

Crossing rules are ``solve_ivp``'s: a guard that is exactly zero at the start of a segment and
then moves in its direction counts as a crossing at that instant (after a transition the Zeno
check then fails the run clearly); use ``Event.arm_after`` to ignore crossings in the first
moments of a mode.

With no events and no breakpoints the trajectory is the one ``solve_ivp`` computes with the
same method and options (tested).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Container, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from scipy.integrate import OdeSolver

from bipedcli.errors import InputError
from bipedcli.simulate.dense import dense_output as _dense
from bipedcli.simulate.dense import root as _root
from bipedcli.simulate.dense import root_scalar as _root_scalar
from bipedcli.simulate.events import Event, EventRecord
from bipedcli.simulate.pushes import Push, total_force
from bipedcli.simulate.result import SimResult, SimStats
from bipedcli.simulate.rk45c import RK45C, Stepper

#: Integrators accepted by ``SimOptions.method`` (``RK45C``: :mod:`bipedcli.simulate.rk45c`;
#: the others are ``scipy.integrate``'s classes of these names, :func:`solver_class`).
METHODS: tuple[str, ...] = ("RK45", "RK45C", "RK23", "DOP853", "Radau", "BDF", "LSODA")
_IMPLICIT = {"Radau", "BDF", "LSODA"}
_EPS = np.finfo(float).eps
#: Continuous (``keep_step``) transitions allowed within ``min_dwell`` of each other.
_MAX_CONTINUOUS = 100


def solver_class(method: str) -> type[OdeSolver] | type[RK45C]:
    """The integrator class of a :data:`METHODS` name.

    ``scipy.integrate`` is imported here, on first use, not with this module: reading a
    cached run back needs no integrator (and the import costs about 0.35 s).
    """
    if method == "RK45C":
        return RK45C
    import scipy.integrate

    return getattr(scipy.integrate, method)  # type: ignore[no-any-return]


RhsFn = Callable[[float, NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]
GuardsFn = Callable[[float, NDArray[np.float64], NDArray[np.float64]], ArrayLike]
#: ``stepper(rtol, atol, w) -> Stepper`` (see :mod:`bipedcli.simulate.rk45c`).
StepperFactory = Callable[[float, float, NDArray[np.float64]], Stepper]


@dataclass(frozen=True)
class Mode:
    """One continuous mode of a hybrid system (e.g. single stance on the left foot).

    Parameters
    ----------
    name : str
        Mode name.
    rhs : callable
        ``rhs(t, x, w) -> xdot``; t [s], x the state, w the push force (fx, fy) [N] (a
        buffer owned by the engine: read it, do not keep it).
    events : sequence of Event
        The mode's guards.
    guards : callable, optional
        ``guards(t, x, w) -> array`` of all indexed guard values, evaluated once per step;
        events whose ``guard`` is an int index into it.
    jac : callable, optional
        ``jac(t, x, w) -> d rhs / d x`` for the implicit methods (finite differences if None).
    max_dwell : float, optional
        Longest time [s] the system may stay in this mode before the run stops with
        "mode never ended" (the biped's "step that never ends"); None: no limit.
    stepper : callable, optional
        ``stepper(rtol, atol, w) -> step`` building the one-call Dormand–Prince step used by
        ``method="RK45C"`` (e.g. compiled with :mod:`bipedcli.simulate.dopri`; ``w`` is the
        engine's push-force buffer); None: RK45C steps ``rhs`` with NumPy.
    """

    name: str
    rhs: RhsFn
    events: Sequence[Event] = ()
    guards: GuardsFn | None = None
    jac: RhsFn | None = None
    max_dwell: float | None = None
    stepper: StepperFactory | None = None


@dataclass
class HybridSystem:
    """Modes plus an optional listener.

    Parameters
    ----------
    modes : sequence of Mode
        The modes (names must be unique).
    on_event : callable, optional
        ``on_event(record) -> str | None`` called after every event (after the reset of a
        transition, so a controller can switch references); returning a string stops the run
        with that reason (outcome ``"stopped"``).
    """

    modes: Sequence[Mode]
    on_event: Callable[[EventRecord], str | None] | None = None

    def __post_init__(self) -> None:
        names = [m.name for m in self.modes]
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"modes need unique names, got {names}")

    @property
    def mode_map(self) -> dict[str, Mode]:
        """Modes by name."""
        return {m.name: m for m in self.modes}


def _positive(name: str, value: Any, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r} is not a number") from None
    if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_inf):
        allowed = "a positive number or inf" if allow_inf else "a positive finite number"
        raise InputError(f"{name}={value!r} is not allowed; use {allowed}")
    return v


@dataclass(frozen=True)
class SimOptions:
    """Integrator and engine settings (defaults: the thesis's rtol = atol = 1e-8, 1 ms steps).

    Parameters
    ----------
    method : str
        One of :data:`METHODS` (RK45, RK45C, RK23, DOP853, Radau, BDF, LSODA). ``RK45C`` is
        RK45 (same steps, same step-size control, results equal to round-off) with each step
        attempt computed by one call of the mode's ``stepper`` (compiled for the walker).
    rtol, atol : float
        Relative and absolute tolerances (> 0).
    max_step : float
        Largest integrator step [s] (> 0; ``inf`` for no limit).
    first_step : float, optional
        Initial step [s]; None lets the solver choose.
    output_dt : float
        Output sample interval [s] (1e-3: 1 kHz); ignored when ``n_out`` is given.
    n_out : int, optional
        Number of output samples evenly spaced over [t0, t0 + duration] (>= 2).
    max_transitions : int, optional
        End the run ("completed") after this many transitions (e.g. a number of steps).
    max_events : int, optional
        End the run ("completed") once this many events of any kind have been recorded.
    min_dwell : float
        Zeno protection [s]: two transitions closer than this fail the run.
    """

    method: str = "RK45"
    rtol: float = 1e-8
    atol: float = 1e-8
    max_step: float = 1e-3
    first_step: float | None = None
    output_dt: float = 1e-3
    n_out: int | None = None
    max_transitions: int | None = None
    max_events: int | None = None
    min_dwell: float = 1e-6

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(
                f"integrator method {self.method!r} is unknown; allowed: {', '.join(METHODS)}"
            )
        object.__setattr__(self, "rtol", _positive("rtol", self.rtol))
        object.__setattr__(self, "atol", _positive("atol", self.atol))
        if self.rtol < 100 * _EPS:
            raise InputError(f"rtol={self.rtol!r} is below the allowed minimum {100 * _EPS:.3g}")
        object.__setattr__(self, "max_step", _positive("max_step", self.max_step, True))
        if self.first_step is not None:
            object.__setattr__(self, "first_step", _positive("first_step", self.first_step))
        object.__setattr__(self, "output_dt", _positive("output_dt", self.output_dt))
        if self.n_out is not None and (
            isinstance(self.n_out, bool) or not isinstance(self.n_out, int) or self.n_out < 2
        ):
            raise InputError(f"n_out={self.n_out!r} must be an integer >= 2")
        for name in ("max_transitions", "max_events"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise InputError(f"{name}={v!r} must be an integer >= 1")
        try:
            md = float(self.min_dwell)
        except (TypeError, ValueError):
            raise InputError(f"min_dwell={self.min_dwell!r} is not a number") from None
        if not (md >= 0 and math.isfinite(md)):
            raise InputError(f"min_dwell={self.min_dwell!r} s must be a finite number >= 0")
        object.__setattr__(self, "min_dwell", md)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (for run specs and cache keys)."""
        return {
            "method": self.method,
            "rtol": self.rtol,
            "atol": self.atol,
            "max_step": None if math.isinf(self.max_step) else self.max_step,
            "first_step": self.first_step,
            "output_dt": self.output_dt,
            "n_out": self.n_out,
            "max_transitions": self.max_transitions,
            "max_events": self.max_events,
            "min_dwell": self.min_dwell,
        }


class _CompiledMode:
    """Per-mode callables and event tables, built once per :class:`Simulator`."""

    def __init__(
        self, mode: Mode, w: NDArray[np.float64], counter: list[int], options: SimOptions
    ) -> None:
        self.mode = mode
        self.name = mode.name
        rhs = mode.rhs
        self.fun = lambda t, x: rhs(t, x, w)
        self.stepper: Stepper | None = None
        if options.method == "RK45C" and mode.stepper is not None:
            self.stepper = mode.stepper(options.rtol, options.atol, w)
        self.jac = None
        if mode.jac is not None:
            jac = mode.jac
            self.jac = lambda t, x: jac(t, x, w)
        self.max_dwell = None if mode.max_dwell is None else float(mode.max_dwell)
        if self.max_dwell is not None and not self.max_dwell > 0:
            raise ValueError(f"mode {mode.name!r}: max_dwell must be > 0")
        self.events: list[Event] = list(mode.events)
        n = len(self.events)
        self.has_events = n > 0
        d = np.array([float(e.direction) for e in self.events])
        self.dir_up = d > 0
        self.dir_down = d < 0
        self.dir_any = d == 0
        self.priority = [
            0 if e.kind == "stop" else (1 if e.kind == "transition" else 2) for e in self.events
        ]
        indexed = [e for e in self.events if isinstance(e.guard, int)]
        if indexed and mode.guards is None:
            raise ValueError(f"mode {mode.name!r}: indexed guards need Mode.guards")
        scalar = [e.guard for e in self.events if not isinstance(e.guard, int)]
        gv = mode.guards
        if n == 0:
            self.gvec = None
        elif not scalar:
            idx = np.array([e.guard for e in self.events], dtype=int)
            sel: Any = slice(0, n) if np.array_equal(idx, np.arange(n)) else idx

            def gvec(t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
                counter[0] += 1
                return np.asarray(gv(t, x, w), dtype=float)[sel]  # type: ignore[misc]

            self.gvec = gvec
        else:
            # mixed or scalar guards: gather into one vector in event order
            kinds = [isinstance(e.guard, int) for e in self.events]
            guards = [e.guard for e in self.events]

            def gvec(t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
                counter[0] += 1
                vec = np.asarray(gv(t, x, w), dtype=float) if gv is not None else None
                return np.array(
                    [
                        vec[g] if k else g(t, x, w)  # type: ignore[index, operator]
                        for g, k in zip(guards, kinds, strict=True)
                    ],
                    dtype=float,
                )

            self.gvec = gvec

    def active(self, g_old: NDArray[np.float64], g_new: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Guards that crossed zero in their direction (``solve_ivp``'s rule)."""
        up = (g_old <= 0) & (g_new >= 0)
        down = (g_old >= 0) & (g_new <= 0)
        return (up & self.dir_up) | (down & self.dir_down) | ((up | down) & self.dir_any)


class Simulator:
    """Runs a :class:`HybridSystem`; compiled once, run many times.

    One instance is not thread-safe (the push-force buffer ``w`` is shared by its modes) and
    holds closures that do not pickle: build one per worker process.

    Parameters
    ----------
    system : HybridSystem
        The system.
    options : SimOptions, optional
        Integrator settings.
    """

    def __init__(self, system: HybridSystem, options: SimOptions | None = None) -> None:
        self.system = system
        self.options = options if options is not None else SimOptions()
        self._w = np.zeros(2)
        self._gcount = [0]
        self._modes = {
            m.name: _CompiledMode(m, self._w, self._gcount, self.options) for m in system.modes
        }
        self._mode_names = tuple(m.name for m in system.modes)
        self._mode_index = {n: i for i, n in enumerate(self._mode_names)}

    # ------------------------------------------------------------------ helpers
    def _grid(self, t0: float, duration: float) -> NDArray[np.float64]:
        o = self.options
        if o.n_out is not None:
            return np.linspace(t0, t0 + duration, o.n_out)
        m = math.floor(duration / o.output_dt * (1 + 1e-12) + 1e-9) + 1
        return np.minimum(t0 + o.output_dt * np.arange(m), t0 + duration)

    def _make_solver(
        self,
        cm: _CompiledMode,
        t: float,
        x: NDArray[np.float64],
        t_bound: float,
        h_carry: float | None = None,
    ) -> OdeSolver | RK45C:
        o = self.options
        kw: dict[str, Any] = {"rtol": o.rtol, "atol": o.atol, "max_step": o.max_step}
        if o.method == "RK45C":
            kw["stepper"] = cm.stepper
        if h_carry is not None and h_carry > 0:
            kw["first_step"] = min(h_carry, o.max_step, t_bound - t)
        elif o.first_step is not None:
            kw["first_step"] = min(o.first_step, t_bound - t)
        if o.method in _IMPLICIT and cm.jac is not None:
            kw["jac"] = cm.jac
        return solver_class(o.method)(cm.fun, t, x, t_bound, **kw)

    # ------------------------------------------------------------------ run
    def run(
        self,
        mode0: str,
        x0: ArrayLike,
        duration: float,
        t0: float = 0.0,
        pushes: Sequence[Push] = (),
        breakpoints: Sequence[float] = (),
    ) -> SimResult:
        """Simulate from ``(t0, x0)`` in ``mode0`` for ``duration`` seconds.

        Parameters
        ----------
        mode0 : str
            Initial mode name.
        x0 : array_like
            Initial state.
        duration : float
            Length of the run [s] (> 0).
        t0 : float
            Initial time [s].
        pushes : sequence of Push
            Push windows; their sum is passed to the modes as ``w`` [N].
        breakpoints : sequence of float
            Extra times [s] at which to restart the integrator (e.g. reference kinks).

        Returns
        -------
        SimResult
            Samples, events, outcome and counters.
        """
        wall0 = time.perf_counter()
        o = self.options
        if mode0 not in self._modes:
            raise InputError(f"initial mode {mode0!r} is unknown; modes: {list(self._modes)}")
        dur = float(duration)
        if not (math.isfinite(dur) and dur > 0):
            raise InputError(f"duration={duration!r} s must be a positive finite number")
        t = float(t0)
        x = np.array(x0, dtype=float)
        if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x)):
            raise InputError("initial state must be a non-empty 1-D array of finite numbers")
        t_final = t + dur
        pushes = tuple(pushes)
        bps = sorted(
            {float(b) for b in breakpoints} | {p.t0 for p in pushes} | {p.t1 for p in pushes}
        )
        bps = [b for b in bps if t < b < t_final]
        bi = 0

        grid = self._grid(t, dur)
        ng = grid.size
        X = np.empty((ng, x.size))
        M = np.empty(ng, dtype=np.int64)
        X[0] = x
        M[0] = self._mode_index[mode0]
        k = 1

        stats = SimStats()
        self._gcount[0] = 0
        events: list[EventRecord] = []
        mode = str(mode0)
        mode_entry = t
        last_tr_t = -math.inf
        last_tr_name = ""
        outcome: str | None = None
        reason = ""
        listener = self.system.on_event

        def notify(rec: EventRecord) -> str | None:
            """Record an event, tell the listener; return a reason to end the run, if any."""
            events.append(rec)
            stop = listener(rec) if listener is not None else None
            if not stop and o.max_events is not None and len(events) >= o.max_events:
                limit[0] = True
                return f"reached max_events={o.max_events}"
            return stop

        limit = [False]  # set when max_events ended the run (outcome "completed")
        h_carry: float | None = None  # step size carried over a keep_step transition
        last_cont_t, n_cont = -math.inf, 0  # keep_step transitions piling up at one instant

        def ended() -> str:
            return "completed" if limit[0] else "stopped"

        for p in pushes:
            if p.t0 == t:
                notify(
                    EventRecord(
                        "push_start",
                        "push_start",
                        t,
                        x.copy(),
                        mode,
                        info={"fx": p.fx, "fy": p.fy, "t1": p.t1},
                    )
                )

        while outcome is None:
            cm = self._modes[mode]
            mi = self._mode_index[mode]
            # ---- segment end: the first of end time, breakpoint, dwell deadline
            seg_end, seg_kind = t_final, "end"
            if bi < len(bps) and bps[bi] < seg_end:
                seg_end, seg_kind = bps[bi], "breakpoint"
            if cm.max_dwell is not None and mode_entry + cm.max_dwell < seg_end:
                seg_end, seg_kind = mode_entry + cm.max_dwell, "dwell"
            self._w[:] = total_force(pushes, t)  # constant on [t, seg_end)
            stats.n_segments += 1
            hit: tuple[float, int] | None = None
            x_hit = x
            if seg_end > t:
                solver = self._make_solver(cm, t, x, seg_end, h_carry)
                h_carry = None
                g_old = cm.gvec(t, x) if cm.gvec is not None else None
                while True:
                    msg = solver.step()
                    if solver.status == "failed":
                        outcome = "failed"
                        reason = f"integrator failed at t={solver.t:.6g} s: {msg}"
                        break
                    stats.n_steps += 1
                    t_old, t_new = solver.t_old, solver.t
                    sol = None
                    if g_old is not None:
                        g_new = cm.gvec(t_new, solver.y)
                        # cheap rejection: no guard touched or crossed zero in this step
                        act = None if (g_old * g_new).min() > 0 else cm.active(g_old, g_new)
                        if act is not None and act.any():
                            sol = _dense(solver)
                            roots = []
                            for i in np.flatnonzero(act):
                                gi = int(i)
                                loc = cm.events[gi].locate
                                if loc is not None:
                                    tr = _root_scalar(loc, sol, t_old, t_new)
                                else:
                                    tr = _root(cm.gvec, sol, gi, t_old, t_new)
                                roots.append((tr, cm.priority[gi], gi))
                            roots.sort()
                            for tr, _, gi in roots:
                                ev = cm.events[gi]
                                if tr < mode_entry + ev.arm_after:
                                    continue
                                if ev.terminal:
                                    hit = (tr, gi)
                                    break
                                xr = sol(tr)
                                info = ev.info(tr, xr) if ev.info is not None else {}
                                stop = notify(
                                    EventRecord(ev.name, "record", tr, xr, mode, info=info)
                                )
                                if stop and outcome is None:
                                    outcome, reason = ended(), stop
                                    hit = (tr, -1)
                                    break
                        g_old = g_new
                    t_stop = hit[0] if hit is not None else t_new
                    # ---- output samples in (t_old, t_stop]
                    if k < ng and grid[k] <= t_stop:
                        k_end = int(np.searchsorted(grid, t_stop, side="right"))
                        if sol is None:
                            sol = _dense(solver)
                        ts = grid[k:k_end]
                        if k_end - k == 1:
                            X[k] = sol(ts[0])
                        else:
                            X[k:k_end] = sol(ts).T
                        if ts[-1] == t_new:
                            X[k_end - 1] = solver.y
                        M[k:k_end] = mi
                        k = k_end
                    if hit is not None:
                        x_hit = sol(hit[0]) if sol is not None else solver.y
                        break
                    if solver.status == "finished":
                        break
                stats.nfev += solver.nfev
                stats.njev += solver.njev
                stats.nlu += solver.nlu
                if outcome is not None and hit is None:
                    t, x = solver.t, solver.y.copy()
                    break
                if hit is None:
                    t, x = seg_end, solver.y.copy()
                elif hit[1] >= 0 and cm.events[hit[1]].keep_step:
                    # the last accepted step size (not the solver's grown proposal, which
                    # after a restart is rejected more often than not)
                    h_abs = getattr(solver, "h_abs", None)
                    h_last = solver.t - solver.t_old if solver.t_old is not None else None
                    h_carry = None if h_abs is None or h_last is None else min(h_abs, h_last)
            if hit is not None:
                t_e, gi = hit
                t, x = t_e, np.array(x_hit, dtype=float)
                if gi < 0:  # a listener stopped the run at a record event
                    break
                ev = cm.events[gi]
                info = ev.info(t_e, x) if ev.info is not None else {}
                if ev.kind == "stop":
                    outcome, reason = "stopped", ev.stop_reason(t_e, x)
                    notify(EventRecord(ev.name, "stop", t_e, x.copy(), mode, info=info))
                    break
                # ---- transition
                rec = transition(ev, t_e, x, mode, info, self._modes)
                new_mode, x_plus = str(rec.mode_after), rec.x_plus.copy()
                continuous = ev.keep_step  # a reference switch, not a physical transition
                if continuous:
                    n_cont = n_cont + 1 if t_e - last_cont_t < o.min_dwell else 0
                    last_cont_t = t_e
                if continuous and n_cont >= _MAX_CONTINUOUS:
                    events.append(rec)
                    outcome = "failed"
                    reason = continuous_zeno_reason(n_cont, ev.name, t_e, o.min_dwell)
                    break
                if not continuous and (t_e - last_tr_t < o.min_dwell or t_e <= last_tr_t):
                    events.append(rec)
                    outcome = "failed"
                    reason = zeno_reason(last_tr_name, last_tr_t, ev.name, t_e, o.min_dwell)
                    break
                stats.n_transitions += 1
                if not continuous:
                    last_tr_t, last_tr_name = t_e, ev.name
                mode, x, mode_entry = str(new_mode), x_plus, t_e
                stop = notify(rec)
                if stop:
                    outcome, reason = ended(), str(stop)
                    break
                if o.max_transitions is not None and stats.n_transitions >= o.max_transitions:
                    outcome = "completed"
                    reason = f"reached max_transitions={o.max_transitions}"
                    break
                continue
            # ---- segment ended at its planned end
            if seg_kind == "end":
                outcome, reason = "completed", f"duration {dur:g} s reached"
            elif seg_kind == "dwell":
                outcome = "stopped"
                reason = (
                    f"mode {mode!r} never ended: no transition within max_dwell={cm.max_dwell:g} s"
                )
            else:
                while bi < len(bps) and bps[bi] <= t:
                    bi += 1
                stop = self._breakpoint_events(pushes, breakpoints, t, x, mode, notify)
                if stop:
                    outcome, reason = ended(), str(stop)

        stats.n_guard_evals = self._gcount[0]
        stats.wall_time = time.perf_counter() - wall0
        return SimResult(
            t=grid[:k].copy(),
            x=X[:k].copy(),
            mode=M[:k].copy(),
            mode_names=self._mode_names,
            events=events,
            outcome=outcome,
            reason=reason,
            t_end=float(t),
            x_end=x,
            mode_end=mode,
            stats=stats,
            options=o.describe(),
        )

    @staticmethod
    def _breakpoint_events(
        pushes: Sequence[Push],
        breakpoints: Sequence[float],
        t: float,
        x: NDArray[np.float64],
        mode: str,
        notify: Callable[[EventRecord], str | None],
    ) -> str | None:
        """Record the push edges / breakpoints at time t; return a listener's stop reason."""
        stop = None
        for p in pushes:
            if p.t1 == t:
                stop = stop or notify(
                    EventRecord(
                        "push_end",
                        "push_end",
                        t,
                        x.copy(),
                        mode,
                        info={"fx": p.fx, "fy": p.fy, "t0": p.t0},
                    )
                )
        for p in pushes:
            if p.t0 == t:
                stop = stop or notify(
                    EventRecord(
                        "push_start",
                        "push_start",
                        t,
                        x.copy(),
                        mode,
                        info={"fx": p.fx, "fy": p.fy, "t1": p.t1},
                    )
                )
        if any(float(b) == t for b in breakpoints):
            stop = stop or notify(EventRecord("breakpoint", "breakpoint", t, x.copy(), mode))
        return stop


def transition(ev: Event, t_e: float, x: NDArray[np.float64], mode: str, info: dict[str, Any],
               modes: Container[str]) -> EventRecord:
    """Apply a transition event's reset at ``(t_e, x)`` and return its record.

    Parameters
    ----------
    ev : Event
        The transition event.
    t_e : float
        Event time [s].
    x : ndarray
        State just before the event.
    mode : str
        Mode it happened in.
    info : dict
        The event's ``info`` facts (the reset's own are merged in).
    modes : container of str
        Known mode names (the reset must return one).

    Returns
    -------
    EventRecord
        With ``x_plus`` and ``mode_after`` set.
    """
    out = ev.reset(t_e, x.copy())  # type: ignore[misc]
    new_mode, x_plus = out[0], np.array(out[1], dtype=float)
    if len(out) > 2 and out[2]:
        info = {**info, **out[2]}
    if new_mode not in modes:
        raise ValueError(f"reset of {ev.name!r} returned unknown mode {new_mode!r}")
    return EventRecord(ev.name, "transition", t_e, x.copy(), mode, x_plus=x_plus,
                       mode_after=str(new_mode), info=info)


def zeno_reason(last_name: str, last_t: float, name: str, t: float, min_dwell: float) -> str:
    """The failure reason of two physical transitions closer than ``min_dwell`` [s]."""
    return (f"zeno: transitions {last_name!r} at t={last_t:.9g} s and {name!r} at t={t:.9g} s "
            f"are closer than min_dwell={min_dwell:g} s")


def continuous_zeno_reason(n_cont: int, name: str, t: float, min_dwell: float) -> str:
    """The failure reason of keep-step transitions piling up at one instant."""
    return (f"zeno: {n_cont + 1} continuous transitions {name!r} within "
            f"min_dwell={min_dwell:g} s at t={t:.9g} s (the reset does not clear its guard)")


def simulate(
    system: HybridSystem,
    mode0: str,
    x0: ArrayLike,
    duration: float,
    *,
    t0: float = 0.0,
    pushes: Sequence[Push] = (),
    breakpoints: Sequence[float] = (),
    options: SimOptions | None = None,
    **option_overrides: Any,
) -> SimResult:
    """One-shot :class:`Simulator` run.

    Parameters
    ----------
    system : HybridSystem
        The system to simulate.
    mode0 : str
        Initial mode name.
    x0 : array_like
        Initial state.
    duration : float
        Length of the run [s].
    t0 : float
        Initial time [s].
    pushes : sequence of Push
        Push windows (forces [N] over [t0, t1) [s]).
    breakpoints : sequence of float
        Extra integrator restart times [s].
    options : SimOptions, optional
        Base settings (defaults: :class:`SimOptions`).
    **option_overrides
        Fields of :class:`SimOptions` to override, e.g. ``method="DOP853", rtol=1e-10``.

    Returns
    -------
    SimResult
        See :meth:`Simulator.run`.
    """
    if option_overrides:
        try:
            options = replace(options if options is not None else SimOptions(), **option_overrides)
        except TypeError as exc:
            raise InputError(f"unknown simulation option: {exc}") from None
    return Simulator(system, options).run(
        mode0, x0, duration, t0=t0, pushes=pushes, breakpoints=breakpoints
    )
