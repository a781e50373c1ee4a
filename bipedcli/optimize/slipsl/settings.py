"""Constraint values of the SLIP-SL gait problem (thesis section 2.2), all in one place.

Every number of eqs. 2.17-2.28 lives in :class:`SlipslSettings`; the choices the thesis leaves
open (duration bounds, the bound of ``L0_ds``, the weight of the swing-foot term, state bounds
that only keep the solver in the physical branch) are documented on each field and can be
overridden with ``--set name=value`` (``name_min`` / ``name_max`` for one end of a range).

Known inconsistency kept visible: eq. 2.19 reads ``0 <= y_CoM <= 0.85 m`` while the CoM height
plots of Figure 2.7 lie between about 0.9 and 1.0 m, and with ``k0 >= 15000 N/m``,
``L0 >= 1 m`` (eq. 2.17) and ``yddot_CoM <= 0`` in single stance (eq. 2.23) a CoM at 0.85 m
cannot be supported (the stance spring would push with more than twice the body weight).
The default therefore uses the figure-consistent reading documented on ``y_com`` below; the
literal bound is one ``--set y_com_max=0.85`` away (and measured infeasible, see the report).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from bipedcli.errors import InputError

#: Optimized model parameters, in the order of :attr:`bipedcli.models.slipsl().p_names`.
PARAM_NAMES = ("k0_ss", "k0_ds", "k_swLeg", "k_swFoot", "L0_ss", "L0_ds", "r0", "theta0")

#: Target kinds of a gait: fixed step length (trajectory A) or fixed average speed (B-D).
TARGETS = ("step_length", "avg_speed")


@dataclass(frozen=True)
class SlipslSettings:
    """All numbers that define a SLIP-SL gait problem (SI units, radians).

    Attributes
    ----------
    target : str
        ``step_length`` (eq. for trajectory A: step length fixed) or ``avg_speed`` (B, C, D).
    value : float
        The target value: step length (m) or average speed (m/s).
    nodes : int
        Finite elements per phase ("10 collocation points for each stage", section 2.2).
    degree : int
        Collocation degree d (3, OpenOCL's default).
    scheme : str
        ``legendre`` (all collocation points interior) or ``radau``.
    k0 : tuple of float
        Bounds of ``k0_ss`` and ``k0_ds``, N/m (eq. 2.17).
    L0_ss : tuple of float
        Bounds of ``L0_ss``, m (eq. 2.17).
    L0_ds : tuple of float
        Bounds of ``L0_ds``, m. Not given in eq. 2.17; we use the ``L0_ss`` range (Figure 2.7
        reports ``L0_ds = 1.00`` m, the lower end of that range).
    k_swFoot : tuple of float
        Bounds of ``k_swFoot``, N/m (eq. 2.17).
    k_swLeg : tuple of float
        Bounds of ``k_swLeg``, N*m/rad (eq. 2.17; Figure 2.7 A's 21321 lies outside it).
    theta0 : tuple of float
        Bounds of ``theta0``, rad (eq. 2.17).
    r0 : tuple of float
        Bounds of ``r0``, m (eq. 2.17).
    y_com : tuple of float
        CoM height bounds, m, both phases (eq. 2.19). Default ``(0.0, 1.2)``: the lower bound
        of eq. 2.19 and, as upper bound, the longest free leg of eq. 2.17 (never active under
        eq. 2.18). The literal upper bound 0.85 m contradicts Figure 2.7 (module docstring).
    obstacle : tuple of float
        Swing-foot ellipse ``(d_obs, w_obs, h_obs)``, m (eq. 2.21).
    swing_xdot_min : float
        Lower bound on the forward swing-foot velocity in single stance, m/s (eq. 2.22).
    com_yddot_max : float
        Upper bound on the CoM vertical acceleration in single stance, m/s^2 (eq. 2.23).
    foot_weight : float
        Weight ``w`` of the swing-foot-near-ground term of the cost (section 2.2 names the
        term, not its form or weight; ours: ``w / T1 * int_0^T1 (y_swFoot / h_obs)^2 dt``).
    step_length : tuple of float
        Bounds of the step length, m (our choice; keeps the solver in walking gaits).
    t_ss, t_ds : tuple of float
        Bounds of the single and double stance durations, s (our choice; the thesis gives
        none; Figure 2.7's steps last about 0.35 s).
    theta : tuple of float
        Bounds of the swing leg angle, rad (our choice: the lower half plane, leg below the
        hip; ``3 pi / 2`` is straight down).
    r : tuple of float
        Bounds of the swing foot spring coordinate ``r``, m (our choice; physical branch
        ``L_thigh + r > 0``).
    max_iter : int
        IPOPT iteration limit.
    """

    target: str = "step_length"
    value: float = 0.25
    nodes: int = 10
    degree: int = 3
    scheme: str = "legendre"
    k0: tuple[float, float] = (15000.0, 16000.0)
    L0_ss: tuple[float, float] = (1.0, 1.2)
    L0_ds: tuple[float, float] = (1.0, 1.2)
    k_swFoot: tuple[float, float] = (0.0, 20000.0)  # noqa: N815 (thesis name)
    k_swLeg: tuple[float, float] = (0.0, 15000.0)  # noqa: N815
    theta0: tuple[float, float] = (0.0, 2.0 * math.pi)
    r0: tuple[float, float] = (-10.0, 10.0)
    y_com: tuple[float, float] = (0.0, 1.2)
    obstacle: tuple[float, float, float] = (0.0, 0.2, 0.04)
    swing_xdot_min: float = 0.0
    com_yddot_max: float = 0.0
    foot_weight: float = 0.01
    step_length: tuple[float, float] = (0.05, 1.0)
    t_ss: tuple[float, float] = (0.05, 1.5)
    t_ds: tuple[float, float] = (0.01, 1.0)
    theta: tuple[float, float] = (math.pi, 2.0 * math.pi)
    r: tuple[float, float] = (-0.6, 0.6)
    max_iter: int = 3000

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists) for canonical specs and storage."""
        return asdict(self)

    def param_bounds(self) -> tuple[list[float], list[float]]:
        """Lower and upper bounds of the model parameters in :data:`PARAM_NAMES` order."""
        rng = [self.k0, self.k0, self.k_swLeg, self.k_swFoot, self.L0_ss, self.L0_ds,
               self.r0, self.theta0]
        return [float(a) for a, _ in rng], [float(b) for _, b in rng]


#: Two-sided ranges of :class:`SlipslSettings` that must not be empty.
_RANGES = ("k0", "L0_ss", "L0_ds", "k_swFoot", "k_swLeg", "theta0", "r0", "y_com",
           "step_length", "t_ss", "t_ds", "theta", "r")

#: Allowed range of the target value per target kind (m or m/s).
TARGET_RANGE = {"step_length": (0.05, 1.0), "avg_speed": (0.1, 3.0)}


def settings_from_dict(d: dict[str, Any]) -> SlipslSettings:
    """Inverse of :meth:`SlipslSettings.to_dict`."""
    return SlipslSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def validate_settings(st: SlipslSettings) -> SlipslSettings:
    """Reject settings no problem can be built from.

    Raises
    ------
    InputError
        Naming the setting and what is allowed: unknown target, target value out of
        :data:`TARGET_RANGE`, grid out of range, empty or non-finite range, obstacle width or
        height not positive, negative foot weight, iteration limit < 1.
    """
    from bipedcli.optimize.collocation import validate_scheme

    if st.target not in TARGETS:
        raise InputError(f"target {st.target!r} unknown; allowed: {', '.join(TARGETS)}")
    lo, hi = TARGET_RANGE[st.target]
    unit = "m" if st.target == "step_length" else "m/s"
    if not (isinstance(st.value, (int, float)) and math.isfinite(st.value)
            and lo <= st.value <= hi):
        raise InputError(f"{st.target.replace('_', ' ')} {st.value!r} {unit} out of range; "
                         f"allowed {lo:g} to {hi:g} {unit}")
    if st.nodes < 2 or st.nodes > 200 or st.degree < 1 or st.degree > 9:
        raise InputError(f"collocation grid N={st.nodes}, d={st.degree}: need 2 <= N <= 200, "
                         "1 <= d <= 9")
    if st.scheme not in ("legendre", "radau"):
        raise InputError(f"scheme {st.scheme!r} unknown; allowed: legendre, radau")
    validate_scheme(st.scheme, st.degree)
    for name, value in st.to_dict().items():
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(v, float) and not math.isfinite(v):
                raise InputError(f"setting {name} = {v!r} is not a finite number")
    for name in _RANGES:
        a, b = getattr(st, name)
        if a > b:
            raise InputError(f"setting {name} = ({a:g}, {b:g}) is an empty range (min > max)")
    if st.t_ss[0] <= 0 or st.t_ds[0] <= 0:
        raise InputError("phase duration lower bounds t_ss_min, t_ds_min must be > 0 s")
    if not (st.obstacle[1] > 0 and st.obstacle[2] > 0):
        raise InputError(f"setting obstacle = {tuple(st.obstacle)!r}: need width and height > 0")
    if st.foot_weight < 0:
        raise InputError(f"setting foot_weight = {st.foot_weight!r} out of range; need >= 0")
    if st.max_iter < 1:
        raise InputError(f"setting max_iter = {st.max_iter!r} out of range; need >= 1")
    return st


def apply_overrides(st: SlipslSettings, overrides: dict[str, str]) -> SlipslSettings:
    """Apply ``--set name=value`` overrides.

    Parameters
    ----------
    st : SlipslSettings
        Base settings.
    overrides : dict of str to str
        Field name to value; ranges as ``lo:hi`` or one end as ``<name>_min`` /
        ``<name>_max``; the obstacle as ``d:w:h``.

    Returns
    -------
    SlipslSettings
        Updated settings (not yet validated).
    """
    names = {f.name for f in fields(SlipslSettings)} - {"target", "value"}
    changes: dict[str, Any] = {}
    for key, raw in overrides.items():
        name, end = key, None
        if name not in names and name.endswith(("_min", "_max")):
            name, end = name[:-4], name[-3:]
        if name not in names:
            raise InputError(f"unknown setting {key!r}; allowed: {', '.join(sorted(names))} "
                             "(+ _min/_max for ranges)")
        current = changes.get(name, getattr(st, name))
        try:
            if isinstance(current, str):
                value: Any = raw
            elif isinstance(current, tuple):
                if end is None:
                    parts = tuple(float(v) for v in raw.split(":"))
                    if len(parts) != len(current):
                        raise ValueError
                    value = parts
                else:
                    if len(current) != 2:
                        raise ValueError
                    v = float(raw)
                    value = (v, current[1]) if end == "min" else (current[0], v)
            elif end is not None:
                raise ValueError
            elif isinstance(current, int) and not isinstance(current, bool):
                value = int(raw)
            else:
                value = float(raw)
        except ValueError:
            raise InputError(f"bad value {raw!r} for setting {key!r}") from None
        changes[name] = value
    return replace(st, **changes)
