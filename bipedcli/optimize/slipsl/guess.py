"""Default initial guess of the SLIP-SL gait problem (no stored gait needed).

A level walk at constant CoM height ``y_CoM = 0.95 m`` and constant forward speed ``v``:

* double stance: the CoM moves through ``x = L/2 +- v T2 / 2`` between the feet ``[L, 0]``;
* single stance: the start state is the lift-off map (``bipedcli.models``) of the CoM state
  with the swing foot at rest at ``x = -L``; the end configuration puts the swing foot at
  ``(L, 0)`` under the CoM (same map, used for the geometry only); the coordinates are
  interpolated linearly between the two, with ``r`` shortened by 0.12 m at mid-swing so the
  foot clears the obstacle of eq. 2.21, and ``qdot`` is the time derivative of that path.

The swing-leg springs of the guess are set so that the free swing lasts half a pendulum
period (``k_swLeg``) and the foot spring makes one retract-extend cycle (``k_swFoot``) in
``T1``, about the mean swing configuration (``theta0``, ``r0``).

This guess is neither dynamically consistent nor periodic; it puts IPOPT in the right branch
(leg below the hip, foot swinging forward). Step time ``T = L / v`` split 80 / 20 between
single and double stance.
"""

from __future__ import annotations

import numpy as np

from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.optimize import Guess, PhaseGuess, samples
from bipedcli.optimize.slipsl.settings import PARAM_NAMES, SlipslSettings

#: CoM height of the guess, m.
Y_COM_GUESS = 0.95
#: Step time of the guess when only the speed or only the step length is given, s.
STEP_TIME_GUESS = 0.4


def guess_step(st: SlipslSettings) -> tuple[float, float]:
    """Step length (m) and average speed (m/s) of the default guess for a target."""
    if st.target == "step_length":
        L = float(st.value)
        return L, L / STEP_TIME_GUESS
    v = float(st.value)
    return float(np.clip(v * STEP_TIME_GUESS, 0.15, 0.8)), v


def default_guess(model: SLIPSLModel, st: SlipslSettings, n: int = 41) -> Guess:
    """Initial guess of :func:`~bipedcli.optimize.slipsl.builder.slipsl_problem`.

    Parameters
    ----------
    model : SLIPSLModel
        The template.
    st : SlipslSettings
        Target and bounds (the parameter guess is the model default clipped into eq. 2.17).
    n : int
        Samples of the single stance path.

    Returns
    -------
    Guess
        Both phases and the parameters (model parameters and step length).
    """
    L, v = guess_step(st)
    T = L / v
    T1, T2 = 0.8 * T, 0.2 * T
    lo, hi = st.param_bounds()
    p = np.clip(np.asarray(model.p_default, dtype=float), lo, hi)
    p[PARAM_NAMES.index("theta0")] = np.clip(1.5 * np.pi, lo[-1], hi[-1])
    y = Y_COM_GUESS
    zdot = np.array([v, 0.0])
    x_c0 = -L / 2 + v * T2 / 2
    x_c1 = L / 2 - v * T2 / 2
    q0, qd0, _ = model.liftoff([x_c0, y], zdot, [0.0, -L], p=p)
    q1, _, _ = model.liftoff([x_c1, y], zdot, [0.0, L], p=p)
    q0, q1, qd0 = (np.asarray(a, dtype=float).reshape(-1) for a in (q0, q1, qd0))
    s = np.linspace(0.0, 1.0, n)
    q = (1 - s)[:, None] * q0 + s[:, None] * q1
    q[:, 3] -= 0.12 * np.sin(np.pi * s)
    # springs tuned so the free swing is half a pendulum period and the foot spring makes one
    # full retract-extend cycle in T1 (linearised about the mean swing-leg configuration)
    c = model.constants
    lr = c["L_thigh"] + float(np.mean(q[:, 3]))
    inertia = c["I_swLeg"] + c["m_swLeg"] * (c["L_thigh"] / 2) ** 2 + c["m_swFoot"] * lr**2
    grav = c["g"] * (c["m_swLeg"] * c["L_thigh"] / 2 + c["m_swFoot"] * lr)
    i = {name: k for k, name in enumerate(PARAM_NAMES)}
    p[i["k_swLeg"]] = (np.pi / T1) ** 2 * inertia - grav
    p[i["k_swFoot"]] = c["m_swFoot"] * (2 * np.pi / T1) ** 2
    p[i["theta0"]] = 0.5 * (q0[2] + q1[2])
    p[i["r0"]] = float(np.mean(q[:, 3]))
    p = np.clip(p, lo, hi)
    qd = np.gradient(q, s * T1, axis=0)
    qd[0] = qd0
    x_ss = np.hstack([q, qd])
    ds = np.array([[L / 2 - v * T2 / 2, y, v, 0.0], [L / 2 + v * T2 / 2, y, v, 0.0]])
    return Guess(
        phases=(
            PhaseGuess(x=samples(s, x_ss), z=1.0, T=T1),
            PhaseGuess(x=samples([0.0, 1.0], ds), z=1.0, T=T2),
        ),
        p=[*p.tolist(), L],
    )
