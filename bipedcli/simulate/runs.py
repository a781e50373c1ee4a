"""Closed-loop runs as library entries: request -> canonical spec -> cache -> simulate -> entry.

A run's canonical spec holds everything that changes the result: the gait id (and the
stepping-down gait's), the controller with its gains and interpolation, the terrain spec (for
a CSV profile its digest), the pushes, the integrator settings, the torque limit, the fall
thresholds, the duration and step limit. It is hashed into the entry id by
:mod:`bipedcli.store`, so the same run asked twice is read back (``force=True`` re-runs).

Metrics (whole run; SI units)
-----------------------------
``steps`` touch-downs; ``distance`` hip travel in x [m]; ``avg_speed`` = distance / simulated
time [m/s]; ``sr`` (eqs. 4.24 / 6.18) = integral of sum_i |u_i w_i| over the actuated joints,
``w_i`` the rate of actuator i's own (relative) joint angle, divided by ``M g distance``;
``cot`` the same with positive work only; ``max_abs_u`` [Nm]; ``zmp_min/zmp_max`` [m] relative
to the stance foot (fully actuated robot); ``tracking_rms`` [rad] RMS of the controller's
tracking error (ffpd: all five link angles; phase: the four outputs of eq. 6.17);
``mean_step_time`` [s], ``mean_step_length`` [m].
"""

from __future__ import annotations

import hashlib
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.control import CONTROLLERS, FFPD, PhaseController
from bipedcli.control.base import Controller
from bipedcli.control.reference import INTERPOLATIONS
from bipedcli.errors import InputError
from bipedcli.models import five_link
from bipedcli.models.biped import JOINT_NAMES, FiveLinkModel
from bipedcli.readings import DEFAULT_FALL_RULES, DEFAULT_PHASE_OUTPUTS
from bipedcli.simulate import terrain as terrain_mod
from bipedcli.simulate.gaits import find_gait, find_stepdown
from bipedcli.simulate.hybrid import SimOptions
from bipedcli.simulate.pushes import Push, parse_pushes
from bipedcli.simulate.run_types import check_reads, simulate_request
from bipedcli.simulate.terrain import DELTA_MAX, SOFT_DAMPING, SOFT_TOUCHDOWN, Terrain
from bipedcli.simulate.validate import check_run_length, check_torque_limit
from bipedcli.simulate.walker import (
    DEFAULT_OPTIONS,
    FALL_RULES,
    TORQUE_LIMIT,
    ClosedLoop,
    FallLimits,
    WalkResult,
)
from bipedcli.store import Entry, Library

TERRAINS = ("flat", "rough", "steps", "slope", "csv")
#: Output sample interval of stored runs [s] (1 kHz).
OUTPUT_DT = 1e-3


