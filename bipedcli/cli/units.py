"""Units of the numbers a person reads: table headers ``name [unit]`` and metric values.

Entries and ``--json`` keep SI units (metres, seconds, newtons); only what is printed for a
person is converted, and only in one place: the rough-terrain amplitude delta-bar (and the
amplitudes it is searched on) is shown in centimetres everywhere, the thesis's unit
(section 6.4.3). ``[-]`` marks a dimensionless quantity; a metric whose unit is not known
here is printed bare.
"""

from __future__ import annotations

from typing import Any

#: The unit delta-bar is shown in, and the factor from the stored metres.
DELTA_BAR_UNIT, DELTA_BAR_SCALE = "cm", 100.0

#: Units of metric keys (after a ``best_``, ``default_``, ``mean_`` or ``reference_`` prefix
#: and an ``_flat`` / ``_rough`` suffix are taken off).
METRIC_UNITS: dict[str, str] = {
    "avg_speed": "m/s", "speed": "m/s", "sr": "-", "cot": "-", "distance": "m",
    "step_length": "m", "step_length_max": "m", "step_time": "s", "t_end": "s",
    "fall_time": "s", "max_abs_u": "Nm", "max_abs_u_raw": "Nm", "torque_limit": "Nm",
    "kappa_bar": "Nm", "r": "-", "zmp_min": "m", "zmp_max": "m", "max_penetration": "m",
    "landing_height": "m", "max_abs_link_rate": "rad/s", "max_abs_joint_rate": "rad/s",
    "real_time_factor": "-", "saturated_fraction": "-", "walks_flat_fraction": "-",
    "margin": "-", "max_modulus": "-", "last_distance": "-", "push_t0": "s",
    "k0_ss": "N/m", "k0_ds": "N/m", "k_swLeg": "Nm/rad", "k_swFoot": "N/m", "L0_ss": "m",
    "L0_ds": "m", "r0": "m", "theta0": "rad",
}
_PREFIXES = ("best_", "default_", "mean_", "reference_")
_SUFFIXES = ("_flat", "_rough", "_mean")


def is_delta_bar(key: str) -> bool:
    """Whether metric ``key`` is a terrain amplitude (delta-bar, ``sr_delta``) [m]."""
    return "delta_bar" in key or key == "sr_delta"


def metric_unit(key: str) -> tuple[float, str | None]:
    """``(factor, unit)`` to print metric ``key``: shown value = factor * stored SI value.

    ``unit`` is ``None`` when not known (printed bare).
    """
    if is_delta_bar(key):
        return DELTA_BAR_SCALE, DELTA_BAR_UNIT
    base = key
    for prefix in _PREFIXES:
        base = base.removeprefix(prefix)
    for suffix in _SUFFIXES:
        base = base.removesuffix(suffix)
    return 1.0, METRIC_UNITS.get(base)


def header(name: str, unit: str | None) -> str:
    """``name [unit]`` (``name`` alone for an unknown unit)."""
    return name if unit is None else f"{name} [{unit}]"


def metric_header(key: str) -> str:
    """A metric's table header with its unit, e.g. ``avg_speed [m/s]``, ``delta_bar [cm]``."""
    return header(key, metric_unit(key)[1])


def metric_value(key: str, value: Any) -> Any:
    """A metric's value in the unit of :func:`metric_unit` (non-numbers unchanged)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value
    factor = metric_unit(key)[0]
    return value if factor == 1.0 else factor * value


def metric_text(key: str, value: Any) -> str:
    """``key=value unit`` for a one-line summary (``best_delta_bar_mean=2.1 cm``)."""
    shown = metric_value(key, value)
    text = f"{shown:.4g}" if isinstance(shown, float) else f"{shown}"
    unit = metric_unit(key)[1]
    return f"{key}={text}" if unit in (None, "-") else f"{key}={text} {unit}"
