"""Rigid-body parameter presets of the 5-link biped, from the thesis tables, and their checks.

Presets (all links with their centre of mass at the link's middle and
``I_i = m_i l_i^2 / 12`` about it, as every thesis table states):

``table_2_3``
    Table 2.3 (= Tables 4.2, 6.1, 7.1): all links 0.48 m, legs 5 kg per link, torso 60 kg.
``table_3_2``
    Table 3.2: shanks 0.55 m / 4.75 kg, thighs 0.50 m / 5.25 kg, torso 0.30 m / 60 kg.
``ch5``
    The chapter 5 wobbling-mass robot. Its Table 5.2 is missing from the thesis text; the text
    says "a 5 [kg] wobbling mass for a 80 [kg] robot" and that locking the mass "just increases
    the total weight", so we read it as the Table 2.3 robot (80 kg) plus a 5 kg wobbling mass
    whose nominal (locked) position is the torso's middle.

Every preset also carries the wobbling-mass parameters ``m_wm`` [kg] (5.0, chapter 5) and
``x_wm0`` [m] (nominal slider position measured from the hip along the torso, default
``l5 / 2``); they are only used when a wobbling-mass variant is requested.
"""

from __future__ import annotations

import math

from bipedcli.errors import InputError

G_DEFAULT = 9.81  # m/s^2, thesis eq. 2.3

_TABLE_2_3 = {"l": (0.48, 0.48, 0.48, 0.48, 0.48), "m": (5.0, 5.0, 5.0, 5.0, 60.0)}
_TABLE_3_2 = {"l": (0.55, 0.50, 0.50, 0.55, 0.30), "m": (4.75, 5.25, 5.25, 4.75, 60.0)}

PRESETS: dict[str, dict[str, tuple[float, ...]]] = {
    "table_2_3": _TABLE_2_3,
    "table_3_2": _TABLE_3_2,
    "ch5": _TABLE_2_3,
}
# the same robot appears under several table numbers in the thesis
ALIASES = {"table_4_2": "table_2_3", "table_6_1": "table_2_3", "table_7_1": "table_2_3"}

M_WM_DEFAULT = 5.0  # kg, chapter 5 text ("a 5 [kg] wobbling mass")

RIGID_NAMES = (
    *(f"l{i}" for i in range(1, 6)),
    *(f"m{i}" for i in range(1, 6)),
    *(f"I{i}" for i in range(1, 6)),
    "g",
    "m_wm",
    "x_wm0",
)


def preset_names() -> list[str]:
    """Return the accepted preset names (canonical names first, then aliases)."""
    return [*PRESETS, *ALIASES]


def resolve_params(preset: str, overrides: dict[str, float]) -> dict[str, float]:
    """Return the full rigid-body parameter dict of a preset with per-parameter overrides.

    Parameters
    ----------
    preset : str
        One of :func:`preset_names`.
    overrides : dict
        Any of ``l1..l5`` [m], ``m1..m5`` [kg], ``I1..I5`` [kg m^2], ``g`` [m/s^2], ``m_wm``
        [kg], ``x_wm0`` [m]. Inertias not overridden follow ``m_i l_i^2 / 12`` of the
        (possibly overridden) mass and length.

    Returns
    -------
    dict
        ``{name: float}`` for every name in :data:`RIGID_NAMES`.

    Raises
    ------
    InputError
        Unknown preset or parameter name, non-finite value, non-positive length or g,
        negative mass or inertia, ``x_wm0`` outside the torso.
    """
    if not isinstance(preset, str) or (preset not in PRESETS and preset not in ALIASES):
        raise InputError(
            f"unknown preset {preset!r}; allowed: {', '.join(preset_names())}"
        )
    base = PRESETS[ALIASES.get(preset, preset)]
    unknown = sorted(set(overrides) - set(RIGID_NAMES))
    if unknown:
        raise InputError(
            f"unknown model parameter {unknown[0]!r}; allowed: {', '.join(RIGID_NAMES)}"
        )
    out: dict[str, float] = {}
    for i in range(5):
        out[f"l{i + 1}"] = base["l"][i]
        out[f"m{i + 1}"] = base["m"][i]
    out["g"] = G_DEFAULT
    out["m_wm"] = M_WM_DEFAULT
    for k, v in overrides.items():
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise InputError(f"model parameter {k}={v!r} is not a number") from None
        if not math.isfinite(fv):
            raise InputError(f"model parameter {k}={v!r} must be finite")
        out[k] = fv
    for i in range(1, 6):
        if f"I{i}" not in out:
            out[f"I{i}"] = out[f"m{i}"] * out[f"l{i}"] ** 2 / 12.0
    out.setdefault("x_wm0", out["l5"] / 2.0)
    for k in RIGID_NAMES:
        v = out[k]
        if k[0] == "l" and v <= 0.0:
            raise InputError(f"link length {k}={v} must be > 0 m")
        if k[0] == "m" and v < 0.0:
            raise InputError(f"mass {k}={v} must be >= 0 kg")
        if k[0] == "I" and v < 0.0:
            raise InputError(f"inertia {k}={v} must be >= 0 kg m^2")
    if out["g"] <= 0.0:
        raise InputError(f"gravity g={out['g']} must be > 0 m/s^2")
    if not 0.0 <= out["x_wm0"] <= out["l5"]:
        raise InputError(f"x_wm0={out['x_wm0']} must lie on the torso, in [0, l5={out['l5']}] m")
    if sum(out[f"m{i}"] for i in range(1, 6)) <= 0.0:
        raise InputError("the link masses m1..m5 must not all be zero")
    return {k: float(out[k]) for k in RIGID_NAMES}
