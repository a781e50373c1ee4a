"""Phase-based feedback linearization on the virtual stance-leg angle (thesis section 6.3).

References ``theta*(alpha)``, ``theta_dot*(alpha)`` are the walking gait's states at the
stored collocation points, linearly interpolated in alpha (the line stance foot -> hip,
``docs/conventions.md``). The actuated outputs are (eq. 6.17)::

    y = T (q*(alpha_hat) - q),   y_dot = T (qdot*(alpha_hat) - qdot)

with ``T`` the constant 4 x 5 task matrix of the outputs, one of two readings of the
thesis's theta_2..theta_5 (:data:`PHASE_OUTPUTS`): ``torso`` stance-knee, swing-hip and
swing-knee flexion and the absolute torso angle theta_5 (the bound "80 deg < theta_5 < 90 deg,
upper body straight" of section 6.2 reads theta_5 as the torso from the horizontal);
``joints`` the four actuated joint angles, knee and hip flexion of both legs (eq. 6.3, the
same as eqs. 5.8/5.10, gives the thesis's theta_1 no spring torque and puts the stance hip
spring torque on theta_5 alone: its theta_2..theta_5 are joint angles, and ``T`` "maps the
generalized coordinates to the actuated ones"; chapter 7's controller reads eq. 7.20 so).
``joints`` is the default since 2026-12-22 (:data:`bipedcli.readings.DEFAULT_PHASE_OUTPUTS`).
The input linearizes ``T qddot = v`` (eqs. 6.15, 6.16)::

    u = (T M^-1 S)^-1 (v + T M^-1 (H - tau)),   v = Kp y + Kd y_dot

with ``tau`` the spring torques of the controller's model: the robot's own springs, or, with
the robot's springs replaced, optionally the gait's (:data:`CONTROLLER_SPRINGS`).

Step logic (section 6.3):

* alpha at lift-off below the gait's range: the remapped ``alpha_hat = alpha + a alpha + b``
  of eq. 6.14 merges linearly into alpha at the middle grid point (k = N/2);
* alpha at lift-off above the range ``alpha*(T)``: the gait has failed;
* alpha passing ``alpha*(T)`` before touch-down: the reference switches to the stepping-down
  gait (when one is given), whose states are appended to the table in alpha.

Default gains Kp = 9700, Kd = 220 (section 6.4.1).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.control.base import BIG, Controller, ReferenceTable, StepPlan, lagrange_eval
from bipedcli.control.reference import alpha_table
from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.readings import DEFAULT_PHASE_OUTPUTS
from bipedcli.store import Entry

DEFAULT_KP = 9700.0
DEFAULT_KD = 220.0
#: Readings of the velocity reference in eq. 6.16 (``y_dot``; the thesis writes only
#: ``theta_dot*(alpha)``, "the reference angular velocity", section 6.3): ``stored`` (default)
#: the optimized trajectory's joint rates interpolated in alpha, as written; ``consistent``
#: the rate of the position reference along the motion, (d theta*/d alpha) alpha_hat_dot,
#: which agrees with ``stored`` on the gait and does not ask for the gait's speed when the
#: robot moves slower or faster in alpha.
VELOCITY_REFS = ("stored", "consistent")
#: Readings of the springs in eq. 6.15's ``tau`` when the robot's biarticular springs were
#: replaced (``--springs``; the thesis does not say, section 6.4.3): ``plant`` (default) the
#: robot's actual springs, which the feedback linearization then cancels exactly; ``gait``
#: the springs the gait was optimized with (``M`` and ``H`` do not depend on the springs), a
#: controller that does not know its springs were swapped: the difference acts on the
#: closed loop as an unmodelled torque.
CONTROLLER_SPRINGS = ("plant", "gait")
#: Readings of the outputs ``y`` of eq. 6.17, ``theta_i* - theta_i`` for the thesis's
#: theta_2..theta_5 (see the module docstring): ``torso`` (the absolute torso angle and three
#: joint flexions; every run before 2026-12-22) or ``joints`` (the four actuated joint angles,
#: ``T = S^T``; the default, :data:`bipedcli.readings.DEFAULT_PHASE_OUTPUTS`).
PHASE_OUTPUTS = ("torso", "joints")


def parse_gains(text: str | None) -> tuple[str, float, float]:
    """``"Kp,Kd"`` (or ``"default"``/None) -> ``(label, Kp [1/s^2], Kd [1/s])``."""
    if text is None or str(text).strip() in ("default", "9700-220"):
        return "9700-220", DEFAULT_KP, DEFAULT_KD
    parts = str(text).replace(":", ",").replace("-", ",").split(",")
    try:
        kp, kd = (float(v) for v in parts)
    except ValueError:
        raise InputError(f"--gains {text!r} for phase must be 'Kp,Kd' (e.g. 9700,220) or "
                         "'default'") from None
    if kp < 0 or kd < 0:
        raise InputError(f"--gains {text!r}: gains must be >= 0")
    return f"{kp:g}-{kd:g}", kp, kd


def task_matrix(model: FiveLinkModel, outputs: str) -> ca.DM:
    """``T`` of eq. 6.17: rows stance-knee, swing-hip, swing-knee flexion, then the torso
    angle (``outputs="torso"``) or the stance-hip flexion (``"joints"``).

    Parameters
    ----------
    model : FiveLinkModel
        The pinned robot (absolute link angles, docs/conventions.md).
    outputs : {"torso", "joints"}
        The reading of the outputs (:data:`PHASE_OUTPUTS`).

    Returns
    -------
    casadi.DM
        4 x 5, constant.
    """
    if outputs not in PHASE_OUTPUTS:
        raise InputError(f"--phase-outputs {outputs!r} unknown; allowed: "
                         f"{', '.join(PHASE_OUTPUTS)}")
    # the actuated joint angles' rows, T = S^T (S = d phi / d q^T, constant for absolute link
    # angles; conventions.md): knee_st = th1 - th2, hip_sw = th5 - th3, knee_sw = th4 - th3,
    # hip_st = th5 - th2
    T = ca.DM(np.asarray(model.input_matrix(np.zeros(model.n_q)), dtype=float)[:, :4].T)
    if outputs == "torso":
        T[3, :] = 0.0
        T[3, 4] = 1.0  # the absolute torso angle th5 instead of the stance hip
    return T


class PhaseController(Controller):
    """Feedback linearization with references in alpha, eq. 6.14 remapping, step-down switch.

    Parameters
    ----------
    model : FiveLinkModel
        The point-foot robot (4 inputs).
    p_model : ndarray
        Model parameters of the gait (springs).
    walk : Entry
        The walking gait.
    stepdown : Entry, optional
        Its stepping-down gait.
    gains : str, optional
        ``"Kp,Kd"`` (default 9700, 220).
    velocity : {"stored", "consistent"}
        The velocity reference (:data:`VELOCITY_REFS`).
    springs : {"plant", "gait"}
        Whose springs eq. 6.15 compensates (:data:`CONTROLLER_SPRINGS`).
    p_gait : ndarray, optional
        With ``springs="gait"``: the model parameters with the springs the gait was optimized
        with (``kappa_bar`` [Nm], ``r`` [-], ...; ``kappa_bar = 0`` for a gait without
        springs), the controller's :attr:`p_control`.
    outputs : {"torso", "joints"}
        The outputs of eq. 6.17 (:data:`PHASE_OUTPUTS`).
    """

    name = "phase"

    def __init__(self, model: FiveLinkModel, p_model: NDArray[np.float64], walk: Entry,
                 stepdown: Entry | None = None, gains: str | None = None,
                 velocity: str = "stored", springs: str = "plant",
                 p_gait: NDArray[np.float64] | None = None,
                 outputs: str = DEFAULT_PHASE_OUTPUTS) -> None:
        if model.n_u != 4 or model.floating_base:
            raise InputError("the phase controller needs the point-foot robot (chapter 6 "
                             "gaits); use --controller ffpd for fully actuated gaits")
        if velocity not in VELOCITY_REFS:
            raise InputError(f"--velocity-ref {velocity!r} unknown; allowed: "
                             f"{', '.join(VELOCITY_REFS)}")
        if springs not in CONTROLLER_SPRINGS:
            raise InputError(f"--controller-springs {springs!r} unknown; allowed: "
                             f"{', '.join(CONTROLLER_SPRINGS)}")
        if (springs == "gait") != (p_gait is not None):
            raise InputError("the phase controller's springs 'gait' need the gait's model "
                             "parameters (p_gait), and only that reading takes them")
        self.velocity = velocity
        self.springs = springs
        self.outputs = outputs
        self.T = task_matrix(model, outputs)  # refuses an unknown reading
        self.p_control = None if p_gait is None else np.array(p_gait, dtype=float)
        self.gains_label, self.kp, self.kd = parse_gains(gains)
        self.table: ReferenceTable = alpha_table(model, p_model, walk, stepdown)
        self.n_gain = 2
        self.stepdown_id = stepdown.id if stepdown is not None else None
        t = np.asarray(walk.array("phases/0/t"), dtype=float)
        tg = np.asarray(walk.array("phases/0/t_grid"), dtype=float)
        x = np.asarray(walk.array("phases/0/x"), dtype=float)
        k_mid = int(np.argmin(np.abs(t - tg[(tg.size - 1) // 2])))  # grid point k = N/2
        self.alpha_merge = float(model.alpha(x[k_mid, : model.n_q], p=p_model))
        self.step_time = float(walk.array("phases/0/T"))

    def gain_vector(self) -> NDArray[np.float64]:
        """``[Kp, Kd]``."""
        return np.array([self.kp, self.kd])

    def describe(self) -> dict[str, Any]:
        """Canonical spec."""
        d = {"name": self.name, "gains": self.gains_label, "kp": self.kp, "kd": self.kd,
             "interpolation": "linear", "stepdown": self.stepdown_id}
        if self.velocity != "stored":  # only when not the default: earlier run ids stay
            d["velocity"] = self.velocity
        if self.springs != "plant":  # likewise
            d["springs"] = self.springs
        if self.outputs != "torso":  # likewise (the outputs of every run before 2026-12-22)
            d["outputs"] = self.outputs
        return d

    def consistent_reference(self, s: ca.SX, q: ca.SX, qdot: ca.SX, s_pts: list[ca.SX],
                             r_pts: list[ca.SX]) -> ca.SX:
        """``[q*(s); (dq*/ds) s_dot]``: the position reference and its rate along the motion
        (``velocity="consistent"``; ``s`` is alpha_hat of eq. 6.14, a function of ``q``)."""
        n = q.shape[0]
        sig = ca.SX.sym("sig")
        pos = [r[:n] for r in r_pts]
        dq = ca.substitute(ca.jacobian(lagrange_eval(sig, s_pts, pos), sig), sig, s)
        return ca.vertcat(lagrange_eval(s, s_pts, pos), dq * ca.jtimes(s, q, qdot))

    def phase_expr(self, model: FiveLinkModel, t: ca.SX, q: ca.SX, p: ca.SX,
                   t_imp: ca.SX, remap: ca.SX) -> ca.SX:
        """``alpha_hat = alpha + a alpha + b`` below ``alpha_merge``, alpha above (eq. 6.14)."""
        alpha = model.fn.alpha(q, p)
        a, b, merge = remap[0], remap[1], remap[2]
        return ca.if_else(alpha < merge, alpha + a * alpha + b, alpha)

    def phase_numeric(self, t: float, t_imp: float, alpha: float,
                      remap: tuple[float, float, float]) -> float:
        """Numeric ``alpha_hat`` [rad]."""
        a, b, merge = remap
        return alpha + a * alpha + b if alpha < merge else alpha

    def law(self, model: FiveLinkModel, q: ca.SX, qdot: ca.SX, p: ca.SX, ref: ca.SX,
            u_ff: ca.SX, gains: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Eqs. 6.15-6.17; the error is ``y`` (4 outputs)."""
        n = model.n_q
        T = ca.SX(self.T)
        y = ca.mtimes(T, ref[:n] - q)  # eq. 6.17
        yd = ca.mtimes(T, ref[n:] - qdot)
        v = gains[0] * y + gains[1] * yd  # eq. 6.16
        M = model.fn.mass_matrix(q, p)
        S = model.fn.input_matrix(q, p)
        H = model.fn.bias(q, qdot, p)
        tau = model.fn.spring_torque(q, ca.SX.zeros(model.n_u), p)
        from bipedcli.models.chain import spd_solve

        MiS_rhs = spd_solve(M, ca.horzcat(S, H - tau))
        A = ca.mtimes(T, MiS_rhs[:, : model.n_u])
        bvec = ca.mtimes(T, MiS_rhs[:, model.n_u])
        u = ca.solve(A, v + bvec)  # eq. 6.15
        return u, y

    def begin_step(self, s0: float) -> StepPlan:
        """Eq. 6.14 remapping below the range; failure above it (section 6.3)."""
        lo, hi = self.table.range
        if s0 > hi:
            return StepPlan(failure=f"alpha at lift-off {s0:.4f} rad above the gait's range "
                            f"[{lo:.4f}, {hi:.4f}] rad")
        if s0 < lo and s0 < self.alpha_merge:
            a = (lo - s0) / (s0 - self.alpha_merge)  # eq. 6.14
            b = -a * self.alpha_merge
            return StepPlan(remap=(a, b, self.alpha_merge),
                            info={"remap_a": a, "remap_b": b, "alpha_lo": s0})
        return StepPlan(remap=(0.0, 0.0, -BIG))
