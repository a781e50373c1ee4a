"""The Table 3.2 robot walking on the VSLIP-SL template's responses (thesis 3.2.2-3.2.3).

``bipedcli simulate slipsl-A --controller vslipsl [--no-template-response]`` closes the loop
of Fig. 3.4: robot state -> encoder -> VSLIP-SL controller -> decoder -> joint-tracking
feedback linearization -> robot.

Control cycle (every ``dt_control`` = 1 ms, and right after every touch-down and lift-off)
    *Single stance.* The encoder (eqs. 3.29-3.30) gives the VSLIP-SL state ``(qbar,
    qbar_dot)`` equivalent to the robot's, the VSLIP-SL controller its stiffness response
    ``u_ss`` (eq. 3.14). The decoder (eqs. 3.31-3.34) gives ``q*`` and ``qdot*`` from the
    natural trajectory at the template's ``x_M`` (the "*" of eq. 3.31: CoM and swing foot of
    the natural state with that ``x_M``) and ``qddot*`` from the template's accelerations at
    the *encoded* state under its inputs (eq. 3.33: ``xddot(qbar, qbar_dot, u)``).
    *Double stance.* The template state is the robot's CoM and its velocity (the text after
    eq. 3.30); the VSLIP-SL double stance controller gives ``u_ds`` (eq. 3.19); the decoder's
    CoM targets are the natural double stance trajectory at the robot's ``x_CoM``, the swing
    foot targets the robot's front foot on the ground with zero velocity and acceleration
    (remark after eq. 3.34), ``qddot*`` from the double stance template (eq. 3.2) with ``u_ds``.
    ``--no-template-response`` sets ``qddot* = 0`` (eq. 3.35); positions and velocities are
    still decoded from the natural trajectory.
Choices where the thesis is open (``RobotSettings``; thesis-as-written values in brackets)
    ``torso_acc = "consistent"`` [``"min-norm"``]
        Eq. 3.33's four kinematic rows leave one degree of freedom; the decoder takes the
        minimum-norm ``qddot*``, whose torso component is not zero (about 4 rad/s^2 along the
        slow gait's single stance) although eqs. 3.31-3.32 fix ``theta5* = 0`` and
        ``thetadot5* = 0``. The PD then fights a feedforward that contradicts its own
        references (a steady ``theta5`` error of 4e-3 rad); "consistent" moves ``qddot*``
        along the null space of the four rows to ``thetaddot5* = 0`` (the derivative of
        eq. 3.32's torso row), the four rows still hold exactly.
    ``switch_blend = 0.1`` s [0]
        At a touch-down the references jump to the natural double stance at the robot's
        ``x_CoM`` (and at a lift-off to the relabelled single stance): the robot lands a few
        mm before the template would (a near-tangential swing foot turns sub-millimetre
        height errors into mm of x), where the double stance reference is 0.01-0.02 m/s
        faster than the robot's CoM. The double-stance PD (``Kd4 = 310`` on the shank that
        carries the body) turns the resulting 0.03-0.08 rad/s error into 400-800 Nm and pulls
        the front foot. With ``switch_blend = T > 0`` the references are made continuous with
        the robot at every phase switch: the error ``(q - q*, qdot - qdot*)`` at the switch is
        added to the references and faded out by a quintic over ``T`` (zero value, slope and
        curvature at ``T``; its derivatives enter ``qdot*`` and ``qddot*``). Measured: the
        nominal gait and the thesis's push walk for ``T`` in 0.03-0.2 s, not at 0.3 s.
    ``liftoff = "first"`` [``"template"``]
        The rear foot lifts off when the CoM reaches the template's double stance leg length
        ``L0_ds`` from it (the template's rule) or, with unilateral feet, when its normal
        force reaches zero (the robot's rule, text after eq. 3.11: the double stance ends
        when the constraint force on the trailing foot changes sign), whichever comes first.
        ``"template"``: only the leg length, an unloaded rear foot is a fall; ``"force"``:
        only the normal force. Held (bilateral) feet use ``"template"``.
    ``landing_speed = 0.05`` m/s [0]
        The natural swing foot of the slow gaits meets the ground tangentially (vertical
        speed +3 mm/s at the template's touch-down; beyond it the continued reference rises
        again), so a robot whose foot is 0.1 mm high after a push never lands and walks on in
        single stance until it falls. Once the encoded template has passed its touch-down
        (``x_M`` beyond the stored single stance) the swing foot target is lowered by
        ``landing_speed`` times the time since then (``(x_M - x_M,td) / xdot_M,td``), the
        CoM and torso targets kept (a linear correction through the 4x5 Jacobian of eq. 3.31
        plus the torso row).
Tracking
    :mod:`bipedcli.control.joint_fl` (eqs. 3.21-3.22 single stance, 3.23-3.28 double stance,
    Table 3.3 gains, torques clipped to ±200 Nm). Between control instants the references are
    held to first order: ``q*(t) = q*_k + qdot*_k (t - t_k)``, ``qdot*``, ``qddot*`` constant
    (a sampled controller at 1 kHz; the thesis does not say how often its encoder and decoder
    ran, only that its solver's step was at most 1 ms); the switch blend is added
    continuously.
Integration
    Classical fourth-order Runge-Kutta with ``substeps`` steps per control period; touch-down
    and lift-off are located by bisection on the step length (1e-9 s).
Phases
    * touch-down: the swing foot reaches ``y = 0`` moving down, at least ``arm_fraction`` of
      the gait's single stance time after lift-off and ahead of the stance foot; inelastic
      impact (eq. 2.11, :meth:`FiveLinkModel.impact`), no relabelling: the rear leg keeps the
      ankle actuator;
    * lift-off: ``liftoff`` above; the front leg becomes the stance leg (relabelling,
      eq. 3.8). A touch-down with the rear leg already beyond ``L0_ds`` lifts off at once.
Falls
    hip below ``hip_min``, ``|theta5| > torso_max``, with ``unilateral=True`` (default) a
    foot's normal force below zero (stance foot in single stance, front foot in double
    stance; the rear foot's unloading in double stance is a lift-off unless
    ``liftoff="template"``), checked after every integration step and right after every
    event, not only at the control instants (a post-impact pull lasts less than 1 ms);
    swing foot more than 2 cm below the ground, a phase lasting longer than
    ``max_phase_factor`` times the gait's step time, or the decoder failing (template out
    of the robot's reach). ``unilateral=False`` (``--bilateral-feet``, a diagnostic) holds
    the feet and reports the forces (``min_stance_normal_force``, ``min_front_normal_force``,
    ``foot_pulled``).
Frames
    The robot state is relative to its stance foot (rear foot in double stance); world
    positions add the stance foot's ``x``. CoP (ZMP) of the ankle-actuated foot relative to its
    ankle: ``-u_ankle / R_y`` (in double stance the rear foot's, unbounded as it unloads).

Run entries: ``kind = "run"``, ``subkind = "vslipsl-robot"`` (docs/library-format.md).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.control import joint_fl
from bipedcli.control.encdec import EncoderDecoder
from bipedcli.control.vslipsl import NaturalReference, VSLIPSLController
from bipedcli.errors import InputError, JobFailedError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.simulate.pushes import Push, total_force
from bipedcli.simulate.sampled import (
    PROGRESS_TICKS,
    Prepared,
    Progress,
    SampledLoop,
    check_request,
    encdec_timing_metrics,
    quintic_fade,
    run_entry,
)
from bipedcli.simulate.sampled_fns import blend_input, fill_inputs, fused_key
from bipedcli.simulate.walker_loop import requested_engine
from bipedcli.store import Entry

SS, DS = 0, 1
#: Subkind of the run entries.
SUBKIND = "vslipsl-robot"
#: Part of the run spec: bumped when the loop's results change for an unchanged spec.
LOOP_REVISION = 2
#: ``RobotSettings.torso_acc`` values (first: default).
TORSO_ACC = ("consistent", "min-norm")
#: ``RobotSettings.liftoff`` values (first: default).
LIFTOFF_RULES = ("first", "template", "force")


@dataclass(frozen=True)
class RobotSettings:
    """Settings of a ``--controller vslipsl`` run (SI units, radians).

    Attributes
    ----------
    template_response : bool
        False: ``qddot* = 0`` (eq. 3.35).
    kp, kd : tuple of float
        Joint gains theta1..theta5 (Table 3.3), 1/s^2 and 1/s.
    weights : tuple of float
        Diagonal of W in eq. 3.28 (identity in the thesis).
    torque_limit : float
        Saturation of every joint, Nm.
    dt_control : float
        Control period, s.
    substeps : int
        Runge-Kutta steps per control period.
    hip_min, torso_max : float
        Fall thresholds, m and rad.
    arm_fraction : float
        Touch-down counts after this fraction of the gait's single stance time.
    min_progress : float
        Swing foot ahead of the stance foot before a touch-down counts, m.
    max_phase_factor : float
        A phase longer than this times the gait's step time is a fall.
    unilateral : bool
        True (default, physical): a foot whose normal force falls below zero ends the run (a
        fall: the foot would lift), except the rear foot in double stance under
        ``liftoff="first"``/``"force"`` (it lifts off). False (``--bilateral-feet``, a
        diagnostic): the feet are held by bilateral constraints, as the thesis's reduced
        double-stance model implies without checking; the negative forces are still
        recorded (``min_front_normal_force``, ``min_stance_normal_force``, ``foot_pulled``).
    switch_blend : float
        Duration of the reference blend after a phase switch, s; 0: references jump as the
        thesis writes them (module docstring).
    torso_acc : {"consistent", "min-norm"}
        ``qddot*`` with ``thetaddot5* = 0`` or the decoder's minimum-norm (eq. 3.33 as the
        encoder-decoder solves it).
    liftoff : {"first", "template", "force"}
        Lift-off rule (module docstring).
    landing_speed : float
        Once the encoded template has passed its natural touch-down with the robot's swing
        foot still in the air, the swing foot target descends at this speed, m/s; 0: the
        natural trajectory's continuation only (module docstring).
    """

    template_response: bool = True
    kp: tuple[float, ...] = joint_fl.TABLE_3_3_KP
    kd: tuple[float, ...] = joint_fl.TABLE_3_3_KD
    weights: tuple[float, ...] = (1.0,) * 5
    torque_limit: float = 200.0
    dt_control: float = 1e-3
    substeps: int = 2
    hip_min: float = 0.5
    torso_max: float = 1.0
    arm_fraction: float = 0.3
    min_progress: float = 0.02
    max_phase_factor: float = 3.0
    unilateral: bool = True
    switch_blend: float = 0.1
    torso_acc: str = "consistent"
    liftoff: str = "first"
    landing_speed: float = 0.05

    def __post_init__(self) -> None:
        if self.torso_acc not in TORSO_ACC:
            raise InputError(f"torso_acc {self.torso_acc!r} unknown; allowed: "
                             f"{', '.join(TORSO_ACC)}")
        if self.liftoff not in LIFTOFF_RULES:
            raise InputError(f"liftoff {self.liftoff!r} unknown; allowed: "
                             f"{', '.join(LIFTOFF_RULES)}")
        if not (math.isfinite(self.landing_speed) and self.landing_speed >= 0):
            raise InputError(f"landing_speed {self.landing_speed!r} must be a number >= 0 "
                             "(m/s)")
        if not (math.isfinite(self.switch_blend) and self.switch_blend >= 0):
            raise InputError(f"switch_blend {self.switch_blend!r} must be a number >= 0 (s)")

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            if isinstance(v, tuple):
                out[k] = [float(a) for a in v]
            elif isinstance(v, (bool, str)):
                out[k] = v
            elif isinstance(v, int):
                out[k] = int(v)
            else:
                out[k] = float(v)
        return out


def natural_state(path: Any, x: float) -> NDArray[np.float64]:
    """State of a natural trajectory phase at its first component ``x``.

    Parameters
    ----------
    path : _PolyPath
        ``NaturalReference.ss_path`` (state ``[q; qdot]`` (8,), located by ``x_M``) or
        ``.ds_path`` (``[x, y, xdot, ydot]_CoM``, located by ``x_CoM``).
    x : float
        Position, m, in the phase's frame (stance / trailing foot at 0).

    Returns
    -------
    numpy.ndarray
        The state; outside the stored range the end state advanced at its own velocity by
        the time it needs to reach ``x`` (positions only).
    """
    edge = min(max(x, path.lo), path.hi)
    k, s = path.locate(edge)
    v = np.array(path.value(k, s), dtype=float)
    if x != edge:
        n = v.size // 2
        dt = (x - edge) / v[n]
        v[:n] += v[n:] * dt
    return v


@dataclass
class RobotRun:
    """Result of a closed-loop run.

    Attributes
    ----------
    walked : bool
        Reached the duration without a fall.
    fall : str or None
        Fall reason.
    t_end : float
        Last simulated time, s.
    samples : dict of str to numpy.ndarray
        Per control instant (see :meth:`RobotLoop.run`).
    events : list of dict
        Touch-downs, lift-offs, pushes, fall.
    x0 : numpy.ndarray
        Initial state.
    timing : dict
        Encoder/decoder calls, mean and max time per call, s.
    wall_time, cpu_time : float
        s.
    min_normal_forces : tuple of float
        Smallest normal force on the stance (rear) foot and on the front foot (double stance)
        after any integration step or event, N (``inf`` when none).
    """

    walked: bool
    fall: str | None
    t_end: float
    samples: dict[str, NDArray[np.float64]]
    events: list[dict[str, Any]]
    x0: NDArray[np.float64]
    timing: dict[str, dict[str, float]]
    wall_time: float
    cpu_time: float
    min_normal_forces: tuple[float, float] = (math.inf, math.inf)


_FNS: dict[tuple, list[Any]] = {}


def _compiled(model: FiveLinkModel) -> list[Any]:
    from bipedcli.codegen import compile_functions

    key = (repr(model.variant), tuple(sorted(model.params.items())))
    if key not in _FNS:
        f = joint_fl.build_joint_fl(model)
        x = ca.SX.sym("x", 10)
        P = ca.SX.sym("P", joint_fl.N_P)
        rhs_ss = ca.Function("jointfl_ss_rhs", [x, P], [f["ss"](x, P)[0]])
        rhs_ds = ca.Function("jointfl_ds_rhs", [x, P], [f["ds"](x, P)[0]])
        pts = ca.Function("jointfl_kin", [x], [model.fn.com(x[:5], model.p_default),
                                               model.fn.swing_foot(x[:5], model.p_default)])
        qs = x[:5]
        jac = ca.Function("jointfl_jac", [qs], [ca.jacobian(ca.vertcat(
            model.fn.com(qs, model.p_default), model.fn.swing_foot(qs, model.p_default)), qs)])
        _FNS[key] = compile_functions([rhs_ss, rhs_ds, f["ss"], f["ds"], pts, jac])
    return _FNS[key]


_FUSED: dict[tuple, Any] = {}
_NAN5 = np.full(5, np.nan)
#: One control instant's recorded values in order (name, length): the aux outputs ``u,
#: u_raw, R_st, lam, zmp, guard``, the references ``q*, qdot*, qddot*`` and the CoM and
#: swing foot relative to the stance foot (the fused period's outputs 7-15).
REC_FIELDS = (("u", 5), ("u_raw", 5), ("R_st", 2), ("lam", 2), ("zmp", 1), ("guard", 3),
              ("refs", 15), ("com", 2), ("swing_foot", 2))
_OFF = {name: sum(n for _, n in REC_FIELDS[:i]) for i, (name, _) in enumerate(REC_FIELDS)}
_GUARD, _R1, _LAM1 = _OFF["guard"], _OFF["R_st"] + 1, _OFF["lam"] + 1


def _samples(rows: list[NDArray[np.float64]], t: list[float], x: list[NDArray[np.float64]],
             mode: list[int], stance: list[float], u_template: list[NDArray[np.float64]]
             ) -> dict[str, NDArray[np.float64]]:
    """``RobotRun.samples`` from the recorded rows (:data:`REC_FIELDS`) and columns."""
    n_rec = sum(n for _, n in REC_FIELDS)
    R = np.array(rows, dtype=float).reshape(-1, n_rec)
    col = {name: R[:, _OFF[name]:_OFF[name] + n] for name, n in REC_FIELDS}
    st = np.asarray(stance, dtype=float)
    off = np.stack([st, np.zeros_like(st)], axis=1)
    return {"t": np.asarray(t, dtype=float), "x": np.array(x, dtype=float).reshape(-1, 10),
            "mode": np.asarray(mode, dtype=float), "u": col["u"], "u_raw": col["u_raw"],
            "zmp": col["zmp"][:, 0], "R_st": col["R_st"], "lam": col["lam"],
            "com": col["com"] + off, "swing_foot": col["swing_foot"] + off, "stance": st,
            "q_ref": col["refs"][:, :5], "qd_ref": col["refs"][:, 5:10],
            "qdd_ref": col["refs"][:, 10:],
            "u_template": np.array(u_template, dtype=float).reshape(-1, 5)}


class RobotLoop(SampledLoop):
    """The Table 3.2 robot on the VSLIP-SL template (module docstring).

    Parameters
    ----------
    reference : NaturalReference
        The SLIP-SL gait's natural trajectory.
    settings : RobotSettings, optional
        Gains, limits, control period.
    model : FiveLinkModel, optional
        Default ``five_link(preset="table_3_2", actuation="full")``.
    """

    def __init__(self, reference: NaturalReference, settings: RobotSettings | None = None,
                 model: FiveLinkModel | None = None) -> None:
        from bipedcli.models import five_link, vslipsl

        self.ref = reference
        self.s = settings or RobotSettings()
        self.model = model or five_link(preset="table_3_2", actuation="full")
        joint_fl.check_model(self.model)
        self.template = vslipsl()
        self.ctrl = VSLIPSLController(self.template, reference)
        self.ed = EncoderDecoder(self.model, self.template, p_template=reference.p)
        (self._rhs_ss, self._rhs_ds, self._aux_ss, self._aux_ds,
         self._kin, self._jac) = _compiled(self.model)
        names = list(self.template.p_names)
        self.L0_ds = float(reference.p[names.index("L0_ds")])
        self.P = joint_fl.pack_p(self.s.kp, self.s.kd, self.s.torque_limit, self.s.weights)
        #: lift-off rule in effect: held (bilateral) feet never unload, so they use the
        #: template's rule only
        self.liftoff_rule = self.s.liftoff if self.s.unilateral else "template"
        #: main mass speed at the natural touch-down (m/s), for ``landing_speed``
        self._vx_td = float(natural_state(reference.ss_path, reference.ss_path.hi)[4])
        self._ref_k = np.zeros(15)  # q*, qdot*, qddot* at the last control instant
        self._t_k = 0.0
        self._blend: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        self.u_template = np.full(5, np.nan)
        #: run each control period as one generated-code call where it can
        #: (:mod:`bipedcli.simulate.vslipsl_fns`); False (or ``BIPEDCLI_ENGINE=python``): the
        #: previous Python engine, for comparisons
        self.compiled_loop = (requested_engine() != "python"
                              and reference.derivatives == "dynamics")
        #: control periods run fused / by the Python code
        self.tick_counts = {"compiled": 0, "python": 0}

    # ------------------------------------------------------------------ fused periods
    def _fused_functions(self) -> list[Any] | None:
        """The compiled fused periods of both modes (built once per loop configuration),
        bound to this loop's input and output buffers (zero-argument calls); None without
        generated code (``BIPEDCLI_NO_CODEGEN``, no compiler)."""
        from bipedcli.simulate.vslipsl_fns import gait_values, tick_functions

        key = fused_key(self)
        if key not in _FUSED:
            _FUSED[key] = tick_functions(self)
        fns_list, self._fin_at, self._fout_at, lm = _FUSED[key]
        if any(fn.backend != "c" for fn in fns_list):
            return None  # no C compiler: CasADi's interpreter is no faster than Python
        self.ed.lm_compiled = lm
        fns = dict(enumerate(fns_list))
        self._fin = np.zeros(self._fin_at[-1].stop)
        self._fin[self._fin_at[4]] = self.P  # constant parts; the rest is set per period
        self._fin[self._fin_at[8]] = gait_values(self)
        self._fout = np.zeros(self._fout_at[-1].stop)
        # private copies bound to this loop's buffers: one ctypes call per period
        runs = {k: copy.copy(fn).bound([self._fout], self._fin) for k, fn in fns.items()}
        self._fout_rec = slice(self._fout_at[7].start, self._fout_at[15].stop)
        self._blend_in: tuple[Any, NDArray[np.float64]] = (None, blend_input(None, 0.0))
        return [runs[SS], runs[DS]]

    def _fused_control(self, fn: Any, mode: int, x: NDArray[np.float64], t: float,
                       t_end: float, pushes: tuple[Push, ...]) -> Any:
        """Run one fused period from the control instant ``t`` [s]; apply its control
        instant as :meth:`references` would and return its outputs (one array,
        :mod:`bipedcli.simulate.vslipsl_fns`'s layout), or None (the Python code runs the
        period: no warm start, a push edge within a step, or a solver left the Python
        path)."""
        ed = self.ed
        if ed._q_prev is None or (mode == SS and ed._qbar_prev is None):
            self.tick_counts["python"] += 1
            return None
        t0 = time.perf_counter()
        if not fill_inputs(self, mode == SS, x, t, t_end, pushes):  # a push edge within a step
            self.tick_counts["python"] += 1
            return None
        fn()
        flat = self._fout.copy()
        o = self._fout_at
        if not flat[o[4].start] > 0.5:
            self.tick_counts["python"] += 1
            return None
        self.tick_counts["compiled"] += 1
        self._ref_k = flat[o[0]]
        self._t_k = t
        ut = _NAN5.copy()
        its = flat[o[6]]
        if mode == SS:
            ut[:3] = flat[o[3]]
            ed._qbar_prev = flat[o[1]]
            ed.last_iterations["encode"] = int(its[0])
        else:
            ut[3:] = flat[o[3].start:o[3].start + 2]
        self.u_template = ut
        ed._q_prev = flat[o[2]]
        ed.last_iterations["decode"] = int(its[1])
        r = float(flat[o[5].start])
        if r > ed.decoder_residual_max:
            ed.decoder_residual_max = r
        dt = time.perf_counter() - t0  # the whole fused period, reported for both
        if mode == SS:
            ed.enc_timer.samples.append(dt)
        ed.dec_timer.samples.append(dt)
        return flat

    # ------------------------------------------------------------------ control
    def references(self, mode: int, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Encoder -> VSLIP-SL controller -> decoder: ``[q*, qdot*, qddot*]`` (15,).

        Parameters
        ----------
        mode : int
            0 single, 1 double stance.
        x : numpy.ndarray, shape (10,)
            Robot state relative to its stance (rear) foot.

        Raises
        ------
        JobFailedError
            The encoder or decoder did not converge.
        """
        ed = self.ed
        q, qd = x[:5], x[5:]
        self.u_template = np.full(5, np.nan)
        if mode == SS:
            qbar, qbd = ed.encode(q, qd)  # eqs. 3.29-3.30
            u, _, _ = self.ctrl.u_ss(np.concatenate([qbar, qbd]), 0.0)  # eq. 3.14
            self.u_template[:3] = u
            nat = natural_state(self.ref.ss_path, float(qbar[0]))
            q_s, qd_s, qdd_s = ed.decode_split(nat[:4], nat[4:], qbar, qbd, u)  # 3.31-3.34
            late = float(qbar[0]) - self.ref.ss_path.hi  # m past the template's touch-down
            if late > 0 and self.s.landing_speed > 0:
                # the template would be in double stance: lower the swing foot target (CoM
                # and torso targets kept) by landing_speed times the time since then
                tau = late / self._vx_td
                A = np.vstack([np.asarray(self._jac.fast(q_s)).reshape(4, 5), np.eye(5)[4]])
                v = self.s.landing_speed
                q_s = q_s + np.linalg.solve(A, [0.0, 0.0, 0.0, -v * tau, 0.0])
                qd_s = qd_s + np.linalg.solve(A, [0.0, 0.0, 0.0, -v, 0.0])
        else:
            com, foot = (np.asarray(a, dtype=float).reshape(-1).copy()
                         for a in self._kin.fast(x))
            vcom = np.asarray(self.model.com_velocity(q, qd)).reshape(-1)
            z = np.concatenate([com, vcom])  # the double stance template's state
            feet = np.array([foot[0], 0.0])
            u, _, _ = self.ctrl.u_ds(z, feet)  # eq. 3.19
            self.u_template[3:] = u
            nat = natural_state(self.ref.ds_path, float(com[0]))
            q_s, qd_s, qdd_s = ed.decode_ds_split(nat[:2], nat[2:], com, vcom, feet, foot, u)
        if self.s.torso_acc == "consistent":
            J = np.asarray(self._jac.fast(q_s)).reshape(4, 5)
            n = np.append(np.linalg.solve(J[:, :4], -J[:, 4]), 1.0)  # J n = 0, n[4] = 1
            qdd_s = qdd_s - qdd_s[4] * n
        if not self.s.template_response:
            qdd_s = np.zeros(5)  # eq. 3.35
        return np.concatenate([q_s, qd_s, qdd_s])

    def _set_P(self, t: float, push: NDArray[np.float64]) -> NDArray[np.float64]:
        r = self._ref_k
        P = self.P
        P[0:5] = r[0:5] + r[5:10] * (t - self._t_k)
        P[5:15] = r[5:15]
        if self._blend is not None:
            t_s, e_q, e_v = self._blend
            fade = quintic_fade(t - t_s, self.s.switch_blend)
            if fade is not None:
                h, h1, h2, g, g1, g2 = fade
                P[0:5] += e_q * h + e_v * g
                P[5:10] += e_q * h1 + e_v * g1
                P[10:15] += e_q * h2 + e_v * g2
        P[joint_fl.P_LAYOUT["push"]] = push
        return P

    # ------------------------------------------------------------------ integration
    def _rhs_of(self, mode: int) -> Any:
        return self._rhs_ss if mode == SS else self._rhs_ds

    def _event_fn(self, mode: int, t: float, x: NDArray[np.float64],
                  pushes: tuple[Push, ...] = ()) -> float:
        com, foot = (np.asarray(a, dtype=float).reshape(-1) for a in self._kin.fast(x))
        if mode == SS:
            return float(foot[1])  # touch-down when it falls through 0
        g_leg = self.L0_ds - math.hypot(com[0], com[1])  # the template's rule (m)
        if self.liftoff_rule == "template":
            return g_leg
        w = total_force(pushes, t) if pushes else np.zeros(2)
        R_y = float(np.asarray(self._aux_ds.fast(x, self._set_P(t, w))[3]).reshape(-1)[1])
        g_force = R_y / (self.model.mass * self.model.params["g"])  # rear foot unloads
        return g_force if self.liftoff_rule == "force" else min(g_leg, g_force)

    # ------------------------------------------------------------------ run
    def initial_state(self) -> NDArray[np.float64]:
        """Robot state decoded from the natural trajectory's start (lift-off) state."""
        z0 = np.asarray(self.ref.x0_ss, dtype=float)
        q, qd, _ = self.ed.decode(z0[:4], z0[4:], np.zeros(3))
        self.ed.reset()
        return np.concatenate([q, qd])

    def run(self, duration: float, pushes: tuple[Push, ...] = (),
            progress: Progress | None = None) -> RobotRun:
        """Simulate ``duration`` seconds from :meth:`initial_state`.

        ``progress(t, duration)`` [s, s], if given, is called every 0.1 s of simulated time.

        Returns
        -------
        RobotRun
            ``samples``: ``t`` (s), ``x`` (N, 10; rad, rad/s, relative to the stance foot),
            ``mode`` (0/1), ``u`` and ``u_raw`` (N, 5; Nm), ``zmp`` (m from the ankle),
            ``R_st``/``lam`` (N, 2; N), ``com``/``swing_foot`` (N, 2; world m), ``stance``
            (world x of the stance foot, m), ``q_ref``/``qd_ref``/``qdd_ref`` (N, 5),
            ``u_template`` (N, 5: ``u1..u3`` single stance, ``u4, u5`` double stance; NaN in
            the other phase; N/m, N*m/rad).
        """
        s = self.s
        T_ss, T = self.ref.T_ss, self.ref.T_ss + self.ref.T_ds
        dt, nsub = s.dt_control, int(s.substeps)
        h = dt / nsub
        x = self.initial_state()
        x0 = x.copy()
        self._blend = None
        mode, x_st, t_phase = SS, 0.0, 0.0
        events: list[dict[str, Any]] = [
            {"name": "push_start", "t": p.t0, "fx": p.fx, "fy": p.fy} for p in pushes]
        rows: list[NDArray[np.float64]] = []  # per control instant, REC_FIELDS
        rec_t: list[float] = []
        rec_x: list[NDArray[np.float64]] = []
        rec_mode: list[int] = []
        rec_stance: list[float] = []
        rec_ut: list[NDArray[np.float64]] = []
        fall: str | None = None
        wall0, cpu0 = time.perf_counter(), time.process_time()
        n_ticks = math.floor(duration / dt + 1e-9)
        t = 0.0

        def control(tc: float, switch: bool = False) -> str | None:
            try:
                self._ref_k = self.references(mode, x)
            except JobFailedError as exc:
                return f"decoder/encoder failed: {exc}"
            self._t_k = tc
            if switch and s.switch_blend > 0:
                self._blend = (tc, x[:5] - self._ref_k[:5], x[5:] - self._ref_k[5:10])
            return None

        def record(tc: float, fused: Any = None) -> str | None:
            if fused is None:
                w = total_force(pushes, tc) if pushes else np.zeros(2)
                aux = self._aux_ss if mode == SS else self._aux_ds
                Pc = self._set_P(tc, w)
                vals = [np.asarray(v, dtype=float).reshape(-1) for v in aux.fast(x, Pc)[1:]]
                row = np.concatenate([*vals, Pc[0:15], *(np.asarray(a, dtype=float).reshape(-1)
                                                          for a in self._kin.fast(x))])
            else:  # the fused period's values at tc (vslipsl_fns), in the same layout
                row = fused[self._fout_rec]
            rows.append(row)
            rec_t.append(tc)
            rec_x.append(x)  # never changed in place
            rec_mode.append(mode)
            rec_stance.append(x_st)
            rec_ut.append(self.u_template.copy())
            if row[_GUARD + 1] < s.hip_min:
                return f"hip below {s.hip_min:g} m"
            if abs(row[_GUARD + 2]) > s.torso_max:
                return f"|theta5| above {s.torso_max:g} rad"
            if (s.unilateral and row[_R1] < 0
                    and not (mode == DS and self.liftoff_rule != "template")):
                return "stance-foot normal force below zero (the foot would lift)"
            if s.unilateral and mode == DS and row[_LAM1] < 0:
                return "front-foot normal force below zero in double stance"
            if mode == SS and row[_GUARD] < -0.02:
                return "swing foot 2 cm below the ground"
            if tc - t_phase > s.max_phase_factor * T:
                return "phase too long (no touch-down / lift-off)"
            return None

        def feet_hold(tc: float) -> str | None:
            """Normal forces between control instants (every step and right after events)."""
            w = total_force(pushes, tc) if pushes else np.zeros(2)
            aux = self._aux_ss if mode == SS else self._aux_ds
            vals = aux.fast(x, self._set_P(tc, w))
            return forces_hold(tc, float(np.asarray(vals[3]).reshape(-1)[1]),
                               float(np.asarray(vals[4]).reshape(-1)[1]))

        def forces_hold(tc: float, R1: float, lam1: float) -> str | None:
            """:func:`feet_hold` on the stance foot's and front foot's normal forces [N]."""
            rear_lifts = mode == DS and self.liftoff_rule != "template"  # a lift-off, not a fall
            self.min_forces[0] = min(self.min_forces[0], R1)
            if mode == DS:
                self.min_forces[1] = min(self.min_forces[1], lam1)
            if s.unilateral and R1 < 0 and not rear_lifts:
                return f"stance-foot normal force below zero at {tc:.4f} s (the foot would lift)"
            if s.unilateral and mode == DS and lam1 < 0:
                return f"front-foot normal force below zero in double stance at {tc:.4f} s"
            return None

        def lift_off(tc: float, xe: NDArray[np.float64]) -> str | None:
            """Double -> single stance at ``tc``: relabel (eq. 3.8), new references."""
            nonlocal x, x_st, mode, t_phase
            com_lo = np.asarray(self._kin.fast(xe)[0]).ravel()
            cause = ("rear leg at L0_ds" if math.hypot(*com_lo) >= self.L0_ds - 1e-6
                     else "rear foot unloaded")
            x, x_st = self._liftoff(xe, x_st)
            mode, t_phase = SS, tc
            events.append({"name": "liftoff", "t": tc, "x_st": x_st, "cause": cause})
            return control(tc, switch=True) or feet_hold(tc)

        def unloaded(tc: float) -> bool:
            """The rear foot carries no load under the current references (lifts now)."""
            return (mode == DS and self.liftoff_rule != "template"
                    and self._event_fn(DS, tc, x, pushes) <= 0)

        def replay(fused: Any) -> str | None:
            """Take the fused period's steps up to the first event (left to the code below)."""
            nonlocal x, t
            o = self._fout_at
            xs = fused[o[16]].reshape(nsub, 10)
            ts, g, R1, lam1 = fused[o[17]], fused[o[18]], fused[o[19]], fused[o[20]]
            for i in range(nsub):
                if ((mode == DS or (t - t_phase) >= s.arm_fraction * T_ss)
                        and g[i] > 0 >= g[i + 1]):
                    return None  # an event in this step: integrated and located below
                x, t = xs[i], float(ts[i])
                fall = forces_hold(t, float(R1[i + 1]), float(lam1[i + 1]))
                if fall is not None:
                    return fall
            return None

        self.min_forces = [math.inf, math.inf]
        fused_fns = self._fused_functions() if self.compiled_loop else None
        for k in range(n_ticks):
            t = k * dt
            if progress is not None and k % PROGRESS_TICKS == 0:
                progress(t, duration)
            t_end_tick = (k + 1) * dt
            fused = (self._fused_control(fused_fns[mode], mode, x, t, t_end_tick, pushes)
                     if fused_fns is not None else None)
            fall = control(t) if fused is None else None
            if fall is None and (unloaded(t) if fused is None else
                                 mode == DS and self.liftoff_rule != "template"
                                 and fused[self._fout_at[18].start] <= 0):
                fall = lift_off(t, x)  # the new references unload the rear foot
                fused = None
            if fall is None:
                fall = record(t, fused)
            if fall is not None:
                break
            if fused is not None:
                # a foot-force fall in a step ends the run there, as feet_hold's does in
                # the loop below
                fall = replay(fused)
            while t < t_end_tick - 1e-12 and fall is None:
                step = min(h, t_end_tick - t)
                x_new = self._rk4(mode, t, x, step, pushes)
                g_old = self._event_fn(mode, t, x, pushes)
                g_new = self._event_fn(mode, t + step, x_new, pushes)
                armed = mode == DS or (t - t_phase) >= s.arm_fraction * T_ss
                if not (armed and g_old > 0 >= g_new):
                    x, t = x_new, t + step
                    fall = feet_hold(t)
                    continue
                he, xe = self._locate(mode, t, x, step, pushes)
                t += he
                if mode == DS:
                    fall = lift_off(t, xe)
                    continue
                foot = np.asarray(self._kin.fast(xe)[1]).reshape(-1)
                if foot[0] < s.min_progress:
                    fall = "swing foot hit the ground behind the stance foot"
                    x = xe
                    break
                q, qdm = xe[:5], xe[5:]
                qdp = np.asarray(self.model.impact(q, qdm)).reshape(-1)  # eq. 2.11
                x = np.concatenate([q, qdp])
                mode, t_phase = DS, t
                events.append({"name": "touchdown", "t": t, "x": x_st + float(foot[0]),
                               "step_length": float(foot[0])})
                com_td = np.asarray(self._kin.fast(x)[0]).ravel()
                if self.liftoff_rule != "force" and self.L0_ds <= math.hypot(*com_td):
                    # the rear leg is already at L0_ds: lift off at once
                    x, x_st = self._liftoff(x, x_st)
                    mode = SS
                    events.append({"name": "liftoff", "t": t, "x_st": x_st,
                                   "double_stance": False, "cause": "rear leg at L0_ds"})
                fall = control(t, switch=True)  # new phase: new references at once
                if fall is None and unloaded(t):
                    fall = lift_off(t, x)
                if fall is None:
                    fall = feet_hold(t)
            if fall is not None:
                break  # a fall between control instants ends the run there
        t_end = min(t, duration) if fall is None else t
        walked = fall is None
        if fall is not None:
            events.append({"name": "fall", "t": t, "reason": fall})
        smp = _samples(rows, rec_t, rec_x, rec_mode, rec_stance, rec_ut)
        return RobotRun(walked, fall, float(t_end if fall is None else t), smp, events, x0,
                        self.ed.timing(), time.perf_counter() - wall0,
                        time.process_time() - cpu0,
                        (float(self.min_forces[0]), float(self.min_forces[1])))

    def _liftoff(self, x: NDArray[np.float64], x_st: float
                 ) -> tuple[NDArray[np.float64], float]:
        foot = np.asarray(self._kin.fast(x)[1]).reshape(-1)
        q2, qd2 = (np.asarray(v, dtype=float).reshape(-1)
                   for v in self.model.relabel(x[:5], x[5:]))  # eq. 3.8
        self.ed.restart(q2)  # the legs swapped labels: restart from the robot's own posture
        return np.concatenate([q2, qd2]), x_st + float(foot[0])


