"""Constraint settings of the 5-link gait problems, one place per chapter.

Angle bounds come from :func:`bipedcli.models.conventions.chapter_bounds` (the single place
that maps the thesis's per-chapter angle conventions into ours); this module adds what the
optimization needs on top of them (criteria, torque limits, grid sizes, duration bounds) and
the choices the thesis leaves open, each documented here and overridable with ``--set``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from bipedcli.errors import InputError
from bipedcli.models.conventions import chapter_bounds

#: Criteria per chapter (thesis sections 4.2.1-4.2.3, 5.2 eq. 5.17, 6.2 eq. 6.12).
CRITERIA = {
    4: ("min-sr", "max-speed", "min-torque"),
    5: ("max-speed",),
    6: ("min-effort",),
}

_DEG = math.pi / 180.0

#: Readings of chapter 6's step time T (section 6.2 lists T among the optimization variables
#: and states no bound on it; section 6.4.1 reports an average flat-ground speed of 0.61 m/s
#: with the 0.25 m step length of section 6.2, i.e. T = 0.25 / 0.61 = 0.41 s):
#: ``thesis-speed`` fixes T at that value (default: eq. 6.12's effort falls steadily with T,
#: so with T free the optimum is a 0.77 s step at the alpha-dot bound, half the thesis's
#: speed); ``free`` leaves T free within :attr:`GaitSettings.t_bounds`. Select with
#: ``--set step_time=none`` (free) or any value in seconds.
CH6_STEP_TIME_READINGS: dict[str, float | None] = {"thesis-speed": 0.41, "free": None}
#: The default reading of chapter 6's step time.
CH6_STEP_TIME_READING = "thesis-speed"


@dataclass(frozen=True)
class GaitSettings:
    """All numbers that define a 5-link walking-gait problem (SI units, radians).

    Attributes
    ----------
    chapter : int
        Thesis chapter whose constraint set is used (4, 5 or 6).
    criterion : str
        ``min-sr`` (eq. 4.24), ``max-speed`` (minimise T at fixed step length, eq. 5.17),
        ``min-torque`` (feasibility at fixed T under a torque bound, section 4.2.3) or
        ``min-effort`` (integral of u'u, eq. 6.12).
    nodes : int
        Finite elements N.
    degree : int
        Collocation degree d.
    scheme : str
        ``legendre`` (default: all collocation points interior, so the thesis's
        "intermediate grid point" constraints hold at every point) or ``radau``.
    step_length : float
        Swing-foot position at touch-down relative to the stance foot, m (eq. 4.19).
    knee_st, knee_sw : tuple of float
        Knee flexion bounds (stance, swing), rad.
    torso : tuple of float
        Torso angle bounds from the vertical, rad.
    joint_speed : float
        Bound on every joint rate (ankle = stance shank rate, knees, hips), rad/s (eq. 4.17).
    torque_limit : float
        Bound on every joint torque, Nm (eq. 5.26; 200 Nm otherwise, the simulation
        saturation; the min-torque criterion bisects it).
    obstacle : tuple of float
        Virtual ellipse (d, w, h), m (eq. 4.23 / 5.24).
    zmp : tuple of float or None
        ZMP bounds for the fully actuated robot, m (eq. 4.18).
    grf_y_min : float or None
        Lower bound on the vertical ground reaction force on the stance foot, N (our
        addition: unilateral contact; ``None`` disables it).
    alpha_dot_min : float or None
        Lower bound on the virtual-leg angle rate, rad/s (eq. 5.22).
    com_xdot_min : float or None
        Lower bound on the forward CoM velocity, m/s (eq. 5.21).
    swing_xdot_min : float or None
        Lower bound on the forward swing-foot velocity at the collocation points, m/s.
    end_ydot_max, end_xdot_max : float or None
        Bounds on the swing-foot velocity at touch-down, m/s (section 5.2 / 6.2.1).
    step_time : float or None
        Fixed step duration T, s (min-torque criterion: 0.8 s), else free.
    t_bounds : tuple of float
        Bounds of a free step duration, s (our choice; the thesis gives none).
    kappa_bar, r : tuple of float
        Bounds of the optimized biarticular parameters (eq. 4.22), Nm and -.
    max_iter : int
        IPOPT iteration limit (a bound is infeasible when IPOPT fails within it).
    torque_bounds : str
        How ``|u_i| <= torque_limit`` enters the NLP (the same feasible set either way):
        ``"constraint"``, two constraint rows per joint torque at every collocation point, or
        ``"variable"``, bounds on the input variables (no rows: a smaller KKT system). The
        choice changes IPOPT's path, not the problem; chapter 6 uses ``variable`` (37 instead
        of 77 iterations to the same optimum), chapters 4 and 5 ``constraint`` (``variable``
        made the chapter 4 BA max-speed solve fail and sent chapter 5 model 6 to a slower
        local optimum; measured, see the CHANGELOG).
    spring_rest : tuple of float
        Set points ``(phi_h0, phi_k0)`` of the biarticular springs, rad (eq. 6.4; the thesis
        gives none: 0, springs relaxed with the leg straight in line with the torso,
        :mod:`bipedcli.models.biarticular`). Only ``r phi_h0 - phi_k0`` matters.
    rate_bound : str
        What eq. 4.17's ``|theta_i dot| < joint_speed`` bounds (:data:`RATE_BOUNDS`):
        ``"absolute"``, the absolute link rates theta1..theta5 dot (chapter 4's generalized
        coordinates are absolute angles, so this is eq. 4.17 as written), or ``"relative"``,
        the actuators' joint rates (ankle, knee and hip flexion rates: what the motors turn
        at, as eq. 4.17's caption "the angular velocity of motors" says; chapters 5 and 6,
        whose coordinates are relative angles). Chapter 4's default: :data:`CH4_RATE_BOUND`.
    """

    chapter: int
    criterion: str
    nodes: int = 12
    degree: int = 3
    scheme: str = "legendre"
    step_length: float = 0.25
    knee_st: tuple[float, float] = (0.0, 0.0)
    knee_sw: tuple[float, float] = (0.0, 0.0)
    torso: tuple[float, float] = (0.0, 0.0)
    joint_speed: float = 10.0
    torque_limit: float = 200.0
    obstacle: tuple[float, float, float] = (0.0, 0.1, 0.02)
    zmp: tuple[float, float] | None = None
    grf_y_min: float | None = 0.0
    alpha_dot_min: float | None = None
    com_xdot_min: float | None = None
    swing_xdot_min: float | None = 0.0
    end_ydot_max: float | None = None
    end_xdot_max: float | None = None
    step_time: float | None = None
    t_bounds: tuple[float, float] = (0.05, 2.0)
    kappa_bar: tuple[float, float] = (0.0, 2000.0)
    r: tuple[float, float] = (0.01, 5.0)
    max_iter: int = 3000
    torque_bounds: str = "constraint"
    spring_rest: tuple[float, float] = (0.0, 0.0)
    rate_bound: str = "relative"
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists) for canonical specs and storage.

        Settings added after the first stored gaits are left out while they hold the value
        that reproduces the earlier behaviour (:data:`LEGACY_DEFAULTS`), so the specs, and
        with them the ids, of gaits solved before stay valid.
        """
        d = asdict(self)
        d.pop("extra")
        for name, legacy in LEGACY_DEFAULTS.items():
            if d[name] == legacy:
                d.pop(name)
        return d


