"""Feed-forward optimal inputs plus PD on the joint errors (thesis section 4.3).

The law, with every reference a function of the time since the last impact ``s = t - t_imp``
(eqs. 4.25-4.27)::

    u_ff(s) = u_opt(s)                                                     (4.25)
    u_fb(s) = Kp (theta_opt(s) - theta) + Kd (theta_dot_opt(s) - theta_dot)  (4.26)
    u       = u_ff + S^-1 u_fb                                             (4.27)

``theta`` are the five generalized coordinates (our absolute link angles, see
``docs/conventions.md``) and ``S`` the input matrix, square for the fully actuated robot. The
reference is linear between the stored collocation points (as in the thesis) or, as an
option, the collocation polynomial of each element; ``u_opt`` is the optimizer's own
element-wise constant input. Past the end of the gait the final values are held.

Gain sets: ``550-40`` (Kp = 550, Kd = 40 for all joints, section 4.4) and ``table-4.3``
(per-coordinate gains of Table 4.3, applied to our ``theta_1..theta_5`` in order).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.control.base import Controller, ReferenceTable, StepPlan
from bipedcli.control.reference import time_table
from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.store import Entry

#: Named gain sets: (Kp [Nm/rad] x5, Kd [Nm s/rad] x5).
GAIN_SETS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "550-40": ((550.0,) * 5, (40.0,) * 5),
    "table-4.3": ((445.3, 307.3, 90.4, 18.6, 275.2), (17.7, 34.0, 12.0, 1.4, 26.6)),
}
DEFAULT_GAINS = "550-40"


def parse_gains(text: str | None) -> tuple[str, NDArray[np.float64], NDArray[np.float64]]:
    """Gains from a set name or ``"Kp,Kd"`` (all joints) [Nm/rad, Nm s/rad].

    Returns
    -------
    tuple
        ``(label, Kp (5,), Kd (5,))``.
    """
    text = DEFAULT_GAINS if text is None else str(text).strip()
    if text in GAIN_SETS:
        kp, kd = GAIN_SETS[text]
        return text, np.array(kp), np.array(kd)
    parts = text.replace(":", ",").split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        vals = []
    if len(vals) == 2 and all(v >= 0 for v in vals):
        return f"{vals[0]:g},{vals[1]:g}", np.full(5, vals[0]), np.full(5, vals[1])
    if len(vals) == 10 and all(v >= 0 for v in vals):
        return "custom", np.array(vals[:5]), np.array(vals[5:])
    raise InputError(f"--gains {text!r} for ffpd unknown; allowed: {', '.join(GAIN_SETS)}, "
                     "'Kp,Kd' or 10 numbers Kp1..Kp5,Kd1..Kd5 (all >= 0)")


class FFPD(Controller):
    """Time-based feed-forward + PD tracking of an optimal gait (section 4.3).

    Parameters
    ----------
    model : FiveLinkModel
        The fully actuated robot (``S`` must be square).
    gait : Entry
        The walking gait to track.
    gains : str, optional
        Gain set name or ``"Kp,Kd"`` (default ``550-40``).
    interpolation : {"linear", "collocation"}
        Reference interpolation between collocation points.
    """

    name = "ffpd"

    def __init__(self, model: FiveLinkModel, gait: Entry, gains: str | None = None,
                 interpolation: str = "linear") -> None:
        if model.n_u != model.n_q:
            raise InputError("the ffpd controller needs the fully actuated robot (chapter 4 "
                             "gaits); use --controller phase for point-foot gaits")
        self.gains_label, self.kp, self.kd = parse_gains(gains)
        self.interpolation = interpolation
        self.table: ReferenceTable = time_table(gait, interpolation)
        self.n_gain = 10
        self.step_time = self.table.range[1]

    def gain_vector(self) -> NDArray[np.float64]:
        """``[Kp (5), Kd (5)]``."""
        return np.concatenate([self.kp, self.kd])

    def describe(self) -> dict[str, Any]:
        """Canonical spec."""
        return {"name": self.name, "gains": self.gains_label, "kp": self.kp.tolist(),
                "kd": self.kd.tolist(), "interpolation": self.interpolation}

    def phase_expr(self, model: FiveLinkModel, t: ca.SX, q: ca.SX, p: ca.SX,
                   t_imp: ca.SX, remap: ca.SX) -> ca.SX:
        """Time since the last impact [s] (section 4.3)."""
        return t - t_imp

    def phase_numeric(self, t: float, t_imp: float, alpha: float,
                      remap: tuple[float, float, float]) -> float:
        """Time since the last impact [s]."""
        return t - t_imp

    def law(self, model: FiveLinkModel, q: ca.SX, qdot: ca.SX, p: ca.SX, ref: ca.SX,
            u_ff: ca.SX, gains: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``u = u_ff + S^-1 u_fb`` (eqs. 4.25-4.27) and the error ``theta_opt - theta``."""
        n = model.n_q
        e = ref[:n] - q
        ed = ref[n:] - qdot
        u_fb = gains[:n] * e + gains[n:2 * n] * ed  # eq. 4.26
        S = model.fn.input_matrix(q, p)
        return u_ff + ca.solve(S, u_fb), e  # eq. 4.27

    def begin_step(self, s0: float) -> StepPlan:
        """Nothing to decide: every step restarts the time reference at 0."""
        return StepPlan()