@dataclass(frozen=True)
class RunRequest:
    """What the user asked for, before canonicalisation.

    Attributes
    ----------
    gait : str
        Gait id (prefix) or reference name (``ch6-ba``: the entry tagged ``reference:ch6-ba``).
    controller : str
        The run type (:mod:`bipedcli.simulate.run_types`): ``ffpd`` or ``phase`` (the 5-link
        walker), ``task-fl``, ``vslipsl``, ``vs-ba`` (robots on a SLIP-SL gait); ignored by
        ``model`` other than ``5link`` (the template).
    gains : str, optional
        ffpd: ``550-40``, ``table-4.3`` or ``Kp,Kd``; phase: ``Kp,Kd`` (default 9700,220).
    interpolation : str
        ffpd reference interpolation: ``linear`` (thesis) or ``collocation``.
    stepdown : str
        phase: ``auto`` (the stored stepping-down gait of this walking gait, if any),
        ``none``, or a gait id.
    terrain : str
        ``flat``, ``rough``, ``steps``, ``slope`` or ``csv``.
    delta : float
        Rough-terrain amplitude [m], in [0, 0.1].
    seed : int
        Rough-terrain seed.
    step_edges, step_heights : tuple of float
        ``steps`` terrain: edge positions [m] and heights [m] after each edge.
    slope_deg : float
        ``slope`` terrain inclination [deg].
    terrain_file : str, optional
        ``csv`` terrain profile.
    duration : float
        Simulated time [s] (> 0).
    steps : int, optional
        Stop after this many touch-downs.
    pushes : tuple of str
        ``t0:t1:fx:fy`` windows [s, s, N, N].
    method, rtol, atol, max_step : optional
        Integrator settings (defaults: :data:`bipedcli.simulate.walker.DEFAULT_OPTIONS`).
    torque_limit : float, optional
        Actuator saturation [Nm]; ``None`` (default): the gait's own limit
        (``spec.settings.torque_limit``, the one it was optimized with), else
        :data:`TORQUE_LIMIT`. The value used is recorded in the run's spec.
    ground : str
        ``rigid`` (pinned model, inelastic impact) or ``soft`` (floating base, eq. 6.10).
    k, d : float
        Soft-ground stiffness [N/m] and damping [N s/m] (thesis: 90e3 and 10).
    """

    gait: str
    controller: str = "phase"
    gains: str | None = None
    interpolation: str = "linear"
    stepdown: str = "auto"
    terrain: str = "flat"
    delta: float = 0.0
    seed: int = 0
    step_edges: tuple[float, ...] = ()
    step_heights: tuple[float, ...] = ()
    slope_deg: float = 0.0
    terrain_file: str | None = None
    duration: float = 10.0
    steps: int | None = None
    pushes: tuple[str, ...] = ()
    method: str | None = None
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None
    torque_limit: float | None = None
    ground: str = "rigid"
    k: float = 90e3
    d: float = 10.0
    limits: FallLimits = field(default_factory=lambda: FALL_RULES[DEFAULT_FALL_RULES])
    #: task-fl only (``bipedcli.simulate.tracking``): diagonal of W in eq. 2.41 and the
    #: optional template-acceleration feed-forward.
    weights: str | None = None
    feedforward: bool = False
    #: vslipsl only (``bipedcli.simulate.vslipsl_robot``): False disables the template's
    #: responses (eq. 3.35, ``--no-template-response``).
    template_response: bool = True
    #: vslipsl and vs-ba: True holds the feet with bilateral constraints (vslipsl: a
    #: diagnostic), False makes a pulled stance foot a fall; None: the controller's default
    #: (vslipsl unilateral, vs-ba pinned as section 7.1.2).
    bilateral_feet: bool | None = None
    #: vs-ba only (``bipedcli.simulate.vsba_robot``, chapter 7): False sets the biarticular
    #: stiffness inputs to zero (``--no-stiffness-control``); the reading of eq. 7.36
    #: (``--stiffness-law``).
    stiffness_control: bool = True
    stiffness_law: str = "deviation"
    #: vs-ba only: double-stance law (``pd`` eq. 7.21 | ``pd-gravity`` | ``fl``; not in the
    #: thesis except ``pd``) and whether the compensation fades in over the blend; None: default.
    ds_control: str | None = None
    gravity_fade: bool | None = None
    #: vslipsl and vs-ba: the lift-off rule (``--liftoff``; None: the controller's default,
    #: ``first`` for vslipsl, ``template`` for vs-ba).
    liftoff: str | None = None
    #: vslipsl (``RobotSettings``) and vs-ba (``VSBASettings``): reference blend after a
    #: phase switch [s]; vslipsl only: torso acceleration of the decoder (``consistent`` |
    #: ``min-norm``), descent speed of a late swing foot [m/s]; None: the defaults.
    switch_blend: float | None = None
    torso_acc: str | None = None
    landing_speed: float | None = None
    #: task-fl only (``bipedcli.simulate.tracking``, section 2.3.2): double-stance allocation
    #: (``contact`` | ``pinv``), what W weights (``generalized`` | ``joint``), which foot keeps
    #: the ankle motor (``rear`` | ``front``), friction coefficient; None: the defaults.
    ds_allocation: str | None = None
    weighting: str | None = None
    ds_ankle: str | None = None
    friction: float | None = None
    #: phase and ffpd only (``bipedcli.simulate.springs``): ``(r, kappa_bar)`` [-, Nm]
    #: replacing the gait's biarticular springs (same reference trajectory; ``--springs``).
    springs: tuple[float, float] | None = None
    #: ``5link`` (the robot) or a template (``slipsl`` | ``vslipsl``: the template itself,
    #: run type ``template``, :mod:`bipedcli.simulate.run_types`).
    model: str = "5link"
    #: task-fl only: single-stance torques (``cop`` | ``fl``, eq. 2.31 as printed) and the
    #: task weights of ``cop`` (``w_xG,w_yG,w_xsw,w_ysw,w_T``); None: the defaults.
    ss_allocation: str | None = None
    task_weights: str | None = None
    #: vs-ba only: contact-respecting torques in both phases (``--contact-limits``; None:
    #: the default, off), the largest spring stiffness [N/m] and the decoder's accepted
    #: residual [m] (``VSBASettings``; None: the defaults).
    contact_limits: bool | None = None
    #: phase only: velocity reference of eq. 6.16 (``stored`` | ``consistent``,
    #: :data:`bipedcli.control.phase.VELOCITY_REFS`).
    velocity_ref: str = "stored"
    #: phase only, with ``springs``: whose springs eq. 6.15 compensates (``plant`` | ``gait``,
    #: :data:`bipedcli.control.phase.CONTROLLER_SPRINGS`).
    controller_springs: str = "plant"
    #: phase only: the outputs of eq. 6.17 (``torso`` | ``joints``,
    #: :data:`bipedcli.control.phase.PHASE_OUTPUTS`).
    phase_outputs: str = DEFAULT_PHASE_OUTPUTS
    #: soft ground only: readings of section 6.1.2 (``bipedcli.simulate.terrain.SOFT_DAMPING``,
    #: ``SOFT_TOUCHDOWN``): damping ``contact`` | ``always``, touch-down ``stop-x`` | ``stop``
    #: | ``keep``.
    soft_damping: str = "contact"
    soft_touchdown: str = "stop"
    stiffness_max: float | None = None
    decoder_tolerance: float | None = None


