"""One grammar for value lists on the command line: ``START:STOP:STEP`` or ``v1,v2,...``.

Used by ``optimize walk --family KEY=...``, ``optimize slipsl --family KEY=...`` and the
axes of ``sweep delta-bar`` (``--r``, ``--kappa``, ``--seeds``); :func:`grid_value` is the
rounding of the push-map and delta-bar grids.
"""

from __future__ import annotations

import math

from bipedcli.errors import InputError

#: Largest number of values a family may have.
MAX_VALUES = 200


def grid_value(value: float) -> float:
    """A grid value rounded to 12 significant digits (the precision of the cache keys,
    ``store.canonical``), without float noise and with ``-0.0`` as ``0.0``."""
    return float(f"{value:.12g}") + 0.0


def split_key(text: str, option: str, form: str) -> tuple[str, str]:
    """``KEY=VALUES`` -> (key, values text); ``form`` is shown when the ``=`` is missing."""
    if "=" not in text:
        raise InputError(f"{option} {text!r} must look like {form}")
    key, rhs = (part.strip() for part in text.split("=", 1))
    return key, rhs


def parse_values(rhs: str, option: str, text: str,
                 default_step: float | None = None) -> list[float]:
    """Values of ``START:STOP:STEP`` (STOP included within rounding) or ``v1,v2,...``.

    Parameters
    ----------
    rhs : str
        The part after ``KEY=``.
    option, text : str
        The option name and its whole value, for the error messages.
    default_step : float, optional
        If given, ``START:STOP`` is accepted too and means ``START:STOP:default_step``
        (e.g. 1 for seeds: ``0:9``).

    Returns
    -------
    list of float
        The values in order (1 to :data:`MAX_VALUES` of them), rounded to 10 significant
        digits so that ``0.7 + 3 * 0.1`` is ``1.0``.

    Raises
    ------
    InputError
        Not numbers, not three parts, a step of 0 or below, STOP below START, no values or
        more than :data:`MAX_VALUES`.
    """
    try:
        if ":" in rhs:
            parts = [float(v) for v in rhs.split(":")]
            if len(parts) == 2 and default_step is not None:
                parts.append(float(default_step))
            if len(parts) != 3:
                raise ValueError
        else:
            parts = [float(v) for v in rhs.split(",") if v.strip()]
        if not all(math.isfinite(v) for v in parts):
            raise ValueError
    except ValueError:
        form = "START:STOP[:STEP]" if default_step is not None else "START:STOP:STEP"
        raise InputError(f"{option} {text!r}: values must be {form} or a comma "
                         "list of numbers") from None
    if ":" in rhs:
        start, stop, step = parts
        if step <= 0:
            raise InputError(f"{option} {text!r}: STEP must be > 0")
        if stop < start:
            raise InputError(f"{option} {text!r} is an empty range (START > STOP)")
        span = (stop - start) / step
        if not span < MAX_VALUES:  # also inf (0:1e308:1e-300), before any list is built
            raise InputError(f"{option} {text!r} gives more than {MAX_VALUES} values; "
                             f"allowed 1-{MAX_VALUES}")
        n = math.floor(span + 1e-9) + 1
        values = [float(f"{start + i * step:.10g}") for i in range(n)]
    else:
        values = parts
    if not values:
        raise InputError(f"{option} {text!r} gives no values")
    if len(values) > MAX_VALUES:
        raise InputError(f"{option} {text!r} gives {len(values)} values; "
                         f"allowed 1-{MAX_VALUES}")
    return values