# ---------------------------------------------------------------------- metrics
def robot_metrics(loop: RobotLoop, run: RobotRun) -> dict[str, Any]:
    """Scalar metrics of a run (SI units; docs/vslipsl.md, 'The 5-link robot').

    ``cot``: positive joint work / (m g distance) (as the task-fl runs); ``sr``: absolute
    joint work / (m g distance); ``zmp_min``/``zmp_max``: CoP of the ankle-actuated foot
    relative to its ankle over the whole run (m; in double stance the rear foot's);
    ``min_stance_normal_force``/``min_front_normal_force``: smallest normal forces at the
    control instants and after every integration step (N); ``encode_*``/``decode_*``: time
    per call (s).
    """
    smp = run.samples
    model = loop.model
    t = smp["t"]
    n = t.size
    qs = ca.SX.sym("q", 5)
    Jphi = np.asarray(ca.Function("J", [qs], [ca.jacobian(model.fn.joint_angles(
        qs, model.p_default), qs)])(np.zeros(5)))
    weight = model.mass * model.params["g"]
    if n > 1:
        rates = smp["x"][:, 5:] @ Jphi.T
        power = smp["u"] * rates
        pos_work = float(np.trapezoid(np.clip(power, 0, None).sum(axis=1), t))
        abs_work = float(np.trapezoid(np.abs(power).sum(axis=1), t))
        dist = float(smp["com"][-1, 0] - smp["com"][0, 0])
    else:
        pos_work = abs_work = dist = 0.0
    tds = [e for e in run.events if e["name"] == "touchdown"]
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    ut = smp["u_template"] if n else np.zeros((0, 5))
    # normal forces at the control instants and after every integration step / event
    min_st = min(float(smp["R_st"][:, 1].min()) if n else math.inf, run.min_normal_forces[0])
    ds = smp["mode"] == DS if n else np.zeros(0, dtype=bool)
    min_fr_all = min(float(smp["lam"][ds, 1].min()) if np.any(ds) else math.inf,
                     run.min_normal_forces[1])
    min_fr = min_fr_all if math.isfinite(min_fr_all) else None
    m: dict[str, Any] = {
        "outcome": "walked" if run.walked else "fell",
        "fall_reason": run.fall,
        "fall_time": None if run.walked else run.t_end,
        "t_end": run.t_end,
        "steps": len(tds),
        "distance": dist,
        "avg_speed": dist / span if span > 0 else float("nan"),
        "cot": pos_work / (weight * dist) if dist > 0 else float("nan"),
        "sr": abs_work / (weight * dist) if dist > 0 else float("nan"),
        "max_abs_u": float(np.max(np.abs(smp["u"]))) if n else 0.0,
        "max_abs_u_raw": float(np.max(np.abs(smp["u_raw"]))) if n else 0.0,
        "saturated_fraction": (float(np.mean(np.any(np.abs(smp["u_raw"])
                                                    > loop.s.torque_limit, axis=1)))
                               if n else 0.0),
        "zmp_min": float(smp["zmp"].min()) if n else float("nan"),
        "zmp_max": float(smp["zmp"].max()) if n else float("nan"),
        "zmp_ss_min": (float(smp["zmp"][smp["mode"] == SS].min())
                       if np.any(smp["mode"] == SS) else None),
        "zmp_ss_max": (float(smp["zmp"][smp["mode"] == SS].max())
                       if np.any(smp["mode"] == SS) else None),
        "min_stance_normal_force": min_st,
        "foot_pulled": bool(min_st < 0 or (min_fr is not None and min_fr < 0)),
        "min_front_normal_force": min_fr,
        "mean_step_length": (float(np.mean([e["step_length"] for e in tds])) if tds
                             else float("nan")),
        "double_stance_fraction": float(np.mean(smp["mode"] == DS)) if n else 0.0,
        "tracking_rms": (float(np.sqrt(np.mean((smp["q_ref"] - smp["x"][:, :5]) ** 2)))
                         if n else float("nan")),
        "max_abs_u_template_ss": (float(np.nanmax(np.abs(ut[:, :3])))
                                  if np.any(np.isfinite(ut[:, :3])) else None),
        "max_abs_u_template_ds": (float(np.nanmax(np.abs(ut[:, 3:])))
                                  if np.any(np.isfinite(ut[:, 3:])) else None),
        **encdec_timing_metrics(run.timing),
        "reference_cot": None,
        "reference_avg_speed": None,
        "real_time_factor": run.t_end / run.cpu_time if run.cpu_time > 0 else None,
    }
    return m