@dataclass
class Prepared:
    """A validated request: everything needed to simulate, plus the canonical spec."""

    spec: dict[str, Any]
    walk: Entry
    model: FiveLinkModel
    p_model: np.ndarray
    controller: Controller
    terrain: Terrain
    pushes: tuple[Push, ...]
    options: SimOptions
    request: RunRequest


def gait_model(walk: Entry, springs: tuple[float, float] | None = None
               ) -> tuple[FiveLinkModel, np.ndarray]:
    """The model (with the gait's spring parameters) and ``p_model`` of a gait entry.

    ``springs = (r, kappa_bar)`` [-, Nm] replaces the gait's biarticular springs (a gait
    without springs gets them); see :mod:`bipedcli.simulate.springs`.
    """
    ms = dict(walk.spec.get("model") or {})
    if not ms:
        raise InputError(f"gait {walk.id[:12]} has no model spec")
    p_model = np.asarray(walk.array("p_model"), dtype=float)
    ba = None
    if ms.get("biarticular"):
        ba = {"kappa_bar": float(p_model[0]), "r": float(p_model[1])}
    if springs is not None:
        from bipedcli.simulate.springs import with_springs

        # the springs act through p_model (a run-time parameter of every compiled function);
        # the model object stays the gait's, so its compiled functions are reused
        p_model = with_springs(p_model, springs)
        ba = {} if ba is None else ba
    model = five_link(preset=ms["preset"], actuation=ms["actuation"], biarticular=ba,
                      wobbling_mass=ms.get("wobbling_mass"))
    if model.wobbling_mass is not None:
        raise InputError(f"gait {walk.id[:12]} uses a wobbling mass; simulation supports the "
                         "chapter 4 and 6 robots (no wobbling mass)")
    return model, p_model


