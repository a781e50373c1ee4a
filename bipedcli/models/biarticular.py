"""Biarticular RF/HA springs between torso and shank (thesis eqs. 4.7-4.13, 6.3-6.5, 7.6-7.8).

Each leg carries two unidirectional linear springs with the same set points: rectus femoris
(RF, in front: shortened by hip flexion, stretched by knee flexion) and hamstrings (HA, behind:
the opposite). With hip/knee flexion angles ``phi_h``, ``phi_k`` (see
:mod:`bipedcli.models.conventions`) the HA stretch is eq. 4.8,

    Delta_l = r_h (phi_h - phi_h0) - r_k (phi_k - phi_k0)          [m],

and the RF stretch is ``-Delta_l``. Only the stretched one pulls (unidirectional), so the two
together store exactly the quadratic energy of eq. 4.7, ``U = 1/2 kappa Delta_l^2``: they act
as one bidirectional spring. With ``r = r_h / r_k`` and ``kappa_bar = kappa r_k^2`` (eq. 4.10)

    U = 1/2 kappa_bar (r (phi_h - phi_h0) - (phi_k - phi_k0))^2      [J],

and the joint torques are ``tau = -dU/dq`` (eq. 4.9 / 4.11; the thesis writes them in its own
coordinates, we differentiate in ours). ``kappa_bar = 0`` removes the springs exactly.

Variable stiffness (chapter 7, eq. 7.6): the stiffness becomes ``kappa + u_n`` [N/m] with a
stiffness input ``u_n`` per leg; in the bar variables ``kappa_bar + u_n r_k^2`` with
``r_k = r_h / r``, so the hip lever arm ``r_h`` [m] is then a parameter (default 0.02 m, the
value chapter 4 chose for simulation).

Set points: the thesis leaves ``phi_h0, phi_k0`` open. This module's defaults (the ONE place they
are chosen) are ``phi_h0 = 0`` and ``phi_k0 = 0`` rad: springs relaxed with the leg straight and
in line with the torso. Only ``r phi_h0 - phi_k0`` matters; both stay tunable parameters.
"""

from __future__ import annotations

import casadi as ca

DEFAULTS: dict[str, float] = {
    "kappa_bar": 0.0,  # Nm
    "r": 1.0,  # -, r_h / r_k
    "phi_h0": 0.0,  # rad, hip-flexion set point
    "phi_k0": 0.0,  # rad, knee-flexion set point
    "r_h": 0.02,  # m, hip lever arm (only used by variable stiffness; thesis ch. 4 value)
}
P_NAMES: tuple[str, ...] = tuple(DEFAULTS)


def deflection_bar(phi_h: ca.SX, phi_k: ca.SX, r: ca.SX, phi_h0: ca.SX, phi_k0: ca.SX) -> ca.SX:
    """Normalised HA stretch ``Delta_l / r_k`` [rad] (eqs. 4.8, 4.10).

    Parameters
    ----------
    phi_h, phi_k : casadi.SX
        Hip and knee flexion angles [rad].
    r : casadi.SX
        Lever ratio ``r_h / r_k`` [-].
    phi_h0, phi_k0 : casadi.SX
        Set points [rad].

    Returns
    -------
    casadi.SX
        ``r (phi_h - phi_h0) - (phi_k - phi_k0)``; positive stretches HA, negative RF.
    """
    return r * (phi_h - phi_h0) - (phi_k - phi_k0)


def spring_energy(dl_bar: ca.SX, kappa_bar_eff: ca.SX) -> ca.SX:
    """Energy of one leg's RF+HA pair [J] (eq. 4.7 in bar variables).

    Parameters
    ----------
    dl_bar : casadi.SX
        Normalised stretch from :func:`deflection_bar` [rad].
    kappa_bar_eff : casadi.SX
        Effective ``kappa_bar`` [Nm] (plus ``u r_k^2`` with variable stiffness).

    Returns
    -------
    casadi.SX
        ``1/2 kappa_bar_eff dl_bar^2``.
    """
    return 0.5 * kappa_bar_eff * dl_bar**2


def muscle_forces(dl: ca.SX, kappa: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Tensions [N] of the unidirectional RF and HA springs for a stretch ``dl`` [m].

    Parameters
    ----------
    dl : casadi.SX
        HA stretch ``Delta_l`` [m] (eq. 4.8).
    kappa : casadi.SX
        Spring stiffness [N/m].

    Returns
    -------
    tuple
        ``(F_RF, F_HA)``, each >= 0; at most one is non-zero.
    """
    return kappa * ca.fmax(-dl, 0), kappa * ca.fmax(dl, 0)