# ---------------------------------------------------------------------- run entries
def prepare_vslipsl_robot(req: Any, library: Any) -> Prepared:
    """Validate a :class:`~bipedcli.simulate.runs.RunRequest` for ``--controller vslipsl``.

    Raises
    ------
    InputError
        Options that do not apply, bad values, not a SLIP-SL gait.
    NotFoundError
        Unknown gait.
    """
    from bipedcli.control.task_fl import parse_weights

    gait, pushes = check_request(req, library, "vslipsl")
    weights = parse_weights(getattr(req, "weights", None))
    # the open choices (RobotSettings), read when the request carries them (None: default)
    extra: dict[str, Any] = {}
    for name, conv in (("switch_blend", float), ("torso_acc", str), ("liftoff", str),
                       ("landing_speed", float)):
        value = getattr(req, name, None)
        if value is not None:
            extra[name] = conv(value)
    settings = RobotSettings(template_response=bool(getattr(req, "template_response", True)),
                             weights=weights, torque_limit=float(req.torque_limit),
                             unilateral=not bool(getattr(req, "bilateral_feet", False)),
                             **extra)
    spec = {
        "gait": gait.id,
        "robot": {"preset": "table_3_2", "actuation": "full"},
        "feet": "unilateral" if settings.unilateral else "bilateral",
        "controller": {"name": "vslipsl", "gains": "table-3.3",
                       "template_response": settings.template_response,
                       "W_diag": list(settings.weights)},
        "template": {"model": "vslipsl", "kappa_p": 200.0, "kappa_d": 40.0,
                     "kappa_v": 40.0, "eps_num": 1e-7},
        "settings": settings.describe(),
        "pushes": [p.describe() for p in pushes],
        "terrain": {"kind": "flat"},
        "ground": {"kind": "rigid"},
        "integrator": {"method": "RK4", "rtol": 0.0, "atol": 0.0,
                       "max_step": settings.dt_control / settings.substeps},
        "duration": float(req.duration),
        "torque_limit": float(req.torque_limit),
        # 2: a foot-force fall found between control instants ends the run (revision 1
        # went on from the truncated period at the next instant), so old runs re-simulate
        "loop_revision": LOOP_REVISION,
    }
    return Prepared(spec, gait, settings, pushes)