def gait_torque_limit(walk: Entry) -> float:
    """The torque limit a gait was optimized with [Nm] (:data:`TORQUE_LIMIT` if unrecorded)."""
    value = (walk.spec.get("settings") or {}).get("torque_limit")
    return float(value) if isinstance(value, (int, float)) and value > 0 else TORQUE_LIMIT


def make_terrain(req: RunRequest) -> Terrain:
    """The terrain of a request (validated; level ground at 0 m as flat, see
    :func:`bipedcli.simulate.terrain.canonical`)."""
    return terrain_mod.canonical(_requested_terrain(req))


def _requested_terrain(req: RunRequest) -> Terrain:
    if req.terrain not in TERRAINS:
        raise InputError(f"--terrain {req.terrain!r} unknown; allowed: {', '.join(TERRAINS)}")
    if not (isinstance(req.delta, (int, float)) and 0.0 <= float(req.delta) <= DELTA_MAX):
        raise InputError(f"--delta {req.delta!r} m is out of range; allowed: 0 to {DELTA_MAX} m")
    if req.terrain == "flat":
        return terrain_mod.flat()
    if req.terrain == "rough":
        return terrain_mod.rough(float(req.delta), int(req.seed),
                                 length=max(20.0, 3.0 * req.duration))
    if req.terrain == "steps":
        if not req.step_edges:
            raise InputError("--terrain steps needs --step-edges (and --step-heights)")
        return terrain_mod.steps(req.step_edges, req.step_heights)
    if req.terrain == "slope":
        return terrain_mod.sloped(math.radians(float(req.slope_deg)))
    if not req.terrain_file:
        raise InputError("--terrain csv needs --terrain-file PATH")
    return terrain_mod.from_csv(req.terrain_file)


def make_options(req: RunRequest) -> SimOptions:
    """Integrator settings: the defaults with the request's overrides."""
    changes: dict[str, Any] = {"output_dt": OUTPUT_DT}
    for name in ("method", "rtol", "atol", "max_step"):
        v = getattr(req, name)
        if v is not None:
            changes[name] = v
    return replace(DEFAULT_OPTIONS, **changes)


