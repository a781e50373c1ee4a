"""The SLIP template family: bipedal SLIP, SLIP-SL and VSLIP-SL (thesis chapters 2 and 3).

Public API::

    from bipedcli.models import slip, slipsl, vslipsl   # (defined here in slip_family)

    m = slipsl()                        # Table 2.1 constants, Fig. 2.7 trajectory A springs
    m.p_names, m.p_default              # parameter vector p (optimizable, eq. 2.16)
    m.forward_dynamics(q, qdot)         # single stance, q = [x_M, y_M, theta, r]
    m.fn.forward_dynamics               # the casadi SX Function behind it: (q, qdot, x_st, p)
    m.ds_forward_dynamics(z, zdot, feet)  # double stance point mass, feet = [x_st, x_sw]
    m.touchdown(q, qdot, x_st)          # -> (z, zdot, feet)
    m.liftoff(z, zdot, feet)            # -> (q, qdot, x_st)

    v = vslipsl()
    v.forward_dynamics(q, qdot, u=[u1, u2, u3])   # stiffness k = k_nominal + u

See ``docs/slip-models.md`` for the geometry, conventions and the choices made where the
thesis is open.
"""

from __future__ import annotations

from typing import Any

from bipedcli.models.slip_bipedal import SLIPModel
from bipedcli.models.slip_params import (
    SLIP_CONSTANT_BOUNDS,
    SLIP_PARAM_BOUNDS,
    SLIP_PRESETS,
    SLIPSL_CONSTANT_BOUNDS,
    SLIPSL_PARAM_BOUNDS,
    SLIPSL_PRESETS,
    resolve,
)
from bipedcli.models.slip_sl import SLIPSLModel, VSLIPSLModel

__all__ = ["SLIPModel", "SLIPSLModel", "VSLIPSLModel", "presets", "slip", "slipsl", "vslipsl"]


def _i_swleg(v: dict[str, float]) -> float:
    # Table 2.1: I_swLeg = m_swLeg L_thigh^2 / 12 (uniform rod about its centre)
    return v["m_swLeg"] * v["L_thigh"] ** 2 / 12.0


def slip(preset: str = "geyer2006", **overrides: Any) -> SLIPModel:
    """Build the bipedal SLIP walking model.

    Parameters
    ----------
    preset : {"geyer2006", "table_2_1"}
        Parameter set, see :mod:`bipedcli.models.slip_params`.
    **overrides : float
        Constants ``m`` (kg), ``g`` (m/s^2) and default parameters ``k`` (N/m), ``L0`` (m),
        ``alpha0`` (rad, angle of attack from the ground, in (0, pi)).

    Returns
    -------
    SLIPModel

    Raises
    ------
    bipedcli.errors.InputError
        Unknown preset or parameter, negative mass or stiffness, non-finite value.
    """
    constants, params = resolve(
        "slip", preset, SLIP_PRESETS, SLIP_CONSTANT_BOUNDS, SLIP_PARAM_BOUNDS, overrides
    )
    return SLIPModel(constants, params)


def slipsl(preset: str = "table_2_1", **overrides: Any) -> SLIPSLModel:
    """Build SLIP-SL (thesis eqs. 2.1–2.6).

    Parameters
    ----------
    preset : {"table_2_1"}
        Table 2.1 constants; default ``p`` from Figure 2.7, trajectory A.
    **overrides : float
        Constants ``m_M, m_swLeg, m_swFoot`` (kg, > 0), ``L_thigh`` (m, > 0), ``I_swLeg``
        (kg*m^2, default ``m_swLeg L_thigh^2 / 12``), ``g`` (m/s^2), and default parameters
        ``k0_ss, k0_ds, k_swFoot`` (N/m, >= 0), ``k_swLeg`` (N*m/rad, >= 0), ``L0_ss, L0_ds``
        (m, > 0), ``r0`` (m), ``theta0`` (rad).

    Returns
    -------
    SLIPSLModel

    Raises
    ------
    bipedcli.errors.InputError
        Unknown preset or parameter, negative mass or stiffness, non-finite value.
    """
    constants, params = resolve(
        "slipsl",
        preset,
        SLIPSL_PRESETS,
        SLIPSL_CONSTANT_BOUNDS,
        SLIPSL_PARAM_BOUNDS,
        overrides,
        derived={"I_swLeg": _i_swleg},
    )
    return SLIPSLModel(constants, params)


def vslipsl(preset: str = "table_2_1", **overrides: Any) -> VSLIPSLModel:
    """Build VSLIP-SL: SLIP-SL with variable-stiffness inputs (thesis eqs. 3.1–3.2).

    Single stance inputs ``u = [u1, u2, u3]`` change the stiffness of the stance leg spring
    (N/m), swing leg torsional spring (N*m/rad) and swing foot spring (N/m); double stance
    inputs ``u = [u4, u5]`` (N/m) those of the stance (leading) and swing (trailing) leg.
    Parameters as :func:`slipsl`.

    Returns
    -------
    VSLIPSLModel
    """
    constants, params = resolve(
        "vslipsl",
        preset,
        SLIPSL_PRESETS,
        SLIPSL_CONSTANT_BOUNDS,
        SLIPSL_PARAM_BOUNDS,
        overrides,
        derived={"I_swLeg": _i_swleg},
    )
    return VSLIPSLModel(constants, params)


def presets(model: str) -> list[str]:
    """Return the preset names of ``"slip"``, ``"slipsl"`` or ``"vslipsl"``."""
    from bipedcli.errors import InputError

    table = {"slip": SLIP_PRESETS, "slipsl": SLIPSL_PRESETS, "vslipsl": SLIPSL_PRESETS}
    if model not in table:
        raise InputError(f"unknown template model {model!r}; allowed: slip, slipsl, vslipsl")
    return sorted(table[model])