def _arrays(run: Any) -> dict[str, tuple[np.ndarray, str]]:
    """The run's datasets with their units (docs/library-format.md)."""
    smp = run.samples
    rad5 = ",".join(["rad"] * 5)
    return {
        "t": (smp["t"], "s"),
        "x": (smp["x"].reshape(-1, 10), rad5 + "," + ",".join(["rad/s"] * 5)),
        "mode": (smp["mode"], "1"),
        "u": (smp["u"].reshape(-1, 5), "Nm"),
        "u_raw": (smp["u_raw"].reshape(-1, 5), "Nm"),
        "zmp": (smp["zmp"], "m"),
        "grf_stance": (smp["R_st"].reshape(-1, 2), "N,N"),
        "grf_front": (smp["lam"].reshape(-1, 2), "N,N"),
        "com": (smp["com"].reshape(-1, 2), "m,m"),
        "swing_foot": (smp["swing_foot"].reshape(-1, 2), "m,m"),
        "stance": (smp["stance"], "m"),
        "q_ref": (smp["q_ref"].reshape(-1, 5), "rad"),
        "qd_ref": (smp["qd_ref"].reshape(-1, 5), "rad/s"),
        "qdd_ref": (smp["qdd_ref"].reshape(-1, 5), "rad/s^2"),
        "u_template": (smp["u_template"].reshape(-1, 5), "N/m,N*m/rad,N/m,N/m,N/m"),
        "x0": (run.x0, rad5 + "," + ",".join(["rad/s"] * 5)),
    }


