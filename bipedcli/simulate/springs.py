"""Simulate a stored gait with other biarticular springs: ``--springs R,KAPPA_BAR``.

The reading (thesis section 6.4.3, Figs. 6.10-6.12): the *same* reference trajectory (the
gait's stored states, hence the same alpha table and step-down gait), on a robot whose
biarticular springs are replaced. The springs enter the equations of motion as the torque
``tau(q)`` of eq. 6.1; in the bar variables of eqs. 6.3-6.5 (and 4.7-4.11) their energy is

    U = 1/2 kappa_bar (r (phi_h - phi_h0) - (phi_k - phi_k0))^2          [J]

with the lever-arm ratio ``r = r_h / r_k`` [-] and ``kappa_bar = kappa r_k^2`` [Nm] (kappa
[N/m] the spring stiffness, r_h, r_k [m] the lever arms). An override sets ``kappa_bar`` and
``r`` of the simulated model (entries 0 and 1 of ``p_model``; the set points ``phi_h0``,
``phi_k0`` and ``r_h`` stay the gait's), so

* the plant has the new springs, and the phase controller's feedback linearization
  (eq. 6.15, ``u = (T M^-1 S)^-1 (v + T M^-1 (H - tau))``) sees the new ``tau``: it
  compensates the new spring torques, within the actuators' +-200 Nm (the reading
  ``--controller-springs plant``, the default); with ``--controller-springs gait`` its
  ``tau`` keeps the springs the gait was optimized with (:func:`gait_springs`), so the
  difference acts on the closed loop as an unmodelled torque
  (:data:`bipedcli.control.phase.CONTROLLER_SPRINGS`);
* ``kappa_bar = 0`` removes the springs exactly ("the default model", ``tau = 0``), whatever
  ``r`` is;
* a gait optimized without springs can be given springs (its model is built with them);
* the ``ffpd`` controller replays the gait's stored feed-forward torques (eq. 4.25), which
  were optimal for the gait's own springs, not for the new ones.

Allowed values are the box of the thesis's optimization (section 6.2, same as chapter 4):
``0.01 <= r <= 5`` and ``0 <= kappa_bar <= 2000`` Nm.
"""

from __future__ import annotations

import math

import numpy as np

from bipedcli.errors import InputError
from bipedcli.models.conventions import chapter_bounds
from bipedcli.store import Entry

#: Allowed lever-arm ratio r = r_h / r_k [-] (section 6.2 optimization bounds).
R_BOUNDS: tuple[float, float] = tuple(chapter_bounds(6)["r"])  # type: ignore[assignment]
#: Allowed kappa_bar = kappa r_k^2 [Nm] (section 6.2 optimization bounds).
KAPPA_BAR_BOUNDS: tuple[float, float] = tuple(chapter_bounds(6)["kappa_bar"])  # type: ignore[assignment]


def check_springs(springs: tuple[float, float], option: str = "--springs") -> tuple[float, float]:
    """Validate ``(r, kappa_bar)`` and return it as floats.

    Parameters
    ----------
    springs : tuple of float
        Lever-arm ratio r [-] and stiffness kappa_bar [Nm].
    option : str
        The option named in error messages.

    Returns
    -------
    tuple of float
        ``(r, kappa_bar)``.

    Raises
    ------
    InputError
        Not two finite numbers, or a value outside :data:`R_BOUNDS` / :data:`KAPPA_BAR_BOUNDS`.
    """
    try:
        r, kb = (float(v) for v in springs)
    except (TypeError, ValueError):
        raise InputError(f"{option} {springs!r} must be two numbers R,KAPPA_BAR") from None
    lo, hi = R_BOUNDS
    if not (math.isfinite(r) and lo <= r <= hi):
        raise InputError(f"{option}: lever-arm ratio r = {r:g} is out of range; allowed: "
                         f"{lo:g} to {hi:g}")
    lo, hi = KAPPA_BAR_BOUNDS
    if not (math.isfinite(kb) and lo <= kb <= hi):
        raise InputError(f"{option}: kappa_bar = {kb:g} Nm is out of range; allowed: "
                         f"{lo:g} to {hi:g} Nm")
    return r + 0.0, kb + 0.0


def parse_springs(text: str | None) -> tuple[float, float] | None:
    """Parse ``--springs R,KAPPA_BAR`` (e.g. ``2.2,105``); None when not given.

    Parameters
    ----------
    text : str or None
        The option value: lever-arm ratio r [-], a comma, kappa_bar [Nm].

    Returns
    -------
    tuple of float or None
        ``(r, kappa_bar)``.
    """
    if text is None:
        return None
    parts = str(text).split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        values = (float(parts[0]), float(parts[1]))
    except ValueError:
        raise InputError(f"--springs {text!r} must be R,KAPPA_BAR (lever-arm ratio r [-], "
                         "stiffness kappa_bar [Nm]), e.g. 2.2,105") from None
    return check_springs(values)


def gait_springs(walk: Entry) -> tuple[float, float]:
    """``(r, kappa_bar)`` [-, Nm] a gait was optimized with (its stored ``p_model``).

    Parameters
    ----------
    walk : Entry
        A 5-link gait.

    Returns
    -------
    tuple of float
        Its springs; ``kappa_bar = 0`` (no springs, ``r`` as stored) for a gait optimized
        without biarticular springs.
    """
    p = np.asarray(walk.array("p_model"), dtype=float)
    kb = float(p[0]) if (walk.spec.get("model") or {}).get("biarticular") else 0.0
    return float(p[1]), kb


def with_springs(p_model: np.ndarray, springs: tuple[float, float]) -> np.ndarray:
    """A copy of a gait's ``p_model`` with ``kappa_bar`` [Nm] and ``r`` [-] replaced.

    Parameters
    ----------
    p_model : ndarray
        ``kappa_bar [Nm], r [-], phi_h0 [rad], phi_k0 [rad], r_h [m]``
        (:data:`bipedcli.models.biarticular.P_NAMES`).
    springs : tuple of float
        ``(r, kappa_bar)``.

    Returns
    -------
    ndarray
        The new parameter vector.
    """
    r, kb = springs
    p = np.array(p_model, dtype=float, copy=True)
    p[0], p[1] = kb, r
    return p


__all__ = ["KAPPA_BAR_BOUNDS", "R_BOUNDS", "check_springs", "gait_springs", "parse_springs",
           "with_springs"]
