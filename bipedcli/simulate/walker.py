"""Closed-loop 5-link walking on the hybrid engine: one compiled call per right-hand side.

:class:`ClosedLoop` couples a pinned single-stance 5-link model, a controller of
:mod:`bipedcli.control`, a terrain and pushes into a :class:`~bipedcli.simulate.HybridSystem`
with one mode (single stance; the legs are relabelled at every touch-down) and runs it.

Continuous part
    ``xdot = [qdot; M^-1 (S sat(u) + tau(q, u) - C qdot - G + J_hip^T w)]`` where ``u`` is the
    controller law, ``sat`` the torque saturation (default +-200 Nm), ``w`` the push force at
    the hip (Jacobian transpose). Controller law and dynamics are one CasADi function compiled
    to C (:mod:`bipedcli.codegen`) with a flat parameter vector ``P`` that holds the active
    reference segment; built once per model and controller structure and cached. With
    ``SimOptions(method="RK45C")`` a whole Dormand–Prince step of this right-hand side (six
    stages, error norm, dense output) is one more compiled function
    (:func:`~bipedcli.simulate.walker_fns.step_function`, compiled on first use), and the
    integrator calls it once per step attempt.
Reference knots
    The phase variable crossing a knot of the (piecewise) reference is an engine transition
    with the identity reset: the supervisor writes the next segment into ``P`` and the
    integrator restarts, so it never steps across a kink.
Touch-down
    The swing foot reaching the terrain height under it, moving down, once it is at least
    ``min_progress`` ahead of the stance foot and ``min_step_time`` into the step; the reset
    map (impact eq. 2.11 + relabelling eq. 3.8) is applied, the new stance foot is placed at
    the old swing foot's world position and the controller starts a new step.
Falls (stop events)
    hip or torso top below a height above the terrain, torso angle out of range, a knee
    hyperextended, a knee below the terrain, the phase variable below its range, a step
    longer than ``max_step_time``, or the controller refusing a step (alpha too large). Each
    rule is a field of :class:`FallLimits` (data the guards read; ``None`` switches it off);
    the named sets are :data:`FALL_RULES`. The rule that ended a run is ``info["fall_rule"]``
    (the stop event's name, ``liftoff_above_range`` for the controller's refusal).

World coordinates: the pinned model's coordinates are relative to the stance foot, whose
world position the supervisor tracks (``stance``).

Soft ground (``ground=(k, d)``)
    The floating-base model (eq. 6.7) with the stance foot on a spring-damper ground
    (eq. 6.10, gated by contact) and ``lambda_x`` holding it from slipping (eqs. 6.8, 6.9);
    the controller is the rigid-ground one and sees only the link angles (blind). At
    touch-down the legs are relabelled (eq. 3.8) and an impulse on the new stance foot stops
    it (``soft_touchdown="stop"``; ``stop-x``: horizontally only; ``keep``: none; the
    readings of section 6.1.2's "elastic" impact, :data:`SOFT_TOUCHDOWN`). Known
    limitation, as in eq. 6.9: ``lambda_x`` also acts while the stance foot bounces off the
    lightly damped ground.
"""

from __future__ import annotations

import bisect
import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.control.base import Controller, Segment
from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.readings import DEFAULT_FALL_RULES
from bipedcli.simulate.events import Event, EventRecord
from bipedcli.simulate.hybrid import HybridSystem, Mode, SimOptions, Simulator
from bipedcli.simulate.pushes import Push
from bipedcli.simulate.result import SimResult
from bipedcli.simulate.rk45c import Stepper
from bipedcli.simulate.terrain import SOFT_DAMPING, SOFT_TOUCHDOWN, Terrain
from bipedcli.simulate.walker_fns import (
    build_functions,
    floating_twin,
    model_function,
    p_layout,
    step_function,
    vlo_function,
)

#: Default actuator torque limit [Nm] (thesis: +-200 Nm).
TORQUE_LIMIT = 200.0
MODE = "single_stance"
#: How reference knots are handled (see :class:`ClosedLoop`).
KNOT_MODES = ("restart", "free")
#: Engines (see :class:`ClosedLoop`).
ENGINES = ("compiled", "python")


