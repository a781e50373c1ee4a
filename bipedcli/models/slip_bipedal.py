"""Bipedal SLIP walking model (thesis section 2.1.1, Figure 2.3).

A point mass ``m`` (kg) on two massless leg springs (stiffness ``k`` in N/m, free length ``L0``
in m). State in both phases: ``q = z = [x, y]`` (m), ``qdot`` (m/s).

* **single stance**: one leg spring from the stance foot ``(x_st, 0)``; the massless swing leg
  is held at the angle of attack ``alpha0`` (rad, measured from the ground, forward), so its
  foot is at ``(x + L0 cos alpha0, y - L0 sin alpha0)``.
* **touch-down** when that foot reaches the ground, ``y - L0 sin alpha0`` falling through 0:
  feet become ``[x + L0 cos alpha0, x_st]`` (landed foot = new stance foot), state unchanged.
* **double stance**: eqs. 2.3–2.6 with ``k0_ds = k``, ``L0_ds = L0``
  (:mod:`bipedcli.models.slip_ds`).
* **lift-off** when the trailing spring is back at free length: ``x_st = feet[0]``, state
  unchanged.

Both transitions keep position and velocity, so the passive model conserves energy over whole
strides.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.models.slip_base import Arr, PArg, SymbolicModel, numpydoc
from bipedcli.models.slip_ds import DoubleStanceMixin, add_double_stance


class SLIPModel(DoubleStanceMixin, SymbolicModel):
    """Bipedal SLIP; build it with :func:`bipedcli.models.slip`.

    Attributes
    ----------
    n_q : int
        2, ``[x, y]`` (m) of the point mass in both phases.
    mass : float
        ``m`` (kg).
    constants : dict
        ``m`` (kg), ``g`` (m/s^2).
    p_names, p_default :
        ``k`` (N/m), ``L0`` (m), ``alpha0`` (rad).
    fn : FunctionSet
        SX functions, last input ``p``.
    """

    n_q = 2
    n_u = 0
    q_names = ("x", "y")

    def __init__(self, constants: Mapping[str, float], params: Mapping[str, float]) -> None:
        super().__init__(constants, params)
        self.name = "slip"
        self.mass = self.constants["m"]
        self._build()

    def _build(self) -> None:
        m, g = self.mass, self.constants["g"]
        k, L0, alpha0 = self._pi("k"), self._pi("L0"), self._pi("alpha0")
        q = ca.SX.sym("q", 2)
        qdot = ca.SX.sym("qdot", 2)
        x_st = ca.SX.sym("x_st")
        d = q - ca.vertcat(x_st, 0)
        L = ca.norm_2(d)
        F = k * (L0 / L - 1) * d  # as eq. 2.5, one leg
        qdd = F / m + ca.vertcat(0, -g)
        foot_sw = q + L0 * ca.vertcat(ca.cos(alpha0), -ca.sin(alpha0))
        T = 0.5 * m * ca.dot(qdot, qdot)
        V_s = 0.5 * k * (L0 - L) ** 2
        V = m * g * q[1] + V_s
        a = self._add
        a("mass_matrix", [("q", q)], [("M", m * ca.DM.eye(2))])
        a("bias", [("q", q), ("qdot", qdot)], [("h", ca.vertcat(0, m * g) + 0 * q[0])])
        a("forward_dynamics", [("q", q), ("qdot", qdot), ("x_st", x_st)], [("qddot", qdd)])
        a("rhs", [("x", ca.vertcat(q, qdot)), ("x_st", x_st)], [("xdot", ca.vertcat(qdot, qdd))])
        a(
            "points",
            [("q", q), ("x_st", x_st)],
            [("stance_foot", ca.vertcat(x_st, 0)), ("com", q), ("swing_foot", foot_sw)],
        )
        a("com", [("q", q)], [("com", q)])
        a("com_velocity", [("q", q), ("qdot", qdot)], [("v", qdot)])
        a("stance_leg_length", [("q", q), ("x_st", x_st)], [("L", L)])
        a("grf", [("q", q), ("x_st", x_st)], [("F", F)])
        a("kinetic_energy", [("q", q), ("qdot", qdot)], [("T", T)])
        a("spring_energy", [("q", q), ("x_st", x_st)], [("V_s", V_s)])
        a("potential_energy", [("q", q), ("x_st", x_st)], [("V", V)])
        a("energy", [("q", q), ("qdot", qdot), ("x_st", x_st)], [("E", T + V)])
        a("touchdown_guard", [("q", q)], [("h", foot_sw[1])])
        a(
            "touchdown",
            [("q", q), ("qdot", qdot), ("x_st", x_st)],
            [("z", q), ("zdot", qdot), ("feet", ca.vertcat(foot_sw[0], x_st))],
        )
        z = ca.SX.sym("z", 2)
        zdot = ca.SX.sym("zdot", 2)
        feet = ca.SX.sym("feet", 2)
        a(
            "liftoff",
            [("z", z), ("zdot", zdot), ("feet", feet)],
            [("q", z), ("qdot", zdot), ("x_st", feet[0])],
        )
        add_double_stance(self, m, g, k, L0, variable_stiffness=False)

    # ------------------------------------------------------------------ numeric API
    @numpydoc("numpy.ndarray, (n_q, n_q) or (N, n_q, n_q)\n    Inertia matrix.")
    def mass_matrix(self, q: Arr, p: PArg = None) -> np.ndarray:
        """``m I`` (kg), (2, 2)."""
        return self._eval("mass_matrix", q, p=p)

    @numpydoc("numpy.ndarray, (n_q,)\n    ``C + G`` (N, N*m).")
    def bias(self, q: Arr, qdot: Arr, p: PArg = None) -> np.ndarray:
        """Gravity ``[0, m g]`` (N), (2,) (no Coriolis terms for a point mass)."""
        return self._eval("bias", q, qdot, p=p)

    @numpydoc("numpy.ndarray, (n_q,) or (N, n_q)\n    ``qddot`` (m/s^2, rad/s^2).")
    def forward_dynamics(self, q: Arr, qdot: Arr, x_st: Arr = 0.0, p: PArg = None) -> np.ndarray:
        """Single stance acceleration (m/s^2), (2,)."""
        return self._eval("forward_dynamics", q, qdot, x_st, p=p)

    @numpydoc("numpy.ndarray, (2 n_q,) or (N, 2 n_q)\n    ``xdot = [qdot, qddot]``.")
    def rhs(self, x: Arr, x_st: Arr = 0.0, p: PArg = None) -> np.ndarray:
        """Single stance state derivative of ``x = [q, qdot]``, (4,)."""
        return self._eval("rhs", x, x_st, p=p)

    @numpydoc("dict of str to numpy.ndarray\n    Named 2-D points (m), each (2,) or (N, 2).")
    def points(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> dict[str, np.ndarray]:
        """Named points (m): stance_foot, com (= the mass), swing_foot (held at alpha0)."""
        vals = self._eval("points", q, x_st, p=p)
        return {self.fn.points.name_out(i): v for i, v in enumerate(vals)}

    @numpydoc("numpy.ndarray, (2,)\n    CoM position (m).")
    def com(self, q: Arr, p: PArg = None) -> np.ndarray:
        """Centre of mass = the point mass (m), (2,)."""
        return self._eval("com", q, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    CoM velocity (m/s).")
    def com_velocity(self, q: Arr, qdot: Arr, p: PArg = None) -> np.ndarray:
        """Centre of mass velocity (m/s), (2,)."""
        return self._eval("com_velocity", q, qdot, p=p)

    @numpydoc("float\n    Stance leg length (m).")
    def stance_leg_length(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Stance leg length (m)."""
        return self._eval("stance_leg_length", q, x_st, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    Ground reaction force (N).")
    def grf(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> np.ndarray:
        """Ground reaction force of the stance leg (N), (2,)."""
        return self._eval("grf", q, x_st, p=p)

    @numpydoc("float\n    Kinetic energy (J).")
    def kinetic_energy(self, q: Arr, qdot: Arr, p: PArg = None) -> float:
        """Kinetic energy (J)."""
        return self._eval("kinetic_energy", q, qdot, p=p)

    @numpydoc("float\n    Spring energy (J).")
    def spring_energy(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Stance spring energy (J)."""
        return self._eval("spring_energy", q, x_st, p=p)

    @numpydoc("float\n    Potential energy (J).")
    def potential_energy(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Gravity plus spring energy (J)."""
        return self._eval("potential_energy", q, x_st, p=p)

    @numpydoc("float\n    Total energy (J).")
    def energy(self, q: Arr, qdot: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Total energy (J) in single stance."""
        return self._eval("energy", q, qdot, x_st, p=p)

    @numpydoc("float\n    Event function value (m).")
    def touchdown_guard(self, q: Arr, p: PArg = None) -> float:
        """Height of the swing foot held at ``alpha0`` (m): falls through 0 at touch-down."""
        return self._eval("touchdown_guard", q, p=p)

    @numpydoc("tuple\n    ``(z, zdot, feet)``: CoM position (m), velocity (m/s), feet (m).")
    def touchdown(
        self, q: Arr, qdot: Arr, x_st: Arr = 0.0, p: PArg = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Touch-down map -> ``(z, zdot, feet)`` with ``feet = [x + L0 cos alpha0, x_st]``."""
        return self._eval("touchdown", q, qdot, x_st, p=p)

    @numpydoc(
        "tuple\n    ``(q, qdot, x_st)``: single stance coordinates, velocities, stance foot (m)."
    )
    def liftoff(self, z: Arr, zdot: Arr, feet: Arr, p: PArg = None) -> tuple[Any, Any, Any]:
        """Lift-off map -> ``(q, qdot, x_st)`` with ``x_st = feet[0]``."""
        return self._eval("liftoff", z, zdot, feet, p=p)