def prepare(req: RunRequest, library: Library) -> Prepared:
    """Validate a request against the library and build the canonical spec.

    Raises
    ------
    InputError
        Bad option values (one line naming the value and what is allowed).
    NotFoundError
        Unknown gait.
    """
    if req.controller not in CONTROLLERS:  # a walker request (run_types.simulate_request)
        raise InputError(f"--controller {req.controller!r} is not a 5-link walker controller;"
                         f" allowed: {', '.join(CONTROLLERS)}")
    check_run_length(req.duration, req.steps)
    if req.interpolation not in INTERPOLATIONS:
        raise InputError(f"--interpolation {req.interpolation!r} unknown; allowed: "
                         f"{', '.join(INTERPOLATIONS)}")
    if req.torque_limit is not None:
        check_torque_limit(req.torque_limit)
    if req.ground not in ("rigid", "soft"):
        raise InputError(f"--ground {req.ground!r} unknown; allowed: rigid, soft")
    if req.ground != "soft" and (req.soft_damping, req.soft_touchdown) != ("contact",
                                                                           "stop"):
        raise InputError("--soft-damping/--soft-touchdown: only with --ground soft")
    if req.soft_damping not in SOFT_DAMPING:
        raise InputError(f"--soft-damping {req.soft_damping!r} unknown; allowed: "
                         f"{', '.join(SOFT_DAMPING)}")
    if req.soft_touchdown not in SOFT_TOUCHDOWN:
        raise InputError(f"--soft-touchdown {req.soft_touchdown!r} unknown; allowed: "
                         f"{', '.join(SOFT_TOUCHDOWN)}")
    if req.ground == "soft" and not (math.isfinite(req.k) and req.k > 0
                                     and math.isfinite(req.d) and req.d >= 0):
        raise InputError(f"--k {req.k!r} N/m must be > 0 and --d {req.d!r} N s/m >= 0")
    terrain = make_terrain(req)
    pushes = parse_pushes(req.pushes)
    options = make_options(req)
    if req.springs is not None:
        from bipedcli.simulate.springs import check_springs

        check_springs(req.springs)
    check_controller_springs(req)
    walk = find_gait(library, req.gait)
    if walk.subkind != "walk":
        raise InputError(f"gait {walk.id[:12]} is a {walk.subkind} gait; simulate a walking gait")
    if walk.status != "ok":
        raise InputError(f"gait {walk.id[:12]} has status {walk.status!r}; need 'ok'")
    if req.torque_limit is None:  # the limit the gait was optimized with (issue 15)
        req = replace(req, torque_limit=gait_torque_limit(walk))
    model, p_model = gait_model(walk, req.springs)
    ctrl: Controller
    if req.controller == "ffpd":
        ctrl = FFPD(model, walk, req.gains, req.interpolation)
    else:
        if req.interpolation != "linear":
            raise InputError("--interpolation collocation is an ffpd option; phase "
                             "references are linear in alpha (section 6.3)")
        sd: Entry | None = None
        if req.stepdown == "auto":
            sd = find_stepdown(library, walk)
        elif req.stepdown not in ("none", ""):
            sd = library.get(req.stepdown)
            if sd.subkind != "stepdown":
                raise InputError(f"--stepdown {req.stepdown!r} is not a stepping-down gait")
        p_gait = None
        if req.controller_springs == "gait":
            from bipedcli.simulate.springs import gait_springs, with_springs

            p_gait = with_springs(p_model, gait_springs(walk))
        ctrl = PhaseController(model, p_model, walk, sd, req.gains, req.velocity_ref,
                               req.controller_springs, p_gait, req.phase_outputs)
    tspec = terrain.describe()
    spec = {
        "gait": walk.id,
        "controller": ctrl.describe(),
        "terrain": tspec,
        "pushes": [p.describe() for p in pushes],
        "integrator": options.describe(),
        "duration": float(req.duration),
        "steps": req.steps,
        "torque_limit": float(req.torque_limit),
        "limits": req.limits.describe(),
        "ground": ({"kind": "soft", "k": float(req.k), "d": float(req.d)}
                   if req.ground == "soft" else {"kind": "rigid"}),
    }
    # soft-ground readings only when not the behaviour of runs stored before they existed
    # (contact damping, stop-x), so those runs keep their keys and are never read back as
    # another reading
    for name, legacy in (("soft_damping", "contact"), ("soft_touchdown", "stop-x")):
        if req.ground == "soft" and getattr(req, name) != legacy:
            spec["ground"][name.removeprefix("soft_")] = getattr(req, name)
    if req.springs is not None:  # only when given: the keys of other runs stay as they were
        spec["springs"] = {"r": float(p_model[1]), "kappa_bar": float(p_model[0])}
    return Prepared(spec, walk, model, p_model, ctrl, terrain, pushes, options, req)


def check_controller_springs(req: RunRequest) -> None:
    """Refuse an unknown ``--controller-springs`` and ``gait`` without ``--springs``.

    Raises
    ------
    InputError
        One line naming the value and what is allowed.
    """
    from bipedcli.control.phase import CONTROLLER_SPRINGS

    if req.controller_springs not in CONTROLLER_SPRINGS:
        raise InputError(f"--controller-springs {req.controller_springs!r} unknown; allowed: "
                         f"{', '.join(CONTROLLER_SPRINGS)}")
    if req.controller_springs != "plant" and req.springs is None:
        raise InputError(f"--controller-springs {req.controller_springs}: only with --springs "
                         "R,KAPPA_BAR (without it the robot has the gait's springs: the same "
                         "run as plant)")


