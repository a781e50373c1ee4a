"""Default initial guesses for the 5-link gait problems (inverse kinematics keyframes).

The guess is three postures — start of the step (hip behind the stance foot, swing foot on the
ground one step behind), mid-swing (hip above the stance foot, swing foot lifted) and end of the
step (the start posture mirrored, swing foot on the ground one step ahead) — interpolated
linearly in time, with velocities from finite differences of the interpolation. Postures are
built by planar two-link inverse kinematics with the knee bent forward (our convention,
``docs/conventions.md``).
"""

from __future__ import annotations

import math

import numpy as np

from bipedcli.models.biped import FiveLinkModel
from bipedcli.optimize import Guess, PhaseGuess


def leg_ik(foot: np.ndarray, hip: np.ndarray, l_shank: float, l_thigh: float
           ) -> tuple[float, float]:
    """Absolute shank and thigh angles [rad] of a leg from its foot and hip positions [m].

    Angles are measured from the upward vertical, positive towards +x, both links pointing
    from the foot towards the hip; the knee is bent forward (shank angle > thigh angle).
    """
    d = hip - foot
    dist = float(np.hypot(d[0], d[1]))
    dist = min(dist, 0.999 * (l_shank + l_thigh))
    beta = math.atan2(d[0], d[1])
    cos_g = (l_shank**2 + dist**2 - l_thigh**2) / (2.0 * l_shank * dist)
    gamma = math.acos(max(-1.0, min(1.0, cos_g)))
    shank = beta + gamma
    knee = foot + l_shank * np.array([math.sin(shank), math.cos(shank)])
    e = hip - knee
    thigh = math.atan2(e[0], e[1])
    return shank, thigh


def posture(model: FiveLinkModel, hip: np.ndarray, swing_foot: np.ndarray,
            torso: float = 0.05) -> np.ndarray:
    """Joint coordinates q of a posture (stance foot at the origin).

    Parameters
    ----------
    model : FiveLinkModel
        The robot (link lengths).
    hip : numpy.ndarray
        Hip position, m.
    swing_foot : numpy.ndarray
        Swing-foot position, m.
    torso : float
        Torso angle from the vertical, rad.
    """
    pr = model.params
    th1, th2 = leg_ik(np.zeros(2), hip, pr["l1"], pr["l2"])
    th4, th3 = leg_ik(swing_foot, hip, pr["l4"], pr["l3"])
    q = [th1, th2, th3, th4, torso]
    if "x_wm" in model.q_names:
        q.append(pr["x_wm0"])
    return np.array(q)


def default_walking_guess(model: FiveLinkModel, step_length: float, step_time: float,
                          knee_bend: float = 0.12, lift: float = 0.06) -> Guess:
    """Keyframe guess of one walking step.

    Parameters
    ----------
    model : FiveLinkModel
        The robot.
    step_length : float
        Step length, m.
    step_time : float
        Guessed step duration, s.
    knee_bend : float
        Hip height below the straight-leg height, m (bends the stance knee).
    lift : float
        Swing-foot height at mid-swing, m.
    """
    pr = model.params
    h = pr["l1"] + pr["l2"] - knee_bend
    half = 0.5 * step_length
    q_start = posture(model, np.array([-half, h]), np.array([-step_length, 0.0]))
    q_mid = posture(model, np.array([0.0, h + 0.01]), np.array([-0.05, lift]))
    q_end = posture(model, np.array([half, h]), np.array([step_length, 0.0]))
    s_knots = np.array([0.0, 0.5, 1.0])
    q_knots = np.vstack([q_start, q_mid, q_end])
    qdot_mean = (q_end - q_start) / step_time

    def xg(s: float) -> np.ndarray:
        q = np.array([np.interp(s, s_knots, q_knots[:, i]) for i in range(q_knots.shape[1])])
        return np.concatenate([q, qdot_mean])

    return Guess(phases=(PhaseGuess(x=xg, u=np.zeros(model.n_u), T=step_time),))


def default_stepdown_guess(model: FiveLinkModel, x_start: np.ndarray, step_length: float,
                           drop: float, step_time: float = 0.3) -> Guess:
    """Guess of the stepping-down motion: from the walking gait's end to a lowered landing.

    Parameters
    ----------
    model : FiveLinkModel
        The robot.
    x_start : numpy.ndarray
        Walking gait's final state [rad, rad/s].
    step_length : float
        Landing position of the swing foot, m.
    drop : float
        Landing height of the swing foot (negative: below the stance foot), m.
    step_time : float
        Guessed duration, s.
    """
    n_q = model.n_q
    q0 = np.asarray(x_start[:n_q], dtype=float)
    hip0 = np.asarray(model.points(q0)["hip"], dtype=float)
    hip1 = np.array([hip0[0] + 0.5 * step_length * step_time / 0.6, hip0[1] + 0.3 * drop])
    q1 = posture(model, hip1, np.array([step_length, drop]), torso=float(q0[4]))
    qdot1 = (q1 - q0) / step_time

    def xg(s: float) -> np.ndarray:
        return np.concatenate([q0 + s * (q1 - q0), (1.0 - s) * x_start[n_q:] + s * qdot1])

    return Guess(phases=(PhaseGuess(x=xg, u=np.zeros(model.n_u), T=step_time),))
