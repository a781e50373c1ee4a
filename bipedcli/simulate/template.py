"""Template closed loop: SLIP-SL / VSLIP-SL walking with pushes (thesis section 3.3.1).

``bipedcli simulate slipsl-A --model vslipsl --push 2.0:2.1:50:50`` simulates the template
itself on the generic hybrid engine (:mod:`bipedcli.simulate.hybrid`):

* modes ``ss`` (single stance, eq. 3.1) and ``ds`` (double stance, eq. 3.2) of
  :func:`bipedcli.models.slipsl` / :func:`bipedcli.models.vslipsl`; state vector (10,):
  ``ss: [x_M, y_M, theta, r, xdot_M, ydot_M, thetadot, rdot, x_st, 0]``,
  ``ds: [x_CoM, y_CoM, xdot_CoM, ydot_CoM, 0, 0, 0, 0, x_lead, x_trail]`` (m, rad, m/s,
  rad/s; world x);
* ``--model vslipsl``: stiffness inputs from :class:`bipedcli.control.vslipsl.VSLIPSLController`
  evaluated continuously inside the right-hand side; ``--model slipsl``: constant stiffness,
  no control;
* touch-down (swing foot height falls through 0, armed after a quarter of the gait's single
  stance time) and lift-off (trailing leg back at free length) maps of the model; a touch-down
  with the trailing leg already at or beyond its free length goes straight on to single stance
  (a double stance of zero length);
* pushes act on the main mass (``ss``) or the point mass (``ds``) as a force ``(fx, fy)`` [N].

Falls (the run stops, status ``fell``): CoM below :attr:`TemplateLimits.com_min`, the CoM
moving backwards (the references are functions of ``x``), the stance leg in single stance or
the leading leg in double stance growing beyond its free length (the leg would have to pull on
the ground: a flight phase, which the template does not have), or a phase lasting more than
:attr:`TemplateLimits.max_phase_factor` times the gait's. A touch-down with the landing leg
already longer than its free length is not a fall by itself (the stored gait B lands 0.87 mm
beyond it); the largest such excess is the metric ``max_landing_excess``.

Engines: by default the right-hand sides carry the reference lookup in generated code and
``RK45`` steps as ``RK45C`` on a compiled Dormand–Prince attempt
(:mod:`bipedcli.simulate.template_fns`); ``BIPEDCLI_ENGINE=python`` runs the lookup in Python
under SciPy's integrators (the previous engine). Same spec and run id, results equal to
round-off; ``solver.engine`` records which ran.

Run entries: ``kind = "run"``, ``subkind = "vslipsl"`` or ``"slipsl"`` (docs/library-format.md,
'Run entries').
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from bipedcli.control.vslipsl import Gains, NaturalReference, VSLIPSLController
from bipedcli.errors import InputError
from bipedcli.models import slipsl, vslipsl
from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.simulate.events import Event, EventRecord
from bipedcli.simulate.hybrid import HybridSystem, Mode, SimOptions, Simulator
from bipedcli.simulate.pushes import Push, parse_pushes
from bipedcli.simulate.result import SimResult
from bipedcli.simulate.validate import check_run_length
from bipedcli.store import Entry, Library

if TYPE_CHECKING:  # the compiled engine's module is imported on use
    from bipedcli.simulate.template_fns import ModeCalls

#: Template models ``--model`` accepts for SLIP-SL gaits.
TEMPLATE_MODELS = ("slipsl", "vslipsl")
#: Integrator defaults of section 3.3: ode45-like RK45, max step 1 ms, atol 1e-8.
DEFAULT_OPTIONS = SimOptions(method="RK45", rtol=1e-8, atol=1e-8, max_step=1e-3,
                             output_dt=1e-3)
NX = 10


@dataclass(frozen=True)
class TemplateLimits:
    """Fall thresholds of the template runs (SI units).

    Attributes
    ----------
    com_min : float
        CoM height below which the template has fallen, m.
    xdot_min : float
        Smallest forward CoM speed, m/s (below: walking backwards).
    max_phase_factor : float
        A phase lasting longer than this times the gait's phase duration is a fall.
    arm_fraction : float
        Fraction of the gait's single stance time before a touch-down counts.
    """

    com_min: float = 0.5
    xdot_min: float = 0.0
    max_phase_factor: float = 3.0
    arm_fraction: float = 0.25

    def describe(self) -> dict[str, float]:
        """Canonical JSON-able form."""
        return {k: float(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class TemplateRequest:
    """A template run as asked for.

    Attributes
    ----------
    gait : str
        A SLIP-SL gait: id prefix or reference name (``slipsl-A``).
    model : str
        ``vslipsl`` (stiffness control of section 3.2.1) or ``slipsl`` (constant stiffness).
    pushes : tuple of str
        ``t0:t1:fx:fy`` [s, s, N, N].
    duration : float
        Simulated time, s.
    steps : int, optional
        Stop after this many touch-downs.
    method, rtol, atol, max_step : optional
        Integrator overrides (defaults :data:`DEFAULT_OPTIONS`).
    control : bool
        ``vslipsl`` only: False sets the stiffness inputs to zero (the VSLIP-SL is then the
        SLIP-SL; used by the tests).
    gains : Gains
        Controller gains (Table 3.3).
    limits : TemplateLimits
        Fall thresholds.
    """

    gait: str
    model: str = "vslipsl"
    pushes: tuple[str, ...] = ()
    duration: float = 10.0
    steps: int | None = None
    method: str | None = None
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None
    control: bool = True
    gains: Gains = field(default_factory=Gains)
    limits: TemplateLimits = field(default_factory=TemplateLimits)


@dataclass
class TemplateRun:
    """Result of a template run.

    Attributes
    ----------
    sim : SimResult
        The engine's result (state samples, events, outcome).
    walked : bool
        Reached the duration (or step count) without a fall.
    fall : str or None
        Fall reason.
    samples : dict of str to numpy.ndarray
        Per-sample derived series (see :meth:`TemplateLoop.samples`).
    events : list of dict
        Touch-downs, lift-offs, pushes, fall (JSON-able).
    wall_time, cpu_time : float
        Simulation time, s.
    """

    sim: SimResult
    walked: bool
    fall: str | None
    samples: dict[str, np.ndarray]
    events: list[dict[str, Any]]
    wall_time: float
    cpu_time: float


# ---------------------------------------------------------------------------- loop
def _closed_loop_functions(model: SLIPSLModel, ctrl: VSLIPSLController | None, p: np.ndarray
                           ) -> tuple[Any, Any]:
    """Compiled ``ss(x8, rho9, w) -> (xdot, u, h, detA)`` and
    ``ds(x4, rho6, feet, w) -> (xdot, u, h, detA)`` with ``p`` fixed (stance/trailing foot at
    x = 0)."""
    from bipedcli.codegen import compile_functions
    from bipedcli.simulate.template_fns import closed_loop_expressions

    pp = ca.DM(p)
    fns = ctrl.fns if ctrl is not None else None
    z = ca.SX.sym("x", 8)
    rho = ca.SX.sym("rho", 9)
    w = ca.SX.sym("w", 2)
    ss = ca.Function("tmpl_ss", [z, rho, w],
                     list(closed_loop_expressions(model, fns, pp, "ss", z, rho, w)),
                     ["x", "rho", "w"], ["xdot", "u", "h", "detA"])
    zd = ca.SX.sym("x", 4)
    rd = ca.SX.sym("rho", 6)
    feet = ca.SX.sym("feet", 2)
    ds = ca.Function("tmpl_ds", [zd, rd, feet, w],
                     list(closed_loop_expressions(model, fns, pp, "ds", zd, rd, w, feet)),
                     ["x", "rho", "feet", "w"], ["xdot", "u", "h", "detA"])
    c_ss, c_ds = compile_functions([ss, ds])
    return c_ss, c_ds


class TemplateLoop:
    """The SLIP-SL / VSLIP-SL template walking in closed loop on the hybrid engine.

    Parameters
    ----------
    reference : NaturalReference
        The gait's natural trajectory (also the start state and parameters).
    model_name : {"slipsl", "vslipsl"}
        Template.
    control : bool
        ``vslipsl``: apply the controller (False: zero stiffness inputs).
    gains : Gains, optional
        Controller gains.
    options : SimOptions, optional
        Integrator settings (default :data:`DEFAULT_OPTIONS`).
    limits : TemplateLimits, optional
        Fall thresholds.
    compiled : bool, optional
        Right-hand sides with the reference lookup in generated code and, where ``RK45`` is
        asked for, each step attempt one compiled call (``RK45C``, same steps;
        :mod:`bipedcli.simulate.template_fns`); False: the reference lookup in Python and
        SciPy's integrators (the previous engine, for comparisons). Default: not
        ``BIPEDCLI_ENGINE=python``. Falls back to the Python path without a C compiler.
    """

    def __init__(self, reference: NaturalReference, model_name: str = "vslipsl",
                 control: bool = True, gains: Gains | None = None,
                 options: SimOptions | None = None, limits: TemplateLimits | None = None,
                 compiled: bool | None = None) -> None:
        if model_name not in TEMPLATE_MODELS:
            raise InputError(f"--model {model_name!r} unknown for a SLIP-SL gait; allowed: "
                             f"{', '.join(TEMPLATE_MODELS)}")
        self.ref = reference
        self.p = np.asarray(reference.p, dtype=float)
        self.model = vslipsl() if model_name == "vslipsl" else slipsl()
        self.model_name = model_name
        self.controlled = model_name == "vslipsl" and control
        self.controller = (VSLIPSLController(self.model, reference, gains)
                           if self.controlled else None)
        self.options = options or DEFAULT_OPTIONS
        self.limits = limits or TemplateLimits()
        names = list(self.model.p_names)
        self.L0_ss = float(self.p[names.index("L0_ss")])
        self.L0_ds = float(self.p[names.index("L0_ds")])
        self.k_nom = np.array([self.p[names.index(n)]
                               for n in ("k0_ss", "k_swLeg", "k_swFoot", "k0_ds", "k0_ds")])
        self._progress: Callable[[float, float], Any] | None = None
        self._duration = 0.0
        from bipedcli.simulate.template_fns import ModeCalls, compiled_functions, parameters

        if compiled is None:
            from bipedcli.simulate.walker_loop import requested_engine

            compiled = requested_engine() != "python"
        #: per mode the compiled calls (:class:`bipedcli.simulate.template_fns.ModeCalls`);
        #: None: the Python path
        self.calls: dict[str, ModeCalls] | None = None
        fns = compiled_functions(self) if compiled else None
        if fns is not None:
            P = parameters(self)
            self.calls = {m: ModeCalls(fns[m], P) for m in ("ss", "ds")}
        else:  # the Python path's right-hand sides (the reference lookup in Python)
            self._f_ss, self._f_ds = _closed_loop_functions(self.model, self.controller,
                                                            self.p)
        self.system = HybridSystem(self._modes(), on_event=self._on_event)

    @property
    def engine(self) -> str:
        """``"compiled"`` or ``"python"`` (see the ``compiled`` parameter)."""
        return "python" if self.calls is None else "compiled"

    def simulator(self) -> Simulator:
        """A :class:`~bipedcli.simulate.hybrid.Simulator` of the loop's system and options
        (compiled engine: ``RK45`` runs as ``RK45C``, the same method and step control)."""
        options = self.options
        if self.calls is not None and options.method == "RK45":
            options = replace(options, method="RK45C")
        return Simulator(self.system, options)

    # ------------------------------------------------------------------ right-hand sides
    def _eval_ss(self, x: np.ndarray, w: np.ndarray) -> tuple[Any, ...]:
        z = x[:8].copy()
        z[0] -= x[8]
        return self._f_ss.fast(z, self.ref.ss(z[0]), w)

    def _eval_ds(self, x: np.ndarray, w: np.ndarray) -> tuple[Any, ...]:
        z = x[:4].copy()
        trail = x[9]
        z[0] -= trail
        feet = np.array([x[8] - trail, 0.0])
        return self._f_ds.fast(z, self.ref.ds(z[0]), feet, w)

    def _aux(self, mode: str, x: np.ndarray, w0: np.ndarray) -> tuple[Any, ...]:
        """``(u, h, detA)`` at ``x`` without a push."""
        if self.calls is not None:
            return self.calls[mode].aux(x)
        return (self._eval_ss if mode == "ss" else self._eval_ds)(x, w0)[1:]

    def _rhs_ss(self, _t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        out = np.zeros(NX)
        out[:8] = self._eval_ss(x, w)[0].reshape(-1)
        return out

    def _rhs_ds(self, _t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        out = np.zeros(NX)
        out[:4] = self._eval_ds(x, w)[0].reshape(-1)
        return out

    # ------------------------------------------------------------------ guards
    def _ss_geometry(self, x: np.ndarray) -> tuple[float, float, float, float]:
        """(swing foot height, stance leg excess length, CoM height, CoM xdot)."""
        m = self.model.constants
        L = m["L_thigh"]
        xm, ym, th, r = x[0] - x[8], x[1], x[2], x[3]
        foot_y = ym + (L + r) * math.sin(th)
        l_st = math.hypot(xm, ym) - self.L0_ss
        mt = self.model.mass
        com_y = (m["m_M"] * ym + m["m_swLeg"] * (ym + 0.5 * L * math.sin(th))
                 + m["m_swFoot"] * foot_y) / mt
        c, s = math.cos(th), math.sin(th)
        xd, thd, rd = x[4], x[6], x[7]
        v_leg = xd - 0.5 * L * s * thd
        v_foot = xd - (L + r) * s * thd + c * rd
        com_xd = (m["m_M"] * xd + m["m_swLeg"] * v_leg + m["m_swFoot"] * v_foot) / mt
        return foot_y, l_st, com_y, com_xd

    def _guards_ss(self, _t: float, x: np.ndarray, _w: np.ndarray) -> np.ndarray:
        foot_y, l_st, com_y, com_xd = self._ss_geometry(x)
        lm = self.limits
        return np.array([foot_y, l_st, com_y - lm.com_min, com_xd - lm.xdot_min])

    def _guards_ds(self, _t: float, x: np.ndarray, _w: np.ndarray) -> np.ndarray:
        l_lead = math.hypot(x[0] - x[8], x[1]) - self.L0_ds
        l_trail = math.hypot(x[0] - x[9], x[1]) - self.L0_ds
        lm = self.limits
        return np.array([l_trail, l_lead, x[1] - lm.com_min, x[2] - lm.xdot_min])

    # ------------------------------------------------------------------ resets
    def _touchdown(self, _t: float, x: np.ndarray) -> tuple[str, np.ndarray, dict[str, Any]]:
        z, zd, feet = self.model.touchdown(x[:4], x[4:8], x[8], p=self.p)
        z, zd, feet = (np.asarray(a, dtype=float).reshape(-1) for a in (z, zd, feet))
        info: dict[str, Any] = {"x": float(feet[0]), "step_length": float(feet[0] - feet[1]),
                                "landing_excess": math.hypot(z[0] - feet[0], z[1]) - self.L0_ds}
        l_trail = math.hypot(z[0] - feet[1], z[1])
        if l_trail >= self.L0_ds:
            # no double stance: the trailing leg is already at free length (zero-length DS)
            return (*self._liftoff_state(z, zd, feet), {**info, "double_stance": False})
        y = np.zeros(NX)
        y[:2], y[2:4], y[8:10] = z, zd, feet
        return "ds", y, info

    def _liftoff_state(self, z: np.ndarray, zd: np.ndarray, feet: np.ndarray
                       ) -> tuple[str, np.ndarray]:
        q, qd, x_st = self.model.liftoff(z, zd, feet, p=self.p)
        y = np.zeros(NX)
        y[:4] = np.asarray(q, dtype=float).reshape(-1)
        y[4:8] = np.asarray(qd, dtype=float).reshape(-1)
        y[8] = float(np.asarray(x_st).reshape(-1)[0])
        return "ss", y

    def _liftoff(self, _t: float, x: np.ndarray) -> tuple[str, np.ndarray]:
        return self._liftoff_state(x[:2], x[2:4], x[8:10])

    def _on_event(self, rec: EventRecord) -> str | None:
        if rec.name == "touchdown" and self._progress is not None:
            self._progress(rec.t, self._duration)
        return None

    def _modes(self) -> list[Mode]:
        lm = self.limits
        arm = lm.arm_fraction * self.ref.T_ss
        ss_events = [
            Event("touchdown", 0, "transition", -1.0, reset=self._touchdown, arm_after=arm),
            Event("stance_leg_lifted", 1, "stop", 1.0,
                  reason="stance leg beyond its free length (it would pull the ground)"),
            Event("com_low", 2, "stop", -1.0, reason=f"CoM below {lm.com_min:g} m"),
            Event("backwards", 3, "stop", -1.0, reason="CoM moving backwards"),
        ]
        ds_events = [
            Event("liftoff", 0, "transition", 1.0, reset=self._liftoff),
            Event("lead_leg_lifted", 1, "stop", 1.0,
                  reason="leading leg beyond its free length (flight)"),
            Event("com_low", 2, "stop", -1.0, reason=f"CoM below {lm.com_min:g} m"),
            Event("backwards", 3, "stop", -1.0, reason="CoM moving backwards"),
        ]
        f = lm.max_phase_factor
        c = self.calls
        return [
            Mode("ss", self._rhs_ss if c is None else c["ss"].rhs, ss_events,
                 guards=self._guards_ss, max_dwell=f * self.ref.T_ss,
                 stepper=None if c is None else c["ss"].stepper),
            Mode("ds", self._rhs_ds if c is None else c["ds"].rhs, ds_events,
                 guards=self._guards_ds, max_dwell=f * self.ref.T_ds,
                 stepper=None if c is None else c["ds"].stepper),
        ]

    # ------------------------------------------------------------------ run
    def initial_state(self) -> np.ndarray:
        """Lift-off state of the stored gait (start of single stance, stance foot at 0)."""
        y = np.zeros(NX)
        y[:8] = self.ref.x0_ss
        return y

    def run(self, duration: float, pushes: tuple[Push, ...] = (), steps: int | None = None,
            progress: Callable[[float, float], Any] | None = None) -> TemplateRun:
        """Simulate from the gait's lift-off state.

        Parameters
        ----------
        duration : float
            Simulated time, s.
        pushes : tuple of Push
            Push windows.
        steps : int, optional
            Stop after this many touch-downs.
        progress : callable, optional
            ``progress(t, duration)`` at every touch-down [s, s].

        Returns
        -------
        TemplateRun
        """
        self._progress, self._duration = progress, float(duration)
        sim = self.simulator()
        w0, c0 = time.perf_counter(), time.process_time()
        if steps is None:
            res = sim.run("ss", self.initial_state(), duration, pushes=pushes)
        else:
            res = self._run_steps(sim, duration, pushes, steps)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        walked = res.outcome == "completed"
        fall = None if walked else res.reason
        events = [self._event_dict(e) for e in res.events]
        if fall is not None and res.outcome == "stopped":
            events.append({"kind": "fall", "t": float(res.t_end), "reason": fall})
        return TemplateRun(res, walked, fall, self.samples(res), events, wall, cpu)

    def _run_steps(self, sim: Simulator, duration: float, pushes: tuple[Push, ...],
                   steps: int) -> SimResult:
        count = [0]
        base = self.system.on_event

        def listener(rec: EventRecord) -> str | None:
            stop = base(rec) if base is not None else None
            if stop:
                return stop
            if rec.name == "touchdown":
                count[0] += 1
                if count[0] >= steps:
                    return "__steps__"
            return None

        sim.system.on_event = listener
        try:
            res = sim.run("ss", self.initial_state(), duration, pushes=pushes)
        finally:
            sim.system.on_event = base
        if res.reason == "__steps__":
            res.outcome, res.reason = "completed", f"{steps} steps reached"
        return res

    @staticmethod
    def _event_dict(e: EventRecord) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": e.name, "t": float(e.t)}
        if e.name == "touchdown":
            d["x"] = float(e.info.get("x", np.nan))
            d["step_length"] = float(e.info.get("step_length", np.nan))
            d["landing_excess"] = float(e.info.get("landing_excess", np.nan))
            if e.info.get("double_stance") is False:
                d["double_stance"] = False
        elif e.name == "liftoff":
            d["x"] = float(e.x[9])
        elif e.kind in ("push_start", "push_end"):
            d.update({k: float(v) for k, v in e.info.items()})
        return d

    def samples(self, res: SimResult) -> dict[str, np.ndarray]:
        """Derived series at the output samples.

        Parameters
        ----------
        res : SimResult
            The engine's result of :meth:`run`.

        Returns
        -------
        dict of str to numpy.ndarray
            ``t`` (s); ``phase`` (0 ss, 1 ds); ``x`` (N, 10) the engine state; ``com``
            (N, 4: x, y, xdot, ydot; m, m/s); ``main_mass`` (N, 2, m; ds: the CoM);
            ``swing_foot`` (N, 2, m; ds: the trailing foot); ``stance`` (N,) stance foot x
            (ds: leading foot), m; ``u`` (N, 5) stiffness inputs ``u1..u5`` (N/m, N*m/rad,
            N/m, N/m, N/m; NaN in the other phase); ``stiffness`` (N, 5) ``k_nominal + u``
            (same units, NaN in the other phase); ``h`` (N, 3) outputs (ss: h1..h3 in m;
            ds: h4 in m, h5 in m/s, NaN); ``det_a`` (N,) ``det A`` of the active phase.
        """
        t, X = res.t, res.x
        n = t.size
        phase = res.mode.astype(float)
        w0 = np.zeros(2)
        com = np.empty((n, 4))
        mm = np.empty((n, 2))
        foot = np.empty((n, 2))
        stance = np.empty(n)
        u = np.full((n, 5), np.nan)
        h = np.full((n, 3), np.nan)
        det_a = np.full(n, np.nan)
        ss_idx = np.flatnonzero(res.mode == 0)
        ds_idx = np.flatnonzero(res.mode == 1)
        if ss_idx.size:
            q = X[ss_idx, :4]
            qd = X[ss_idx, 4:8]
            com[ss_idx, :2] = np.atleast_2d(self.model.com(q, p=self.p))
            com[ss_idx, 2:] = np.atleast_2d(self.model.com_velocity(q, qd, p=self.p))
            foot[ss_idx] = np.atleast_2d(self.model.swing_foot(q, p=self.p))
            mm[ss_idx] = q[:, :2]
            stance[ss_idx] = X[ss_idx, 8]
            for i in ss_idx:
                ui, hi, di = self._aux("ss", X[i], w0)
                u[i, :3] = np.asarray(ui).reshape(-1)
                h[i, :3] = np.asarray(hi).reshape(-1)
                det_a[i] = float(np.asarray(di).reshape(-1)[0])
        if ds_idx.size:
            com[ds_idx] = X[ds_idx, :4]
            mm[ds_idx] = X[ds_idx, :2]
            foot[ds_idx, 0] = X[ds_idx, 9]
            foot[ds_idx, 1] = 0.0
            stance[ds_idx] = X[ds_idx, 8]
            for i in ds_idx:
                ui, hi, di = self._aux("ds", X[i], w0)
                u[i, 3:] = np.asarray(ui).reshape(-1)
                h[i, :2] = np.asarray(hi).reshape(-1)
                det_a[i] = float(np.asarray(di).reshape(-1)[0])
        stiff = u + self.k_nom
        if not self.controlled:
            stiff = np.where(np.isnan(u), np.nan, self.k_nom)
        return {"t": t, "phase": phase, "x": X, "com": com, "main_mass": mm,
                "swing_foot": foot, "stance": stance, "u": u, "stiffness": stiff, "h": h,
                "det_a": det_a}


# ---------------------------------------------------------------------------- metrics
def spring_power(loop: TemplateLoop, smp: dict[str, np.ndarray]) -> np.ndarray:
    """Absolute power of all springs at each sample, W (as the gait's ``cot`` metric).

    Force of each spring (actual stiffness ``k_nominal + u`` times deflection) times the rate
    of its own deflection coordinate, summed in absolute value.

    Parameters
    ----------
    loop : TemplateLoop
        The loop that produced the samples (parameters).
    smp : dict of str to numpy.ndarray
        :meth:`TemplateLoop.samples` output.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Power, W.
    """
    X, ph = smp["x"], smp["phase"]
    k = smp["stiffness"]
    P = np.zeros(X.shape[0])
    names = list(loop.model.p_names)
    th0 = loop.p[names.index("theta0")]
    r0 = loop.p[names.index("r0")]
    for i in range(X.shape[0]):
        x = X[i]
        if ph[i] == 0:
            dx, dy = x[0] - x[8], x[1]
            ls = math.hypot(dx, dy)
            ls_dot = (dx * x[4] + dy * x[5]) / ls
            P[i] = (abs(k[i, 0] * (loop.L0_ss - ls) * ls_dot)
                    + abs(k[i, 1] * (th0 - x[2]) * x[6]) + abs(k[i, 2] * (r0 - x[3]) * x[7]))
        else:
            for j, xf in ((3, x[8]), (4, x[9])):
                dx, dy = x[0] - xf, x[1]
                ln = math.hypot(dx, dy)
                rate = (dx * x[2] + dy * x[3]) / ln
                P[i] += abs(k[i, j] * (loop.L0_ds - ln) * rate)
    return P


def template_metrics(loop: TemplateLoop, run: TemplateRun,
                     pushes: tuple[Push, ...] = ()) -> dict[str, Any]:
    """Scalar metrics of a template run (SI units).

    ``outcome`` (walked/fell), ``fall_reason``, ``fall_time``, ``t_end``, ``steps``
    (touch-downs), ``distance`` (CoM x travel, m), ``avg_speed`` (m/s), ``cot`` (absolute spring
    power integrated over the run / (m g distance), the gait's ``cot`` definition),
    ``tracking_rms``, ``tracking_max`` (m: position outputs h1-h3 in single stance, h4 in
    double stance), ``speed_error_rms`` (h5, m/s), ``tracking_max_last_s`` (m, over the last
    second simulated), ``tracking_max_before_push`` (m, before the first push; None without
    pushes), ``k_<spring>_min/max`` (N/m, N*m/rad) the stiffness ranges, ``max_abs_u``
    (N/m), ``max_landing_excess`` (m, landing leg length minus ``L0_ds`` at touch-down, largest
    over the run), ``real_time_factor``.

    Parameters
    ----------
    loop : TemplateLoop
        The loop that ran.
    run : TemplateRun
        Its result.
    pushes : tuple of Push
        The pushes applied (for ``tracking_max_before_push``).

    Returns
    -------
    dict of str to Any
        Metric name to value.
    """
    smp = run.samples
    t = smp["t"]
    h = smp["h"]
    ph = smp["phase"]
    pos = np.where(ph[:, None] == 0, np.abs(h), np.nan)
    pos[ph == 1, 0] = np.abs(h[ph == 1, 0])
    pos_err = np.nanmax(pos, axis=1) if t.size else np.array([])
    t_end = float(run.sim.t_end)
    distance = float(smp["com"][-1, 0] - smp["com"][0, 0]) if t.size else 0.0
    weight = loop.model.mass * loop.model.constants["g"]
    work = float(np.trapezoid(spring_power(loop, smp), t)) if t.size > 1 else 0.0
    tds = [e for e in run.events if e["kind"] == "touchdown"]
    last = t >= max(t_end - 1.0, 0.0)
    m: dict[str, Any] = {
        "outcome": "walked" if run.walked else "fell",
        "fall_reason": run.fall,
        "fall_time": None if run.walked else t_end,
        "t_end": t_end,
        "steps": len(tds),
        "distance": distance,
        "avg_speed": distance / t_end if t_end > 0 else float("nan"),
        "cot": work / (weight * distance) if distance > 0 else float("nan"),
        "tracking_rms": float(np.sqrt(np.mean(pos_err**2))) if t.size else float("nan"),
        "tracking_max": float(np.max(pos_err)) if t.size else float("nan"),
        "tracking_max_last_s": float(np.max(pos_err[last])) if np.any(last) else float("nan"),
        "speed_error_rms": (float(np.sqrt(np.mean(h[ph == 1, 1] ** 2)))
                            if np.any(ph == 1) else float("nan")),
        "tracking_max_before_push": None,
        "mean_step_length": (float(np.mean([e["step_length"] for e in tds]))
                             if tds else float("nan")),
        "max_landing_excess": (float(max(e["landing_excess"] for e in tds))
                               if tds else None),
    }
    if pushes:
        before = t < pushes[0].t0
        if np.any(before):
            m["tracking_max_before_push"] = float(np.max(pos_err[before]))
    names = ("k_st_ss", "k_swLeg", "k_swFoot", "k_lead_ds", "k_trail_ds")
    k = smp["stiffness"]
    for j, nm in enumerate(names):
        col = k[:, j]
        ok = ~np.isnan(col)
        m[f"{nm}_min"] = float(col[ok].min()) if ok.any() else None
        m[f"{nm}_max"] = float(col[ok].max()) if ok.any() else None
    u = smp["u"]
    m["max_abs_u"] = float(np.nanmax(np.abs(u))) if np.any(~np.isnan(u)) else 0.0
    m["real_time_factor"] = t_end / run.cpu_time if run.cpu_time > 0 else None
    return m


# ---------------------------------------------------------------------------- runs
@dataclass
class TemplatePrepared:
    """A validated template request."""

    spec: dict[str, Any]
    gait: Entry
    reference: NaturalReference
    pushes: tuple[Push, ...]
    options: SimOptions
    request: TemplateRequest


def prepare_template(req: TemplateRequest, library: Library) -> TemplatePrepared:
    """Validate a template request and build its canonical spec (the cache key).

    Parameters
    ----------
    req : TemplateRequest
        What was asked for.
    library : Library
        Where the gait is looked up.

    Returns
    -------
    TemplatePrepared

    Raises
    ------
    InputError
        Bad option values, a gait that is not a SLIP-SL gait.
    NotFoundError
        Unknown gait.
    """
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.gaits import find_gait

    if req.model not in TEMPLATE_MODELS:
        raise InputError(f"--model {req.model!r} unknown for a SLIP-SL gait; allowed: "
                         f"{', '.join(TEMPLATE_MODELS)}")
    check_run_length(req.duration, req.steps)
    pushes = parse_pushes(req.pushes)
    changes = {n: getattr(req, n) for n in ("method", "rtol", "atol", "max_step")
               if getattr(req, n) is not None}
    options = replace(DEFAULT_OPTIONS, **changes)
    gait = find_gait(library, req.gait)
    if gait.subkind != "slipsl":
        raise InputError(f"gait {gait.id[:12]} is a {gait.subkind} gait; --model "
                         f"{req.model} simulates SLIP-SL gaits (slipsl-A ... slipsl-D)")
    if gait.status != "ok":
        raise InputError(f"gait {gait.id[:12]} has status {gait.status!r}; need 'ok'")
    reference = NaturalReference(result_from_entry(gait))
    controlled = req.model == "vslipsl" and req.control
    spec = {
        "gait": gait.id,
        "model": req.model,
        "controller": ({"name": "vslipsl", **req.gains.describe()} if controlled
                       else {"name": "none"}),
        "pushes": [p.describe() for p in pushes],
        "integrator": options.describe(),
        "duration": float(req.duration),
        "steps": req.steps,
        "limits": req.limits.describe(),
        "push_point": "main mass (single stance) / CoM (double stance)",
    }
    return TemplatePrepared(spec, gait, reference, pushes, options, req)


def make_template_entry(prep: TemplatePrepared, loop: TemplateLoop, run: TemplateRun,
                        wall_total: float) -> Entry:
    """A ``run`` entry (subkind ``slipsl``/``vslipsl``) with the stiffness histories.

    Parameters
    ----------
    prep : TemplatePrepared
        The validated request (spec, gait, pushes).
    loop : TemplateLoop
        The loop that ran.
    run : TemplateRun
        Its result.
    wall_total : float
        Wall time of the whole computation, s.

    Returns
    -------
    Entry
    """
    smp = run.samples
    metrics = template_metrics(loop, run, prep.pushes)
    tds = [e for e in run.events if e["kind"] == "touchdown"]
    arrays: dict[str, tuple[np.ndarray, str]] = {
        "t": (smp["t"], "s"),
        "x": (smp["x"], "m,m,rad,m,m/s,m/s,rad/s,m/s,m,m (ss) | m,m,m/s,m/s,-,-,-,-,m,m (ds)"),
        "phase": (smp["phase"], "1"),
        "com": (smp["com"], "m,m,m/s,m/s"),
        "main_mass": (smp["main_mass"], "m"),
        "swing_foot": (smp["swing_foot"], "m"),
        "stance": (smp["stance"], "m"),
        "u": (smp["u"], "N/m,N*m/rad,N/m,N/m,N/m"),
        "stiffness": (smp["stiffness"], "N/m,N*m/rad,N/m,N/m,N/m"),
        "error": (smp["h"], "m,m,m (ss) | m,m/s,- (ds)"),
        "det_a": (smp["det_a"], "1"),
        "touchdowns": (np.array([[e["t"], e["x"], e["step_length"]] for e in tds]
                                ).reshape(-1, 3), "s,m,m"),
        "p_model": (loop.p, "N/m,N/m,N*m/rad,N/m,m,m,m,rad"),
    }
    status = "ok" if run.walked else "fell"
    if run.sim.outcome == "failed":
        status = "failed"
    solver = {"outcome": run.sim.outcome, "reason": run.sim.reason, "engine": loop.engine,
              **run.sim.stats.to_dict(), "sim_wall_time_s": run.wall_time,
              "sim_cpu_time_s": run.cpu_time, "t_total_s": wall_total}
    meta = {
        "events": run.events,
        "model": prep.request.model,
        "q_names": list(loop.model.q_names),
        "stiffness_names": ["k_st_ss", "k_swLeg", "k_swFoot", "k_lead_ds", "k_trail_ds"],
        "gait_tags": prep.gait.tags,
        "units": "see docs/library-format.md, 'Run entries' (template runs)",
        "run_on": socket.gethostname(),
    }
    return Entry(kind="run", subkind=prep.request.model, spec=prep.spec, status=status,
                 metrics=metrics, solver=solver, meta=meta, arrays=arrays)


def simulate_template(req: TemplateRequest, library: Library, force: bool = False,
                      progress: Callable[[float, float], Any] | None = None
                      ) -> tuple[Entry, bool]:
    """Get a template run from the library or simulate and store it.

    Parameters
    ----------
    req : TemplateRequest
        What to simulate.
    library : Library
        Where the gait is read and the run stored.
    force : bool
        Re-run even when stored.
    progress : callable, optional
        ``progress(t, duration)`` at every touch-down [s, s].

    Returns
    -------
    tuple of (Entry, bool)
        The run entry and whether it came from the cache.
    """
    prep = prepare_template(req, library)

    def compute() -> Entry:
        t0 = time.perf_counter()
        loop = TemplateLoop(prep.reference, req.model, req.control, req.gains, prep.options,
                            req.limits)
        run = loop.run(req.duration, prep.pushes, req.steps, progress)
        return make_template_entry(prep, loop, run, time.perf_counter() - t0)

    return library.get_or_compute("run", req.model, prep.spec, compute, force=force)


__all__ = ["DEFAULT_OPTIONS", "TEMPLATE_MODELS", "TemplateLimits", "TemplateLoop",
           "TemplatePrepared", "TemplateRequest", "TemplateRun", "make_template_entry",
           "prepare_template", "simulate_template", "spring_power", "template_metrics"]