def pin_gaits(req: RunRequest, library: Library) -> RunRequest:
    """The same request with its gait, and the phase controller's ``auto`` stepping-down
    gait, named by full id: the same canonical spec, without a library listing per run.

    A sweep's search simulates several runs of one gait; pinned once per search, each run
    reads its gaits directly (:func:`bipedcli.simulate.gaits.find_gait`).

    Raises
    ------
    InputError, NotFoundError
        As :func:`prepare` for an unknown gait.
    """
    if req.controller not in CONTROLLERS:
        return req
    walk = find_gait(library, req.gait)
    pinned = replace(req, gait=walk.id)
    if req.controller == "phase" and req.stepdown == "auto":
        sd = find_stepdown(library, walk)
        pinned = replace(pinned, stepdown=sd.id if sd is not None else "none")
    return pinned


# ---------------------------------------------------------------------- metrics
_JOINT_MAPS: dict[str, np.ndarray] = {}


def _joint_rates(model: FiveLinkModel, qdot: np.ndarray) -> np.ndarray:
    """Joint rates [rad/s] from link rates (joint angles are linear in q: one matrix per
    model, built once per process)."""
    key = repr(model)
    if key not in _JOINT_MAPS:
        import casadi as ca

        q = ca.SX.sym("q", model.n_q)
        J = ca.Function("J", [q], [ca.jacobian(model.fn.joint_angles(q, model.p_default), q)])
        _JOINT_MAPS[key] = np.asarray(J(np.zeros(model.n_q)))
    return qdot @ _JOINT_MAPS[key].T


def run_metrics(prep: Prepared, wr: WalkResult, smp: dict[str, np.ndarray]) -> dict[str, Any]:
    """Scalar metrics of a run (see the module docstring)."""
    model = prep.model
    n = model.n_q
    t = smp["t"]
    X = smp.get("xq", smp["x"])
    U = smp["u"]
    rates = _joint_rates(model, X[:, n:])
    joint_of = {f"u_{j}": i for i, j in enumerate(JOINT_NAMES)}
    cols = [i for i, name in enumerate(model.u_names) if name in joint_of]
    power = U[:, cols] * rates[:, [joint_of[model.u_names[i]] for i in cols]]
    hip_x = smp["points"][:, 2, 0]
    distance = float(hip_x[-1] - hip_x[0]) if t.size else 0.0
    t_end = float(wr.sim.t_end)
    weight = model.mass * model.params["g"]
    abs_work = float(np.trapezoid(np.abs(power).sum(axis=1), t)) if t.size > 1 else 0.0
    pos_work = float(np.trapezoid(np.clip(power, 0, None).sum(axis=1), t)) if t.size > 1 else 0.0
    tds = [e for e in wr.events if e["kind"] == "touchdown"]
    td_t = np.array([0.0] + [e["t"] for e in tds])
    td_x = np.array([0.0] + [e["x"] for e in tds])
    m: dict[str, Any] = {
        "outcome": "walked" if wr.walked else "fell",
        "fall_reason": wr.fall,
        "fall_rule": wr.info.get("fall_rule"),
        "fall_rules": prep.request.limits.rule_set,
        "fall_time": t_end if not wr.walked else None,
        "t_end": t_end,
        "steps": len(tds),
        "distance": distance,
        "avg_speed": distance / t_end if t_end > 0 else float("nan"),
        "sr": abs_work / (weight * distance) if distance > 0 else float("nan"),
        "cot": pos_work / (weight * distance) if distance > 0 else float("nan"),
        "max_abs_u": float(np.max(np.abs(U[:, cols]))) if U.size else 0.0,
        "tracking_rms": float(np.sqrt(np.mean(smp["error"] ** 2))) if t.size else float("nan"),
        "mean_step_time": float(np.mean(np.diff(td_t))) if len(tds) else float("nan"),
        "mean_step_length": float(np.mean(np.diff(td_x))) if len(tds) else float("nan"),
        "reference_switches": sum(1 for e in wr.events if e["kind"] == "reference_switch"),
        "remaps": sum(1 for e in wr.events if e["kind"] == "remap"),
        "saturated_fraction": float(np.mean(np.any(np.abs(smp["u_raw"]) > prep.request.torque_limit,
                                                   axis=1))) if t.size else 0.0,
    }
    if prep.request.ground == "soft":
        m["max_penetration"] = float(np.max(smp["contact"][:, 0])) if t.size else float("nan")
        m["min_ground_force"] = float(np.min(smp["contact"][:, 2])) if t.size else float("nan")
    elif model.actuation == "full" and t.size:
        zmp = np.asarray(model.zmp(X[:, :n], X[:, n:], U, p=prep.p_model)).reshape(-1)
        m["zmp_min"] = float(zmp.min())
        m["zmp_max"] = float(zmp.max())
    return m