def vslipsl_robot_entry(prep: Prepared, progress: Progress | None = None) -> Entry:
    """Simulate a prepared request and build its ``run/vslipsl-robot`` entry."""
    return run_entry(prep, RobotLoop, robot_metrics, _arrays, SUBKIND, 5,
                     "x: rad, rad/s (relative to the stance foot; rear foot in double stance); "
                     "u: Nm; com, swing_foot: world m; zmp: m from the ankle", progress)


def simulate_vslipsl_robot(req: Any, library: Any, force: bool = False,
                  progress: Progress | None = None) -> tuple[Entry, bool]:
    """Get a ``--controller vslipsl`` run from the library or simulate and store it.

    Parameters
    ----------
    req : RunRequest
        ``controller="vslipsl"``.
    library : Library
        Where the gait is read and the run stored.
    force : bool
        Re-run even when stored.
    progress : callable, optional
        ``progress(t, duration)`` [s, s] every 0.1 s of simulated time.

    Returns
    -------
    tuple of (Entry, bool)
        The run entry and whether it came from the cache.
    """
    prep = prepare_vslipsl_robot(req, library)
    return library.get_or_compute("run", SUBKIND, prep.spec,
                                  lambda: vslipsl_robot_entry(prep, progress), force=force)


__all__ = [
    "DS",
    "LIFTOFF_RULES",
    "SS",
    "SUBKIND",
    "TORSO_ACC",
    "Prepared",
    "RobotLoop",
    "RobotRun",
    "RobotSettings",
    "natural_state",
    "prepare_vslipsl_robot",
    "robot_metrics",
    "simulate_vslipsl_robot",
    "vslipsl_robot_entry",
]