#: Settings introduced after schema v1 gaits were stored, with their behaviour-preserving value.
LEGACY_DEFAULTS: dict[str, Any] = {"torque_bounds": "constraint", "spring_rest": (0.0, 0.0),
                                   "rate_bound": "relative"}
#: Allowed values of :attr:`GaitSettings.torque_bounds`.
TORQUE_BOUNDS = ("constraint", "variable")
#: Allowed values of :attr:`GaitSettings.rate_bound` (readings of eq. 4.17).
RATE_BOUNDS = ("absolute", "relative")

#: Readings of eq. 4.15's stance-knee bound "95 deg < theta2 - theta1 < 112.5 deg", stated
#: "so that they don't bend backwards and gaits are human-like", as knee flexion in our
#: convention (straight knee = 0), deg. ``no-hyperextension`` (the default): the upper bound as
#: written, the lower one read as its stated purpose (the knee does not bend backwards), 0 deg;
#: it is the reading that reproduces Table 4.1's min-torque figure (BA 4.69 Nm on N = 24 vs
#: 4.6). ``offset-90``: the thesis's angles with chapter 4's 90 deg offset, so a 5 deg minimum
#: flexion (``--set knee_st_min_deg=5``; BA min torque 9.18 Nm). Under both readings BA beats
#: nominal on all three criteria (docs/chapter4.md, measured 2026-12-22).
CH4_KNEE_ST_READINGS: dict[str, tuple[float, float]] = {
    "no-hyperextension": (0.0, 22.5),
    "offset-90": (5.0, 22.5),
}
#: The chapter 4 default reading of eq. 4.15 (see :data:`CH4_KNEE_ST_READINGS`).
CH4_KNEE_ST_READING = "no-hyperextension"
#: The chapter 4 default reading of eq. 4.17: ``absolute``, eq. 4.17 as written (chapter 4's
#: generalized coordinates are absolute link angles; ``--set rate_bound=relative`` bounds the
#: actuators' joint rates instead, see :data:`RATE_BOUNDS`).
CH4_RATE_BOUND = "absolute"
#: Chapter 4's grid of the min-torque problem (nodes N, with d = 3): on the thesis's N = 12 the
#: min-torque gaits, whose torques sit at the bound for most of the step, re-integrate above
#: the solve-time tolerance (stored ``inaccurate``); N = 24 is the coarsest grid tried on
#: which nominal and BA pass (13.96 / 4.69 Nm; docs/chapter4.md). ``--nodes 12`` for the
#: thesis's grid.
CH4_MIN_TORQUE_NODES = 24
#: Chapter 4's previous readings (``offset-90`` knee, eq. 4.17 on the relative joint rates,
#: the defaults until 2026-12-22) as ``--set`` overrides: the alternative the reference table
#: shows beside the defaults (``ch4-*-knee5-rel``), and the neighbouring problem the
#: ``continuation`` start solves first, its optimum then starting the problem under the
#: readings asked for (:data:`bipedcli.optimize.gaits.runner.STARTS`): under these readings
#: the chapter 4 solves converge from the default starts.
CH4_PREVIOUS_READINGS: dict[str, str] = {"knee_st_min_deg": "5", "rate_bound": "relative"}