@dataclass(frozen=True)
class FallLimits:
    """Thresholds of the fall and touch-down events (SI units, radians): data the engine's
    guards read, one field per rule. ``None`` (or ``False``) switches a rule off.

    The named rule sets are :data:`FALL_RULES` (``strict``: every rule, what ``FallLimits()``
    is; ``thesis``: only what section 6.3 states plus the robot touching the ground;
    ``knee-stop``: strict with a mechanical knee stop, the runs' default,
    :data:`bipedcli.readings.DEFAULT_FALL_RULES`); see docs/chapter6.md.

    Attributes
    ----------
    hip_min : float or None
        Hip height above the terrain under it below which the robot has fallen [m].
    torso_top_min : float or None
        Same for the top of the torso [m].
    torso_max : float or None
        Largest |theta_5| (torso from the vertical) [rad].
    knee_min : float or None
        Smallest knee flexion (below: hyperextended) [rad].
    knee_ground : bool
        A knee below the terrain is a fall.
    min_progress : float
        Swing foot ahead of the stance foot before a touch-down counts [m].
    min_step_time : float
        Time into the step before a touch-down counts [s].
    max_step_time : float or None
        Longest step [s]; None: three times the gait's step time, at least 1.5 s.
    step_timeout : bool
        A step longer than ``max_step_time`` is a fall.
    knee_stop : float or None
        Stiffness [Nm/rad] of a mechanical stop on each knee at ``knee_min`` (a stiff
        unilateral spring-damper in the dynamics, the way a robot's knee is built) instead of
        the knee-hyperextension fall rule; None: no stop (``knee_min`` is a fall rule).
    knee_stop_damping : float
        Damping [Nm s/rad] of that stop (it pushes, never pulls).
    phase_margin : float or None
        How far the phase variable may fall below the reference's range [rad] (phase only).
    """

    hip_min: float | None = 0.5
    torso_top_min: float | None = 0.8
    torso_max: float | None = 1.0
    knee_min: float | None = -0.1
    min_progress: float = 0.02
    min_step_time: float = 0.02
    max_step_time: float | None = None
    phase_margin: float | None = 0.3
    knee_ground: bool = True
    step_timeout: bool = True
    knee_stop: float | None = None
    knee_stop_damping: float = 0.0

    def __post_init__(self) -> None:
        if self.knee_stop is not None and self.knee_min is None:
            raise InputError("knee_stop needs knee_min (the stop's angle [rad]); "
                             "set knee_min=-0.1 or knee_stop=off")

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (the switches only when off and the knee stop only when
        set, so the keys of runs stored before they existed stay valid)."""
        d = dict(self.__dict__)
        for name in _SWITCHES:
            if d[name]:
                d.pop(name)
        if d["knee_stop"] is None:
            d.pop("knee_stop")
            d.pop("knee_stop_damping")
        return d

    @property
    def knee_rule(self) -> bool:
        """Whether knee hyperextension past ``knee_min`` is a fall (no mechanical stop)."""
        return self.knee_min is not None and self.knee_stop is None

    @property
    def rule_set(self) -> str:
        """The name of the rule set these limits equal, else ``custom``."""
        return next((k for k, v in FALL_RULES.items() if v == self), "custom")


def _g(v: float | None) -> str:
    return "-" if v is None else f"{v:g}"


#: Rule switches of :class:`FallLimits` (booleans).
_SWITCHES = ("knee_ground", "step_timeout")
#: Limits that a per-limit override may set to ``off`` (``None``).
_OPTIONAL = ("hip_min", "torso_top_min", "torso_max", "knee_min", "phase_margin", "knee_stop")
#: Limits that must be >= 0 when set.
_NON_NEGATIVE = ("min_progress", "min_step_time", "max_step_time", "torso_max", "phase_margin",
                 "knee_stop", "knee_stop_damping")

#: Named fall-rule sets. ``strict``: every rule (the default until 2026-12-22; what all runs
#: used before 2026-12-21). ``thesis``: only the failure section 6.3 states (alpha at lift-off
#: above alpha*(T), a controller rule, always on) plus the least needed to see that the robot
#: lies on the ground: the hip, the torso top or a knee reaching the terrain. The thesis gives
#: no torso, knee-extension, phase or step-time limit. ``knee-stop``: the default since
#: 2026-12-22 (:data:`bipedcli.readings.DEFAULT_FALL_RULES`).
FALL_RULES: dict[str, FallLimits] = {
    "strict": FallLimits(),
    "thesis": FallLimits(hip_min=0.0, torso_top_min=0.0, torso_max=None, knee_min=None,
                         phase_margin=None, step_timeout=False),
    # strict's rules, but the knees end on a mechanical stop at full extension (knee flexion
    # 0 rad: "so that they don't bend backwards", sections 4.2, 5.2 and 6.2) instead of
    # falling past -0.1 rad: 1e4 Nm/rad (1 deg of overtravel at 175 Nm), 100 Nm s/rad (about
    # critical for a 0.25 kg m^2 shank about the knee); until 2026-12-22 15:30 the stop sat at
    # the strict rule's -0.1 rad (``--fall-limit knee_min=-0.1``); docs/chapter6.md "The knee
    # limit"
    "knee-stop": FallLimits(knee_min=0.0, knee_stop=1e4, knee_stop_damping=100.0),
}


def limits_from_spec(d: dict[str, Any] | None) -> FallLimits:
    """The :class:`FallLimits` of a stored run spec's ``limits`` (inverse of ``describe``)."""
    return replace(FallLimits(), **(d or {}))


