"""Double stance phase of the SLIP family: a point mass on two massless leg springs.

Thesis eqs. 2.3–2.6 (SLIP-SL, identical to the bipedal SLIP) and eq. 3.2 (VSLIP-SL, variable
stiffness inputs u4, u5). State ``z = [x_CoM, y_CoM]`` (m), ``zdot`` (m/s); feet
``feet = [x_st, x_sw]`` (m, both on the ground y = 0):

* ``x_st`` — the leading foot, which touched down at the start of double stance and carries on
  as the stance foot of the next single stance phase (the legs are relabelled at touch-down,
  as for the 5-link robot after eq. 2.11);
* ``x_sw`` — the trailing foot; its leg reaching free length ``L_sw = L0`` is the lift-off
  event (eq. 2.28 and chapter 3, "when the spring in the back reaches its free length").

The springs are bilateral linear springs; that legs only push (eq. 2.18) is the job of the
phase guards and of the optimizer's path constraints.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from bipedcli.models.slip_base import Arr, PArg, SymbolicModel, numpydoc


def add_double_stance(
    model: SymbolicModel,
    m: float,
    g: float,
    k: ca.SX,
    L0: ca.SX,
    variable_stiffness: bool = False,
) -> None:
    """Add the double stance functions ``ds_*`` and ``liftoff_guard`` to ``model.fn``.

    Parameters
    ----------
    model : SymbolicModel
        Model whose ``fn`` set receives the functions; ``k`` and ``L0`` are expressions of its
        parameter vector ``model.p_sym``.
    m : float
        Total mass (kg), eq. 2.4.
    g : float
        Gravitational acceleration magnitude (m/s^2).
    k : casadi.SX
        Nominal leg stiffness of both legs (N/m), ``k0_ds``.
    L0 : casadi.SX
        Leg free length (m), ``L0_ds``.
    variable_stiffness : bool
        If True the functions take ``u = [u4, u5]`` (N/m), added to the stiffness of the stance
        (leading) and swing (trailing) leg spring (eq. 3.2: ``B u_ds``), as their third-last
        input.
    """
    z = ca.SX.sym("z", 2)
    zdot = ca.SX.sym("zdot", 2)
    feet = ca.SX.sym("feet", 2)
    u = ca.SX.sym("u_ds", 2) if variable_stiffness else ca.SX.zeros(2)
    f_st = ca.vertcat(feet[0], 0)
    f_sw = ca.vertcat(feet[1], 0)
    d_st = z - f_st
    d_sw = z - f_sw
    L_st = ca.norm_2(d_st)
    L_sw = ca.norm_2(d_sw)
    # eqs. 2.5, 2.6: F = k (L0 / L - 1) (p_CoM - p_foot); eq. 3.2 adds B u_ds
    b_st = (L0 / L_st - 1) * d_st
    b_sw = (L0 / L_sw - 1) * d_sw
    F_st = (k + u[0]) * b_st
    F_sw = (k + u[1]) * b_sw
    gvec = ca.vertcat(0, -g)
    zddot = (F_st + F_sw) / m + gvec  # eq. 2.3
    ins_u = [("u", u)] if variable_stiffness else []

    model._add("ds_leg_lengths", [("z", z), ("feet", feet)], [("L", ca.vertcat(L_st, L_sw))])
    model._add(
        "ds_leg_forces",
        [("z", z), *ins_u, ("feet", feet)],
        [("F", ca.vertcat(F_st.T, F_sw.T))],
    )
    model._add(
        "ds_forward_dynamics",
        [("z", z), ("zdot", zdot), *ins_u, ("feet", feet)],
        [("zddot", zddot)],
    )
    x = ca.vertcat(z, zdot)
    model._add(
        "ds_rhs",
        [("x", x), *ins_u, ("feet", feet)],
        [("xdot", ca.vertcat(zdot, zddot))],
    )
    if variable_stiffness:
        model._add("ds_input_matrix", [("z", z), ("feet", feet)], [("B", ca.horzcat(b_st, b_sw))])
    T = 0.5 * m * ca.dot(zdot, zdot)
    V_s = 0.5 * k * (L0 - L_st) ** 2 + 0.5 * k * (L0 - L_sw) ** 2
    V = m * g * z[1] + V_s
    model._add("ds_kinetic_energy", [("zdot", zdot)], [("T", T)])
    model._add("ds_spring_energy", [("z", z), ("feet", feet)], [("V_s", V_s)])
    model._add("ds_potential_energy", [("z", z), ("feet", feet)], [("V", V)])
    model._add("ds_energy", [("z", z), ("zdot", zdot), ("feet", feet)], [("E", T + V)])
    # lift-off: trailing leg back to free length (crosses zero upwards), eq. 2.28
    model._add("liftoff_guard", [("z", z), ("feet", feet)], [("h", L_sw - L0)])


class DoubleStanceMixin:
    """Numeric double stance methods shared by :class:`SLIPModel` and :class:`SLIPSLModel`.

    All take ``z`` (m), ``zdot`` (m/s), ``feet = [x_st, x_sw]`` (m) as numpy arrays (rows of a
    2-D array are a batch), the keyword-only ``u = [u4, u5]`` (N/m, variable stiffness models
    only; None means zeros) and ``p`` (None: ``p_default``).
    """

    variable_stiffness: bool = False

    def _u_args(self, u: Arr | None, n: int) -> tuple:
        if self.variable_stiffness:
            import numpy as np

            return (np.zeros(n) if u is None else u,)
        if u is not None:
            from bipedcli.errors import InputError

            raise InputError(
                f"{self.name} has no stiffness inputs u; use vslipsl for variable stiffness"
            )
        return ()

    @numpydoc("numpy.ndarray, (2,)\n    ``[L_st, L_sw]`` (m).")
    def ds_leg_lengths(self, z: Arr, feet: Arr, p: PArg = None) -> Any:
        """Leg lengths ``[L_st, L_sw]`` (m) from CoM ``z`` (m) to the feet ``feet`` (m)."""
        return self._eval("ds_leg_lengths", z, feet, p=p)

    @numpydoc("numpy.ndarray, (2, 2)\n    Rows ``[F_st, F_sw]`` (N).")
    def ds_leg_forces(self, z: Arr, feet: Arr, *, u: Arr | None = None, p: PArg = None) -> Any:
        """Leg spring forces on the mass, eqs. 2.5–2.6, as rows ``[F_st, F_sw]`` (N), (2, 2).

        They are the ground reaction forces at the leading (row 0) and trailing (row 1) foot.
        """
        return self._eval("ds_leg_forces", z, *self._u_args(u, 2), feet, p=p)

    @numpydoc("numpy.ndarray, (2,)\n    ``zddot`` (m/s^2).")
    def ds_forward_dynamics(
        self, z: Arr, zdot: Arr, feet: Arr, *, u: Arr | None = None, p: PArg = None
    ) -> Any:
        """CoM acceleration ``zddot`` (m/s^2) in double stance, eq. 2.3 (eq. 3.2 with ``u``)."""
        return self._eval("ds_forward_dynamics", z, zdot, *self._u_args(u, 2), feet, p=p)

    @numpydoc("numpy.ndarray, (4,)\n    ``[zdot, zddot]``.")
    def ds_rhs(self, x: Arr, feet: Arr, *, u: Arr | None = None, p: PArg = None) -> Any:
        """State derivative of ``x = [z, zdot]`` (m, m/s) in double stance, shape (4,)."""
        return self._eval("ds_rhs", x, *self._u_args(u, 2), feet, p=p)

    @numpydoc("numpy.ndarray, (2, 2)\n    ``B`` (m).")
    def ds_input_matrix(self, z: Arr, feet: Arr, p: PArg = None) -> Any:
        """Matrix ``B`` (m, 2x2) of eq. 3.2 mapping ``u_ds = [u4, u5]`` (N/m) to force (N)."""
        if not self.variable_stiffness:
            from bipedcli.errors import InputError

            raise InputError(f"{self.name} has no stiffness inputs; use vslipsl")
        return self._eval("ds_input_matrix", z, feet, p=p)

    @numpydoc("float\n    Kinetic energy (J).")
    def ds_kinetic_energy(self, zdot: Arr, p: PArg = None) -> Any:
        """Kinetic energy ``m |zdot|^2 / 2`` (J) of the point mass."""
        return self._eval("ds_kinetic_energy", zdot, p=p)

    @numpydoc("float\n    Spring energy (J).")
    def ds_spring_energy(self, z: Arr, feet: Arr, p: PArg = None) -> Any:
        """Elastic energy of both leg springs (J), nominal stiffness ``k0_ds``."""
        return self._eval("ds_spring_energy", z, feet, p=p)

    @numpydoc("float\n    Potential energy (J).")
    def ds_potential_energy(self, z: Arr, feet: Arr, p: PArg = None) -> Any:
        """Gravity plus spring potential energy (J) in double stance."""
        return self._eval("ds_potential_energy", z, feet, p=p)

    @numpydoc("float\n    Total energy (J).")
    def ds_energy(self, z: Arr, zdot: Arr, feet: Arr, p: PArg = None) -> Any:
        """Total energy (J) in double stance (springs included)."""
        return self._eval("ds_energy", z, zdot, feet, p=p)

    @numpydoc("float\n    Event function value (m).")
    def liftoff_guard(self, z: Arr, feet: Arr, p: PArg = None) -> Any:
        """Lift-off event function ``L_sw - L0`` (m): crosses zero upwards at lift-off."""
        return self._eval("liftoff_guard", z, feet, p=p)