def settings_for(chapter: int, criterion: str | None = None) -> GaitSettings:
    """The thesis's constraint set of a chapter, in our convention.

    Parameters
    ----------
    chapter : int
        4, 5 or 6.
    criterion : str, optional
        One of :data:`CRITERIA` for the chapter (default: the first).

    Returns
    -------
    GaitSettings
        Settings with every value taken from the thesis (or a documented choice).
    """
    if chapter not in CRITERIA:
        raise InputError(f"unknown chapter {chapter!r}; allowed: 4, 5, 6")
    allowed = CRITERIA[chapter]
    criterion = criterion or allowed[0]
    if criterion not in allowed:
        raise InputError(
            f"criterion {criterion!r} is not defined for chapter {chapter}; "
            f"allowed: {', '.join(allowed)}"
        )
    b = chapter_bounds(chapter)
    ob = b["obstacle"]
    common = dict(
        chapter=chapter,
        criterion=criterion,
        step_length=b["step_length"],
        knee_st=tuple(b["knee_flexion_st"]),
        knee_sw=tuple(b["knee_flexion_sw"]),
        torso=tuple(b["torso"]),
        joint_speed=b["joint_speed"],
        obstacle=(ob["d"], ob["w"], ob["h"]),
        kappa_bar=tuple(b["kappa_bar"]),
        r=tuple(b["r"]),
    )
    if chapter == 4:
        lo, hi = CH4_KNEE_ST_READINGS[CH4_KNEE_ST_READING]
        common["knee_st"] = (lo * _DEG, hi * _DEG)
        s = GaitSettings(nodes=12, zmp=tuple(b["zmp"]), rate_bound=CH4_RATE_BOUND, **common)
        if criterion == "max-speed":
            s = replace(s, torque_limit=50.0)  # section 4.2.2
        elif criterion == "min-torque":  # section 4.2.3; the grid: CH4_MIN_TORQUE_NODES
            s = replace(s, torque_limit=50.0, step_time=0.8, nodes=CH4_MIN_TORQUE_NODES)
        return s
    end = b["swing_foot_end"]
    s = GaitSettings(
        nodes=12 if chapter == 5 else 24,
        alpha_dot_min=b["alpha_dot_min"],
        com_xdot_min=0.0,
        end_ydot_max=end["ydot_max"],
        end_xdot_max=end["xdot_max"],
        **common,
    )
    if chapter == 5:
        s = replace(s, torque_limit=b["torque_limit"])
    else:
        # see GaitSettings.torque_bounds; T: CH6_STEP_TIME_READINGS
        s = replace(s, torque_bounds="variable",
                    step_time=CH6_STEP_TIME_READINGS[CH6_STEP_TIME_READING])
    return s


#: Two-sided ranges ``(lo, hi)`` of :class:`GaitSettings` that must not be empty.
_RANGES = ("knee_st", "knee_sw", "torso", "t_bounds", "kappa_bar", "r", "zmp")
#: Settings that must be strictly positive when set.
_POSITIVE = ("step_length", "joint_speed", "torque_limit", "step_time")