# ---------------------------------------------------------------------- entry
def simulate_prepared(prep: Prepared, progress: Callable[[float, float], Any] | None = None
                      ) -> tuple[WalkResult, dict[str, np.ndarray]]:
    """Run a prepared request; returns the walk result and its per-sample arrays."""
    req = prep.request
    ground = (req.k, req.d) if req.ground == "soft" else None
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                    prep.options, req.limits, req.torque_limit, ground=ground,
                    soft_damping=req.soft_damping, soft_touchdown=req.soft_touchdown)
    wr = cl.run(prep.request.duration, prep.request.steps, progress=progress)
    return wr, cl.samples(wr)


def make_run_entry(prep: Prepared, wr: WalkResult, smp: dict[str, np.ndarray],
                   wall_total: float) -> Entry:
    """Turn a run into a ``run`` entry (arrays with units, events, metrics, statistics)."""
    model = prep.model
    n = model.n_q
    metrics = run_metrics(prep, wr, smp)
    metrics["real_time_factor"] = (wr.sim.t_end / wr.cpu_time) if wr.cpu_time > 0 else None
    tx, ty = prep.terrain.samples()
    tds = [e for e in wr.events if e["kind"] == "touchdown"]
    if prep.request.ground == "soft":
        x_units = ",".join(["m", "m"] + ["rad"] * n + ["m/s", "m/s"] + ["rad/s"] * n)
    else:
        x_units = ",".join(["rad"] * n + ["rad/s"] * n)
    u_units = ",".join("Nm" for _ in model.u_names)
    phase_unit = "s" if prep.controller.name == "ffpd" else "rad"
    arrays: dict[str, tuple[np.ndarray, str]] = {
        "t": (smp["t"], "s"),
        "x": (smp["x"], x_units),
        "u": (smp["u"], u_units),
        "phase": (smp["phase"], phase_unit),
        "reference": (smp["reference"], "1"),
        "segment": (smp["segment"], "1"),
        "error": (smp["error"], "rad"),
        "points": (smp["points"], "m"),
        "stance": (smp["stance"], "m"),
        "step": (smp["step"], "1"),
        "terrain/x": (np.asarray(tx, dtype=float), "m"),
        "terrain/y": (np.asarray(ty, dtype=float), "m"),
        "touchdowns": (np.array([[e["t"], e["x"], e["y"]] for e in tds]).reshape(-1, 3),
                       "s,m,m"),
        "p_model": (prep.p_model, "Nm,1,rad,rad,m"),
    }
    if prep.request.ground == "soft":
        arrays["contact"] = (smp["contact"], "m,N,N")
    status = "ok" if wr.walked else "fell"
    if wr.sim.outcome == "failed":
        status = "failed"
    st = wr.sim.stats
    solver = {"outcome": wr.sim.outcome, "reason": wr.sim.reason, **st.to_dict(),
              "engine": wr.info.get("engine"),
              "sim_wall_time_s": wr.wall_time, "sim_cpu_time_s": wr.cpu_time,
              "t_total_s": wall_total}
    meta = {
        "events": wr.events,
        "point_names": list(model.point_names),
        "q_names": list(model.q_names), "u_names": list(model.u_names),
        "model": model.describe(prep.p_model), "gait_tags": prep.walk.tags,
        "reference_labels": ["walk", "stepdown"],
        "units": "x: rad, rad/s; u: Nm; points: (sample, point, xy) m world; phase: "
                 + phase_unit,
        "run_on": socket.gethostname(),
    }
    return Entry(kind="run", subkind=prep.controller.name, spec=prep.spec, status=status,
                 metrics=metrics, solver=solver, meta=meta, arrays=arrays)