def fall_limits(rules: str = DEFAULT_FALL_RULES, overrides: Sequence[str] = ()) -> FallLimits:
    """A named rule set with ``NAME=VALUE`` overrides (``off`` disables a rule).

    Parameters
    ----------
    rules : str
        A key of :data:`FALL_RULES`.
    overrides : sequence of str
        ``knee_min=-0.2``, ``torso_max=off``, ``knee_ground=on`` ... (SI units, radians).

    Raises
    ------
    InputError
        An unknown set, limit name or value.
    """
    if rules not in FALL_RULES:
        raise InputError(f"--fall-rules {rules!r} unknown; allowed: {', '.join(FALL_RULES)}")
    lm = FALL_RULES[rules]
    names = [f for f in lm.__dict__]
    changes: dict[str, Any] = {}
    for item in overrides:
        name, sep, raw = str(item).partition("=")
        name, raw = name.strip(), raw.strip().lower()
        if not sep or name not in names:
            raise InputError(f"--fall-limit {item!r}: need NAME=VALUE with NAME one of "
                             f"{', '.join(names)}")
        if name in _SWITCHES:
            if raw not in ("on", "off", "true", "false"):
                raise InputError(f"--fall-limit {item!r}: {name} is on or off")
            changes[name] = raw in ("on", "true")
            continue
        if raw in ("off", "none"):
            if name == "max_step_time":
                changes["step_timeout"] = False
                continue
            if name not in _OPTIONAL:
                raise InputError(f"--fall-limit {item!r}: {name} cannot be switched off")
            changes[name] = None
            continue
        try:
            v = float(raw)
        except ValueError:
            raise InputError(f"--fall-limit {item!r}: {raw!r} is not a number or 'off'"
                             ) from None
        if not math.isfinite(v) or (name in _NON_NEGATIVE and v < 0):
            raise InputError(f"--fall-limit {item!r}: need a finite number"
                             f"{' >= 0' if name != 'knee_min' else ''}")
        changes[name] = v
        if name == "max_step_time":
            changes["step_timeout"] = True
    try:
        return replace(lm, **changes)
    except InputError as exc:
        raise InputError(f"--fall-limit: {exc}") from None


@dataclass
class StepLog:
    """Start of one step: impact time [s], stance foot (world) [m], eq. 6.14 remap, and the
    ground height under the stance foot [m] (soft ground)."""

    t: float
    stance: tuple[float, float]
    remap: tuple[float, float, float]
    y_ground: float = 0.0


@dataclass
class WalkResult:
    """A closed-loop run: the engine's result plus what the supervisor recorded.

    Attributes
    ----------
    sim : SimResult
        Engine result (relative coordinates, knot transitions included).
    steps : list of StepLog
        One per step, the first at t = 0.
    fall : str or None
        The fall reason (None: walked).
    events : list of dict
        Touch-downs, lift-offs, reference switches, pushes and the fall (JSON-able).
    wall_time : float
        Wall-clock time of the simulation itself [s].
    cpu_time : float
        CPU time of this process during the simulation [s] (robust to other load).
    """

    sim: SimResult
    steps: list[StepLog]
    fall: str | None
    events: list[dict[str, Any]]
    wall_time: float
    cpu_time: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def walked(self) -> bool:
        """True when the robot did not fall."""
        return self.fall is None