def validate_settings(st: GaitSettings) -> GaitSettings:
    """Reject settings no problem can be built from (after ``--set`` overrides).

    Raises
    ------
    InputError
        Naming the offending setting and value: an unknown criterion for the chapter, a grid
        out of range, an empty range (``lo > hi``), a non-positive step length, joint speed,
        torque limit, step time or iteration limit, or a non-finite number.
    """
    from bipedcli.optimize.collocation import validate_scheme

    allowed = CRITERIA[st.chapter]
    if st.criterion not in allowed:
        raise InputError(f"criterion {st.criterion!r} is not defined for chapter {st.chapter}; "
                         f"allowed: {', '.join(allowed)}")
    if st.nodes < 2 or st.degree < 1:
        raise InputError(f"collocation grid N={st.nodes}, d={st.degree}: need N >= 2, d >= 1")
    if st.scheme not in ("legendre", "radau"):
        raise InputError(f"scheme {st.scheme!r} unknown; allowed: legendre, radau")
    validate_scheme(st.scheme, st.degree)
    from bipedcli.limits import check_setting

    for name, value in st.to_dict().items():  # finite and in range (bipedcli.limits)
        check_setting(name, value)
    for name in _RANGES:
        rng = getattr(st, name)
        if rng is not None and rng[0] > rng[1]:
            raise InputError(f"setting {name} = {tuple(rng)!r} is an empty range (min > max)")
    for name in _POSITIVE:
        v = getattr(st, name)
        if v is not None and not v > 0:
            raise InputError(f"setting {name} = {v!r} out of range; need > 0")
    if st.torque_bounds not in TORQUE_BOUNDS:
        raise InputError(f"setting torque_bounds = {st.torque_bounds!r} unknown; allowed: "
                         f"{', '.join(TORQUE_BOUNDS)}")
    if st.rate_bound not in RATE_BOUNDS:
        raise InputError(f"setting rate_bound = {st.rate_bound!r} unknown; allowed: "
                         f"{', '.join(RATE_BOUNDS)}")
    if st.max_iter < 1:
        raise InputError(f"setting max_iter = {st.max_iter!r} out of range; need >= 1")
    if not (st.obstacle[1] > 0 and st.obstacle[2] > 0):
        raise InputError(f"setting obstacle = {tuple(st.obstacle)!r}: need width and height > 0")
    return st


def apply_overrides(settings: GaitSettings, overrides: dict[str, str]) -> GaitSettings:
    """Apply ``--set name=value`` overrides (``*_deg`` names take degrees).

    Parameters
    ----------
    settings : GaitSettings
        The base settings.
    overrides : dict of str to str
        Field name (or ``<field>_deg`` for angle fields, or ``<field>_min`` / ``<field>_max``
        for one end of a range) to value.

    Returns
    -------
    GaitSettings
        The updated settings.
    """
    names = {f.name: f for f in fields(GaitSettings) if f.name not in ("chapter", "extra")}
    changes: dict[str, Any] = {}
    for key, raw in overrides.items():
        scale = 1.0
        name = key
        if name.endswith("_deg"):
            name, scale = name[:-4], _DEG
        end = None
        if name not in names and name.endswith(("_min", "_max")):
            name, end = name[:-4], name[-3:]
        if name not in names:
            allowed = ", ".join(sorted(names))
            raise InputError(f"unknown setting {key!r}; allowed: {allowed} (+ _deg/_min/_max)")
        current = changes.get(name, getattr(settings, name))
        try:
            if isinstance(current, str):
                value: Any = raw
            elif isinstance(current, tuple) or end is not None:
                if end is None:
                    parts = [float(v) * scale for v in raw.split(":")]
                    if len(parts) != len(current):
                        raise ValueError
                    value = tuple(parts)
                else:
                    lo, hi = current
                    v = float(raw) * scale
                    value = (v, hi) if end == "min" else (lo, v)
            elif isinstance(current, int) and not isinstance(current, bool):
                value = int(raw)
            else:
                value = None if raw.lower() in ("none", "off") else float(raw) * scale
        except ValueError:
            raise InputError(f"bad value {raw!r} for setting {key!r}") from None
        if name in _RANGES and value is not None and value[0] > value[1]:
            raise InputError(f"setting {key}={raw} leaves {name} an empty range "
                             f"(min {value[0]:.6g} > max {value[1]:.6g}, SI units)")
        changes[name] = value
    return replace(settings, **changes)
