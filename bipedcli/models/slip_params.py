"""Parameter presets and validation for the SLIP template family.

Every model of the family splits its numbers in two groups:

* **constants** (masses, inertias, segment length, gravity) fixed when the model is built, and
* **parameters** ``p`` (stiffnesses, free lengths, free angle, angle of attack) that are inputs
  of every symbolic function, so that direct collocation can optimize them (thesis eq. 2.16).

Presets
-------
``slipsl`` / ``vslipsl``:
    ``table_2_1``  SLIP-SL constants of thesis Table 2.1 with the spring parameters of
    Figure 2.7, trajectory A, as the default ``p``.
``slip`` (bipedal SLIP):
    ``geyer2006``  m = 80 kg, k = 20 kN/m, L0 = 1 m, angle of attack 69 deg (Geyer, Seyfarth and
    Blickhan 2006, the bipedal SLIP walking model the thesis refers to as [7]).
    ``table_2_1``  the SLIP-SL double stance phase as a bipedal SLIP: m = 80 kg (eq. 2.4 with
    Table 2.1), k = k0_ds = 16000 N/m, L0 = L0_ds = 1.0 m; the thesis gives no angle of attack,
    so the 69 deg of ``geyer2006`` is used.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from bipedcli.errors import InputError, NotFoundError


@dataclass(frozen=True)
class Bound:
    """Allowed range of one number: ``lo <(=) value <(=) hi``.

    Parameters
    ----------
    lo, hi : float
        Lower and upper limit (``-inf``/``inf`` for none).
    lo_open : bool
        If True the lower limit itself is not allowed (strictly positive quantities).
    unit : str
        SI unit, used in messages.
    """

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    unit: str = ""

    def describe(self) -> str:
        """Return the allowed range as text, e.g. ``> 0 kg``."""
        if self.hi == math.inf:
            return f"{'>' if self.lo_open else '>='} {self.lo:g} {self.unit}".rstrip()
        left = "(" if self.lo_open else "["
        return f"in {left}{self.lo:g}, {self.hi:g}] {self.unit}".rstrip()

    def ok(self, value: float) -> bool:
        """Return True if ``value`` is finite and inside the range."""
        if not math.isfinite(value):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        return above and value <= self.hi


POSITIVE_MASS = Bound(0.0, lo_open=True, unit="kg")
NONNEG_INERTIA = Bound(0.0, unit="kg*m^2")
POSITIVE_LENGTH = Bound(0.0, lo_open=True, unit="m")
NONNEG_STIFFNESS = Bound(0.0, unit="N/m")
NONNEG_TORSION = Bound(0.0, unit="N*m/rad")
GRAVITY = Bound(0.0, unit="m/s^2")
ANY_LENGTH = Bound(unit="m")
ANY_ANGLE = Bound(unit="rad")
ATTACK_ANGLE = Bound(0.0, math.pi, lo_open=True, unit="rad")

G0 = 9.81  # m/s^2, thesis eq. 2.3

# ---------------------------------------------------------------- SLIP-SL (Table 2.1, Fig. 2.7 A)
SLIPSL_CONSTANT_BOUNDS: dict[str, Bound] = {
    "m_M": POSITIVE_MASS,
    "m_swLeg": POSITIVE_MASS,
    "m_swFoot": POSITIVE_MASS,
    "L_thigh": POSITIVE_LENGTH,
    "I_swLeg": NONNEG_INERTIA,
    "g": GRAVITY,
}
SLIPSL_PARAM_BOUNDS: dict[str, Bound] = {
    "k0_ss": NONNEG_STIFFNESS,
    "k0_ds": NONNEG_STIFFNESS,
    "k_swLeg": NONNEG_TORSION,
    "k_swFoot": NONNEG_STIFFNESS,
    "L0_ss": POSITIVE_LENGTH,
    "L0_ds": POSITIVE_LENGTH,
    "r0": ANY_LENGTH,
    "theta0": ANY_ANGLE,
}
SLIPSL_PRESETS: dict[str, dict[str, float]] = {
    "table_2_1": {
        # Table 2.1 constants
        "m_M": 70.0,
        "m_swLeg": 7.0,
        "m_swFoot": 3.0,
        "L_thigh": 0.7,  # garbled in the text; 0.7 m makes L_thigh + r0 = 1.02 m ~ L0_ds
        "g": G0,
        # Figure 2.7, trajectory A (listed beside Table 2.1)
        "k0_ss": 15000.0,
        "k0_ds": 16000.0,
        "k_swLeg": 21321.0,
        "k_swFoot": 19330.0,
        "L0_ss": 1.08,
        "L0_ds": 1.0,
        "r0": 0.32,
        "theta0": 4.70,
    },
}

# ---------------------------------------------------------------- bipedal SLIP
SLIP_CONSTANT_BOUNDS: dict[str, Bound] = {"m": POSITIVE_MASS, "g": GRAVITY}
SLIP_PARAM_BOUNDS: dict[str, Bound] = {
    "k": NONNEG_STIFFNESS,
    "L0": POSITIVE_LENGTH,
    "alpha0": ATTACK_ANGLE,
}
SLIP_PRESETS: dict[str, dict[str, float]] = {
    "geyer2006": {"m": 80.0, "g": G0, "k": 20000.0, "L0": 1.0, "alpha0": math.radians(69.0)},
    "table_2_1": {"m": 80.0, "g": G0, "k": 16000.0, "L0": 1.0, "alpha0": math.radians(69.0)},
}


def resolve(
    model: str,
    preset: str,
    presets: Mapping[str, Mapping[str, float]],
    constant_bounds: Mapping[str, Bound],
    param_bounds: Mapping[str, Bound],
    overrides: Mapping[str, object],
    derived: Mapping[str, object] | None = None,
) -> tuple[dict[str, float], dict[str, float]]:
    """Look up a preset, apply overrides and validate every number.

    Parameters
    ----------
    model : str
        Model name used in messages (``"slipsl"``).
    preset : str
        Preset name; must be a key of ``presets``.
    presets : mapping
        Preset name -> {name: value}.
    constant_bounds, param_bounds : mapping
        Allowed names and ranges of the constants and of the parameters ``p``.
    overrides : mapping
        User values replacing preset values (any constant or parameter name).
    derived : mapping, optional
        name -> callable(values) giving a default computed from the other values when the name
        is neither in the preset nor overridden (e.g. ``I_swLeg = m_swLeg L_thigh^2 / 12``).

    Returns
    -------
    constants, params : dict
        Validated constants and parameters (floats), params in ``param_bounds`` order.

    Raises
    ------
    NotFoundError
        Unknown preset.
    InputError
        Unknown name, non-numeric, non-finite or out-of-range value.
    """
    if preset not in presets:
        raise NotFoundError(
            f"unknown {model} preset {preset!r}; allowed: {', '.join(sorted(presets))}"
        )
    allowed = {**constant_bounds, **param_bounds}
    for name in overrides:
        if name not in allowed:
            raise InputError(f"unknown {model} parameter {name!r}; allowed: {', '.join(allowed)}")
    values: dict[str, float] = {}
    for name, raw in {**presets[preset], **overrides}.items():
        values[name] = _as_float(model, name, raw)
    for name, fn in (derived or {}).items():
        if name not in values:
            values[name] = float(fn(values))  # type: ignore[operator]
    for name, bound in allowed.items():
        if name not in values:
            raise InputError(f"{model} parameter {name!r} has no value in preset {preset!r}")
        if not bound.ok(values[name]):
            raise InputError(
                f"{model} parameter {name}={values[name]!r} is not allowed; "
                f"must be {bound.describe()}"
            )
    constants = {n: values[n] for n in constant_bounds}
    params = {n: values[n] for n in param_bounds}
    return constants, params


def _as_float(model: str, name: str, raw: object) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        try:
            import numpy as np

            if isinstance(raw, np.generic) and np.isreal(raw):
                return float(raw)  # type: ignore[arg-type]
        except ImportError:  # pragma: no cover
            pass
        raise InputError(f"{model} parameter {name}={raw!r} is not a number")
    return float(raw)
