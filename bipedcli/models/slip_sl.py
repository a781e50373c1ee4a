"""SLIP-SL and VSLIP-SL: the SLIP template with swing leg dynamics (thesis ch. 2 and 3).

Single stance (eqs. 2.1–2.2, 3.1), generalized coordinates ``q = [x_M, y_M, theta, r]``:

* main point mass ``m_M`` at ``P_M = (x_M, y_M)`` (m); the stance leg spring (``k0_ss``,
  ``L0_ss``) joins the stance foot ``(x_st, 0)`` to ``P_M``; the swing leg is hinged at ``P_M``
  (so ``P_M`` is also the "hip");
* swing leg: a uniform rigid rod of mass ``m_swLeg``, length ``L_thigh``, inertia ``I_swLeg``
  about its centre, direction ``e(theta) = (cos theta, sin theta)``: ``theta`` (rad) is measured
  counter-clockwise from the +x axis (forward), so ``theta = 3 pi / 2`` is straight down. This
  is the reading under which the thesis's free angles (theta0 = 4.70, 4.80 rad, eq. 2.17 range
  [0, 2 pi]) describe a near-vertical swing leg; a torsional spring ``k_swLeg`` pulls
  ``theta`` to ``theta0`` (absolute angle: the main mass is a point and has no orientation);
* swing foot: a point mass ``m_swFoot`` at ``P_M + (L_thigh + r) e(theta)``, on a linear spring
  ``k_swFoot`` along the leg from the leg's end, free length ``r0``.

Double stance (eqs. 2.3–2.6, 3.2) is the point mass of :mod:`bipedcli.models.slip_ds`.

Transitions (section 2.2):

* **touch-down** (single -> double) when the swing foot height ``y_swFoot`` crosses zero
  downwards: ``z = CoM(q)``, ``zdot = CoM velocity``, feet ``[x_swFoot, x_st]`` (legs
  relabelled: the landed foot becomes the stance foot).
* **lift-off** (double -> single) when the trailing leg reaches free length (eq. 2.28): the CoM
  position and velocity are kept, and the swing foot is placed at the trailing foot, on the
  ground and at rest (eq. 2.24). Because ``P_M``, the rod centre and the foot lie on one line,
  these 8 conditions fix ``q`` and ``qdot`` uniquely (see ``docs/slip-models.md``); ``theta`` is
  taken in the 2 pi window centred on ``theta0``.

VSLIP-SL adds stiffness inputs: ``k = k_nominal + u`` for each spring (eq. 3.1: ``S_bar u_ss``
with ``S_bar = S diag(L0_ss - L_st, theta0 - theta, r0 - r)``, singular at the springs' free
lengths as the thesis notes after eq. 3.15; eq. 3.2: ``B u_ds``). With ``u = 0`` it is SLIP-SL.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.models.slip_base import Arr, PArg, SymbolicModel, numpydoc
from bipedcli.models.slip_ds import DoubleStanceMixin, add_double_stance

POINT_NAMES = (
    "stance_foot",
    "main_mass",
    "hip",
    "swing_leg_com",
    "swing_leg_end",
    "swing_foot",
    "com",
)


class SLIPSLModel(DoubleStanceMixin, SymbolicModel):
    """SLIP-SL (``variable_stiffness=False``) or VSLIP-SL (True).

    Use the factories :func:`bipedcli.models.slipsl` / :func:`bipedcli.models.vslipsl`.

    Attributes
    ----------
    n_q : int
        4, single stance coordinates ``[x_M (m), y_M (m), theta (rad), r (m)]``.
    n_u : int
        Stiffness inputs in single stance: 3 for VSLIP-SL (``[u1, u2, u3]`` in N/m, N*m/rad,
        N/m), 0 for SLIP-SL.
    n_u_ds : int
        Stiffness inputs in double stance: 2 for VSLIP-SL (``[u4, u5]``, N/m), else 0.
    constants : dict
        ``m_M, m_swLeg, m_swFoot`` (kg), ``L_thigh`` (m), ``I_swLeg`` (kg*m^2), ``g`` (m/s^2).
    mass : float
        Total mass ``m`` (kg), eq. 2.4.
    p_names, p_default :
        ``k0_ss, k0_ds`` (N/m), ``k_swLeg`` (N*m/rad), ``k_swFoot`` (N/m), ``L0_ss, L0_ds``
        (m), ``r0`` (m), ``theta0`` (rad).
    fn : FunctionSet
        The SX functions; last input ``p``; VSLIP-SL functions take ``u`` before ``x_st`` /
        ``feet``.
    """

    n_q = 4
    q_names = ("x_M", "y_M", "theta", "r")

    def __init__(
        self,
        constants: Mapping[str, float],
        params: Mapping[str, float],
        variable_stiffness: bool = False,
    ) -> None:
        super().__init__(constants, params)
        self.variable_stiffness = variable_stiffness
        self.name = "vslipsl" if variable_stiffness else "slipsl"
        self.n_u = 3 if variable_stiffness else 0
        self.n_u_ds = 2 if variable_stiffness else 0
        c = self.constants
        self.mass = c["m_M"] + c["m_swLeg"] + c["m_swFoot"]  # eq. 2.4
        self._build_single_stance()
        self._build_transitions()
        add_double_stance(
            self, self.mass, c["g"], self._pi("k0_ds"), self._pi("L0_ds"), variable_stiffness
        )

    # ================================================================== symbolic build
    def _kinematics(self, q: ca.SX) -> dict[str, ca.SX]:
        c = self.constants
        L = c["L_thigh"]
        PM = q[0:2]
        e = ca.vertcat(ca.cos(q[2]), ca.sin(q[2]))
        pts = {
            "main_mass": PM,
            "swing_leg_com": PM + 0.5 * L * e,
            "swing_leg_end": PM + L * e,
            "swing_foot": PM + (L + q[3]) * e,
        }
        pts["com"] = (
            c["m_M"] * pts["main_mass"]
            + c["m_swLeg"] * pts["swing_leg_com"]
            + c["m_swFoot"] * pts["swing_foot"]
        ) / self.mass
        return pts

    def _build_single_stance(self) -> None:
        c = self.constants
        g = c["g"]
        q = ca.SX.sym("q", 4)
        qdot = ca.SX.sym("qdot", 4)
        qddot = ca.SX.sym("qddot", 4)
        x_st = ca.SX.sym("x_st")
        vs = self.variable_stiffness
        u = ca.SX.sym("u", 3) if vs else ca.SX.zeros(3)
        ins_u = [("u", u)] if vs else []
        pts = self._kinematics(q)
        J = {n: ca.jacobian(v, q) for n, v in pts.items()}
        J_theta = ca.DM([[0, 0, 1, 0]])
        # inertia matrix from the bodies' velocities: sum m J^T J + I J_theta^T J_theta
        Mq = (
            c["m_M"] * J["main_mass"].T @ J["main_mass"]
            + c["m_swLeg"] * J["swing_leg_com"].T @ J["swing_leg_com"]
            + c["I_swLeg"] * J_theta.T @ J_theta
            + c["m_swFoot"] * J["swing_foot"].T @ J["swing_foot"]
        )
        T = 0.5 * qdot.T @ Mq @ qdot
        # Coriolis/centrifugal vector: d/dt(M) qdot - dT/dq
        Cvec = ca.jacobian(Mq @ qdot, q) @ qdot - ca.gradient(T, q)
        # gravity by virtual work of each weight (not from the potential; the tests compare)
        Gvec = (
            g
            * (
                c["m_M"] * J["main_mass"][1, :]
                + c["m_swLeg"] * J["swing_leg_com"][1, :]
                + c["m_swFoot"] * J["swing_foot"][1, :]
            ).T
        )
        V_g = self.mass * g * pts["com"][1]

        k0_ss, L0_ss = self._pi("k0_ss"), self._pi("L0_ss")
        k_leg, th0 = self._pi("k_swLeg"), self._pi("theta0")
        k_foot, r0 = self._pi("k_swFoot"), self._pi("r0")
        d_st = q[0:2] - ca.vertcat(x_st, 0)
        L_st = ca.norm_2(d_st)
        defl = ca.vertcat(L0_ss - L_st, th0 - q[2], r0 - q[3])
        k_nom = ca.vertcat(k0_ss, k_leg, k_foot)
        tau = (k_nom + u) * defl  # eq. 2.2 (+ u for VSLIP-SL, eq. 3.1)
        S = ca.SX.zeros(4, 3)  # eq. 2.1: columns are the gradients of the spring coordinates
        S[0:2, 0] = d_st / L_st
        S[2, 1] = 1
        S[3, 2] = 1
        S_bar = S @ ca.diag(defl)  # eq. 3.1 mapping of u_ss
        V_s = 0.5 * ca.dot(k_nom, defl**2)
        Qs = S @ tau
        qdd = ca.solve(Mq, Qs - Cvec - Gvec)
        grf = tau[0] * d_st / L_st  # force of the ground on the model through the stance leg
        com_acc = J["com"] @ qddot + ca.jacobian(J["com"] @ qdot, q) @ qdot

        a = self._add
        a("mass_matrix", [("q", q)], [("M", Mq)])
        a("coriolis", [("q", q), ("qdot", qdot)], [("C", Cvec)])
        a("gravity", [("q", q)], [("G", Gvec)])
        a("bias", [("q", q), ("qdot", qdot)], [("h", Cvec + Gvec)])
        a("tau", [("q", q), *ins_u, ("x_st", x_st)], [("tau", tau)])
        a("input_matrix", [("q", q), ("x_st", x_st)], [("S", S)])
        if vs:
            a("stiffness_input_matrix", [("q", q), ("x_st", x_st)], [("S_bar", S_bar)])
        a("spring_force", [("q", q), *ins_u, ("x_st", x_st)], [("Q", Qs)])
        a("forward_dynamics", [("q", q), ("qdot", qdot), *ins_u, ("x_st", x_st)], [("qddot", qdd)])
        a(
            "rhs",
            [("x", ca.vertcat(q, qdot)), *ins_u, ("x_st", x_st)],
            [("xdot", ca.vertcat(qdot, qdd))],
        )
        a(
            "points",
            [("q", q), ("x_st", x_st)],
            [
                ("stance_foot", ca.vertcat(x_st, 0)),
                ("main_mass", pts["main_mass"]),
                ("swing_leg_com", pts["swing_leg_com"]),
                ("swing_leg_end", pts["swing_leg_end"]),
                ("swing_foot", pts["swing_foot"]),
                ("com", pts["com"]),
            ],
        )
        a("com", [("q", q)], [("com", pts["com"])])
        a("com_jacobian", [("q", q)], [("J", J["com"])])
        a("com_velocity", [("q", q), ("qdot", qdot)], [("v", J["com"] @ qdot)])
        a("com_acceleration", [("q", q), ("qdot", qdot), ("qddot", qddot)], [("a", com_acc)])
        a("swing_foot", [("q", q)], [("pos", pts["swing_foot"])])
        a("swing_foot_jacobian", [("q", q)], [("J", J["swing_foot"])])
        a("swing_foot_velocity", [("q", q), ("qdot", qdot)], [("v", J["swing_foot"] @ qdot)])
        a("stance_leg_length", [("q", q), ("x_st", x_st)], [("L", L_st)])
        a("grf", [("q", q), *ins_u, ("x_st", x_st)], [("F", grf)])
        a("kinetic_energy", [("q", q), ("qdot", qdot)], [("T", T)])
        a("spring_energy", [("q", q), ("x_st", x_st)], [("V_s", V_s)])
        a("potential_energy", [("q", q), ("x_st", x_st)], [("V", V_g + V_s)])
        a("energy", [("q", q), ("qdot", qdot), ("x_st", x_st)], [("E", T + V_g + V_s)])
        a("touchdown_guard", [("q", q)], [("h", pts["swing_foot"][1])])

    def _build_transitions(self) -> None:
        c = self.constants
        L, m = c["L_thigh"], self.mass
        p = self.p_sym
        # ---- touch-down: single -> double, CoM state kept, legs relabelled
        q = ca.SX.sym("q", 4)
        qdot = ca.SX.sym("qdot", 4)
        x_st = ca.SX.sym("x_st")
        z = self.fn.com(q, p)
        zdot = self.fn.com_velocity(q, qdot, p)
        foot = self.fn.swing_foot(q, p)
        self._add(
            "touchdown",
            [("q", q), ("qdot", qdot), ("x_st", x_st)],
            [("z", z), ("zdot", zdot), ("feet", ca.vertcat(foot[0], x_st))],
        )
        # ---- lift-off: double -> single, CoM state kept, swing foot at trailing foot, at rest
        zs = ca.SX.sym("z", 2)
        zds = ca.SX.sym("zdot", 2)
        feet = ca.SX.sym("feet", 2)
        dvec = ca.vertcat(feet[1], 0) - zs
        d = ca.norm_2(dvec)
        # CoM lies on the line P_M -> foot: foot - CoM = ((L + r)(m_M + m_swLeg) - m_swLeg L/2)/m e
        Lr = (m * d + 0.5 * c["m_swLeg"] * L) / (c["m_M"] + c["m_swLeg"])
        th_raw = ca.atan2(dvec[1], dvec[0])
        th0 = self._pi("theta0")
        theta = th0 + ca.atan2(ca.sin(th_raw - th0), ca.cos(th_raw - th0))
        e = ca.vertcat(ca.cos(theta), ca.sin(theta))
        PM = ca.vertcat(feet[1], 0) - Lr * e
        q_plus = ca.vertcat(PM, theta, Lr - L)
        # velocities: J_com qdot = zdot and J_foot qdot = 0 (4 x 4, regular for d > 0)
        J = ca.vertcat(self.fn.com_jacobian(q_plus, p), self.fn.swing_foot_jacobian(q_plus, p))
        qdot_plus = ca.solve(J, ca.vertcat(zds, 0, 0))
        self._add(
            "liftoff",
            [("z", zs), ("zdot", zds), ("feet", feet)],
            [("q", q_plus), ("qdot", qdot_plus), ("x_st", feet[0])],
        )

    # ================================================================== numeric API
    @numpydoc("numpy.ndarray, (n_q, n_q) or (N, n_q, n_q)\n    Inertia matrix.")
    def mass_matrix(self, q: Arr, p: PArg = None) -> np.ndarray:
        """Inertia matrix ``M(q)`` (kg, kg*m, kg*m^2 entries), (4, 4), eq. 2.1."""
        return self._eval("mass_matrix", q, p=p)

    @numpydoc("numpy.ndarray, (n_q,)\n    Coriolis and centrifugal vector.")
    def coriolis(self, q: Arr, qdot: Arr, p: PArg = None) -> np.ndarray:
        """Coriolis and centrifugal vector ``C(q, qdot)`` (N, N*m), (4,)."""
        return self._eval("coriolis", q, qdot, p=p)

    @numpydoc("numpy.ndarray, (n_q,)\n    Gravity vector.")
    def gravity(self, q: Arr, p: PArg = None) -> np.ndarray:
        """Gravity vector ``G(q)`` (N, N*m), (4,): gradient of the gravity potential."""
        return self._eval("gravity", q, p=p)

    @numpydoc("numpy.ndarray, (n_q,)\n    ``C + G`` (N, N*m).")
    def bias(self, q: Arr, qdot: Arr, p: PArg = None) -> np.ndarray:
        """``C(q, qdot) + G(q)`` (N, N*m), springs and inputs excluded, (4,)."""
        return self._eval("bias", q, qdot, p=p)

    @numpydoc("numpy.ndarray, (3,)\n    Spring forces/torque (N, N*m, N).")
    def tau(self, q: Arr, x_st: Arr = 0.0, *, u: Arr | None = None, p: PArg = None) -> np.ndarray:
        """Spring forces/torque ``tau`` of eq. 2.2: ``[N, N*m, N]``, (3,)."""
        return self._eval("tau", q, *self._u_args(u, 3), x_st, p=p)

    @numpydoc("numpy.ndarray, (4, 3)\n    ``S(q)``.")
    def input_matrix(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> np.ndarray:
        """Mapping ``S(q)`` (4, 3) of ``tau`` to generalized forces, eq. 2.1."""
        return self._eval("input_matrix", q, x_st, p=p)

    @numpydoc("numpy.ndarray, (4, 3)\n    ``S_bar(q)`` (m, rad, m entries).")
    def stiffness_input_matrix(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> np.ndarray:
        """``S_bar(q)`` (4, 3) of eq. 3.1 mapping ``u_ss`` (stiffness change) to forces."""
        if not self.variable_stiffness:
            from bipedcli.errors import InputError

            raise InputError("slipsl has no stiffness inputs; use vslipsl")
        return self._eval("stiffness_input_matrix", q, x_st, p=p)

    @numpydoc("numpy.ndarray, (4,)\n    Generalized spring force (N, N*m).")
    def spring_force(
        self, q: Arr, x_st: Arr = 0.0, *, u: Arr | None = None, p: PArg = None
    ) -> np.ndarray:
        """Generalized spring force ``S tau`` (N, N*m), (4,) (equals -grad of spring energy)."""
        return self._eval("spring_force", q, *self._u_args(u, 3), x_st, p=p)

    @numpydoc("numpy.ndarray, (n_q,) or (N, n_q)\n    ``qddot`` (m/s^2, rad/s^2).")
    def forward_dynamics(
        self, q: Arr, qdot: Arr, x_st: Arr = 0.0, *, u: Arr | None = None, p: PArg = None
    ) -> np.ndarray:
        """Single stance ``qddot`` (m/s^2, rad/s^2), eq. 2.1 (eq. 3.1 with ``u``), (4,)."""
        return self._eval("forward_dynamics", q, qdot, *self._u_args(u, 3), x_st, p=p)

    @numpydoc("numpy.ndarray, (2 n_q,) or (N, 2 n_q)\n    ``xdot = [qdot, qddot]``.")
    def rhs(self, x: Arr, x_st: Arr = 0.0, *, u: Arr | None = None, p: PArg = None) -> np.ndarray:
        """Single stance state derivative of ``x = [q, qdot]``, (8,)."""
        return self._eval("rhs", x, *self._u_args(u, 3), x_st, p=p)

    @numpydoc("dict of str to numpy.ndarray\n    Named 2-D points (m), each (2,) or (N, 2).")
    def points(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> dict[str, np.ndarray]:
        """Named 2-D points (m): stance_foot, main_mass (= hip), swing_leg_com, swing_leg_end,
        swing_foot, com."""
        vals = self._eval("points", q, x_st, p=p)
        f = self.fn.points
        out = {f.name_out(i): v for i, v in enumerate(vals)}
        out["hip"] = out["main_mass"]
        return out

    @numpydoc("numpy.ndarray, (2,)\n    CoM position (m).")
    def com(self, q: Arr, p: PArg = None) -> np.ndarray:
        """Centre of mass (m), (2,)."""
        return self._eval("com", q, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    CoM velocity (m/s).")
    def com_velocity(self, q: Arr, qdot: Arr, p: PArg = None) -> np.ndarray:
        """Centre of mass velocity (m/s), (2,)."""
        return self._eval("com_velocity", q, qdot, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    CoM acceleration (m/s^2).")
    def com_acceleration(self, q: Arr, qdot: Arr, qddot: Arr, p: PArg = None) -> np.ndarray:
        """Centre of mass acceleration (m/s^2) for given ``qddot``, (2,) (for eq. 2.23)."""
        return self._eval("com_acceleration", q, qdot, qddot, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    Swing foot position (m).")
    def swing_foot(self, q: Arr, p: PArg = None) -> np.ndarray:
        """Swing foot position (m), (2,)."""
        return self._eval("swing_foot", q, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    Swing foot velocity (m/s).")
    def swing_foot_velocity(self, q: Arr, qdot: Arr, p: PArg = None) -> np.ndarray:
        """Swing foot velocity (m/s), (2,)."""
        return self._eval("swing_foot_velocity", q, qdot, p=p)

    @numpydoc("float\n    Stance leg length (m).")
    def stance_leg_length(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Stance leg length ``L_st,ss = |P_M - (x_st, 0)|`` (m)."""
        return self._eval("stance_leg_length", q, x_st, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    Ground reaction force (N).")
    def grf(self, q: Arr, x_st: Arr = 0.0, *, u: Arr | None = None, p: PArg = None) -> np.ndarray:
        """Ground reaction force on the stance foot (N), (2,): the stance spring force."""
        return self._eval("grf", q, *self._u_args(u, 3), x_st, p=p)

    @numpydoc("float\n    Kinetic energy (J).")
    def kinetic_energy(self, q: Arr, qdot: Arr, p: PArg = None) -> float:
        """Kinetic energy ``qdot^T M qdot / 2`` (J)."""
        return self._eval("kinetic_energy", q, qdot, p=p)

    @numpydoc("float\n    Spring energy (J).")
    def spring_energy(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Elastic energy of the three springs at nominal stiffness (J)."""
        return self._eval("spring_energy", q, x_st, p=p)

    @numpydoc("float\n    Potential energy (J).")
    def potential_energy(self, q: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Gravity plus spring potential energy (J)."""
        return self._eval("potential_energy", q, x_st, p=p)

    @numpydoc("float\n    Total energy (J).")
    def energy(self, q: Arr, qdot: Arr, x_st: Arr = 0.0, p: PArg = None) -> float:
        """Total energy (J) in single stance (springs included)."""
        return self._eval("energy", q, qdot, x_st, p=p)

    @numpydoc("float\n    Event function value (m).")
    def touchdown_guard(self, q: Arr, p: PArg = None) -> float:
        """Touch-down event function: swing foot height ``y_swFoot`` (m), falling through 0."""
        return self._eval("touchdown_guard", q, p=p)

    @numpydoc("tuple\n    ``(z, zdot, feet)``: CoM position (m), velocity (m/s), feet (m).")
    def touchdown(
        self, q: Arr, qdot: Arr, x_st: Arr = 0.0, p: PArg = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Touch-down map: single stance ``(q, qdot, x_st)`` -> double stance ``(z, zdot, feet)``.

        ``z`` (m) and ``zdot`` (m/s) are the CoM position and velocity; ``feet = [x_swFoot,
        x_st]`` (m): the landed foot is the new stance foot.
        """
        return self._eval("touchdown", q, qdot, x_st, p=p)

    @numpydoc(
        "tuple\n    ``(q, qdot, x_st)``: single stance coordinates, velocities, stance foot (m)."
    )
    def liftoff(
        self, z: Arr, zdot: Arr, feet: Arr, p: PArg = None
    ) -> tuple[np.ndarray, np.ndarray, Any]:
        """Lift-off map: double stance ``(z, zdot, feet)`` -> single stance ``(q, qdot, x_st)``.

        CoM position/velocity kept, swing foot placed at the trailing foot ``feet[1]`` at rest,
        ``x_st = feet[0]``.
        """
        return self._eval("liftoff", z, zdot, feet, p=p)

    def _init_args(self) -> tuple:
        return (*super()._init_args(), self.variable_stiffness)


class VSLIPSLModel(SLIPSLModel):
    """VSLIP-SL: :class:`SLIPSLModel` with variable-stiffness inputs (thesis eqs. 3.1–3.2)."""

    def __init__(self, constants: Mapping[str, float], params: Mapping[str, float]) -> None:
        super().__init__(constants, params, variable_stiffness=True)

    def _init_args(self) -> tuple:
        return SymbolicModel._init_args(self)
