"""The fully actuated 5-link robot tracking a SLIP-SL template (thesis sections 2.3-2.4).

Two modes on the generic hybrid engine (:mod:`bipedcli.simulate.hybrid`), the controller of
:mod:`bipedcli.control.task_fl` compiled with the dynamics (:mod:`bipedcli.codegen`):

``single_stance``
    Pinned stance foot, eq. 2.7, control eqs. 2.29-2.32 (CoM, swing foot, trunk).
``double_stance``
    One foot pinned (ankle actuated; the rear foot by default, see ``ds_ankle``), the other a
    point contact held by the constraint (eqs. 2.12-2.15), control eqs. 2.33-2.41 (CoM and
    trunk). Torques: by default the contact-respecting member of eq. 2.41's family
    (:func:`bipedcli.control.task_fl.contact_allocation`: both feet loaded, CoP inside the
    actuated foot, torques within the limit, least W-cost); ``ds_allocation="pinv"`` is eq.
    2.41 as printed.

Reference (the template, time-indexed)
    The stored SLIP-SL gait (kind ``gait/slipsl``) evaluated from its collocation polynomials
    on a fine grid (``samples`` per phase; linear interpolation between samples): CoM
    position and velocity (eqs. 2.1-2.6), swing foot (single stance), accelerations by
    differentiating the sampled velocities (feed-forward option only). The template walks
    in world coordinates: its cycle (single stance ``T1`` then double stance ``T2``) repeats
    every ``T = T1 + T2`` with positions shifted by the step length ``L``; its k-th single
    stance has the stance foot at ``x = k L`` (the stored frame: stance foot at 0, swing
    foot from ``-L`` to ``L``).
Phase switching (section 2.3)
    * single -> double stance: the robot's swing foot reaches the ground (``y = 0``, moving
      down, at least ``arm_fraction * T1`` into the step and ahead of the stance foot);
      inelastic impact (eq. 2.11, :meth:`FiveLinkModel.impact`). ``ds_ankle="rear"``
      (default): no relabelling, the rear leg stays the "stance" leg with the ankle
      actuator; ``"front"``: relabelled at the impact as section 2.1.3 says, the front foot
      carries the ankle actuator.
    * double -> single stance: when the *template* enters single stance (time ``(k+1) T``;
      if the robot touched down later than that, ``min_ds`` after its touch-down). The front
      leg becomes the stance leg (``rear``: relabelling, eq. 3.8, velocities continuous) and
      the controller lifts the rear foot by tracking the template's swing foot.
    * a foot whose normal force is already negative when a mode starts (e.g. the front foot
      right after the impact) stops the run: the engine only detects zero crossings.
    * if the robot's swing foot has not landed when the template's swing ends, its
      reference stays at the template's foothold horizontally (``x = L``, ``xdot = 0``: the
      template's front foot rests there in double stance) and keeps descending at the
      template's touch-down vertical velocity, so the robot's foot still reaches the ground
      (our choice; the thesis does not say). Continuing the foot forward at the touch-down
      velocity, as earlier versions did, drove the swing leg past the foothold: on the slow
      trajectory-A optimum (0.383 s single stance) the foot landed 0.375 m ahead instead of
      0.25 m with the swing leg still rotating at 5 rad/s, and no admissible double-stance
      torques existed after that impact (the robot fell at the first double stance).
Initial state (matched to the template at lift-off, t = 0)
    ``q0`` solves the five task equations ``x_t,ss(q) = [x_G*(0), xi*(0), theta5_des]``
    (CoM and swing foot of the template, trunk upright) by Newton's method from a bent-knee
    guess (knees flexed forward, ``theta_shank - theta_thigh > 0``); ``qdot0 =
    J_t,ss(q0)^-1 [xdot_G*(0), xidot*(0), 0]``. The robot starts in single stance.
Falls (stop events)
    hip below ``hip_min``, ``|theta5| > torso_max``, a foot loses its ground contact force
    (stance foot normal force below 0 in either phase, front-foot normal force below 0 in
    double stance), swing foot more than 2 cm below the ground, no touch-down within
    ``max_swing_factor * T1`` past the template's touch-down.
Centre of pressure
    Of the ankle-actuated foot (stance foot; in double stance the ``ds_ankle`` foot),
    relative to its ankle: ``x_cop = -u_ankle / R_y`` (moment balance of the massless foot;
    ``R_y`` its own normal force, in double stance the total minus the other foot's). The
    foot is ``foot_length`` long with the ankle at ``ankle_position`` from the heel (default
    0.30 m, ankle in the middle). The other foot in double stance is a point contact at its
    ankle (no torque, cannot tip). :func:`support_cop` adds the combined CoP of both feet.
"""

from __future__ import annotations

import copy
import math
import time
from bisect import bisect_left
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.codegen import compile_functions
from bipedcli.control import task_fl
from bipedcli.control.task_fl import TaskFLGains
from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.simulate.events import Event, EventRecord
from bipedcli.simulate.hybrid import HybridSystem, Mode, SimOptions, Simulator
from bipedcli.simulate.result import SimResult
from bipedcli.simulate.validate import check_run_length, check_torque_limit
from bipedcli.store import Entry

SS, DS = "single_stance", "double_stance"
MODES = (SS, DS)
#: Which foot carries the ankle actuator in double stance (``TrackingSettings.ds_ankle``).
DS_ANKLE = ("rear", "front")
#: Double-stance allocation (``TrackingSettings.ds_allocation``).
DS_ALLOCATIONS = ("contact", "pinv")
#: Single-stance torque choices (``TrackingSettings.ss_allocation``).
SS_ALLOCATIONS = ("fl", "cop")
#: The robot's swing-foot reference once the template's foot has landed and the robot's has
#: not (:meth:`SlipslReference.swing_foot`): held at the foothold, descending vertically.
SWING_AFTER_TOUCHDOWN = "foothold-descend"
#: Integrator defaults of task-fl runs (the thesis: ode45, atol 1e-8).
DEFAULT_OPTIONS = SimOptions(method="RK45", rtol=1e-6, atol=1e-8, max_step=2e-3,
                             output_dt=1e-3, min_dwell=1e-6)


