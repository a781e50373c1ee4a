"""The Table 7.1 robot with variable-stiffness biarticular springs on VSLIP-SL (chapter 7).

``bipedcli simulate <slipsl-gait> --controller vs-ba [--no-stiffness-control]`` closes the
loop of Fig. 7.4: robot state -> encoder -> VSLIP-SL controller -> decoder (joint references)
and energy ratios (stiffness inputs) -> joint tracking -> robot.

Robot
    ``five_link(preset="table_2_3", actuation="under", biarticular={"kappa": 75e3, "r": 2},
    variable_stiffness=True)`` (:func:`bipedcli.control.vs_ba.robot`): point feet, four joint
    torques, two stiffness inputs ``u_ba_st, u_ba_sw`` [N/m] (eq. 7.6).
Control cycle (every ``dt_control`` = 1 ms, and right after every touch-down and lift-off)
    *Single stance.* Encoder (eqs. 7.22-7.23) -> VSLIP-SL state ``(qbar, qbar_dot)``;
    VSLIP-SL controller ``u_ss`` (eq. 3.14); decoder (eqs. 7.24-7.25): ``q*, qdot*`` of the
    natural trajectory's state at the encoded ``x_M`` (the "*" of eq. 7.24); energy ratios
    (eqs. 7.27-7.28, 7.31-7.32, 7.35) of ``u_ss`` at the encoded state and stiffness inputs
    (eq. 7.36).
    *Double stance.* The template state is the robot's CoM and velocity; VSLIP-SL double
    stance controller ``u_ds`` (eq. 3.19, leading leg = the robot's stance leg, trailing =
    the robot's swing leg after the relabelling); decoder CoM targets from the natural double
    stance state at the robot's ``x_CoM``, swing foot targets the robot's rear foot on the
    ground with zero velocity (text after eq. 7.25); ratios of eqs. 7.29-7.30, 7.33-7.34.
    ``--no-stiffness-control``: ``u_ba = 0`` (springs at ``kappa``), the references are
    unchanged.
Tracking
    :mod:`bipedcli.control.vs_ba`: single stance feedback linearization of the four actuated
    joints with the spring torques compensated (eq. 7.18), double stance PD ``u = v``
    (eq. 7.21), ``Kp = 1000``, ``Kd = 75`` (eq. 7.37). References held to first order between
    control instants (``q*(t) = q*_k + qdot*_k (t - t_k)``), ``u_ba`` held.
Defaults: the thesis's controller (``VSBASettings``; docs/vsba.md)
    ``ds_control = "pd"`` (eq. 7.21), ``contact = False``, ``unilateral = False`` (stance foot
    pinned, section 7.1.2; its force reported), ``switch_blend = 0``; readings of what the
    thesis leaves open: ``decoder_tolerance = 0.01`` m, ``stiffness_max = 2 kappa``, torque
    limit 200 Nm, push 0.1 s. Variants (not in the thesis): ``fl`` / ``pd-gravity`` double
    stance, ``contact`` (in both phases the law's torques wherever they keep every foot on
    the ground loaded, else the closest torques that do), unilateral feet, a reference blend:
    ``switch_blend = T`` [0]
        At every phase switch (touch-down, the controller's lift-off, the rear foot's
        lift-off) the references jump to the new phase's (at the first touch-down of the slow
        gait 0.30 rad/s in the joint velocities, a 22 Nm kick of the double stance PD): right
        after the impact the landed foot is pulled (-0.25 N; a fall). With ``T > 0`` the
        robot-minus-reference error at the switch is added to ``q*, qdot*`` and faded out by
        a quintic over ``T`` (as ``RobotSettings.switch_blend`` of the chapter 3 loop).
    ``liftoff = "template"``
        See :class:`VSBASettings`; the rear foot always leaves when its force reaches zero,
        so "template" is already "whichever comes first" of the chapter 3 loop.
    Not applicable here: eq. 7.19 has no ``qddot*`` feed-forward (so the chapter 3 loop's
    ``torso_acc`` has nothing to act on), and no late landing was measured (``landing_speed``).
Integration
    Classical fourth-order Runge-Kutta, ``substeps`` steps per control period; events located
    by bisection on the step (1e-9 s).
Phases (section 7.1)
    * touch-down: swing foot reaches ``y = 0`` moving down, at least ``arm_fraction`` of the
      gait's single stance time after lift-off and ahead of the stance foot; inelastic impact
      (eq. 7.12) then relabelling (eq. 7.13): the landed leg is the new stance leg, the rear
      foot (new swing foot) is held on the ground (eq. 7.14);
    * lift-off: the rear foot's vertical constraint force ``lam_y`` (eq. 7.17) reaches zero
      (the ground cannot pull). If it is not positive right after the impact the rear foot
      leaves at once (no double stance).
Falls
    hip below ``hip_min``; ``|theta5| > torso_max``; swing foot 2 cm below the ground; a swing
    foot landing behind the stance foot; a phase longer than ``max_phase_factor`` times the
    gait's step time; the encoder or decoder failing (decoder residual above
    ``decoder_tolerance``); with ``unilateral`` the stance foot's normal force below zero. The
    force is computed at the control instants, after every integration step and right after
    every event (a pull right after an impact lasts less than 1 ms) and, with the pinned
    default, reported (``stance_pull_time``, ``stance_pull_fraction``,
    ``min_stance_normal_force``).
Frames
    The robot state is relative to its stance foot (the front foot in double stance); world
    positions add the stance foot's ``x``.

Run entries: ``kind = "run"``, ``subkind = "vs-ba"`` (docs/vsba.md).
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

from bipedcli.control import vs_ba
from bipedcli.control.encdec import EncoderDecoder
from bipedcli.control.vslipsl import NaturalReference, VSLIPSLController
from bipedcli.errors import InputError, JobFailedError, OutOfReachError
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
from bipedcli.simulate.vslipsl_robot import natural_state
from bipedcli.simulate.walker_loop import requested_engine
from bipedcli.store import Entry

SS, DS = 0, 1
#: Subkind of the run entries.
SUBKIND = "vs-ba"
#: Lift-off rules (:class:`VSBASettings`).
LIFTOFF_RULES = ("template", "force")


@dataclass(frozen=True)
class VSBASettings:
    """Settings of a ``--controller vs-ba`` run (SI units, radians).

    Attributes
    ----------
    stiffness_control : bool
        False: ``u_ba = 0`` (``--no-stiffness-control``).
    law : str
        Reading of eq. 7.36 (:data:`bipedcli.control.vs_ba.STIFFNESS_LAWS`).
    c : float
        Reduction constant C (eq. 7.36).
    kappa : float
        Nominal spring stiffness, N/m (Table 7.1).
    r : float
        Lever ratio (Table 7.1).
    pe_eps : float
        Guard of the energy ratio, J: ``p = (PE_var + eps) / (PE_nom + eps)``.
    kp, kd : float
        Joint gains (eq. 7.37).
    torque_limit : float
        Saturation of every joint torque, Nm.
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
    liftoff : str
        ``template`` (default): the controller switches to single stance when the encoded
        template lifts off (CoM at ``L0_ds`` from the rear foot) and the rear foot leaves
        the ground when its normal force reaches zero under that control; ``force``: the
        controller stays in double stance until the rear foot's force reaches zero
        (docs/vsba.md, "Lift-off").
    unilateral : bool
        False (default, ``--bilateral-feet``): the stance foot is pinned, as section 7.1.2
        models it (eq. 7.1 has no contact condition for it); its normal force is recorded and
        checked separately (``min_stance_normal_force``, ``stance_pull_time``,
        ``stance_pull_fraction``), so a pulling foot is visible, not a fall. True
        (``--unilateral-feet``, physical): a stance-foot normal force below zero is a fall.
    switch_blend : float
        Reference blend after every phase switch (touch-down, controller lift-off, lift-off),
        s: the robot-minus-reference error at the switch is added to ``q*, qdot*`` and faded
        out by a quintic over this time (as ``RobotSettings.switch_blend`` of the chapter 3
        loop; not in chapter 7). Default 0 (as written): the references jump.
    ds_control : str
        Double stance tracking law (:data:`bipedcli.control.vs_ba.DS_CONTROLS`): ``pd``
        (default, eq. 7.21 as written), ``fl`` (eq. 7.18's feedback linearization with the
        double stance constrained dynamics, eqs. 7.15-7.17; it cancels the spring torques, so
        the stiffness inputs cannot change the motion), ``pd-gravity`` (eq. 7.21 plus the
        static holding torques of gravity in the closed chain). docs/vsba.md. Only ``pd`` is
        in the thesis.
    gravity_fade : bool
        False (default): the ``pd-gravity`` compensation (``fl``: the feedback linearization)
        acts in full from the touch-down. True: it is faded in from eq. 7.21's PD by the
        ``switch_blend`` quintic (weight ``1 - h``), so that the torques start as the PD's.
        No effect with ``ds_control = "pd"``, nor with ``fl`` and ``contact`` (so the CLI
        refuses it there).
    contact : bool
        Contact-respecting torques in both phases (not in the thesis; ``--contact-limits``):
        the law's torques wherever they keep every foot on the ground loaded by at least
        ``min_normal_force`` and within ``torque_limit``, otherwise the closest torques that
        do (:func:`bipedcli.control.vs_ba.contact_torques`; single stance and ``fl``: the
        feedback linearization's least squares, ``pd``/``pd-gravity``: least ``|u -
        u_law|``). Default False (the thesis's laws as written).
    min_normal_force : float
        With ``contact``, the least vertical force on a foot on the ground [N].
    stiffness_max : float
        Largest spring stiffness ``kappa + u_ba`` [N/m] (``--stiffness-max``; default 2
        kappa, :data:`bipedcli.control.vs_ba.STIFFNESS_MAX_RATIO`; ``inf``: unbounded). The
        stiffness never goes below 0. Not in the thesis (eq. 7.36 is unbounded).
    decoder_tolerance : float
        Decoder failure handling [m] (not in the thesis, whose ``fsolve`` returns its last
        iterate): a decoding whose residual stays above the solver tolerance is used when the
        residual is at most this (a template slightly out of the robot's reach); above it the
        run ends as a fall ("decoder/encoder failed"). Default 0.01 m; 0: strict.
    """

    stiffness_control: bool = True
    law: str = "deviation"
    c: float = vs_ba.C_REDUCTION
    kappa: float = vs_ba.KAPPA
    r: float = vs_ba.LEVER_RATIO
    pe_eps: float = vs_ba.PE_EPS
    kp: float = vs_ba.KP
    kd: float = vs_ba.KD
    torque_limit: float = 200.0
    dt_control: float = 1e-3
    substeps: int = 2
    hip_min: float = 0.5
    torso_max: float = 1.0
    arm_fraction: float = 0.3
    min_progress: float = 0.02
    max_phase_factor: float = 3.0
    unilateral: bool = False
    liftoff: str = "template"
    switch_blend: float = 0.0
    ds_control: str = "pd"
    gravity_fade: bool = False
    contact: bool = False
    min_normal_force: float = 10.0
    stiffness_max: float = vs_ba.STIFFNESS_MAX_RATIO * vs_ba.KAPPA
    decoder_tolerance: float = 0.01

    def __post_init__(self) -> None:
        if self.ds_control not in vs_ba.DS_CONTROLS:
            raise InputError(f"double stance control {self.ds_control!r} unknown; allowed: "
                             f"{', '.join(vs_ba.DS_CONTROLS)}")
        if not (math.isfinite(self.switch_blend) and self.switch_blend >= 0):
            raise InputError(f"switch_blend {self.switch_blend!r} must be a number >= 0 (s)")
        if not self.stiffness_max >= 0:  # inf allowed: unbounded above
            raise InputError(f"stiffness_max {self.stiffness_max!r} must be a number >= 0 "
                             "(N/m; inf: no upper bound)")
        if not (math.isfinite(self.decoder_tolerance) and self.decoder_tolerance >= 0):
            raise InputError(f"decoder_tolerance {self.decoder_tolerance!r} must be a number "
                             ">= 0 (m)")

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            if k in ("contact", "min_normal_force") and not self.contact:
                continue  # only contact reads them (and older run ids stay valid)
            if isinstance(v, (bool, str)):
                out[k] = v
            elif k == "stiffness_max" and math.isinf(v):
                out[k] = None  # no upper bound (spec numbers must be finite)
            elif isinstance(v, int):
                out[k] = int(v)
            else:
                out[k] = float(v)
        return out


@dataclass
class VSBARun:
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
        Per control instant (see :meth:`VSBALoop.run`).
    events : list of dict
        Touch-downs, lift-offs, pushes, fall.
    x0 : numpy.ndarray
        Initial state.
    timing : dict
        Encoder/decoder calls, mean and max time per call, s.
    wall_time, cpu_time : float
        s.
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


_FNS: dict[tuple, dict[str, Any]] = {}
_FUSED: dict[tuple, Any] = {}
_NAN5 = np.full(5, np.nan)
#: One control instant's recorded values in order (name, length): the aux outputs ``u,
#: u_raw, tau, R_st, lam, guard, y`` and the CoM and swing foot relative to the stance foot
#: (the fused period's outputs 9-17).
REC_FIELDS = (("u", 4), ("u_raw", 4), ("tau", 5), ("R_st", 2), ("lam", 2), ("guard", 3),
              ("y", 4), ("com", 2), ("swing_foot", 2))
_OFF = {name: sum(n for _, n in REC_FIELDS[:i]) for i, (name, _) in enumerate(REC_FIELDS)}
_GUARD, _R1 = _OFF["guard"], _OFF["R_st"] + 1


def _samples(rows: list[NDArray[np.float64]], cols: tuple[list[Any], ...]
             ) -> dict[str, NDArray[np.float64]]:
    """``VSBARun.samples`` from the recorded rows (:data:`REC_FIELDS`) and the columns
    ``t, x, mode, cmode, u_ba, p, stance, references, u_template``."""
    n_rec = sum(n for _, n in REC_FIELDS)
    R = np.array(rows, dtype=float).reshape(-1, n_rec)
    col = {name: R[:, _OFF[name]:_OFF[name] + n] for name, n in REC_FIELDS}
    t, x, mode, cmode, u_ba, p, stance, refs, u_t = cols
    st = np.asarray(stance, dtype=float)
    off = np.stack([st, np.zeros_like(st)], axis=1)
    refs_a = np.array(refs, dtype=float).reshape(-1, 10)
    return {"t": np.asarray(t, dtype=float), "x": np.array(x, dtype=float).reshape(-1, 10),
            "mode": np.asarray(mode, dtype=float), "cmode": np.asarray(cmode, dtype=float),
            "u": col["u"], "u_raw": col["u_raw"],
            "u_ba": np.array(u_ba, dtype=float).reshape(-1, 2),
            "p": np.array(p, dtype=float).reshape(-1, 2), "tau": col["tau"],
            "R_st": col["R_st"], "lam": col["lam"], "com": col["com"] + off,
            "swing_foot": col["swing_foot"] + off, "stance": st, "q_ref": refs_a[:, :5],
            "qd_ref": refs_a[:, 5:], "y": col["y"],
            "u_template": np.array(u_t, dtype=float).reshape(-1, 5)}
#: Phases of the loop: plant contact and control law.
PHASES = ("ss", "ds", "ds_fl")  # single stance; double stance; both feet down, SS control


def _compiled(model: FiveLinkModel, ds_control: str, contact: bool) -> dict[str, Any]:
    from bipedcli.codegen import compile_functions

    key = (repr(model.variant), tuple(sorted(model.params.items())), ds_control, contact)
    if key not in _FNS:
        f = vs_ba.build_vsba(model, ds_control, contact)
        x = ca.SX.sym("x", 10)
        P = ca.SX.sym("P", vs_ba.N_P)
        fns = [ca.Function(f"vsba_{k}_rhs", [x, P], [f[k](x, P)[0]]) for k in PHASES]
        fns += [f[k] for k in PHASES]
        fns += [ca.Function(f"vsba_{k}_lam", [x, P], [f[k](x, P)[5][1]]) for k in PHASES[1:]]
        fns.append(ca.Function("vsba_kin", [x], [
            model.fn.com(x[:5], model.p_default), model.fn.swing_foot(x[:5], model.p_default),
            model.fn.com_velocity(x[:5], x[5:], model.p_default)]))
        qp_keys = [k for k in ("ss_qp", "ds_qp") if k in f]
        fns += [f[k] for k in qp_keys]
        fns += [_enumerated_contact_qp(f[k], x, P) for k in qp_keys]
        c = compile_functions(fns)
        _FNS[key] = {"rhs": dict(zip(PHASES, c[0:3], strict=True)),
                     "aux": dict(zip(PHASES, c[3:6], strict=True)),
                     "lam": dict(zip(PHASES[1:], c[6:8], strict=True)), "kin": c[8],
                     "qp": {k[:2]: fn for k, fn in zip(qp_keys, c[9:9 + len(qp_keys)],
                                                       strict=True)},
                     "alloc": {k[:2]: fn for k, fn in zip(qp_keys, c[9 + len(qp_keys):],
                                                          strict=True)}}
    return _FNS[key]


def _enumerated_contact_qp(qp: ca.Function, x: ca.SX, P: ca.SX) -> ca.Function:
    """``(x, P, f_min) -> (u, ok)``: :func:`bipedcli.control.vs_ba.contact_torques` at its
    first level (all rows) in generated code, by :func:`bipedcli.control.qp_enum.enumerate_qp`
    over active sets of at most one row; ``ok = 0``: the Python QP decides."""
    from bipedcli.control.qp_enum import enumerate_qp

    f_min = ca.SX.sym("f_min")
    H, g, Fy_u, Fy_0, u_law = qp(x, P)
    u_max = P[vs_ba.P_LAYOUT["u_max"].start]
    eye = ca.SX.eye(4)
    G = ca.vertcat(-ca.reshape(Fy_u, -1, 4), eye, -eye)
    h = ca.vertcat(ca.vec(Fy_0) - f_min, u_max * ca.SX.ones(8))
    u, ok = enumerate_qp(ca.reshape(H, 4, 4), ca.vec(g), G, h, z0=ca.vec(u_law), max_active=1)
    return ca.Function(f"{qp.name()}_enum", [x, P, f_min], [u, ok], ["x", "P", "f_min"],
                       ["u", "ok"])


class _ContactTorques:
    """A phase's compiled function of ``(x, P)`` whose torques ``P["u_qp"]`` are first solved
    by :func:`bipedcli.control.vs_ba.contact_torques` at ``(x, P)`` (``contact``)."""

    def __init__(self, inner: Any, qp: Any, alloc: Any, settings: VSBASettings) -> None:
        self.inner, self.qp, self.alloc, self.s = inner, qp, alloc, settings
        self._f_min = np.array([float(settings.min_normal_force)])
        #: solve the QP in generated code first (False: always in Python, the previous
        #: engine, for comparisons)
        self.compiled = True

    def fast(self, x: NDArray[np.float64], P: NDArray[np.float64]) -> Any:
        if self.compiled:
            u, ok = self.alloc.fast(x, P, self._f_min)
            if ok[0] > 0.5:
                P[vs_ba.P_LAYOUT["u_qp"]] = u
                return self.inner.fast(x, P)
        H, g, Fy_u, Fy_0, u_law = (np.array(v, dtype=float) for v in self.qp.fast(x, P))
        u, _ = vs_ba.contact_torques(H, g, Fy_u, Fy_0, u_law, self.s.torque_limit,
                                     self.s.min_normal_force)
        P[vs_ba.P_LAYOUT["u_qp"]] = u
        return self.inner.fast(x, P)


class VSBALoop(SampledLoop):
    """The Table 7.1 robot on the VSLIP-SL template (module docstring).

    Parameters
    ----------
    reference : NaturalReference
        The SLIP-SL gait's natural trajectory.
    settings : VSBASettings, optional
        Gains, stiffness law, limits, control period.
    """

    def __init__(self, reference: NaturalReference, settings: VSBASettings | None = None
                 ) -> None:
        from bipedcli.models import vslipsl

        self.ref = reference
        self.s = settings or VSBASettings()
        if self.s.law not in vs_ba.STIFFNESS_LAWS:
            raise InputError(f"stiffness law {self.s.law!r} unknown; allowed: "
                             f"{', '.join(vs_ba.STIFFNESS_LAWS)}")
        if self.s.liftoff not in LIFTOFF_RULES:
            raise InputError(f"lift-off rule {self.s.liftoff!r} unknown; allowed: "
                             f"{', '.join(LIFTOFF_RULES)}")
        self.model = vs_ba.robot(self.s.kappa, self.s.r)
        vs_ba.check_model(self.model)
        self.template = vslipsl()
        self.p_t = np.asarray(reference.p, dtype=float)
        self.L0_ds = float(self.p_t[list(self.template.p_names).index("L0_ds")])
        self.ctrl = VSLIPSLController(self.template, reference)
        self.ed = EncoderDecoder(self.model, self.template, p_template=reference.p,
                                 decoder_accept=self.s.decoder_tolerance)
        fns = _compiled(self.model, self.s.ds_control, self.s.contact)
        self._rhs, self._aux, self._lam, self._kin = (dict(fns["rhs"]), dict(fns["aux"]),
                                                      dict(fns["lam"]), fns["kin"])
        for phase, qp in fns["qp"].items():  # contact: the phase's torques are a QP
            for table in (self._rhs, self._aux, self._lam):
                if phase in table:
                    table[phase] = _ContactTorques(table[phase], qp, fns["alloc"][phase],
                                                   self.s)
        self.P = vs_ba.pack_p(self.s.kp, self.s.kd, self.s.torque_limit)
        self._ref_k = np.zeros(10)  # q*, qdot* at the last control instant
        self._u_ba = np.zeros(2)
        self._t_k = 0.0
        #: actuated joint angles phi_a = T q (joint angles are linear in q)
        qs = ca.SX.sym("q", 5)
        self._Tact = np.asarray(ca.Function("T", [qs], [ca.jacobian(
            self.model.fn.joint_angles(qs, self.model.p_default)[1:5], qs)])(np.zeros(5)))
        #: max |T (q - q*)| (rad) and |T (qdot - qdot*)| (rad/s) at the last phase switch
        self.switch_error = (0.0, 0.0)
        #: reference blend after a phase switch: (t_switch, e_q, e_qdot)
        self._blend: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        self.u_template = np.full(5, np.nan)
        self.ratios = np.full(2, np.nan)
        #: run each control period as one generated-code call where it can
        #: (:mod:`bipedcli.simulate.vsba_fns`; not with contact limits, whose QPs fall back
        #: to Python); False (or ``BIPEDCLI_ENGINE=python``): the previous Python engine
        self.compiled_loop = (requested_engine() != "python" and not self.s.contact
                              and reference.derivatives == "dynamics")
        #: control periods run fused / by the Python code
        self.tick_counts = {"compiled": 0, "python": 0}

    # ------------------------------------------------------------------ fused periods
    def _fused_functions(self) -> dict[str, Any] | None:
        """The compiled fused periods by plant phase (built once per configuration), bound
        to this loop's input and output buffers (zero-argument calls); None without generated
        code (``BIPEDCLI_NO_CODEGEN``, no compiler)."""
        from bipedcli.simulate.vsba_fns import gait_values, tick_functions

        key = fused_key(self, (self.s.ds_control,))
        if key not in _FUSED:
            _FUSED[key] = tick_functions(self)
        fns, self._fin_at, self._fout_at, lm = _FUSED[key]
        if any(fn.backend != "c" for fn in fns.values()):
            return None  # no C compiler: CasADi's interpreter is no faster than Python
        self.ed.lm_compiled = lm
        self._fin = np.zeros(self._fin_at[-1].stop)
        self._fin[self._fin_at[4]] = self.P  # constant parts; the rest is set per period
        self._fin[self._fin_at[8]] = gait_values(self)
        self._fout = np.zeros(self._fout_at[-1].stop)
        # private copies bound to this loop's buffers: one ctypes call per period
        runs = {k: copy.copy(fn).bound([self._fout], self._fin) for k, fn in fns.items()}
        self._fout_rec = slice(self._fout_at[9].start, self._fout_at[17].stop)
        self._blend_in: tuple[Any, NDArray[np.float64]] = (None, blend_input(None, 0.0))
        return runs

    def _fused_control(self, fn: Any, cmode: int, x: NDArray[np.float64], t: float,
                       t_end: float, pushes: tuple[Push, ...], lift_check: bool) -> Any:
        """Run one fused period from the control instant ``t`` [s]; apply its control
        instant as :meth:`control` would and return its outputs (one array,
        :mod:`bipedcli.simulate.vsba_fns`'s layout), or None (the Python code runs the
        period: no warm start, a push edge within a step, a solver left the Python path, or
        with ``lift_check`` the template has lifted off, :meth:`template_lifted`)."""
        ed = self.ed
        if ed._q_prev is None or (cmode == SS and ed._qbar_prev is None):
            self.tick_counts["python"] += 1
            return None
        t0 = time.perf_counter()
        if not fill_inputs(self, cmode == SS, x, t, t_end, pushes):  # a push edge within a step
            self.tick_counts["python"] += 1
            return None
        fn()
        flat = self._fout.copy()
        o = self._fout_at
        if not flat[o[4].start] > 0.5 or (lift_check and flat[o[22].start] > 0.5):
            self.tick_counts["python"] += 1
            return None
        self.tick_counts["compiled"] += 1
        self._ref_k = flat[o[0]]
        self._t_k = t
        ut = _NAN5.copy()
        its = flat[o[6]]
        if cmode == SS:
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
        self._u_ba = flat[o[7]]
        self.ratios = flat[o[8]]
        dt = time.perf_counter() - t0  # the whole fused period, reported for both
        if cmode == SS:
            ed.enc_timer.samples.append(dt)
        ed.dec_timer.samples.append(dt)
        return flat

    # ------------------------------------------------------------------ control
    def _kinematics(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        return tuple(np.asarray(a, dtype=float).reshape(-1).copy() for a in self._kin.fast(x))

    def template_lifted(self, x: NDArray[np.float64]) -> bool:
        """The template's lift-off rule (section 3.1.1): the CoM at ``L0_ds`` from the rear
        foot (the trailing spring at its free length)."""
        com, foot, _ = self._kinematics(x)
        return math.hypot(com[0] - foot[0], com[1] - foot[1]) >= self.L0_ds

    def control(self, cmode: int, x: NDArray[np.float64]) -> None:
        """Encoder -> VSLIP-SL -> decoder and stiffness controller at one instant.

        Parameters
        ----------
        cmode : int
            Controller phase: 0 single stance, 1 double stance.
        x : numpy.ndarray, shape (10,)
            Robot state relative to its stance foot.

        Sets the references ``q*, qdot*``, the stiffness inputs ``u_ba`` [N/m], the
        template's response ``u_template`` and the energy ratios ``ratios``.

        Raises
        ------
        JobFailedError
            The encoder or decoder did not converge.
        """
        ed = self.ed
        q, qd = x[:5], x[5:]
        self.u_template = np.full(5, np.nan)
        if cmode == SS:
            qbar, qbd = ed.encode(q, qd)  # eqs. 7.22-7.23
            u, _, _ = self.ctrl.u_ss(np.concatenate([qbar, qbd]), 0.0)  # eq. 3.14
            self.u_template[:3] = u
            nat = natural_state(self.ref.ss_path, float(qbar[0]))
            q_s, qd_s, _ = ed.decode(nat[:4], nat[4:])  # eqs. 7.24-7.25
            p_st, p_sw, _ = vs_ba.energy_ratios_ss(self.template, self.p_t, qbar, u,
                                                   self.s.pe_eps)
        else:
            com, foot, vcom = self._kinematics(x)
            x_rear = float(foot[0])
            feet = np.array([0.0, x_rear])  # leading = stance foot, trailing = rear foot
            z = np.concatenate([com, vcom])
            u, _, _ = self.ctrl.u_ds(z, feet)  # eq. 3.19
            self.u_template[3:] = u
            nat = natural_state(self.ref.ds_path, float(com[0]) - x_rear)
            z_ref = nat[:2] + np.array([x_rear, 0.0])
            q_s, qd_s, _ = ed.decode_ds_split(z_ref, nat[2:], com, vcom, feet,
                                              np.array([x_rear, 0.0]), u)
            p_st, p_sw, _ = vs_ba.energy_ratios_ds(self.template, self.p_t, com, feet, u,
                                                   self.s.pe_eps)
        self.ratios = np.array([p_st, p_sw])
        if self.s.stiffness_control:
            self._u_ba = vs_ba.stiffness_inputs(p_st, p_sw, self.s.law, self.s.c,
                                                self.s.kappa, self.s.stiffness_max)  # 7.36
        else:
            self._u_ba = np.zeros(2)
        self._ref_k = np.concatenate([q_s, qd_s])

    def _set_P(self, t: float, push: NDArray[np.float64]) -> NDArray[np.float64]:
        r = self._ref_k
        P = self.P
        P[0:5] = r[0:5] + r[5:10] * (t - self._t_k)
        P[5:10] = r[5:10]
        P[vs_ba.P_LAYOUT["g_scale"]] = 1.0
        if self._blend is not None:
            t_s, e_q, e_v = self._blend
            fade = quintic_fade(t - t_s, self.s.switch_blend)
            if fade is not None:
                h, h1, _, g, g1, _ = fade
                P[0:5] += e_q * h + e_v * g
                P[5:10] += e_q * h1 + e_v * g1
                if self.s.gravity_fade:
                    P[vs_ba.P_LAYOUT["g_scale"]] = 1.0 - h
        P[vs_ba.P_LAYOUT["u_ba"]] = self._u_ba
        P[vs_ba.P_LAYOUT["push"]] = push
        return P

    # ------------------------------------------------------------------ integration
    def _rhs_of(self, phase: str) -> Any:
        return self._rhs[phase]

    def _event_fn(self, phase: str, t: float, x: NDArray[np.float64],
                  pushes: tuple[Push, ...]) -> float:
        if phase == "ss":
            return float(np.asarray(self._kin.fast(x)[1]).reshape(-1)[1])  # swing foot y
        w = total_force(pushes, t) if pushes else np.zeros(2)
        return float(np.asarray(self._lam[phase].fast(x, self._set_P(t, w))).reshape(-1)[0])

    # ------------------------------------------------------------------ run
    def initial_state(self) -> NDArray[np.float64]:
        """Robot state decoded from the natural trajectory's start (lift-off) state."""
        z0 = np.asarray(self.ref.x0_ss, dtype=float)
        q, qd, _ = self.ed.decode(z0[:4], z0[4:], np.zeros(3))
        self.ed.reset()
        return np.concatenate([q, qd])

    def run(self, duration: float, pushes: tuple[Push, ...] = (),
            progress: Progress | None = None) -> VSBARun:
        """Simulate ``duration`` seconds from :meth:`initial_state`.

        ``progress(t, duration)`` [s, s], if given, is called every 0.1 s of simulated time.

        Raises
        ------
        InputError
            The gait's start state is out of the robot's reach.

        Returns
        -------
        VSBARun
            ``samples`` per control instant: ``t`` (s), ``x`` (N, 10; rad, rad/s, relative to
            the stance foot), ``mode`` (contact: 0 single, 1 double stance), ``cmode``
            (controller phase), ``u`` and ``u_raw`` (N, 4; Nm), ``u_ba`` (N, 2; N/m), ``p``
            (N, 2; energy ratios), ``tau`` (N, 5; spring generalized forces, Nm),
            ``R_st``/``lam`` (N, 2; N, stance and rear foot), ``com``/``swing_foot`` (N, 2;
            world m), ``stance`` (world x of the stance foot, m), ``q_ref``/``qd_ref`` (N, 5),
            ``y`` (N, 4; rad), ``u_template`` (N, 5: ``u1..u3`` single stance, ``u4, u5``
            double stance; NaN in the other phase; N/m, N*m/rad).
        """
        s = self.s
        T_ss, T = self.ref.T_ss, self.ref.T_ss + self.ref.T_ds
        dt, nsub = s.dt_control, int(s.substeps)
        h = dt / nsub
        try:
            x = self.initial_state()
        except JobFailedError as exc:
            raise OutOfReachError(f"this gait's start state is out of the Table 7.1 robot's reach "
                             f"({exc}); use a slower SLIP-SL gait with shorter steps, e.g. "
                             "optimize slipsl --avg-speed 0.33 --set step_length_max=0.3"
                             ) from None
        x0 = x.copy()
        mode, cmode, x_st, t_phase = SS, SS, 0.0, 0.0
        events: list[dict[str, Any]] = [
            {"name": "push_start", "t": p.t0, "fx": p.fx, "fy": p.fy} for p in pushes]
        rows: list[NDArray[np.float64]] = []  # per control instant, REC_FIELDS
        #: t, x, mode, cmode, u_ba, p, stance, references, u_template per control instant
        cols: tuple[list[Any], ...] = tuple([] for _ in range(9))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        n_ticks = math.floor(duration / dt + 1e-9)
        t = 0.0

        def phase() -> str:
            return "ss" if mode == SS else ("ds" if cmode == DS else "ds_fl")

        def control(tc: float, switch: bool = False) -> str | None:
            nonlocal cmode
            if (mode == DS and cmode == DS and s.liftoff == "template"
                    and self.template_lifted(x)):
                cmode = SS  # the encoded template has lifted off: single stance control
                self.ed.restart(x[:5].copy())
                events.append({"name": "control_liftoff", "t": tc})
                switch = True
            try:
                self.control(cmode, x)
            except JobFailedError as exc:
                return f"decoder/encoder failed: {exc}"
            self._t_k = tc
            if switch:
                r = self._ref_k
                e_q, e_v = x[:5] - r[:5], x[5:] - r[5:]
                self.switch_error = (float(np.abs(self._Tact @ e_q).max()),
                                     float(np.abs(self._Tact @ e_v).max()))
                if s.switch_blend > 0:
                    self._blend = (tc, e_q, e_v)
            return None

        def feet_hold(tc: float) -> str | None:
            """The stance foot's normal force between control instants (after every
            integration step and right after every event)."""
            w = total_force(pushes, tc) if pushes else np.zeros(2)
            return force_hold(tc, float(np.asarray(self._aux[phase()].fast(
                x, self._set_P(tc, w))[4]).reshape(-1)[1]))

        def force_hold(tc: float, R_y: float) -> str | None:
            """:func:`feet_hold` on the stance foot's normal force ``R_y`` [N]."""
            self.min_normal_force = min(self.min_normal_force, R_y)
            if R_y < 0 and self.first_pull_time is None:
                self.first_pull_time = tc  # a pinned stance foot pulled (reported)
            if s.unilateral and R_y < 0:
                return (f"stance-foot normal force below zero at {tc:.4f} s (the foot would "
                        "lift)")
            return None

        def record(tc: float, fused: Any = None) -> str | None:
            if fused is None:
                w = total_force(pushes, tc) if pushes else np.zeros(2)
                vals = [np.asarray(v, dtype=float).reshape(-1)
                        for v in self._aux[phase()].fast(x, self._set_P(tc, w))[1:]]
                row = np.concatenate([*vals, *self._kinematics(x)[:2]])
            else:  # the fused period's values at tc (vsba_fns), in the same layout
                row = fused[self._fout_rec]
            rows.append(row)
            for col, v in zip(cols, (tc, x, mode, cmode, self._u_ba, self.ratios, x_st,
                                     self._ref_k, self.u_template), strict=True):
                col.append(v)
            if row[_GUARD + 1] < s.hip_min:
                return f"hip below {s.hip_min:g} m"
            if abs(row[_GUARD + 2]) > s.torso_max:
                return f"|theta5| above {s.torso_max:g} rad"
            if row[_R1] < 0 and self.first_pull_time is None:
                self.first_pull_time = tc  # a pinned stance foot pulled (reported)
            if s.unilateral and row[_R1] < 0:
                return "stance-foot normal force below zero (the foot would lift)"
            if mode == SS and row[_GUARD] < -0.02:
                return "swing foot 2 cm below the ground"
            if tc - t_phase > s.max_phase_factor * T:
                return "phase too long (no touch-down / lift-off)"
            return None

        def lift_off(tc: float, immediate: bool) -> bool:
            nonlocal mode, cmode, t_phase
            if cmode == DS:
                self.ed.restart(x[:5].copy())  # the encoder's warm start was the other frame
            switch = cmode == DS  # the controller changes phase here (not if it already did)
            mode, cmode, t_phase = SS, SS, tc
            events.append({"name": "liftoff", "t": tc, "x_st": x_st,
                           "double_stance": not immediate})
            return switch

        fall: str | None = None
        self._blend = None
        self.min_normal_force = math.inf
        #: first time the stance foot's normal force was below zero (s; None: never)
        self.first_pull_time: float | None = None
        def replay(fused: Any) -> str | None:
            """Take the fused period's steps up to the first event (left to the code below)."""
            nonlocal x, t
            o = self._fout_at
            xs = fused[o[18]].reshape(nsub, 10)
            ts, g, R_y = fused[o[19]], fused[o[20]], fused[o[21]]
            for i in range(nsub):
                if ((mode == DS or (t - t_phase) >= s.arm_fraction * T_ss)
                        and g[i] > 0 >= g[i + 1]):
                    return None  # an event in this step: integrated and located below
                x, t = xs[i], float(ts[i])
                fall = force_hold(t, float(R_y[i + 1]))
                if fall is not None:
                    return fall
            return None

        fused_fns = self._fused_functions() if self.compiled_loop else None
        for k in range(n_ticks):
            t = k * dt
            if progress is not None and k % PROGRESS_TICKS == 0:
                progress(t, duration)
            t_end_tick = (k + 1) * dt
            fused = None
            if fused_fns is not None:
                fused = self._fused_control(
                    fused_fns[phase()], cmode, x, t, t_end_tick, pushes,
                    lift_check=mode == DS and cmode == DS and s.liftoff == "template")
            fall = control(t) if fused is None else None
            if fall is None and mode == DS and (
                    self._event_fn(phase(), t, x, pushes) <= 0 if fused is None
                    else fused[self._fout_at[20].start] <= 0):
                sw = lift_off(t, immediate=False)  # new inputs unload the rear foot: it leaves
                fall = control(t, switch=sw)
                fused = None
            if fall is None:
                fall = record(t, fused)
            if fall is None and fused is not None:
                fall = replay(fused)
            if fall is not None:
                break
            while t < t_end_tick - 1e-12 and fall is None:
                step = min(h, t_end_tick - t)
                ph = phase()
                x_new = self._rk4(ph, t, x, step, pushes)
                g_old = self._event_fn(ph, t, x, pushes)
                g_new = self._event_fn(ph, t + step, x_new, pushes)
                armed = mode == DS or (t - t_phase) >= s.arm_fraction * T_ss
                if not (armed and g_old > 0 >= g_new):
                    x, t = x_new, t + step
                    fall = feet_hold(t)
                    continue
                he, xe = self._locate(ph, t, x, step, pushes)
                t += he
                x = xe
                switch = True
                if mode == SS:
                    foot = self._kinematics(xe)[1]
                    if foot[0] < s.min_progress:
                        fall = "swing foot hit the ground behind the stance foot"
                        break
                    qdp = np.asarray(self.model.impact(xe[:5], xe[5:])).reshape(-1)  # 7.12
                    q2, qd2 = (np.asarray(v, dtype=float).reshape(-1)
                               for v in self.model.relabel(xe[:5], qdp))  # eq. 7.13
                    x = np.concatenate([q2, qd2])
                    x_st += float(foot[0])
                    mode, cmode, t_phase = DS, DS, t
                    self.ed.restart(q2)
                    events.append({"name": "touchdown", "t": t, "x": x_st,
                                   "step_length": float(foot[0])})
                    fall = control(t, switch=True)
                    # robot minus (unblended) reference at the switch, actuated joints
                    events[-1]["ref_jump"] = list(self.switch_error)
                    if fall is None and self._event_fn(phase(), t, x, pushes) <= 0:
                        lift_off(t, immediate=True)  # the rear foot is not pressed: no DS
                else:
                    switch = lift_off(t, immediate=False)
                if fall is None:
                    fall = control(t, switch=switch)  # new phase: new references at once
                if fall is None:
                    fall = feet_hold(t)
            if fall is not None:
                break  # a fall between control instants ends the run there
        walked = fall is None
        if fall is not None:
            events.append({"name": "fall", "t": t, "reason": fall})
        smp = _samples(rows, cols)
        return VSBARun(walked, fall, float(min(t, duration) if walked else t), smp, events, x0,
                       self.ed.timing(), time.perf_counter() - wall0,
                       time.process_time() - cpu0)


# ---------------------------------------------------------------------- metrics
def _range(a: NDArray[np.float64]) -> tuple[float | None, float | None]:
    a = a[np.isfinite(a)]
    return (float(a.min()), float(a.max())) if a.size else (None, None)


def vsba_metrics(loop: VSBALoop, run: VSBARun) -> dict[str, Any]:
    """Scalar metrics of a run (SI units; docs/vsba.md).

    ``cot``: positive joint (motor) work / (m g distance); ``sr``: absolute joint work /
    (m g distance); distance is the CoM's travel in x; stiffness and ratio ranges over the
    run; ``ds_support_min``: smallest total vertical ground force in double stance over the
    body weight (1 holds the body statically); ``ds_time_mean``: mean touch-down to lift-off
    time (s); ``encode_*``/``decode_*``: time per call (s).
    """
    smp = run.samples
    model = loop.model
    t = smp["t"]
    n = t.size
    qs = ca.SX.sym("q", 5)
    Jphi = np.asarray(ca.Function("J", [qs], [ca.jacobian(model.fn.joint_angles(
        qs, model.p_default)[1:5], qs)])(np.zeros(5)))
    weight = model.mass * model.params["g"]
    if n > 1:
        power = smp["u"] * (smp["x"][:, 5:] @ Jphi.T)
        pos_work = float(np.trapezoid(np.clip(power, 0, None).sum(axis=1), t))
        abs_work = float(np.trapezoid(np.abs(power).sum(axis=1), t))
        dist = float(smp["com"][-1, 0] - smp["com"][0, 0])
    else:
        pos_work = abs_work = dist = 0.0
    tds = [e for e in run.events if e["name"] == "touchdown"]
    los = [e for e in run.events if e["name"] == "liftoff"]
    td_t = [e["t"] for e in tds]
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    ust_lo, ust_hi = _range(smp["u_ba"][:, 0]) if n else (None, None)
    usw_lo, usw_hi = _range(smp["u_ba"][:, 1]) if n else (None, None)
    pst_lo, pst_hi = _range(smp["p"][:, 0]) if n else (None, None)
    psw_lo, psw_hi = _range(smp["p"][:, 1]) if n else (None, None)
    ds = smp["mode"] == DS if n else np.zeros(0, bool)
    ds_times = [lo["t"] - td["t"] for td, lo in zip(tds, [e for e in los if e["t"] >= tds[0]["t"]],
                                                    strict=False)] if tds else []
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
        "tracking_rms": float(np.sqrt(np.mean(smp["y"] ** 2))) if n else float("nan"),
        "u_ba_st_min": ust_lo, "u_ba_st_max": ust_hi,
        "u_ba_sw_min": usw_lo, "u_ba_sw_max": usw_hi,
        "p_st_min": pst_lo, "p_st_max": pst_hi, "p_sw_min": psw_lo, "p_sw_max": psw_hi,
        "max_abs_spring_torque": float(np.max(np.abs(smp["tau"]))) if n else 0.0,
        "min_stance_normal_force": (min(float(smp["R_st"][:, 1].min()),
                                        getattr(loop, "min_normal_force", math.inf))
                                    if n else float("nan")),
        # the stance foot's force, reported and checked apart from the outcome: with the
        # stance foot pinned (section 7.1.2, the default) a pull is not a fall
        "stance_pull_time": getattr(loop, "first_pull_time", None),
        "stance_pull_fraction": float(np.mean(smp["R_st"][:, 1] < 0)) if n else 0.0,
        "stiffness_min": (float((loop.s.kappa + smp["u_ba"]).min()) if n else None),
        "stiffness_max": (float((loop.s.kappa + smp["u_ba"]).max()) if n else None),
        "decoder_inexact": int(getattr(loop.ed, "decoder_inexact", 0)),
        "decoder_residual_max": float(getattr(loop.ed, "decoder_residual_max", 0.0)),
        "double_stance_fraction": float(np.mean(ds)) if n else 0.0,
        "double_stances": sum(1 for e in los if e.get("double_stance")),
        "ds_support_min": (float(((smp["R_st"][ds, 1] + smp["lam"][ds, 1]) / weight).min())
                           if np.any(ds) else None),
        "ds_time_mean": (float(np.mean(ds_times)) if ds_times else None),
        "mean_step_length": (float(np.mean([e["step_length"] for e in tds])) if tds
                             else float("nan")),
        "mean_step_time": float(np.mean(np.diff(td_t))) if len(td_t) > 1 else float("nan"),
        **encdec_timing_metrics(run.timing),
        "reference_cot": None,
        "reference_avg_speed": None,
        "real_time_factor": run.t_end / run.cpu_time if run.cpu_time > 0 else None,
    }
    return m


# ---------------------------------------------------------------------- run entries
def prepare_vsba(req: Any, library: Any) -> Prepared:
    """Validate a :class:`~bipedcli.simulate.runs.RunRequest` for ``--controller vs-ba``.

    Raises
    ------
    InputError
        Options that do not apply, bad values, not a SLIP-SL gait.
    NotFoundError
        Unknown gait.
    """
    law = getattr(req, "stiffness_law", "deviation")
    if law not in vs_ba.STIFFNESS_LAWS:
        raise InputError(f"--stiffness-law {law!r} unknown; allowed: "
                         f"{', '.join(vs_ba.STIFFNESS_LAWS)}")
    liftoff = getattr(req, "liftoff", None) or "template"
    if liftoff not in LIFTOFF_RULES:
        raise InputError(f"--liftoff {liftoff!r} unknown; allowed: {', '.join(LIFTOFF_RULES)}")
    gait, pushes = check_request(req, library, "vs-ba")
    extra: dict[str, Any] = {}
    blend = getattr(req, "switch_blend", None)  # an open choice (VSBASettings); None: default
    if blend is not None:
        extra["switch_blend"] = float(blend)
    ds_control = getattr(req, "ds_control", None)  # VSBASettings.ds_control; None: default
    if ds_control is not None:
        if ds_control not in vs_ba.DS_CONTROLS:
            raise InputError(f"--ds-control {ds_control!r} unknown; allowed: "
                             f"{', '.join(vs_ba.DS_CONTROLS)}")
        extra["ds_control"] = str(ds_control)
    if getattr(req, "gravity_fade", None) is not None:
        extra["gravity_fade"] = bool(req.gravity_fade)
    if getattr(req, "contact_limits", None) is not None:
        extra["contact"] = bool(req.contact_limits)
    bilateral = getattr(req, "bilateral_feet", None)  # None: pinned (section 7.1.2)
    if bilateral is not None:
        extra["unilateral"] = not bool(bilateral)
    for name in ("stiffness_max", "decoder_tolerance"):
        if getattr(req, name, None) is not None:
            extra[name] = float(getattr(req, name))
    settings = VSBASettings(stiffness_control=bool(getattr(req, "stiffness_control", True)),
                            law=law, torque_limit=float(req.torque_limit), liftoff=liftoff,
                            **extra)
    if settings.gravity_fade and (settings.ds_control == "pd"
                                  or (settings.ds_control == "fl" and settings.contact)):
        raise InputError(f"--gravity-fade has no effect with --ds-control {settings.ds_control}"
                         f"{' and contact limits' if settings.contact else ''}; allowed with "
                         "--ds-control pd-gravity, or fl with --no-contact-limits")
    spec = {
        "gait": gait.id,
        "robot": {"preset": "table_2_3", "actuation": "under",
                  "biarticular": {"kappa": settings.kappa, "r": settings.r},
                  "variable_stiffness": True},
        "feet": "unilateral" if settings.unilateral else "pinned",
        "controller": {"name": "vs-ba", "gains": "eq-7.37",
                       "stiffness_control": settings.stiffness_control,
                       "stiffness_law": settings.law, "C": settings.c,
                       "liftoff": settings.liftoff, "ds_control": settings.ds_control,
                       "gravity_fade": settings.gravity_fade,
                       **({"contact_limits": True} if settings.contact else {})},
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
    }
    return Prepared(spec, gait, settings, pushes)


def _arrays(run: Any) -> dict[str, tuple[np.ndarray, str]]:
    """The run's datasets with their units (docs/library-format.md)."""
    smp = run.samples
    rad5 = ",".join(["rad"] * 5)
    xu = rad5 + "," + ",".join(["rad/s"] * 5)
    return {
        "t": (smp["t"], "s"),
        "x": (smp["x"].reshape(-1, 10), xu),
        "mode": (smp["mode"], "1"),
        "cmode": (smp["cmode"], "1"),
        "u": (smp["u"].reshape(-1, 4), "Nm"),
        "u_raw": (smp["u_raw"].reshape(-1, 4), "Nm"),
        "u_ba": (smp["u_ba"].reshape(-1, 2), "N/m,N/m"),
        "p_ratio": (smp["p"].reshape(-1, 2), "1,1"),
        "tau_spring": (smp["tau"].reshape(-1, 5), "Nm"),
        "grf_stance": (smp["R_st"].reshape(-1, 2), "N,N"),
        "grf_rear": (smp["lam"].reshape(-1, 2), "N,N"),
        "com": (smp["com"].reshape(-1, 2), "m,m"),
        "swing_foot": (smp["swing_foot"].reshape(-1, 2), "m,m"),
        "stance": (smp["stance"], "m"),
        "q_ref": (smp["q_ref"].reshape(-1, 5), "rad"),
        "qd_ref": (smp["qd_ref"].reshape(-1, 5), "rad/s"),
        "error": (smp["y"].reshape(-1, 4), "rad"),
        "u_template": (smp["u_template"].reshape(-1, 5), "N/m,N*m/rad,N/m,N/m,N/m"),
        "x0": (run.x0, xu),
    }


def vsba_entry(prep: Prepared, progress: Progress | None = None) -> Entry:
    """Simulate a prepared request and build its ``run/vs-ba`` entry."""
    return run_entry(prep, VSBALoop, vsba_metrics, _arrays, SUBKIND, 4,
                     "x: rad, rad/s (relative to the stance foot; front foot in double "
                     "stance); u: Nm; u_ba: N/m; com, swing_foot: world m", progress)


def simulate_vsba(req: Any, library: Any, force: bool = False,
                  progress: Progress | None = None) -> tuple[Entry, bool]:
    """Get a ``--controller vs-ba`` run from the library or simulate and store it.

    Parameters
    ----------
    req : RunRequest
        ``controller="vs-ba"``.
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
    prep = prepare_vsba(req, library)
    return library.get_or_compute("run", SUBKIND, prep.spec, lambda: vsba_entry(prep, progress),
                                  force=force)


__all__ = [
    "DS",
    "SS",
    "SUBKIND",
    "Prepared",
    "VSBALoop",
    "VSBARun",
    "VSBASettings",
    "prepare_vsba",
    "simulate_vsba",
    "vsba_entry",
    "vsba_metrics",
]