def check_options(req: RunRequest) -> None:
    """Refuse options that do not apply to the request (before any work).

    Those its run type does not read (:func:`bipedcli.simulate.run_types.check_reads`), and
    those of a terrain or ground the request does not use.

    Raises
    ------
    InputError
        One line naming the option and where it applies.
    """
    check_reads(req)
    # options of one terrain, ground or controller: elsewhere they would be silently ignored
    defaults = RunRequest(gait="")
    for flag, name, where, applies in (
            ("--delta", "delta", "--terrain rough", req.terrain == "rough"),
            ("--seed", "seed", "--terrain rough", req.terrain == "rough"),
            ("--step-edges", "step_edges", "--terrain steps", req.terrain == "steps"),
            ("--step-heights", "step_heights", "--terrain steps", req.terrain == "steps"),
            ("--slope-deg", "slope_deg", "--terrain slope", req.terrain == "slope"),
            ("--terrain-file", "terrain_file", "--terrain csv", req.terrain == "csv"),
            ("--k", "k", "--ground soft", req.ground == "soft"),
            ("--d", "d", "--ground soft", req.ground == "soft")):
        if not applies and getattr(req, name) != getattr(defaults, name):
            raise InputError(f"{flag} {getattr(req, name)!r} has no effect without {where}; "
                             "leave it out")


#: Get a run of any run type from the library or simulate and store it: the one dispatch
#: over the run types, kept under its old name for the callers of this module.
simulate_run = simulate_request


def simulate_walker(req: RunRequest, library: Library, force: bool = False,
                    progress: Callable[[float, float], Any] | None = None
                    ) -> tuple[Entry, bool]:
    """The 5-link walker's run (``--controller ffpd | phase``), read back or simulated.

    Parameters and returns as :func:`bipedcli.simulate.run_types.simulate_request`.
    """
    check_options(req)
    prep = prepare(req, library)
    if req.terrain == "csv" and req.terrain_file:
        digest = hashlib.sha256(Path(req.terrain_file).read_bytes()).hexdigest()
        prep.spec["terrain"] = {**prep.spec["terrain"], "file_sha256": digest}

    def compute() -> Entry:
        t0 = time.perf_counter()
        wr, smp = simulate_prepared(prep, progress)
        return make_run_entry(prep, wr, smp, time.perf_counter() - t0)

    return library.get_or_compute("run", prep.controller.name, prep.spec, compute, force=force)


__all__ = [
    "OUTPUT_DT",
    "TERRAINS",
    "Prepared",
    "RunRequest",
    "check_options",
    "find_gait",
    "find_stepdown",
    "make_run_entry",
    "pin_gaits",
    "prepare",
    "run_metrics",
    "simulate_prepared",
    "simulate_run",
    "simulate_walker",
]