# ---------------------------------------------------------------------- reference
class SlipslReference:
    """Time-indexed SLIP-SL reference in world coordinates (see the module docstring).

    Parameters
    ----------
    entry : Entry
        A ``gait/slipsl`` entry.
    samples : int
        Samples per phase of the fine table (both ends included).

    Attributes
    ----------
    T1, T2, T : float
        Single stance, double stance and step duration [s].
    L : float
        Step length [m].
    samples : int
        Samples per phase of the tables.
    """

    def __init__(self, entry: Entry, samples: int = 4001) -> None:
        from bipedcli.models import slipsl
        from bipedcli.optimize.slipsl.trajectory import (
            model_params,
            result_from_entry,
            step_length,
        )

        if entry.kind != "gait" or entry.subkind != "slipsl":
            raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}; "
                             "task-fl tracks a SLIP-SL gait (gait/slipsl)")
        model = slipsl()
        res = result_from_entry(entry)
        p = model_params(res)
        self.L = step_length(res)
        ss, ds = res.phases
        self.samples = int(samples)
        self.T1, self.T2 = float(ss.T), float(ds.T)
        self.T = self.T1 + self.T2
        t1 = np.linspace(ss.t0, ss.t0 + ss.T, samples)
        x1 = np.atleast_2d(ss.evaluate(t1))
        q1, qd1 = x1[:, :4], x1[:, 4:]
        qdd1 = np.atleast_2d(model.rhs(x1, 0.0, p=p))[:, 4:]
        com1 = np.atleast_2d(model.com(q1, p=p))
        vcom1 = np.atleast_2d(model.com_velocity(q1, qd1, p=p))
        acom1 = np.atleast_2d(model.com_acceleration(q1, qd1, qdd1, p=p))
        foot = np.atleast_2d(model.swing_foot(q1, p=p))
        vfoot = np.atleast_2d(model.swing_foot_velocity(q1, qd1, p=p))
        afoot = np.gradient(vfoot, t1 - ss.t0, axis=0)
        t2 = np.linspace(ds.t0, ds.t0 + ds.T, samples)
        z2 = np.atleast_2d(ds.evaluate(t2))
        acom2 = np.gradient(z2[:, 2:4], t2 - ds.t0, axis=0)
        self.t_ss = t1 - ss.t0
        self.t_ds = t2 - ds.t0
        self.com_ss = np.hstack([com1, vcom1, acom1])  # (n, 6)
        self.com_ds = np.hstack([z2, acom2])
        self.foot = np.hstack([foot, vfoot, afoot])  # (n, 6), stance foot at x = 0
        self.metrics = {k: entry.metrics.get(k) for k in ("cot", "avg_speed", "step_length",
                                                          "step_time", "t_ss", "t_ds")}
        # the time grids as Python lists: bisect on them is the searchsorted of a lookup
        # without NumPy's per-call overhead (the reference is read at every evaluation)
        self._grid = {"ss": self.t_ss.tolist(), "ds": self.t_ds.tolist()}

    @staticmethod
    def _interp(tq: float, tg: list[float], tab: NDArray[np.float64]) -> NDArray:
        i = min(max(bisect_left(tg, tq) - 1, 0), len(tg) - 2)
        a = (tq - tg[i]) / (tg[i + 1] - tg[i])
        return (1.0 - a) * tab[i] + a * tab[i + 1]

    def phase(self, t: float, tol: float = 1e-9) -> int:
        """Template phase at world time t [s]: 0 single, 1 double stance (a time within
        ``tol`` [s] of a phase change counts as the phase that starts there)."""
        tau = (t + tol) - math.floor((t + tol) / self.T) * self.T
        return 0 if tau < self.T1 else 1

    def com(self, t: float) -> NDArray[np.float64]:
        """CoM ``[x, y, vx, vy, ax, ay]`` (world; m, m/s, m/s^2) at time t [s]."""
        j = math.floor(t / self.T)
        tau = t - j * self.T
        if tau < self.T1:
            out = self._interp(tau, self._grid["ss"], self.com_ss)
        else:
            out = self._interp(tau - self.T1, self._grid["ds"], self.com_ds)
        out[0] += j * self.L
        return out

    def swing_foot(self, t: float, k: int) -> NDArray[np.float64]:
        """Swing foot ``[x, y, vx, vy, ax, ay]`` (world) of template step k at time t [s].

        After the template's touch-down (``tau > T1``): held at the foothold horizontally
        (``x = L``, ``vx = 0``) and descending at the template's touch-down vertical velocity
        (module docstring)."""
        tau = t - k * self.T
        if tau <= self.T1:
            out = self._interp(max(tau, 0.0), self._grid["ss"], self.foot)
        else:
            td = self.foot[-1]
            dt = tau - self.T1
            out = np.array([td[0], td[1] + td[3] * dt, 0.0, td[3], 0.0, 0.0])
        out[0] += k * self.L
        return out


# ---------------------------------------------------------------------- closed loop
@dataclass(frozen=True)
class TrackingSettings:
    """Settings of a task-fl run (SI units, radians).

    Attributes
    ----------
    gains : TaskFLGains
        Table 2.2 by default.
    weights : tuple of float
        Diagonal of W (eq. 2.41), joint order of ``JOINT_NAMES``.
    theta5_des : float
        Trunk reference [rad] (0 = upright in our convention; thesis: pi in its own).
    feedforward : bool
        Add the template's acceleration to eqs. 2.32/2.40 (not in the thesis).
    torque_limit : float
        Saturation of every joint [Nm].
    foot_length, ankle_position : float
        Foot [m] and the ankle's distance from the heel [m].
    hip_min, torso_max : float
        Fall thresholds [m], [rad].
    arm_fraction : float
        Touch-down counts after this fraction of ``T1`` into the step.
    min_progress : float
        Swing foot ahead of the stance foot before a touch-down counts [m].
    min_ds : float
        Shortest double stance when the robot lands after the template lifted off [s].
    max_swing_factor : float
        A step with no touch-down ``max_swing_factor * T1`` after the template's is a fall.
    ds_ankle : {"rear", "front"}
        Which foot keeps the ankle actuator (the model's stance leg) in double stance:
        ``rear`` (default) -- relabelled at lift-off, the rear foot keeps the ankle until it
        leaves the ground; ``front`` -- the legs are relabelled at the impact as thesis
        section 2.1.3 says (after eq. 2.11), so the new (front) foot carries ``u_ankle`` and
        the rear foot is the point contact that lifts off. A point-contact rear foot cannot
        take a combined CoP of both feet behind the rear ankle: on the slow trajectory-A
        optimum (0.383 s single stance) it reaches 0.067 m behind it and ``front`` falls at
        the second double stance (rear foot unloaded); on the shipped trajectory A (combined
        CoP 0.035-0.18 m ahead of the rear ankle) both choices walk.
    weighting : {"generalized", "joint"}
        What the diagonal W of eq. 2.41 weights: the generalized forces ``S u`` (as printed)
        or the joint torques ``u`` (:data:`bipedcli.control.task_fl.WEIGHTINGS`).
    ds_allocation : {"contact", "pinv"}
        Double stance: ``contact`` -- among the torques giving eq. 2.39's motion the one of
        least W-cost that keeps both feet loaded, the CoP in the ankle-actuated foot and the
        torques within the limit (:func:`bipedcli.control.task_fl.contact_allocation`);
        ``pinv`` -- eq. 2.41 as printed (the unconstrained minimum of the same cost).
    cop_margin : float
        With ``contact``, the CoP is kept this far inside the foot's edges [m].
    min_normal_force : float
        With ``contact``, the least normal force on either foot [N].
    friction : float or None
        With ``contact``, keep both feet's ground forces in this friction cone (None: no
        limit; the thesis models no friction).
    ss_allocation : {"fl", "cop"}
        Single stance: ``fl`` -- eq. 2.31 as printed (five tasks fix the five torques; the
        CoP goes wherever the tasks need it); ``cop`` -- the torques whose task
        accelerations are closest to eq. 2.32's in the ``task_weights`` norm subject to the
        stance foot loaded, its CoP ``cop_margin`` inside the foot and ``|u| <=
        torque_limit`` (:func:`bipedcli.control.task_fl.cop_allocation`; eq. 2.31 whenever
        eq. 2.31 satisfies them). Not in the thesis.
    task_weights : tuple of float
        With ``cop``, the diagonal of ``W_t`` on the task-acceleration errors of CoM x, y
        [m/s^2], swing foot x, y [m/s^2] and trunk [rad/s^2]: which tasks give way when the
        foot cannot supply eq. 2.31's ankle torque.
    """

    gains: TaskFLGains = field(default_factory=lambda: task_fl.parse_gains(None))
    weights: tuple[float, ...] = (1.0,) * 5
    theta5_des: float = 0.0
    feedforward: bool = False
    torque_limit: float = 200.0
    foot_length: float = 0.30
    ankle_position: float = 0.15
    hip_min: float = 0.5
    torso_max: float = 1.0
    arm_fraction: float = 0.3
    min_progress: float = 0.02
    min_ds: float = 1e-3
    max_swing_factor: float = 1.0
    ds_ankle: str = "rear"
    weighting: str = "generalized"
    ds_allocation: str = "contact"
    cop_margin: float = 0.01
    min_normal_force: float = 10.0
    friction: float | None = None
    ss_allocation: str = "cop"
    task_weights: tuple[float, ...] = (1.0,) * 5

    def __post_init__(self) -> None:
        if self.ss_allocation not in SS_ALLOCATIONS:
            raise InputError(f"ss_allocation {self.ss_allocation!r}: use one of "
                             f"{', '.join(SS_ALLOCATIONS)}")
        tw = self.task_weights
        if len(tw) != 5 or not all(math.isfinite(v) and v > 0 for v in tw):
            raise InputError(f"task weights {','.join(map(str, tw))}: five numbers > 0 "
                             "(CoM x, CoM y, swing x, swing y, trunk)")
        if self.ds_ankle not in DS_ANKLE:
            raise InputError(f"ds_ankle {self.ds_ankle!r}: use one of {', '.join(DS_ANKLE)}")
        if self.ds_allocation not in DS_ALLOCATIONS:
            raise InputError(f"ds_allocation {self.ds_allocation!r}: use one of "
                             f"{', '.join(DS_ALLOCATIONS)}")
        if self.weighting not in task_fl.WEIGHTINGS:
            raise InputError(f"weighting {self.weighting!r}: use one of "
                             f"{', '.join(task_fl.WEIGHTINGS)}")
        half = 0.5 * self.foot_length
        if not (0.0 <= self.cop_margin < half and self.min_normal_force >= 0.0):
            raise InputError(f"cop_margin must be in [0, {half}) m and min_normal_force >= 0 N")
        if self.friction is not None and not (math.isfinite(self.friction)
                                              and self.friction > 0):
            raise InputError(f"friction {self.friction!r}: a coefficient > 0, or None")

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (without the gains: see ``task_fl.describe``)."""
        d = {k: v for k, v in self.__dict__.items() if k not in ("gains", "weights")}
        if d["ss_allocation"] == "fl":  # spec (cache key) of runs made before the option
            del d["ss_allocation"], d["task_weights"]
        else:
            d["task_weights"] = [float(v) for v in d["task_weights"]]
        return {k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
                for k, v in d.items()}


_FNS: dict[tuple, dict[str, Any]] = {}


def compiled(model: FiveLinkModel) -> dict[str, Any]:
    """Compiled task-fl closed-loop functions of a model (cached per parameters)."""
    key = (repr(model.variant), tuple(sorted(model.params.items())))
    if key not in _FNS:
        fns = task_fl.build_task_fl(model)
        names = ["ss_rhs", "ds_rhs", "ss_aux", "ds_aux", "ss_guard", "ds_guard", "ds_rhs_u",
                 "ds_aux_u", "ds_guard_u", "ds_family", "ss_rhs_u", "ss_aux_u", "ss_guard_u",
                 "ss_family", "ss_alloc", "ds_alloc", "ds_alloc_friction"]
        comp = compile_functions([fns[k] for k in names])
        out: dict[str, Any] = dict(zip(names, comp, strict=True))
        out["gamma"], out["task_ss"] = fns["gamma"], fns["task_ss"]
        out["ss_inverse"] = fns["ss_inverse"]
        _FNS[key] = out
    return _FNS[key]


@dataclass
class Segment:
    """One mode interval: start time [s], mode, robot step k, stance foot world x [m]."""

    t: float
    mode: str
    k: int
    x_st: float
    t_lift: float = math.inf


@dataclass
class TrackingResult:
    """Engine result plus the supervisor's record (segments, events as dicts)."""

    sim: SimResult
    segments: list[Segment]
    events: list[dict[str, Any]]
    x0: NDArray[np.float64]
    wall_time: float
    cpu_time: float

    @property
    def walked(self) -> bool:
        """Completed the requested duration."""
        return self.sim.outcome == "completed"

    @property
    def fall(self) -> str | None:
        """Why the run stopped (None if it walked)."""
        return None if self.walked else self.sim.reason


