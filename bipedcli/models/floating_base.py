"""Soft-ground contact of the floating-base 5-link model (thesis eqs. 6.7-6.10).

The floating-base coordinates are ``q_f = [x_st, y_st, theta1..theta5 (, x_wm)]`` (eq. 6.7):
the stance-foot position is free and the ground acts on it through ``lambda = [lambda_x,
lambda_y]`` (eq. 6.8).
"""

from __future__ import annotations

import casadi as ca


def ground_force_y(y_foot: ca.SX, ydot_foot: ca.SX, k: ca.SX, d: ca.SX, y_ground: ca.SX) -> ca.SX:
    """Vertical soft-ground force on a foot [N] (eq. 6.10, damping gated by contact).

    Parameters
    ----------
    y_foot, ydot_foot : casadi.SX
        Foot height [m] and vertical velocity [m/s].
    k : casadi.SX
        Ground stiffness [N/m].
    d : casadi.SX
        Ground damping [N s/m].
    y_ground : casadi.SX
        Ground height under the foot [m].

    Returns
    -------
    casadi.SX
        ``k (y_ground - y_foot) - d ydot_foot`` while the foot penetrates
        (``y_foot < y_ground``), else exactly 0.

    Notes
    -----
    Eq. 6.10 reads ``max(k (y_ground - y_st), 0) - d ydot_st``; taken literally its damping
    term acts with the foot in the air. The ground can only act in contact, so we apply the
    whole spring-damper only while penetrating (the value may still be slightly negative when
    the foot leaves fast, as in eq. 6.10).
    """
    pen = y_ground - y_foot
    return ca.if_else(pen > 0, k * pen - d * ydot_foot, 0)
