"""The ONE angle convention of the 5-link biped, and the thesis's bounds mapped into it.

Convention (full text and figure-in-words: ``docs/conventions.md``)
--------------------------------------------------------------------
World frame: x forward (walking direction), y up, stance foot at the origin (pinned model).
Every link angle ``theta_i`` is ABSOLUTE, measured from the upward vertical, POSITIVE TOWARDS
+x (clockwise in a figure with x to the right): a link direction ``e(theta) = (sin theta,
cos theta)``. Each leg link points from its foot end towards the hip, the torso from the hip
to its top:

* ``theta1`` stance shank, stance foot -> stance knee
* ``theta2`` stance thigh, stance knee -> hip
* ``theta3`` swing thigh,  swing knee  -> hip
* ``theta4`` swing shank,  swing foot  -> swing knee
* ``theta5`` torso,        hip         -> torso top

So relabelling the legs after an impact is a pure swap ``(theta1, theta2, theta3, theta4) ->
(theta4, theta3, theta2, theta1)`` and standing straight is ``q = 0``.

Joint angles (actuator coordinates, also the biarticular-spring angles):

* knee flexion   ``phi_k = theta_shank - theta_thigh``   (>= 0 for a human-like knee)
* hip flexion    ``phi_h = theta5 - theta_thigh``        (> 0 thigh in front of the torso)
* ankle          ``theta1``

Torques/forces are positive in the direction that increases the coordinate they drive.

The thesis uses other conventions per chapter: chapter 4 (eqs. 4.15-4.16) writes the stance
knee as ``theta2 - theta1`` with a 90 degree offset and the swing knee as ``theta4 - theta3``
modulo 360 degrees; chapters 5-7 (eqs. 5.10, 5.18-5.19, 7.8, section 6.2) write the stance
knee ``theta2`` as a flexion angle and the swing knee ``theta4`` modulo 360 degrees; all write
the torso angle from the horizontal (90 degrees = upright). :func:`chapter_bounds` is the one
place that translates them.
"""

from __future__ import annotations

import math
from typing import Any

from bipedcli.errors import InputError

_DEG = math.pi / 180.0


def _deg(lo: float, hi: float) -> tuple[float, float]:
    return (lo * _DEG, hi * _DEG)


def _torso_from_horizontal(lo_deg: float, hi_deg: float) -> tuple[float, float]:
    """Thesis torso angle from the +x axis (90 deg upright) -> ours from vertical, +forward."""
    return _deg(90.0 - hi_deg, 90.0 - lo_deg)


def chapter_bounds(chapter: int) -> dict[str, Any]:
    """Return a chapter's constraint bounds in this project's angle convention.

    Parameters
    ----------
    chapter : int
        4 (eqs. 4.15-4.23), 5 (eqs. 5.18-5.26) or 6 (section 6.2 / 6.2.1).

    Returns
    -------
    dict
        ``knee_flexion_st``, ``knee_flexion_sw``: (lo, hi) bounds [rad] on
        ``phi_k = theta_shank - theta_thigh`` of the stance and swing leg;
        ``torso``: (lo, hi) [rad] on ``theta5`` (from vertical, + forward);
        ``joint_speed``: max |joint rate| [rad/s]; ``r``: (lo, hi) lever ratio [-];
        ``kappa_bar``: (lo, hi) [Nm]; ``step_length`` [m]; ``obstacle``: dict ``d, w, h`` [m]
        of the virtual ellipse; plus per chapter ``zmp`` (lo, hi) [m] (ch. 4),
        ``alpha_dot_min`` [rad/s], ``torque_limit`` [Nm], ``x_wm`` (lo, hi) as fractions of
        ``l5`` (ch. 5), ``swing_foot_end`` velocity bounds (ch. 5, 6). ``source`` names the
        equations.

    Raises
    ------
    InputError
        For a chapter without 5-link bounds.

    Notes
    -----
    Chapter 4's stance-knee bound ``95 < theta2 - theta1 < 112.5 deg`` carries a 90 degree
    offset of that chapter's figure convention; we read it as a flexion of 5-22.5 degrees, the
    same range chapter 5 states directly ("same as in Chapter 4"). Swing knee: chapter 4
    ``270 < theta4 - theta3 < 360`` -> flexion 0-90 deg; chapters 5/6 ``270 < theta4 < 345``
    -> flexion 15-90 deg. Torso ``80 < theta5 < 90`` from the horizontal -> 0-10 deg forward
    lean.
    """
    common = {
        "torso": _torso_from_horizontal(80.0, 90.0),
        "joint_speed": 10.0,
        "r": (0.01, 5.0),
        "kappa_bar": (0.0, 2000.0),
        "step_length": 0.25,
    }
    if chapter == 4:
        return {
            **common,
            "knee_flexion_st": _deg(95.0 - 90.0, 112.5 - 90.0),  # 90 deg offset of ch. 4
            "knee_flexion_sw": _deg(360.0 - 360.0, 360.0 - 270.0),
            "zmp": (-0.1, 0.25),
            "obstacle": {"d": 0.0, "w": 0.1, "h": 0.02},
            "source": "thesis eqs. 4.15-4.23",
        }
    if chapter in (5, 6):
        out = {
            **common,
            "knee_flexion_st": _deg(5.0, 22.5),
            "knee_flexion_sw": _deg(360.0 - 345.0, 360.0 - 270.0),
            "alpha_dot_min": 0.3,
            "obstacle": {"d": 0.0, "w": 0.2, "h": 0.05},
            "swing_foot_end": {"ydot_max": -0.2, "xdot_max": 0.0},
        }
        if chapter == 5:
            out.update(
                torque_limit=50.0,
                x_wm=(0.0, 1.0),
                source="thesis eqs. 5.18-5.26",
            )
        else:
            out.update(
                stepdown_swing_foot_y=(-0.11, -0.10),
                source="thesis section 6.2 and 6.2.1",
            )
        return out
    raise InputError(f"no 5-link constraint bounds for chapter {chapter!r}; allowed: 4, 5, 6")