class TrackingLoop:
    """The robot tracking a SLIP-SL reference with task-space feedback linearization.

    Parameters
    ----------
    model : FiveLinkModel
        Pinned, fully actuated robot (Table 2.3).
    reference : SlipslReference
        The template.
    settings : TrackingSettings
        Gains, W, limits.
    options : SimOptions, optional
        Integrator settings (default :data:`DEFAULT_OPTIONS`).
    compiled_allocation : bool
        Solve the allocations' QPs in generated code (``ss_alloc``/``ds_alloc`` of
        :func:`bipedcli.control.task_fl.build_task_fl`), falling back to the Python
        allocation where that needs two or more active rows or a relaxed level; False:
        the Python allocation at every evaluation (the previous engine, for comparisons).
    """

    def __init__(self, model: FiveLinkModel, reference: SlipslReference,
                 settings: TrackingSettings | None = None,
                 options: SimOptions | None = None, compiled_allocation: bool = True) -> None:
        task_fl.check_model(model)
        self.model = model
        self.ref = reference
        self.s = settings or TrackingSettings()
        self.options = options or DEFAULT_OPTIONS
        self.f = compiled(model)
        self.P = task_fl.pack_p(np.zeros(task_fl.N_REF), self.s.gains, self.s.theta5_des,
                                self.s.feedforward, self.s.torque_limit, self.s.weights,
                                self.s.weighting)
        self.seg = Segment(0.0, SS, 0, 0.0)
        self.segments: list[Segment] = []
        self._stop: str | None = None
        self._progress: Callable[[float, float], Any] | None = None
        self._duration = 0.0
        self._last_torques: tuple[tuple, tuple[NDArray[np.float64], int]] | None = None
        self.compiled_allocation = compiled_allocation
        s = self.s
        #: settings of the compiled allocations (:data:`bipedcli.control.task_fl.Q_LAYOUT`)
        self.Q = np.zeros(task_fl.N_Q)
        self.Q[task_fl.Q_LAYOUT["heel"]] = -s.ankle_position + s.cop_margin
        self.Q[task_fl.Q_LAYOUT["toe"]] = s.foot_length - s.ankle_position - s.cop_margin
        self.Q[task_fl.Q_LAYOUT["f_min"]] = s.min_normal_force
        self.Q[task_fl.Q_LAYOUT["u_max"]] = s.torque_limit
        self.Q[task_fl.Q_LAYOUT["mu"]] = 0.0 if s.friction is None else s.friction
        self.Q[task_fl.Q_LAYOUT["task_weights"]] = s.task_weights
        self._alloc = {"ss": self.f["ss_alloc"],
                       "ds": self.f["ds_alloc" if s.friction is None else "ds_alloc_friction"]}
        #: evaluations whose allocation ran in generated code / in Python
        self.alloc_counts = {"compiled": 0, "python": 0}
        #: Dormand–Prince attempts in one compiled call / redone in Python (an allocation
        #: outside the compiled QP's reach)
        self.step_counts = {"compiled": 0, "python": 0}
        #: ``RK45`` (and ``RK45C``) runs as ``RK45C`` on the compiled closed-loop step (same
        #: method and step control, equal to round-off; :mod:`bipedcli.simulate.tracking_fns`)
        self.compiled_step = compiled_allocation and self.options.method in ("RK45", "RK45C")
        self._bound: list[tuple[list, list]] = []

    # -------------------------------------------------------------- reference in P
    def ref_vector(self, t: float, seg: Segment) -> NDArray[np.float64]:
        """Reference relative to the segment's stance foot (:data:`task_fl.REF_NAMES`)."""
        r = np.empty(task_fl.N_REF)
        r[0:6] = self.ref.com(t)
        r[6:12] = self.ref.swing_foot(t, seg.k)
        r[0] -= seg.x_st
        r[6] -= seg.x_st
        return r

    def _P(self, t: float, seg: Segment) -> NDArray[np.float64]:
        self.P[task_fl.P_LAYOUT["ref"]] = self.ref_vector(t, seg)
        return self.P

    # -------------------------------------------------------------- initial state
    def initial_state(self) -> NDArray[np.float64]:
        """Robot state matching the template at lift-off (module docstring)."""
        c = self.ref.com(0.0)
        ft = self.ref.swing_foot(0.0, 0)
        target = np.array([c[0], c[1], ft[0], ft[1], self.s.theta5_des])
        task = self.f["task_ss"]
        pr = self.model.params
        hip = np.array([c[0], c[1] - 0.06])  # guess: the CoM is a few cm above the hip
        found = None
        for bend in (0.05, 0.15, 0.3, 0.5):
            q = _leg_guess(hip, ft[:2], pr, bend, self.s.theta5_des)
            for _ in range(60):
                xt, J = (np.asarray(v, dtype=float) for v in task(q))
                res = xt.reshape(-1) - target
                if np.max(np.abs(res)) < 1e-13:
                    break
                q = q - np.linalg.solve(J, res)
            xt, J = (np.asarray(v, dtype=float) for v in task(q))
            phi = np.asarray(self.model.joint_angles(q)).reshape(-1)
            if np.max(np.abs(xt.reshape(-1) - target)) < 1e-9 and phi[1] > 0 and phi[3] > 0:
                found = q
                break
        if found is None:
            raise InputError(
                "cannot place the robot on the template's start: no inverse kinematics "
                f"solution with both knees flexed forward (template CoM ({c[0]:.3f}, "
                f"{c[1]:.3f}) m, swing foot ({ft[0]:.3f}, {ft[1]:.3f}) m, stance foot at 0; "
                "out of the Table 2.3 robot's reach?)")
        q = found
        qd = np.linalg.solve(J, np.array([c[2], c[3], ft[2], ft[3], 0.0]))
        return np.concatenate([q, qd])

    def template_demand(self, n: int = 201) -> dict[str, NDArray[np.float64]]:
        """What perfect tracking of the template's single stance would need (eq. 2.31).

        In single stance the five tasks fix the robot's motion: ``q(t)`` solves
        ``x_t,ss(q) = [x_G*(t), xi*(t), theta5_des]``, ``qdot`` and ``qddot`` follow from the
        template's velocities and accelerations, and eq. 2.31 without PD terms gives the
        torques, hence the CoP; no gains or allocation can change them. Compare with the
        CoP of the template's CoM motion alone, ``x_G - y_G a_x / (a_y + g)`` (no angular
        momentum about the CoM).

        Parameters
        ----------
        n : int
            Samples over the template's single stance.

        Returns
        -------
        dict
            ``tau`` [s], ``cop`` [m from the ankle], ``u`` (n, 5) [Nm], ``R`` (n, 2) [N],
            ``cop_com`` [m], ``a_swing`` (n,) swing-foot acceleration magnitude [m/s^2].
        """
        task, inv = self.f["task_ss"], self.f["ss_inverse"]
        g = self.model.params["g"]
        q = self.initial_state()[:5]
        taus = np.linspace(0.0, self.ref.T1, n)
        out = {"tau": taus, "cop": np.empty(n), "u": np.empty((n, 5)), "R": np.empty((n, 2)),
               "cop_com": np.empty(n), "a_swing": np.empty(n)}
        for i, tau in enumerate(taus):
            c, ft = self.ref.com(float(tau)), self.ref.swing_foot(float(tau), 0)
            target = np.array([c[0], c[1], ft[0], ft[1], self.s.theta5_des])
            for _ in range(50):
                xt, J = (np.asarray(v, dtype=float) for v in task(q))
                res = xt.reshape(-1) - target
                if np.max(np.abs(res)) < 1e-12:
                    break
                q = q - np.linalg.solve(J, res)
            J = np.asarray(task(q)[1], dtype=float)
            qd = np.linalg.solve(J, np.array([c[2], c[3], ft[2], ft[3], 0.0]))
            a_t = np.array([c[4], c[5], ft[4], ft[5], 0.0])
            u, cop, R = (np.asarray(v, dtype=float).reshape(-1) for v in inv(np.r_[q, qd], a_t))
            out["u"][i], out["cop"][i], out["R"][i] = u, cop[0], R
            out["cop_com"][i] = c[0] - c[1] * c[4] / (c[5] + g)
            out["a_swing"][i] = float(np.hypot(ft[4], ft[5]))
        return out

    # -------------------------------------------------------------- modes
    def allocated(self, name: str) -> bool:
        """Whether mode ``name``'s torques come from a Python allocation (see :meth:`torques`)."""
        return (self.s.ds_allocation == "contact") if name == "ds" else (
            self.s.ss_allocation == "cop")

    def torques(self, name: str, x: NDArray[np.float64], P: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], int]:
        """Unsaturated torques [Nm] of mode ``name`` and the allocation status.

        Double stance: eq. 2.41 (``ds_allocation="pinv"``, status -1) or the
        contact-respecting member of its family (``"contact"``,
        :func:`bipedcli.control.task_fl.contact_allocation`, status 0-3 of
        :data:`bipedcli.control.task_fl.ALLOCATION_STATUS`). Single stance: eq. 2.31
        (``ss_allocation="fl"``, status -1) or the CoP-constrained torques (``"cop"``,
        :func:`bipedcli.control.task_fl.cop_allocation`, status 0-2 of
        :data:`bipedcli.control.task_fl.SS_ALLOCATION_STATUS`).
        """
        # the integrator evaluates the guards at the point of its last right-hand side
        key = (name, P.tobytes(), x.tobytes())
        if self._last_torques is not None and self._last_torques[0] == key:
            return self._last_torques[1]
        out = self._torques(name, x, P)
        self._last_torques = (key, out)
        return out

    def _torques(self, name: str, x: NDArray[np.float64], P: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], int]:
        s = self.s
        if self.compiled_allocation and self.allocated(name):
            u, ok = self._alloc[name].fast(x, P, self.Q)
            if ok[0] > 0.5:  # all constraints met with at most one active row: status 0
                self.alloc_counts["compiled"] += 1
                return u.copy(), 0
        self.alloc_counts["python"] += int(self.allocated(name))
        heel = -s.ankle_position + s.cop_margin
        toe = s.foot_length - s.ankle_position - s.cop_margin
        fam = (np.array(v, dtype=float) for v in self.f[f"{name}_family"].fast(x, P))
        if name == "ss":
            u_fl, A, c, xdd_d = fam
            if s.ss_allocation != "cop":
                return u_fl, -1
            return task_fl.cop_allocation(u_fl, A.reshape(5, 5), c, xdd_d,
                                          np.asarray(s.task_weights), heel, toe,
                                          s.torque_limit, self.model.mass,
                                          self.model.params["g"], s.min_normal_force)
        u_p, u_m, B, F, W = fam
        if s.ds_allocation != "contact":
            return u_p, -1
        u, _, status = task_fl.contact_allocation(u_m, B.reshape(5, 2), F, W.reshape(5, 5),
                                                  heel, toe, s.torque_limit,
                                                  s.min_normal_force, s.friction)
        return u, status

    def _rhs(self, name: str) -> Any:
        if self.allocated(name):
            fu = self.f[f"{name}_rhs_u"]

            def rhs_u(t: float, x: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray:
                P = self._P(t, self.seg)
                return fu.fast(x, P, self.torques(name, x, P)[0]).copy()

            return rhs_u
        fn = self.f[f"{name}_rhs"]

        def rhs(t: float, x: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray:
            return fn.fast(x, self._P(t, self.seg)).copy()

        return rhs

    def _compiled_loop(self) -> dict[str, dict[str, Any]]:
        """:func:`bipedcli.simulate.tracking_fns.step_functions` of this loop."""
        from bipedcli.simulate.tracking_fns import step_functions

        return step_functions(self.f, self.ref.samples,
                              {m: self.allocated(m) for m in ("ss", "ds")},
                              self.s.friction is not None)

    def _loop_params(self) -> NDArray[np.float64]:
        """A fresh ``S`` vector of :mod:`bipedcli.simulate.tracking_fns` (k and x_st zero)."""
        from bipedcli.simulate import tracking_fns as tf

        S = np.zeros(tf.n_s(self.ref.samples))
        p0 = tf.N_SEG + task_fl.N_P
        S[tf.N_SEG:p0] = self.P
        S[p0:p0 + task_fl.N_Q] = self.Q
        S[p0 + task_fl.N_Q:] = tf.reference_data(self.ref)
        return S

    def _stepper(self, name: str) -> Any:
        """``Mode.stepper`` factory of mode ``name``: one compiled call per attempt
        (:func:`bipedcli.simulate.tracking_fns.step_functions`), the attempt redone in Python
        (:func:`bipedcli.simulate.rk45c.numpy_stepper`) where the compiled step is not finite
        (an allocation it does not solve)."""
        from bipedcli.simulate.rk45c import numpy_stepper

        fn = self._compiled_loop()[name]["step"]
        rhs = self._rhs(name)

        def factory(rtol: float, atol: float, w: NDArray[np.float64]) -> Any:
            nx = 10
            S = self._loop_params()
            ins = [np.zeros(1), np.zeros(nx), np.zeros(nx), np.zeros(1), S,
                   np.array([rtol, atol])]
            outs = [np.zeros(nx), np.zeros(7 * nx), np.zeros(4 * nx), np.zeros(1)]
            run = copy.copy(fn).bound(outs, *ins)
            self._bound.append((ins, outs))  # the kernel holds raw pointers to them
            tb, xb, fb, hb = ins[:4]
            y_new, K, Qd, err = outs
            K2, Q2 = K.reshape(7, nx), Qd.reshape(4, nx)
            python_step = numpy_stepper(lambda t, x: rhs(t, x, w), rtol, atol)
            counts = self.step_counts

            def step(t: float, x: NDArray[np.float64], f: NDArray[np.float64], h: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                NDArray[np.float64], float]:
                seg = self.seg
                S[0], S[1] = seg.k, seg.x_st
                tb[0], hb[0] = t, h
                xb[:] = x
                fb[:] = f
                run()
                e = err.item()
                if math.isfinite(e):
                    counts["compiled"] += 1
                    return y_new, K2, Q2, e
                counts["python"] += 1
                return python_step(t, x, f, h)

            return step

        return factory

    def _guard_values(self, name: str, t: float, x: NDArray[np.float64]) -> NDArray:
        P = self._P(t, self.seg)
        if self.allocated(name):
            return np.array(self.f[f"{name}_guard_u"].fast(x, P, self.torques(name, x, P)[0]),
                            dtype=float)
        return np.array(self.f[f"{name}_guard"].fast(x, P), dtype=float)

    def _compiled_guards(self, name: str) -> Any:
        """``(t, x) -> g``: the five guard values of :meth:`_guard_values` in one compiled call
        (:func:`bipedcli.simulate.tracking_fns.step_functions`), in Python where it is NaN."""
        fn = copy.copy(self._compiled_loop()[name]["guards"])
        S = self._loop_params()
        ins = [np.zeros(1), np.zeros(10), S]
        out = np.zeros(5)
        run = fn.bound([out], *ins)
        self._bound.append((ins, [out]))
        tb, xb = ins[0], ins[1]

        def values(t: float, x: NDArray[np.float64]) -> NDArray:
            seg = self.seg
            S[0], S[1] = seg.k, seg.x_st
            tb[0] = t
            xb[:] = x
            run()
            if math.isfinite(out[0]):
                return out
            return self._guard_values(name, t, x)

        return values

    def _guards(self, name: str) -> Any:
        s = self.s
        values = (self._compiled_guards(name) if self.compiled_step
                  else lambda t, x: self._guard_values(name, t, x))

        def guards(t: float, x: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray:
            g = values(t, x).tolist()  # Python floats: the same arithmetic, less overhead
            seg = self.seg
            t_td_ref = seg.k * self.ref.T + self.ref.T1
            return np.array([
                g[0],                                  # 0 swing foot height (touch-down)
                g[1] - s.hip_min,                      # 1 hip low
                s.torso_max - abs(g[2]),               # 2 torso
                g[3],                                  # 3 stance (rear) foot normal force
                g[4],                                  # 4 front foot normal force (DS)
                g[0] + 0.02,                           # 5 swing foot 2 cm below ground
                t_td_ref + s.max_swing_factor * self.ref.T1 - t,  # 6 swing too long
                t - seg.t_lift,                        # 7 template enters single stance
            ])

        return guards

    def _touchdown(self, t: float, x: NDArray[np.float64]) -> tuple[Any, ...]:
        seg = self.seg
        q, qd = x[:5], x[5:]
        foot = np.asarray(self.model.swing_foot(q)).reshape(-1)
        if foot[0] < self.s.min_progress:  # behind the stance foot: a scuff, not a step
            self._stop = "swing foot hit the ground behind the stance foot"
        qd_plus = np.asarray(self.model.impact(q, qd)).reshape(-1)  # eq. 2.11
        t_lift = max((seg.k + 1) * self.ref.T, t + self.s.min_ds)
        info = {"x": seg.x_st + float(foot[0]), "y": float(foot[1]),
                "step_length": float(foot[0]), "template_phase": self.ref.phase(t),
                "impact_speed": float(np.linalg.norm(
                    np.asarray(self.model.swing_foot_velocity(q, qd)).reshape(-1)))}
        if self.s.ds_ankle == "front":  # relabel at the impact (section 2.1.3, eq. 3.8)
            q, qd_plus = (np.asarray(v).reshape(-1) for v in self.model.relabel(q, qd_plus))
            new = Segment(t, DS, seg.k, seg.x_st + float(foot[0]), t_lift=t_lift)
        else:
            new = Segment(t, DS, seg.k, seg.x_st, t_lift=t_lift)
        self._switch(new)
        x_new = np.concatenate([q, qd_plus])
        self._check_loaded("ds", t, x_new)
        return DS, x_new, info

    def _liftoff(self, t: float, x: NDArray[np.float64]) -> tuple[Any, ...]:
        seg = self.seg
        q, qd = x[:5], x[5:]
        if self.s.ds_ankle == "front":  # already relabelled at the touch-down
            new = Segment(t, SS, seg.k + 1, seg.x_st)
            q2, qd2 = q, qd
        else:
            foot = np.asarray(self.model.swing_foot(q)).reshape(-1)
            q2, qd2 = (np.asarray(v).reshape(-1) for v in self.model.relabel(q, qd))  # eq. 3.8
            new = Segment(t, SS, seg.k + 1, seg.x_st + float(foot[0]))
        self._switch(new)
        x_new = np.concatenate([q2, qd2])
        self._check_loaded("ss", t, x_new)
        return SS, x_new, {"x_st": new.x_st, "step": new.k,
                           "template_phase": self.ref.phase(t)}

    def _check_loaded(self, name: str, t: float, x: NDArray[np.float64]) -> None:
        """Stop if a foot's normal force is already negative when a mode starts.

        The engine's guards only catch zero crossings inside a mode, so a foot that would pull
        on the ground from the first instant of the mode (e.g. the front foot right after an
        impact) is checked here.
        """
        if self._stop is not None:
            return
        g = self._guard_values(name, t, x)
        if g[3] < 0:
            self._stop = (f"{'stance' if name == 'ss' else 'ankle-actuated'}-foot normal "
                          f"force {g[3]:.1f} N < 0 at the start of {MODES[name == 'ds']}")
        elif name == "ds" and g[4] < 0:
            self._stop = (f"{'rear' if self.s.ds_ankle == 'front' else 'front'}-foot normal "
                          f"force {g[4]:.1f} N < 0 at the start of double stance")

    def _switch(self, seg: Segment) -> None:
        self.seg = seg
        self.segments.append(seg)

    def system(self) -> HybridSystem:
        """The hybrid system (two modes, guards of :meth:`_guards`)."""
        arm = self.s.arm_fraction * self.ref.T1
        falls = [
            Event("hip_low", 1, "stop", -1, reason=f"hip below {self.s.hip_min} m"),
            Event("torso", 2, "stop", -1, reason=f"|theta5| above {self.s.torso_max} rad"),
            Event("stance_foot_unloaded", 3, "stop", -1,
                  reason="stance-foot (ankle-actuated) normal force below zero (the foot "
                         "would lift)"),
        ]
        ss_events = [
            Event("touchdown", 0, "transition", -1, reset=self._touchdown, arm_after=arm),
            *falls,
            Event("swing_foot_below_ground", 5, "stop", -1, arm_after=0.0,
                  reason="swing foot 2 cm below the ground"),
            Event("no_touchdown", 6, "stop", -1, reason="no touch-down (swing too long)"),
        ]
        other = "rear" if self.s.ds_ankle == "front" else "front"
        ds_events = [
            Event("liftoff", 7, "transition", 1, reset=self._liftoff),
            *falls,
            Event(f"{other}_foot_unloaded", 4, "stop", -1,
                  reason=f"{other}-foot normal force below zero in double stance"),
        ]
        step = self._stepper if self.compiled_step else (lambda name: None)
        return HybridSystem([
            Mode(SS, self._rhs("ss"), ss_events, guards=self._guards("ss"), stepper=step("ss")),
            Mode(DS, self._rhs("ds"), ds_events, guards=self._guards("ds"), stepper=step("ds")),
        ], on_event=self._on_event)

    def _on_event(self, rec: EventRecord) -> str | None:
        if rec.name == "touchdown" and self._progress is not None:
            self._progress(rec.t, self._duration)
        stop, self._stop = self._stop, None
        return stop

    def run(self, duration: float,
            progress: Callable[[float, float], Any] | None = None) -> TrackingResult:
        """Simulate ``duration`` seconds from :meth:`initial_state`.

        ``progress(t, duration)`` [s, s], if given, is called at every touch-down.
        """
        self._progress, self._duration = progress, duration
        x0 = self.initial_state()
        self.seg = Segment(0.0, SS, 0, 0.0)
        self.segments = [self.seg]
        options = self.options
        self._bound.clear()
        if self.compiled_step:
            from dataclasses import replace

            options = replace(options, method="RK45C")
        sim = Simulator(self.system(), options)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        res = sim.run(SS, x0, duration)
        events = [{"name": e.name, "kind": e.kind, "t": float(e.t), "mode": e.mode,
                   **{k: v for k, v in (e.info or {}).items()}} for e in res.events]
        return TrackingResult(res, list(self.segments), events, x0,
                              time.perf_counter() - wall0, time.process_time() - cpu0)

    # -------------------------------------------------------------- samples
    def samples(self, tr: TrackingResult) -> dict[str, NDArray[np.float64]]:
        """Per-sample arrays: torques, errors, CoP, forces, world points, reference."""
        sim = tr.sim
        t, X = sim.t, sim.x
        segs = tr.segments
        st = np.array([s.t for s in segs])
        n = t.size
        out = {k: np.zeros(shape) for k, shape in (
            ("u", (n, 5)), ("u_raw", (n, 5)), ("error", (n, 5)), ("cop", (n,)),
            ("R_st", (n, 2)), ("lam", (n, 2)), ("com", (n, 2)), ("foot", (n, 2)),
            ("reference", (n, 4)), ("mode", (n,)), ("step", (n,)), ("stance", (n, 2)),
            ("template_phase", (n,)), ("allocation_status", (n,)))}
        for i in range(n):
            j = max(int(np.searchsorted(st, t[i], side="left")) - 1, 0)
            seg = segs[j]
            name = "ss" if seg.mode == SS else "ds"
            P = self._P(float(t[i]), seg)
            if self.allocated(name):
                u_c, status = self.torques(name, X[i], P)
                vals = self.f[f"{name}_aux_u"].fast(X[i], P, u_c)
                out["allocation_status"][i] = status
            else:
                vals = self.f[f"{name}_aux"].fast(X[i], P)
                out["allocation_status"][i] = -1
            # the function's own buffers, copied into ``out`` before the next call
            u, u_raw, err, cop, R, lam, com, foot = (np.asarray(v).reshape(-1) for v in vals)
            out["u"][i], out["u_raw"][i], out["error"][i] = u, u_raw, err
            out["cop"][i], out["R_st"][i], out["lam"][i] = cop[0], R, lam
            out["com"][i] = com + np.array([seg.x_st, 0.0])
            out["foot"][i] = foot + np.array([seg.x_st, 0.0])
            out["reference"][i] = [P[0] + seg.x_st, P[1], P[6] + seg.x_st, P[7]]
            out["mode"][i] = 0 if seg.mode == SS else 1
            out["step"][i] = seg.k
            out["stance"][i] = [seg.x_st, 0.0]
            out["template_phase"][i] = self.ref.phase(float(t[i]))
        P_all = self.model.points(X[:, :5])
        pts = _points_world(P_all, n, out["stance"][:, 0])
        out["points"] = pts
        out["t"], out["x"] = t, X
        return out


def _leg_guess(hip: NDArray[np.float64], foot_sw: NDArray[np.float64], pr: dict[str, float],
               bend: float, theta5: float) -> NDArray[np.float64]:
    """Joint-angle guess with the hip at ``hip`` and knees flexed forward [rad]."""
    q = np.zeros(5)
    q[4] = theta5
    for (i_sh, i_th), foot in (((0, 1), np.zeros(2)), ((3, 2), np.asarray(foot_sw))):
        d = hip - foot
        a = math.atan2(d[0], d[1])  # foot -> hip line from the vertical
        lsum = pr[f"l{i_sh + 1}"] + pr[f"l{i_th + 1}"]
        delta = math.acos(min(float(np.linalg.norm(d)) / lsum, 1.0)) + bend
        q[i_sh], q[i_th] = a + delta, a - delta  # shank leans more forward: knee flexed
    return q


def _points_world(P_all: Any, n: int, x_st: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 6, 2) world points from ``FiveLinkModel.points`` output (dict or array)."""
    from bipedcli.models.biped import POINT_NAMES

    if isinstance(P_all, dict):
        arr = np.stack([np.atleast_2d(P_all[k]) for k in POINT_NAMES], axis=1)
    else:
        arr = np.asarray(P_all).reshape(n, 6, 2)
    arr = arr.reshape(n, 6, 2).copy()
    arr[:, :, 0] += x_st[:, None]
    return arr


# ---------------------------------------------------------------------- metrics
def tracking_metrics(model: FiveLinkModel, ref: SlipslReference, s: TrackingSettings,
                     tr: TrackingResult, smp: dict[str, NDArray[np.float64]]
                     ) -> dict[str, Any]:
    """Scalar metrics of a task-fl run (SI units; see docs/simulate-taskfl.md)."""
    import casadi as ca

    t, X = smp["t"], smp["x"]
    qs = ca.SX.sym("q", 5)
    Jphi = np.asarray(ca.Function("J", [qs], [ca.jacobian(model.fn.joint_angles(
        qs, model.p_default), qs)])(np.zeros(5)))
    rates = X[:, 5:] @ Jphi.T  # joint angle rates, JOINT_NAMES order
    power = smp["u"] * rates
    weight = model.mass * model.params["g"]
    t_end = float(tr.sim.t_end)
    dist = float(smp["com"][-1, 0] - smp["com"][0, 0]) if t.size > 1 else 0.0
    abs_work = float(np.trapezoid(np.abs(power).sum(axis=1), t)) if t.size > 1 else 0.0
    pos_work = float(np.trapezoid(np.clip(power, 0, None).sum(axis=1), t)) if t.size > 1 else 0.0
    tds = [e for e in tr.events if e["name"] == "touchdown"]
    lifts = [e for e in tr.events if e["name"] == "liftoff"]
    heel, toe = -s.ankle_position, s.foot_length - s.ankle_position
    cop = smp["cop"]
    mode = smp["mode"]
    ss_m, ds_m = mode == 0, mode == 1
    err = smp["error"]

    def lo(a: NDArray, mask: NDArray) -> float | None:
        return float(a[mask].min()) if np.any(mask) else None

    def hi(a: NDArray, mask: NDArray) -> float | None:
        return float(a[mask].max()) if np.any(mask) else None

    def frac(a: NDArray, mask: NDArray) -> float | None:
        return float(np.mean(a[mask])) if np.any(mask) else None

    outside = (cop < heel) | (cop > toe)
    late = ss_m & (smp["template_phase"] == 1)  # robot still swinging, template landed
    sup = support_cop(s, smp)
    sup_out = ds_m & ((sup[:, 0] < heel) | (sup[:, 0] > sup[:, 1] + toe))
    status = smp.get("allocation_status", np.full(t.size, -1.0))
    # CoP on the margin-reduced edge the cop allocation enforces
    at_limit = ((np.abs(cop - (heel + s.cop_margin)) < 1e-6)
                | (np.abs(cop - (toe - s.cop_margin)) < 1e-6))

    seq_ok = _order_ok(tr.events)
    m: dict[str, Any] = {
        "outcome": "walked" if tr.walked else "fell",
        "fall_reason": tr.fall,
        "fall_time": None if tr.walked else t_end,
        "t_end": t_end,
        "steps": len(tds),
        "liftoffs": len(lifts),
        "distance": dist,
        "avg_speed": dist / t_end if t_end > 0 else float("nan"),
        "sr": abs_work / (weight * dist) if dist > 0 else float("nan"),
        "cot": pos_work / (weight * dist) if dist > 0 else float("nan"),
        "max_abs_u": float(np.max(np.abs(smp["u"]))) if t.size else 0.0,
        "max_abs_u_raw": float(np.max(np.abs(smp["u_raw"]))) if t.size else 0.0,
        "saturated_fraction": float(np.mean(np.any(np.abs(smp["u_raw"]) > s.torque_limit,
                                                   axis=1))) if t.size else 0.0,
        "cop_min": float(cop.min()) if t.size else float("nan"),
        "cop_max": float(cop.max()) if t.size else float("nan"),
        "cop_ss_min": lo(cop, ss_m),
        "cop_ss_max": hi(cop, ss_m),
        "cop_ds_min": lo(cop, ds_m),
        "cop_ds_max": hi(cop, ds_m),
        "foot_heel": heel,
        "foot_toe": toe,
        "cop_violation": bool(t.size and (cop.min() < heel or cop.max() > toe)),
        "cop_violation_fraction": float(np.mean((cop < heel) | (cop > toe))) if t.size else 0.0,
        "cop_fits_foot_length": bool(t.size and cop.max() - cop.min() <= s.foot_length),
        "cop_ss_violation_fraction": frac(outside, ss_m),
        "cop_ds_violation_fraction": frac(outside, ds_m),
        "cop_ss_late_fraction": frac(late, ss_m),
        "cop_ss_late_violation_fraction": frac(outside, late),
        "cop_ss_late_min": lo(cop, late),
        "cop_support_ds_min": lo(sup[:, 0], ds_m),
        "cop_support_ds_max": hi(sup[:, 0], ds_m),
        "cop_support_ds_violation_fraction": frac(sup_out, ds_m),
        "ds_allocation_relaxed_fraction": (frac(status > 0, ds_m)
                                           if s.ds_allocation == "contact" else None),
        "ss_cop_at_limit_fraction": (frac(at_limit, ss_m) if s.ss_allocation == "cop"
                                     else None),
        "ss_allocation_relaxed_fraction": (frac(status > 0, ss_m) if s.ss_allocation == "cop"
                                           else None),
        "min_stance_normal_force": float(smp["R_st"][:, 1].min()) if t.size else float("nan"),
        "max_friction_ratio": _friction_ratio(smp),
        "min_front_normal_force": (float(smp["lam"][ds_m, 1].min()) if np.any(ds_m)
                                   else None),
        "com_rms": float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1)))),
        "swing_rms": (float(np.sqrt(np.mean(np.sum(err[ss_m, 2:4] ** 2, axis=1))))
                      if np.any(ss_m) else None),
        "trunk_rms": float(np.sqrt(np.mean(err[:, 4] ** 2))),
        "tracking_rms": float(np.sqrt(np.mean(err ** 2))),
        "mean_step_time": (float(np.mean(np.diff([0.0] + [e["t"] for e in lifts])))
                           if lifts else float("nan")),
        "mean_step_length": (float(np.mean([e["step_length"] for e in tds])) if tds
                             else float("nan")),
        "double_stance_fraction": float(np.mean(ds_m)) if t.size else 0.0,
        "mean_touchdown_lag": (float(np.mean([e["t"] - (i * ref.T + ref.T1)
                                              for i, e in enumerate(tds)])) if tds
                               else float("nan")),
        "phase_order_ok": seq_ok,
        "reference_cot": ref.metrics.get("cot"),
        "reference_avg_speed": ref.metrics.get("avg_speed"),
        "reference_step_time": ref.T,
        "reference_t_ss": ref.T1,
    }
    return m


def template_demand_metrics(s: TrackingSettings, dem: dict[str, NDArray[np.float64]]
                            ) -> dict[str, Any]:
    """Scalar summary of :meth:`TrackingLoop.template_demand` (m, Nm, m/s^2)."""
    heel, toe = -s.ankle_position, s.foot_length - s.ankle_position
    cop = dem["cop"]
    return {
        "template_cop_ss_min": float(cop.min()),
        "template_cop_ss_max": float(cop.max()),
        "template_cop_ss_violation_fraction": float(np.mean((cop < heel) | (cop > toe))),
        "template_cop_com_min": float(dem["cop_com"].min()),
        "template_cop_com_max": float(dem["cop_com"].max()),
        "template_max_abs_u_ss": float(np.abs(dem["u"]).max()),
        "template_max_swing_acceleration": float(dem["a_swing"].max()),
    }


def _friction_ratio(smp: dict[str, NDArray[np.float64]]) -> float | None:
    """Largest ``|F_x| / F_y`` of any loaded foot in any sample (the friction it needs)."""
    ratios = []
    for F, mask in ((smp["R_st"], np.ones(smp["mode"].size, bool)),
                    (smp["lam"], smp["mode"] == 1)):
        ok = mask & (F[:, 1] > 0)
        if np.any(ok):
            ratios.append(float(np.max(np.abs(F[ok, 0]) / F[ok, 1])))
    return max(ratios) if ratios else None


def support_cop(s: TrackingSettings, smp: dict[str, NDArray[np.float64]]
                ) -> NDArray[np.float64]:
    """Centre of pressure of both feet together in double stance (informational).

    The total ground moment over the total normal force, from the rear ankle [m]: the
    ankle-actuated foot contributes its CoP (``-u_ankle / R_y`` from its ankle), the other foot
    is a point contact at its ankle. It must lie between the rear heel and the front toe for
    the feet as a whole (two flat ``foot_length`` feet) not to tip, but each actuated foot's
    own CoP (``cop``) is the criterion that matters for that foot. NaN in single stance.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Combined CoP from the rear ankle and the front ankle's distance from the rear ankle
        (step length) [m].
    """
    mode = smp["mode"]
    n = mode.size
    out = np.full((n, 2), np.nan)
    ds = mode == 1
    if not np.any(ds):
        return out
    R, lam, u = smp["R_st"][ds], smp["lam"][ds], smp["u"][ds]
    x_other = smp["foot"][ds, 0] - smp["stance"][ds, 0]  # other foot from the actuated ankle
    comb = (-u[:, 0] + x_other * lam[:, 1]) / (R[:, 1] + lam[:, 1])
    if s.ds_ankle == "front":  # actuated foot in front: measure from the rear (other) foot
        out[ds, 0], out[ds, 1] = comb - x_other, -x_other
    else:
        out[ds, 0], out[ds, 1] = comb, x_other
    return out


def vlo_section(model: FiveLinkModel, smp: dict[str, NDArray[np.float64]]
                ) -> NDArray[np.float64]:
    """Poincare section at vertical leg orientation (section 2.4, Fig. 2.12).

    VLO: the CoM above the stance foot (``x_CoM = x_stance``, crossed upwards in single
    stance), located between output samples by
    :func:`bipedcli.analysis.sections.vlo_points`. Coordinates
    ``theta_P = atan2(ydot_CoM, xdot_CoM)``, ``y_CoM`` and the robot's total energy.

    Returns
    -------
    numpy.ndarray, shape (n, 4)
        ``[t (s), theta_P (rad), y_CoM (m), E (J)]`` per crossing.
    """
    from bipedcli.analysis.sections import vlo_points

    ss = smp["mode"] == 0  # in double stance x is relative to the rear foot: not a section
    t, x = smp["t"], smp["x"]
    rows: list[list[float]] = []
    # crossings inside single stance stretches only
    edges = np.flatnonzero(np.diff(ss.astype(int)) != 0) + 1
    for chunk in np.split(np.arange(t.size), edges):
        if chunk.size > 1 and ss[chunk[0]]:
            for pnt in vlo_points(model, model.p_default, t[chunk], x[chunk]):
                rows.append([pnt["t"], pnt["theta_p"], pnt["y_com"], pnt["energy"]])
    return np.array(rows, dtype=float).reshape(-1, 4)


def vlo_metrics(vlo: NDArray[np.float64], weight: float) -> dict[str, Any]:
    """Convergence of the VLO return map: step-to-step changes of the section point.

    ``vlo_change_first``/``vlo_change_last``: largest change between the first two and the
    last two section points of ``theta_P`` [rad], ``y_CoM`` [m] and ``E/(m g)`` [m] (energy as
    a height, so the three are comparable); ``vlo_theta_p``, ``vlo_y_com``, ``vlo_energy``:
    the last section point. ``weight``: the robot's m g [N].
    """
    out: dict[str, Any] = {"vlo_sections": int(vlo.shape[0])}
    if vlo.shape[0] >= 3:
        scale = np.array([1.0, 1.0, 1.0 / weight])
        d = np.abs(np.diff(vlo[:, 1:], axis=0)) * scale
        out["vlo_change_first"] = float(d[0].max())
        out["vlo_change_last"] = float(d[-1].max())
        out["vlo_theta_p"], out["vlo_y_com"], out["vlo_energy"] = (float(v) for v in vlo[-1, 1:])
    return out


def _order_ok(events: list[dict[str, Any]]) -> bool:
    """Touch-down and lift-off alternate (touch-down first), the template's order."""
    seq = [e["name"] for e in events if e["name"] in ("touchdown", "liftoff")]
    return all(n == ("touchdown" if i % 2 == 0 else "liftoff") for i, n in enumerate(seq))



# ---------------------------------------------------------------------- run entries
#: Integrator settings a request may override.
_OPTION_FIELDS = ("method", "rtol", "atol", "max_step")


def prepare_taskfl(req: Any, library: Any) -> tuple[dict[str, Any], Entry, TrackingSettings,
                                                    SimOptions]:
    """Validate a :class:`~bipedcli.simulate.runs.RunRequest` for ``--controller task-fl``.

    Returns
    -------
    tuple
        ``(spec, gait_entry, settings, options)``; ``spec`` is the run's cache key.

    Raises
    ------
    InputError
        Bad gains/weights, not a SLIP-SL gait (options of other run types were refused by
        :func:`bipedcli.simulate.run_types.simulate_request`).
    """
    from dataclasses import replace

    from bipedcli.simulate.gaits import find_gait

    check_run_length(req.duration)
    check_torque_limit(req.torque_limit)
    gains = task_fl.parse_gains(req.gains)
    weights = task_fl.parse_weights(getattr(req, "weights", None))
    feedforward = bool(getattr(req, "feedforward", False))
    changes: dict[str, Any] = {}
    for name in _OPTION_FIELDS:
        v = getattr(req, name)
        if v is not None:
            changes[name] = v
    try:
        options = replace(DEFAULT_OPTIONS, **changes)
    except (TypeError, ValueError) as exc:
        raise InputError(f"integrator settings: {exc}") from None
    gait = find_gait(library, req.gait)
    if gait.subkind != "slipsl":
        raise InputError(f"gait {gait.id[:12]} is a {gait.subkind} gait; --controller task-fl "
                         "tracks a SLIP-SL gait (e.g. slipsl-A)")
    if gait.status != "ok":
        raise InputError(f"gait {gait.id[:12]} has status {gait.status!r}; need 'ok'")
    # double-stance choices (section 2.3.2); RunRequest fields once the CLI exposes them
    choices = {name: getattr(req, name, None) for name in (
        "ds_allocation", "weighting", "ds_ankle", "friction", "ss_allocation")}
    tw = getattr(req, "task_weights", None)
    if tw is not None and choices["ss_allocation"] == "fl":
        raise InputError("--task-weights: only with --ss-allocation cop (the weights of its "
                         "least squares; eq. 2.31 tracks every task exactly)")
    if tw is not None:
        try:
            choices["task_weights"] = tuple(float(v) for v in str(tw).split(","))
        except ValueError:
            raise InputError(f"--task-weights {tw!r}: five numbers > 0 (CoM x, CoM y, "
                             "swing x, swing y, trunk)") from None
    if choices["friction"] is not None:
        try:
            choices["friction"] = float(choices["friction"])
        except (TypeError, ValueError):
            raise InputError(f"--friction {choices['friction']!r}: a number > 0") from None
    settings = TrackingSettings(gains=gains, weights=weights, feedforward=feedforward,
                                torque_limit=float(req.torque_limit),
                                **{k: v for k, v in choices.items() if v is not None})
    spec = {
        "gait": gait.id,
        "robot": {"preset": "table_2_3", "actuation": "full"},
        "controller": task_fl.describe(gains, settings.theta5_des, feedforward, weights),
        # swing foot after the template's touch-down (SlipslReference.swing_foot); part of
        # the cache key so runs made with the earlier forward continuation are not reused
        "reference": {"kind": "slipsl", "timing": "time", "samples": 4001,
                      "swing_after_touchdown": SWING_AFTER_TOUCHDOWN},
        "settings": settings.describe(),
        "terrain": {"kind": "flat"},
        "pushes": [],
        "ground": {"kind": "rigid"},
        "integrator": options.describe(),
        "duration": float(req.duration),
        "torque_limit": float(req.torque_limit),
    }
    return spec, gait, settings, options


def taskfl_entry(spec: dict[str, Any], gait: Entry, settings: TrackingSettings,
                 options: SimOptions,
                 progress: Callable[[float, float], Any] | None = None) -> Entry:
    """Simulate a prepared task-fl request and build its ``run/task-fl`` entry."""
    import socket

    from bipedcli.models import five_link

    t0 = time.perf_counter()
    model = five_link(preset="table_2_3", actuation="full")
    ref = SlipslReference(gait, samples=int(spec["reference"]["samples"]))
    loop = TrackingLoop(model, ref, settings, options)
    tr = loop.run(float(spec["duration"]), progress)
    smp = loop.samples(tr)
    metrics = tracking_metrics(model, ref, settings, tr, smp)
    metrics.update(template_demand_metrics(settings, loop.template_demand()))
    metrics["real_time_factor"] = (tr.sim.t_end / tr.cpu_time) if tr.cpu_time > 0 else None
    vlo = vlo_section(model, smp)
    metrics.update(vlo_metrics(vlo, model.mass * model.params["g"]))
    tds = [e for e in tr.events if e["name"] == "touchdown"]
    lifts = [e for e in tr.events if e["name"] == "liftoff"]
    u_units = ",".join("Nm" for _ in model.u_names)
    arrays: dict[str, tuple[np.ndarray, str]] = {
        "t": (smp["t"], "s"),
        "x": (smp["x"], ",".join(["rad"] * 5 + ["rad/s"] * 5)),
        "u": (smp["u"], u_units),
        "u_raw": (smp["u_raw"], u_units),
        "mode": (smp["mode"], "1"),
        "template_phase": (smp["template_phase"], "1"),
        "error": (smp["error"], "m,m,m,m,rad"),
        "cop": (smp["cop"], "m"),
        "grf_stance": (smp["R_st"], "N,N"),
        "grf_front": (smp["lam"], "N,N"),
        "allocation_status": (smp["allocation_status"], "1"),
        "com": (smp["com"], "m,m"),
        "swing_foot": (smp["foot"], "m,m"),
        "reference": (smp["reference"], "m,m,m,m"),
        "points": (smp["points"], "m"),
        "stance": (smp["stance"], "m"),
        "step": (smp["step"], "1"),
        "touchdowns": (np.array([[e["t"], e["x"], e["y"]] for e in tds]).reshape(-1, 3),
                       "s,m,m"),
        "liftoffs": (np.array([[e["t"], e["x_st"]] for e in lifts]).reshape(-1, 2), "s,m"),
        "x0": (tr.x0, ",".join(["rad"] * 5 + ["rad/s"] * 5)),
        "vlo": (vlo, "s,rad,m,J"),
    }
    status = "ok" if tr.walked else "fell"
    if tr.sim.outcome == "failed":
        status = "failed"
    solver = {"outcome": tr.sim.outcome, "reason": tr.sim.reason, **tr.sim.stats.to_dict(),
              "sim_wall_time_s": tr.wall_time, "sim_cpu_time_s": tr.cpu_time,
              "t_total_s": time.perf_counter() - t0}
    meta = {
        "events": tr.events,
        "point_names": ["stance_foot", "stance_knee", "hip", "swing_knee", "swing_foot",
                        "torso_top"],
        "q_names": list(model.q_names), "u_names": list(model.u_names),
        "model": repr(model), "gait_tags": gait.tags, "modes": list(MODES),
        "units": "x: rad, rad/s (relative to the ankle-actuated foot; in double stance the "
                 f"{settings.ds_ankle} foot); u: Nm; points, com, swing_foot, reference: world "
                 "m; cop: m from the ankle; grf_front: the foot without ankle torque in double "
                 "stance",
        "run_on": socket.gethostname(),
    }
    return Entry(kind="run", subkind="task-fl", spec=spec, status=status, metrics=metrics,
                 solver=solver, meta=meta, arrays=arrays)


def simulate_taskfl(req: Any, library: Any, force: bool = False,
                    progress: Callable[[float, float], Any] | None = None
                    ) -> tuple[Entry, bool]:
    """Get a task-fl run from the library or simulate and store it.

    Parameters
    ----------
    req : RunRequest
        The request (``controller="task-fl"``).
    library : Library
        Where the gait is read and the run stored.
    force : bool
        Re-run even when stored.
    progress : callable, optional
        ``progress(t, duration)`` [s, s] at every touch-down.

    Returns
    -------
    tuple of (Entry, bool)
        The run entry and whether it came from the cache.
    """
    spec, gait, settings, options = prepare_taskfl(req, library)
    return library.get_or_compute("run", "task-fl", spec,
                                  lambda: taskfl_entry(spec, gait, settings, options, progress),
                                  force=force)

__all__ = [
    "DEFAULT_OPTIONS",
    "DS",
    "DS_ALLOCATIONS",
    "DS_ANKLE",
    "MODES",
    "SS",
    "SWING_AFTER_TOUCHDOWN",
    "SlipslReference",
    "TrackingLoop",
    "TrackingResult",
    "TrackingSettings",
    "compiled",
    "prepare_taskfl",
    "simulate_taskfl",
    "support_cop",
    "taskfl_entry",
    "template_demand_metrics",
    "tracking_metrics",
    "vlo_metrics",
    "vlo_section",
]