# ---------------------------------------------------------------------- the closed loop
class ClosedLoop:
    """A 5-link robot walking under a controller on a terrain.

    Parameters
    ----------
    model : FiveLinkModel
        Pinned single-stance model (the gait's).
    p_model : ndarray
        Model parameter vector (``model.p_names``) [SI] of the robot; the controller's law
        uses it too unless the controller has its own (``controller.p_control``).
    controller : Controller
        The controller with its references.
    terrain : Terrain
        Ground profile.
    pushes : sequence of Push
        Forces at the hip [N] over time windows.
    options : SimOptions, optional
        Integrator settings (default :data:`DEFAULT_OPTIONS`).
    limits : FallLimits, optional
        Fall thresholds.
    torque_limit : float
        Actuator saturation [Nm].
    knots : {"restart", "free"}
        ``restart``: restart the integrator at every reference knot (engine transition);
        ``free``: select the segment inside the right-hand side and let the step-size control
        handle the kinks.
    ground : tuple of float, optional
        ``(k [N/m], d [N s/m])``: soft ground (eqs. 6.7-6.10) with the floating-base model;
        None: rigid ground with the pinned model and the inelastic impact (eq. 2.11).
    soft_damping, soft_touchdown : str
        Soft-ground readings (:data:`~bipedcli.simulate.terrain.SOFT_DAMPING`,
        :data:`~bipedcli.simulate.terrain.SOFT_TOUCHDOWN`).
    engine : {"compiled", "python"}, optional
        ``compiled``: the inner loop in C (:mod:`bipedcli.simulate.walker_loop`) where it
        applies (RK45C, restarting knots, flat, sloped or piecewise-linear terrain), else the
        generic Python engine; None: ``$BIPEDCLI_ENGINE`` (default ``compiled``). Results
        agree to round-off; the run spec does not depend on it.
    """

    def __init__(self, model: FiveLinkModel, p_model: NDArray[np.float64],
                 controller: Controller, terrain: Terrain, pushes: Sequence[Push] = (),
                 options: SimOptions | None = None, limits: FallLimits | None = None,
                 torque_limit: float = TORQUE_LIMIT, knots: str = "restart",
                 ground: tuple[float, float] | None = None, soft_damping: str = "contact",
                 soft_touchdown: str = "stop", engine: str | None = None) -> None:
        if knots not in KNOT_MODES:
            raise InputError(f"knots={knots!r} unknown; allowed: {', '.join(KNOT_MODES)}")
        self.knots = knots
        self.model = model
        self.p_model = np.ascontiguousarray(p_model, dtype=float)
        self.ctrl = controller
        self.terrain = terrain
        self.pushes = tuple(pushes)
        self.options = options if options is not None else DEFAULT_OPTIONS
        self.limits = limits if limits is not None else FALL_RULES[DEFAULT_FALL_RULES]
        self.torque_limit = float(torque_limit)
        self.soft = ground is not None
        self._qo = 2 if self.soft else 0  # offset of theta_1 in the state
        stop = self.limits.knee_stop is not None
        self.rhs_c, self.aux_c, self.geom_c = build_functions(model, controller, self.soft, stop)
        self._vlo_c = None if self.soft else vlo_function(model)
        self.lay = p_layout(model, controller, self.soft, stop)
        self.P = np.zeros(self.lay["n"].stop)
        self.P[self.lay["p"]] = self.p_model
        # the controller's model: the robot's unless the controller keeps other springs
        p_ctrl = controller.p_control
        self.P[self.lay["p_ctrl"]] = self.p_model if p_ctrl is None else p_ctrl
        self.P[self.lay["u_max"]] = self.torque_limit
        self.P[self.lay["gains"]] = controller.gain_vector()
        if stop:
            lm = self.limits
            self.P[self.lay["knee_stop"]] = (lm.knee_stop, lm.knee_stop_damping, lm.knee_min)
        if ground is not None:
            k, d = (float(v) for v in ground)
            if not (k > 0 and d >= 0 and math.isfinite(k) and math.isfinite(d)):
                raise InputError(f"soft ground k={k!r} N/m must be > 0 and d={d!r} N s/m >= 0")
            if soft_damping not in SOFT_DAMPING:
                raise InputError(f"--soft-damping {soft_damping!r} unknown; allowed: "
                                 f"{', '.join(SOFT_DAMPING)}")
            if soft_touchdown not in SOFT_TOUCHDOWN:
                raise InputError(f"--soft-touchdown {soft_touchdown!r} unknown; allowed: "
                                 f"{', '.join(SOFT_TOUCHDOWN)}")
            self.P[self.lay["ground"]] = (k, d, 0.0, float(soft_damping == "always"))
            self.soft_touchdown = soft_touchdown
            self._fm = floating_twin(model)
        T = getattr(controller, "step_time", 1.0)
        lm = self.limits
        self.max_step_time = lm.max_step_time if lm.max_step_time is not None else max(
            1.5, 3.0 * T)
        self._flat = terrain.describe().get("kind") == "flat"
        self._h0 = float(terrain.height(0.0))
        self._reset_fn = model_function(model, "reset")
        self._edges = [float(e) for e in controller.table.edges]
        self._is_time = controller.name == "ffpd"
        self._l1, self._l2 = float(model.params["l1"]), float(model.params["l2"])
        self._alpha_fn = model_function(model, "alpha")
        self._bind_buffers()
        if engine is None:
            from bipedcli.simulate.walker_loop import requested_engine

            engine = requested_engine()
        if engine not in ENGINES:
            raise InputError(f"engine={engine!r} unknown; allowed: {', '.join(ENGINES)}")
        self.engine = engine
        self._loop: Any = None

    def _bind_buffers(self) -> None:
        """Call buffers, bound once to private copies of the compiled functions."""
        nx = 2 * (self.model.n_q + self._qo)
        self._tb = np.zeros(1)
        self._xb = np.zeros(nx)
        self._xdot = np.zeros(nx)
        self._g = np.zeros(16)
        self._vlo_v = np.zeros(1)
        self._w0 = np.zeros(2)
        self._rhs_run = copy.copy(self.rhs_c).bound([self._xdot], self._tb, self._xb, self.P)
        self._geom_run = copy.copy(self.geom_c).bound([self._g], self._tb, self._xb, self.P)
        self._vlo_run = (None if self._vlo_c is None else
                         copy.copy(self._vlo_c).bound([self._vlo_v], self._xb, self.p_model))
        self._step_fn: Any = None  # (run, buffers) of the compiled RK45C step, on first use

    # ------------------------------------------------------------------ supervisor state
    def _set_segment(self, i: int) -> None:
        segs = self.ctrl.table.segments
        i = max(0, min(i, len(segs) - 1))
        seg: Segment = segs[i]
        self.seg_i, self.seg = i, seg
        self.P[self.lay["s"]] = seg.s
        self.P[self.lay["r"]] = seg.r.reshape(-1)
        self.P[self.lay["u_ff"]] = seg.u_ff

    def _start_step(self, t: float, q: NDArray[np.float64]) -> dict[str, Any]:
        alpha = float(self._alpha_fn(q, self.p_model)[0])
        s_raw = self.ctrl.phase_numeric(t, t, alpha, (0.0, 0.0, -1e9))
        plan = self.ctrl.begin_step(s_raw)
        self.t_imp = t
        self.remap = plan.remap
        self.P[self.lay["t_imp"]] = t
        self.P[self.lay["remap"]] = plan.remap
        s = self.ctrl.phase_numeric(t, t, alpha, plan.remap)
        # a phase on (or within rounding of) a knot starts in the segment after it, so the
        # knot guard does not fire at the very start of the step
        self._set_segment(self.ctrl.table.index(s + 1e-9 * max(1.0, abs(s))))
        y_g = float(self.P[self.lay["ground"].start + 2]) if self.soft else self.stance[1]
        self.step_log.append(StepLog(t, (self.stance[0], self.stance[1]), plan.remap, y_g))
        if plan.failure:
            self.pending_fall = plan.failure
        return {"alpha": alpha, **plan.info}

    # ------------------------------------------------------------------ engine callbacks
    def _phase(self, t: float, x: NDArray[np.float64]) -> float:
        """Phase variable in Python (same as the compiled one; pinned model, alpha of
        ``docs/conventions.md``)."""
        if self._is_time:
            return t - self.t_imp
        o = self._qo
        c1 = self._l1 * math.sin(x[o]) + self._l2 * math.sin(x[o + 1])
        c2 = self._l1 * math.cos(x[o]) + self._l2 * math.cos(x[o + 1])
        alpha = math.atan2(c1, c2)
        a, b, merge = self.remap
        return alpha + a * alpha + b if alpha < merge else alpha

    def _rhs_free(self, t: float, x: NDArray[np.float64], w: NDArray[np.float64]
                  ) -> NDArray[np.float64]:
        s = self._phase(t, x)
        seg = self.seg
        if not seg.lo <= s < seg.hi:
            self._set_segment(bisect.bisect_right(self._edges, s))
        return self._rhs(t, x, w)

    def _rhs(self, t: float, x: NDArray[np.float64], w: NDArray[np.float64]
             ) -> NDArray[np.float64]:
        P = self.P
        P[5] = w[0]
        P[6] = w[1]
        self._tb[0] = t
        self._xb[:] = x
        self._rhs_run()
        return self._xdot.copy()

    def _stepper(self, rtol: float, atol: float, w: NDArray[np.float64]) -> Stepper:
        """One-call compiled Dormand–Prince step for ``method="RK45C"`` (compiled on first
        use; see :mod:`bipedcli.simulate.rk45c`)."""
        if self._step_fn is None:
            nx = self._xb.size
            ins = [np.zeros(1), np.zeros(nx), np.zeros(nx), np.zeros(1), self.P, np.zeros(2)]
            outs = [np.zeros(nx), np.zeros(7 * nx), np.zeros(4 * nx), np.zeros(1)]
            run = copy.copy(step_function(self.rhs_c)).bound(outs, *ins)
            self._step_fn = (run, ins, outs)
        run, (tb, xb, fb, hb, P, tol), (y_new, K, Q, err) = self._step_fn
        nx = xb.size
        K2, Q2 = K.reshape(7, nx), Q.reshape(4, nx)
        tol[0], tol[1] = rtol, atol

        def step(t: float, x: NDArray[np.float64], f: NDArray[np.float64], h: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                            float]:
            P[5] = w[0]
            P[6] = w[1]
            tb[0] = t
            hb[0] = h
            xb[:] = x
            fb[:] = f
            run()
            return y_new, K2, Q2, err.item()

        return step

    def _guards(self, t: float, x: NDArray[np.float64], w: NDArray[np.float64]
                ) -> NDArray[np.float64]:
        """All guard values (event order of :meth:`_system`; index 13: x_CoM - x_stance
        [m] on rigid ground), from one geometry call (plus one CoM call)."""
        self._tb[0] = t
        self._xb[:] = x
        self._geom_run()
        g = self._g
        xs, ys = (x[0], x[1]) if self.soft else self.stance
        py = g[2:13:2] + ys  # heights above the terrain: py - h
        if self._flat:
            py -= self._h0
        else:
            py -= np.asarray(self.terrain.height(g[1:13:2] + xs))
        d = py.tolist()
        gl = g.tolist()
        lm = self.limits
        s = gl[0]
        dt = t - self.t_imp
        armed = gl[9] > lm.min_progress and dt > lm.min_step_time
        seg = self.seg
        restart = self.knots == "restart"
        # a rule switched off (None / False) is a guard that never crosses zero
        out = [
            d[4] if armed else 1.0,
            s - seg.hi if restart else -1.0,
            seg.lo - s if restart else -1.0,
            d[2] - lm.hip_min if lm.hip_min is not None else 1.0,
            d[5] - lm.torso_top_min if lm.torso_top_min is not None else 1.0,
            gl[13] - lm.torso_max if lm.torso_max is not None else -1.0,
            -lm.torso_max - gl[13] if lm.torso_max is not None else -1.0,
            lm.knee_min - gl[14] if lm.knee_rule else -1.0,
            lm.knee_min - gl[15] if lm.knee_rule else -1.0,
            d[1] if lm.knee_ground else 1.0,
            d[3] if lm.knee_ground else 1.0,
            dt - self.max_step_time if lm.step_timeout else -1.0,
            (s - (self.ctrl.table.range[0] - lm.phase_margin)
             if self.ctrl.name == "phase" and lm.phase_margin is not None else 1.0),
        ]
        if self._vlo_run is not None:
            self._vlo_run()
            out.append(self._vlo_v[0])
        return np.array(out)

    def _stance_now(self, x: NDArray[np.float64]) -> tuple[float, float]:
        return (float(x[0]), float(x[1])) if self.soft else self.stance

    def _touchdown_info(self, t: float, x: NDArray[np.float64]) -> dict[str, Any]:
        self._guards(t, x, self._w0)
        xs, ys = self._stance_now(x)
        return {"x": float(xs + self._g[9]), "y": float(ys + self._g[10])}

    def _touchdown(self, t: float, x: NDArray[np.float64]) -> tuple[str, NDArray[np.float64],
                                                                     dict[str, Any]]:
        n = self.model.n_q
        self._guards(t, x, self._w0)
        old_stance = self._stance_now(x)
        new_stance = (old_stance[0] + float(self._g[9]), old_stance[1] + float(self._g[10]))
        if self.soft:
            x_plus = self._soft_touchdown(x)
        else:
            qp, qdp = self._reset_fn(x[:n], x[n:], self.p_model)
            x_plus = np.concatenate([np.asarray(qp).reshape(-1), np.asarray(qdp).reshape(-1)])
        self.stance = new_stance
        self.n_steps += 1
        o = self._qo
        info = self._start_step(t, x_plus[o:o + n])
        info.update({"step": self.n_steps, "lift_off_x": old_stance[0],
                     "lift_off_y": old_stance[1]})
        return MODE, x_plus, info

    def _soft_touchdown(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Soft-ground touch-down: relabel (eq. 3.8, the old swing foot becomes the stance
        foot with its velocity), then the impulse of ``soft_touchdown``: ``stop`` zeroes the
        foot's velocity (it comes to rest on the ground, which then deforms elastically),
        ``stop-x`` only its horizontal rate (the no-slip constraint of eq. 6.9 as an impact;
        the ground spring takes the vertical velocity), ``keep`` none."""
        fm = self._fm
        nf = fm.n_q
        qp, qdp = fm.fn.relabel(x[:nf], x[nf:], self.p_model)
        qp = np.asarray(qp, dtype=float).reshape(-1)
        qdp = np.asarray(qdp, dtype=float).reshape(-1)
        M = np.asarray(fm.fn.mass_matrix(qp, self.p_model), dtype=float)
        # impulses on the foot coordinates that zero their rates: qdot+ = qdot - M^-1 E mu,
        # E^T qdot+ = 0 (E: x_st, or x_st and y_st; SOFT_TOUCHDOWN)
        cols = {"stop-x": [0], "stop": [0, 1], "keep": []}[self.soft_touchdown]
        if cols:
            E = np.eye(nf)[:, cols]
            mi_e = np.linalg.solve(M, E)
            qdp = qdp - mi_e @ np.linalg.solve(E.T @ mi_e, E.T @ qdp)
        self.P[self.lay["ground"].start + 2] = float(self.terrain.height(float(qp[0])))
        return np.concatenate([qp, qdp])

    def _knot(self, direction: int) -> Callable[[float, NDArray[np.float64]], tuple[Any, ...]]:
        def reset(t: float, x: NDArray[np.float64]) -> tuple[str, NDArray[np.float64],
                                                              dict[str, Any]]:
            old = self.seg.label
            self._set_segment(self.seg_i + direction)
            info: dict[str, Any] = {"segment": self.seg_i}
            if self.seg.label != old:
                info["switch"] = f"{old}->{self.seg.label}"
            return MODE, x, info
        return reset

    def _listener(self, rec: EventRecord) -> str | None:
        if rec.name == "touchdown":
            if self.progress is not None:
                self.progress(rec.t, self.duration)
            if self.pending_fall:
                return self.pending_fall
            if self.max_steps is not None and self.n_steps >= self.max_steps:
                self.reached_steps = True
                return f"reached {self.max_steps} steps"
        return None

    def _system(self) -> HybridSystem:
        lm = self.limits
        stops = [
            ("hip_low", 3, -1, f"hip below {_g(lm.hip_min)} m above the terrain"),
            ("torso_low", 4, -1, f"torso top below {_g(lm.torso_top_min)} m above the terrain"),
            ("torso_forward", 5, 1, f"torso angle above {_g(lm.torso_max)} rad"),
            ("torso_backward", 6, 1, f"torso angle below -{_g(lm.torso_max)} rad"),
            ("knee_st_hyperextended", 7, 1, "stance knee hyperextended"),
            ("knee_sw_hyperextended", 8, 1, "swing knee hyperextended"),
            ("stance_knee_ground", 9, -1, "stance knee below the terrain"),
            ("swing_knee_ground", 10, -1, "swing knee below the terrain"),
            ("step_never_ends", 11, 1, f"step longer than {self.max_step_time:g} s"),
            ("phase_low", 12, -1, "phase variable below the reference range"),
        ]
        events = [
            Event("touchdown", 0, "transition", -1.0, reset=self._touchdown,
                  info=self._touchdown_info),
            Event("knot", 1, "transition", 1.0, reset=self._knot(+1), keep_step=True,
                  locate=lambda t, x: self._phase(t, x) - self.seg.hi),
            Event("knot_back", 2, "transition", 1.0, reset=self._knot(-1), keep_step=True,
                  locate=lambda t, x: self.seg.lo - self._phase(t, x)),
        ]
        events += [Event(name, i, "stop", d, reason=r) for name, i, d, r in stops]
        if self._vlo_c is not None:
            # Poincare section of the thesis (Figs. 2.12, 4.9): vertical leg orientation,
            # x_CoM = x of the stance foot, crossed forward (recorded, run continues)
            events.append(Event("vlo", 13, "record", 1.0))
        restart = self.knots == "restart"
        rhs = self._rhs if restart else self._rhs_free
        mode = Mode(MODE, rhs, events, guards=self._guards,
                    stepper=self._stepper if restart else None)
        return HybridSystem([mode], on_event=self._listener)

    # ------------------------------------------------------------------ run
    def initial_state(self) -> NDArray[np.float64]:
        """The gait's initial (post-impact) state ``x = [q; qdot]`` (floating base: the
        stance foot at rest on the ground surface at x = 0)."""
        seg = self.ctrl.table.segments[1]
        x = np.array(seg.r[0], dtype=float)
        if not self.soft:
            return x
        n = self.model.n_q
        return np.concatenate([[0.0, self._h0], x[:n], [0.0, 0.0], x[n:]])

    def run(self, duration: float, steps: int | None = None,
            x0: NDArray[np.float64] | None = None,
            progress: Callable[[float, float], Any] | None = None) -> WalkResult:
        """Walk for ``duration`` seconds (or until ``steps`` touch-downs, or a fall).

        Parameters
        ----------
        duration : float
            Simulated time [s].
        steps : int, optional
            Stop after this many touch-downs.
        x0 : ndarray, optional
            Initial state (default: the gait's first point).
        progress : callable, optional
            ``progress(t, duration)`` called at every touch-down [s, s].

        Returns
        -------
        WalkResult
            Engine result and supervisor records.
        """
        n = self.model.n_q
        self.stance = (0.0, self._h0)
        self.step_log: list[StepLog] = []
        self.n_steps = 0
        self.max_steps = steps
        self.progress = progress
        self.duration = float(duration)
        self.reached_steps = False
        self.pending_fall: str | None = None
        self.P[self.lay["w"]] = 0.0
        if self.soft:
            self.P[self.lay["ground"].start + 2] = self._h0
        x_init = self.initial_state() if x0 is None else np.asarray(x0, dtype=float)
        self._start_step(0.0, x_init[self._qo:self._qo + n])
        loop = self._compiled_loop()
        wall0, cpu0 = time.perf_counter(), time.process_time()
        if loop is not None:
            res = loop.run(MODE, x_init, duration, self.pushes)
        else:
            res = Simulator(self._system(), self.options).run(MODE, x_init, duration,
                                                              pushes=self.pushes)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        fall: str | None = None
        rule: str | None = None
        if self.pending_fall:
            fall, rule = self.pending_fall, "liftoff_above_range"  # section 6.3
        elif res.outcome == "completed" or self.reached_steps:
            fall = None
        else:
            fall = res.reason or res.outcome
            stops = [ev.name for ev in res.events if ev.kind == "stop"]
            rule = stops[-1] if stops else res.outcome
        return WalkResult(sim=res, steps=list(self.step_log), fall=fall,
                          events=self._events(res, fall), wall_time=wall, cpu_time=cpu,
                          info={"fall_rule": rule, "fall_rules": self.limits.rule_set,
                                "engine": "compiled" if loop is not None else "python"})

    def _compiled_loop(self) -> Any:
        """The :class:`~bipedcli.simulate.walker_loop.CompiledLoop` of this closed loop, or
        None where it does not apply (``self.engine``, the method, the terrain; no compiler)."""
        from bipedcli.simulate import walker_loop

        if self.engine != "compiled" or walker_loop.unsupported(self) is not None:
            return None
        if self._loop is None:
            try:
                self._loop = walker_loop.CompiledLoop(self)
            except walker_loop.CodegenUnavailable:
                self.engine = "python"
                return None
        return self._loop

    def _events(self, res: SimResult, fall: str | None) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for ev in res.events:
            if ev.name == "touchdown":
                inf = ev.info
                out.append({"t": ev.t, "kind": "lift_off", "x": inf.get("lift_off_x"),
                            "y": inf.get("lift_off_y")})
                out.append({"t": ev.t, "kind": "touchdown", "x": inf.get("x"),
                            "y": inf.get("y"), "step": inf.get("step"),
                            "alpha": inf.get("alpha")})
                if "remap_a" in inf:
                    out.append({"t": ev.t, "kind": "remap", "a": inf["remap_a"],
                                "b": inf["remap_b"], "alpha_lo": inf["alpha_lo"]})
            elif ev.name in ("knot", "knot_back"):
                if "switch" in ev.info:
                    out.append({"t": ev.t, "kind": "reference_switch",
                                "switch": ev.info["switch"]})
            elif ev.kind in ("push_start", "push_end"):
                out.append({"t": ev.t, "kind": ev.kind, **ev.info})
            elif ev.name == "vlo":
                out.append({"t": ev.t, "kind": "vlo", "state": np.asarray(ev.x).tolist()})
            elif ev.kind == "stop":
                out.append({"t": ev.t, "kind": "fall", "reason": fall or ev.name,
                            "event": ev.name})
        if fall and not any(e["kind"] == "fall" for e in out):
            out.append({"t": float(res.t_end), "kind": "fall", "reason": fall})
        return out

    # ------------------------------------------------------------------ samples
    def samples(self, wr: WalkResult) -> dict[str, NDArray[np.float64]]:
        """Per-sample inputs, phase, active segment, tracking error and world points.

        Parameters
        ----------
        wr : WalkResult
            A result of :meth:`run` on this object.

        Returns
        -------
        dict
            ``t`` (N,), ``x`` (N, 2 n_q), ``u``, ``u_raw`` (N, n_u), ``phase`` (N,),
            ``segment`` (N,) int, ``reference`` (N,) int (0 walk, 1 stepdown), ``error``
            (N, n_e), ``points`` (N, 6, 2) world [m], ``stance`` (N, 2), ``step`` (N,) int,
            ``xq`` (N, 2 n_q) the link angles and rates (= ``x`` on rigid ground; ``x`` is the
            floating-base state on soft ground), ``contact`` (N, 3): penetration [m],
            lambda_x, lambda_y [N] (zeros on rigid ground).
        """
        t, X = wr.sim.t, wr.sim.x
        N = t.size
        n = self.model.n_q
        t_steps = np.array([s.t for s in wr.steps])
        k = np.clip(np.searchsorted(t_steps, t, side="left") - 1, 0, len(wr.steps) - 1)
        k[t <= 0.0] = 0
        n_u = self.model.n_u
        U = np.zeros((N, n_u))
        Ur = np.zeros((N, n_u))
        S = np.zeros(N)
        seg_idx = np.zeros(N, dtype=np.int64)
        ref_kind = np.zeros(N, dtype=np.int64)
        e_size = self.aux_c.nnz_out(2)
        E = np.zeros((N, e_size))
        pts = np.zeros((N, 6, 2))
        stance = np.zeros((N, 2))
        P = self.P.copy()
        P[self.lay["w"]] = 0.0
        tb, xb = np.zeros(1), np.zeros(X.shape[1])
        u, s1, e, pv, ur, cb = (np.zeros(n_u), np.zeros(1), np.zeros(e_size), np.zeros(12),
                                np.zeros(n_u), np.zeros(3))
        C = np.zeros((N, 3))
        table = self.ctrl.table
        # phase and active segment of every sample, vectorized (same definitions as _phase)
        o = self._qo
        t_imp = np.array([st.t for st in wr.steps])[k]
        if self._is_time:
            s_all = t - t_imp
        else:
            alpha = np.arctan2(self._l1 * np.sin(X[:, o]) + self._l2 * np.sin(X[:, o + 1]),
                               self._l1 * np.cos(X[:, o]) + self._l2 * np.cos(X[:, o + 1]))
            rm = np.array([st.remap for st in wr.steps])[k]
            s_all = np.where(alpha < rm[:, 2], alpha + rm[:, 0] * alpha + rm[:, 1], alpha)
        seg_all = np.searchsorted(table.edges, s_all, side="right")
        lay_s, lay_r, lay_u = self.lay["s"], self.lay["r"], self.lay["u_ff"]
        lay_t, lay_m = self.lay["t_imp"], self.lay["remap"]
        g_at = self.lay["ground"].start + 2 if self.soft else None
        batch = None
        if self.engine == "compiled":
            from bipedcli.simulate.walker_loop import batch_samples

            batch = batch_samples(self, t, X, k, seg_all, wr.steps, P)
        if batch is not None:
            U, Ur, S, E, C, pts = batch
            seg_idx[:] = seg_all
        else:
            last_seg, last_step = -1, -1
            aux_out = [u, s1, e, pv, ur, cb]
            for i in range(N):
                ki = int(k[i])
                if ki != last_step:
                    st = wr.steps[ki]
                    P[lay_t] = st.t
                    P[lay_m] = st.remap
                    if g_at is not None:
                        P[g_at] = st.y_ground
                    last_step = ki
                j = int(seg_all[i])
                if j != last_seg:
                    seg = table.segments[j]
                    P[lay_s] = seg.s
                    P[lay_r] = seg.r.reshape(-1)
                    P[lay_u] = seg.u_ff
                    last_seg = j
                tb[0] = t[i]
                xb[:] = X[i]
                self.aux_c.call_into(aux_out, tb, xb, P)
                U[i] = u
                Ur[i] = ur
                S[i] = s1[0]
                E[i] = e
                C[i] = cb
                pts[i] = pv.reshape(6, 2)
                seg_idx[i] = j
        if self.soft:
            stance[:] = X[:, 0:2]
        else:
            stance[:] = np.array([st.stance for st in wr.steps])[k]
        pts += stance[:, None, :]
        labels = np.array([seg.label == "stepdown" for seg in table.segments])
        ref_kind[:] = labels[seg_idx]
        return {"t": t, "x": X, "u": U, "u_raw": Ur, "phase": S, "segment": seg_idx,
                "reference": ref_kind, "error": E, "points": pts, "stance": stance,
                "step": k.astype(np.int64), "contact": C,
                "xq": np.hstack([X[:, o:o + n], X[:, 2 * o + n:]]) if (o := self._qo) else X}


#: Default integrator settings: RK45C (SciPy RK45's steps and step-size control, each step
#: attempt one compiled Dormand-Prince call; :mod:`bipedcli.simulate.rk45c`), rtol = atol =
#: 1e-5, no max step. The engine restarts at every reference knot, so no step crosses a kink
#: and the thesis's 1 ms max step is not needed. Measured against rtol = atol = 1e-8 with a
#: 1 ms max step (the thesis's setting) on the chapter 4 and 6 reference gaits, flat and rough
#: terrain: same outcome, same steps, the same fall time to 1 ms, speed and SR within 0.1 %
#: (``bench/bench_simulate.py`` for the speed;
#: ``tests/test_simulate_walk.py::test_defaults_reproduce_tight_reference``). ``RK45`` (the
#: default until 2026-12-17, its run ids unchanged) agrees to round-off (tests/test_rk45c.py).
DEFAULT_OPTIONS = SimOptions(method="RK45C", rtol=1e-5, atol=1e-5, max_step=math.inf)
