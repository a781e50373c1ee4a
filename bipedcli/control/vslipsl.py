"""VSLIP-SL template controller: exact input-output linearization (thesis section 3.2.1).

The VSLIP-SL (eqs. 3.1-3.2, :func:`bipedcli.models.vslipsl`) changes its spring stiffnesses
``k = k_nominal + u`` so that it follows the *natural trajectory* of a SLIP-SL gait (the
passive motion, no inputs) expressed as a function of the horizontal position:

* single stance, state ``z_ss = [q; qdot]``, ``q = [x_M, y_M, theta, r]`` (eq. 3.12), outputs
  (eq. 3.13) ``h1 = y_M - y_M*(x_M)``, ``h2 = x_sw - x_sw*(x_M)``, ``h3 = y_sw - y_sw*(x_M)``,
  inputs ``u_ss = E A_ss^-1 v`` with ``v_i = -L_f^2 h_i - kappa_d L_f h_i - kappa_p h_i``
  (eq. 3.14), ``A_ss[i, j] = L_gj L_f h_i`` (eq. 3.15) and the regularization
  ``E = diag(1 / (eps_i + 1))``, ``eps_i = 1e-7 / det(A_ss)`` (eq. 3.16);
* double stance, state ``z_ds = [x, y, xdot, ydot]_CoM`` (eq. 3.17), outputs (eq. 3.18)
  ``h4 = y_CoM - y_CoM*(x_CoM)`` (relative degree 2) and ``h5 = xdot_CoM - xdot_CoM*(x_CoM)``
  (relative degree 1), inputs ``u_ds = A_ds^-1 [-L_f^2 h4 - kappa_d L_f h4 - kappa_p h4;
  -L_f h5 - kappa_v h5]`` (eqs. 3.19-3.20).

The Lie derivatives are exact: CasADi differentiates the outputs symbolically along the
drift ``f`` (the SLIP-SL dynamics with nominal stiffness) and the input fields ``g`` (the
columns of ``M^-1 S_bar`` in single stance, ``B / m`` in double stance). The references enter
through their value and first two derivatives with respect to ``x`` at the current ``x``
(:class:`NaturalReference`): the outputs are written with the second-order Taylor expansion
of the reference about a symbol ``x0``, differentiated, and ``x0`` is then substituted by the
current ``x``. Lie derivatives up to second order only involve the reference's derivatives up
to second order at that point, so this is exact, not an approximation.

The references are the stored collocation polynomials of the gait themselves (the thesis
used the numerical solution directly instead of Fourier fits): on each element the state is a
polynomial in time, ``x(s)`` is inverted by Newton's method, and ``d rho / dx`` and
``d^2 rho / dx^2`` follow from the polynomials' time derivatives. The swing foot reference
``x_sw*(x_M), y_sw*(x_M)`` is the swing foot of the reference configuration
``[x_M, y_M*(x_M), theta*(x_M), r*(x_M)]``.

Choices where the thesis is open (documented in ``docs/vslipsl.md``):

* ``eps = 1e-7 / |det(A_ss)|``: with the signed determinant ``1 / (eps + 1)`` has a pole at
  ``det(A_ss) = -1e-7``, and ``det(A_ss)`` does change sign within every single stance of the
  stored gaits (it passes through zero when a spring passes its free length), so the signed
  form would divide by zero; with the magnitude ``E A^-1 = sign(det) adj(A) / (|det| + 1e-7)``
  stays bounded, at the price of a jump of the inputs where ``det(A_ss)`` changes sign (they
  are zero there on the reference, where ``v = 0``).
* References are evaluated in the frame of the current stance foot (single stance) and of the
  trailing foot (double stance: the stance foot of the single stance that preceded it), as
  the stored gait's frame; outside the stored range they are continued linearly (value and
  slope at the end of the range).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError
from bipedcli.models.slip_sl import SLIPSLModel

#: Table 3.3 gains of the VSLIP-SL controller (1/s^2, 1/s, 1/s).
KAPPA_P = 200.0
KAPPA_D = 40.0
KAPPA_V = 40.0
#: Numerator of the regularization ``eps = 1e-7 / det(A_ss)`` (eq. 3.16).
EPS_NUM = 1e-7


@dataclass(frozen=True)
class Gains:
    """Gains of eqs. 3.14 and 3.19 (Table 3.3).

    Parameters
    ----------
    kappa_p : float
        Position gain, 1/s^2.
    kappa_d : float
        Velocity gain of the relative-degree-2 outputs, 1/s.
    kappa_v : float
        Gain of the relative-degree-1 output ``h5``, 1/s.
    eps_num : float
        Numerator of the regularization ``eps = eps_num / |det(A_ss)|`` (eq. 3.16), units of
        ``det(A_ss)``; 0 disables the regularization.
    """

    kappa_p: float = KAPPA_P
    kappa_d: float = KAPPA_D
    kappa_v: float = KAPPA_V
    eps_num: float = EPS_NUM

    def __post_init__(self) -> None:
        for name in ("kappa_p", "kappa_d", "kappa_v", "eps_num"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"VSLIP-SL gain {name}={v!r} must be a finite number >= 0")

    def describe(self) -> dict[str, float]:
        """Canonical JSON-able form."""
        return {"kappa_p": float(self.kappa_p), "kappa_d": float(self.kappa_d),
                "kappa_v": float(self.kappa_v), "eps_num": float(self.eps_num)}


# ---------------------------------------------------------------------------- references
#: How the reference's derivatives in x are formed (see :class:`NaturalReference`).
DERIVATIVES = ("dynamics", "polynomial")


class _PolyPath:
    """A phase's state polynomial, located by its component 0 (``x_M`` or ``x_CoM``).

    Parameters
    ----------
    phase : PhaseResult
        A phase of a stored gait (``x_coeff`` node values on ``tau``).
    """

    def __init__(self, phase: Any) -> None:
        tau = np.asarray(phase.tau, dtype=float)
        d1 = tau.size
        V = np.vander(tau, d1, increasing=True)  # V[i, j] = tau_i^j
        X = np.asarray(phase.x_coeff, dtype=float)
        # monomial coefficients c[k, j, :]: x(s) = sum_j c[k, j, :] s^j on element k
        self.c = np.stack([np.linalg.solve(V, X[k]) for k in range(X.shape[0])])
        self.n = self.c.shape[0]
        self.pow = np.arange(d1)
        self.dc = self.c[:, 1:, :] * self.pow[1:, None]  # d/ds
        self.ddc = self.dc[:, 1:, :] * self.pow[1:-1, None]  # d^2/ds^2
        self.c0 = [list(self.c[k, :, 0]) for k in range(self.n)]
        self.x_nodes = np.append(self.c[:, 0, 0], self.c[-1, :, 0].sum())
        if not np.all(np.diff(self.x_nodes) > 0):
            raise InputError("the reference's x is not increasing along the gait; the natural "
                             "trajectory cannot be written as a function of x (section 3.2.1)")
        self.lo, self.hi = float(self.x_nodes[0]), float(self.x_nodes[-1])
        self.h = float(phase.T) / self.n  # element length, s

    def locate(self, x: float) -> tuple[int, float]:
        """Element and normalised time ``s`` in [0, 1] with ``x_0(s) = x`` (clamped)."""
        x = min(max(x, self.lo), self.hi)
        k = int(np.searchsorted(self.x_nodes, x, side="right") - 1)
        k = min(max(k, 0), self.n - 1)
        a, b = self.x_nodes[k], self.x_nodes[k + 1]
        c = self.c0[k]
        s = (x - a) / (b - a)
        for _ in range(40):  # Newton on the scalar polynomial x_0(s) - x
            v, dv = 0.0, 0.0
            for j in range(len(c) - 1, -1, -1):
                dv = dv * s + v
                v = v * s + c[j]
            if dv <= 0:
                break
            s_new = min(max(s - (v - x) / dv, 0.0), 1.0)
            if abs(s_new - s) < 1e-15:
                s = s_new
                break
            s = s_new
        return k, s

    def value(self, k: int, s: float) -> np.ndarray:
        """State on element ``k`` at ``s``."""
        return (s ** self.pow) @ self.c[k]

    def state(self, k: int, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State and its first two time derivatives (per second) on element ``k`` at ``s``."""
        sp = s ** self.pow
        return (sp @ self.c[k], sp[:-1] @ self.dc[k] / self.h,
                sp[:-2] @ self.ddc[k] / self.h**2)


class NaturalReference:
    """The natural trajectories of a SLIP-SL gait as functions of ``x`` (section 3.2.1).

    For a given ``x`` (``x_M`` in single stance, eq. 3.13; ``x_CoM`` in double stance,
    eq. 3.18) the time on the stored collocation polynomial with that ``x`` is found by
    Newton's method, and the reference is the polynomial's state there. Its first and second
    derivatives with respect to ``x`` come either

    * (``derivatives="dynamics"``, default) from the stored velocities and the passive
      SLIP-SL accelerations at that state: ``rho' = rhodot / xdot``,
      ``rho'' = (rhoddot xdot - rhodot xddot) / xdot^3``. The natural trajectory is by
      definition a solution of the passive dynamics, and with these derivatives the drift
      term ``L_f^2 h`` vanishes on it, so the inputs are zero on the reference;
    * or (``"polynomial"``) from the time derivatives of the position polynomials (the
      derivatives of the stored path itself), which differ from the dynamics by the
      collocation error, so the inputs are small but not zero on the reference.

    Parameters
    ----------
    result : Result
        The gait's solution (two phases): see
        :func:`bipedcli.optimize.slipsl.trajectory.result_from_entry`.
    derivatives : {"dynamics", "polynomial"}
        See above.

    Notes
    -----
    Frames as the stored gait: single stance foot at ``x = 0``; in double stance the
    trailing foot at 0 and the leading one at the step length ``L``. Outside the stored range
    the reference is continued linearly (value and slope at the end, zero curvature).
    """

    def __init__(self, result: Any, derivatives: str = "dynamics") -> None:
        from bipedcli.models import slipsl
        from bipedcli.optimize.slipsl.trajectory import model_params, step_length

        if derivatives not in DERIVATIVES:
            raise InputError(f"reference derivatives {derivatives!r} unknown; allowed: "
                             f"{', '.join(DERIVATIVES)}")
        self.derivatives = derivatives
        ss, ds = result.phases
        self.p = model_params(result)
        self.L = step_length(result)
        self.T_ss, self.T_ds = float(ss.T), float(ds.T)
        self.ss_path = _PolyPath(ss)
        self.ds_path = _PolyPath(ds)
        self.x0_ss = np.asarray(ss.x[0], dtype=float)
        m = slipsl()
        fn = m.fn
        q = ca.SX.sym("q", 4)
        qd = ca.SX.sym("qd", 4)
        pp = ca.DM(self.p)
        # "dynamics" jets, compiled functions of the reference state: rho = state components,
        # rho' = rhodot / xdot, rho'' = (rhoddot xdot - rhodot xddot) / xdot^3 with the passive
        # SLIP-SL accelerations (double stance: only the slope of xdot*(x) is needed)
        a = fn.forward_dynamics(q, qd, 0.0, pp)
        jet_ss = ca.vertcat(q[1:4], qd[1:4] / qd[0],
                            (a[1:4] * qd[0] - qd[1:4] * a[0]) / qd[0] ** 3)
        z = ca.SX.sym("z", 2)
        zd = ca.SX.sym("zd", 2)
        ad = fn.ds_forward_dynamics(z, zd, ca.DM([self.L, 0.0]), pp)
        jet_ds = ca.vertcat(z[1], zd[0], zd[1] / zd[0], ad[0] / zd[0],
                            (ad[1] * zd[0] - zd[1] * ad[0]) / zd[0] ** 3, 0.0)
        from bipedcli.codegen import compile_functions

        c_ss, c_ds = compile_functions([
            ca.Function("nat_jet_ss", [ca.vertcat(q, qd)], [jet_ss]),
            ca.Function("nat_jet_ds", [ca.vertcat(z, zd)], [jet_ds])])
        self._jet_ss, self._jet_ds = c_ss.fast, c_ds.fast
        self._edge: dict[tuple[str, float], np.ndarray] = {}
        for name, path in (("ss", self.ss_path), ("ds", self.ds_path)):
            for x_edge in (path.lo, path.hi):
                self._edge[(name, x_edge)] = self._jet(name, x_edge)

    def _jet(self, name: str, x: float) -> np.ndarray:
        path = self.ss_path if name == "ss" else self.ds_path
        k, s = path.locate(x)
        if self.derivatives == "dynamics":
            v = path.value(k, s)
            jet = self._jet_ss(v) if name == "ss" else self._jet_ds(v)
            return jet.reshape(-1).copy()
        v, dv, ddv = path.state(k, s)  # "polynomial": time derivatives of the stored path
        idx = [1, 2, 3] if name == "ss" else [1, 2]
        pos, vel, acc = v, dv, ddv
        xs, xss = vel[0], acc[0]
        r0 = pos[idx]
        r1 = vel[idx] / xs
        r2 = (acc[idx] * xs - vel[idx] * xss) / xs**3
        if name == "ds":
            r2[1] = 0.0  # h5 has relative degree 1: only the slope of xdot*(x) enters
        return np.concatenate([r0, r1, r2])

    def _eval(self, name: str, x: float) -> np.ndarray:
        path = self.ss_path if name == "ss" else self.ds_path
        # a state within 1e-9 m of the stored range (rounding, e.g. an encoded robot state)
        # is inside it: the continuation's zero curvature would make the inputs jump
        if x < path.lo - 1e-9 or x > path.hi + 1e-9:
            edge = path.lo if x < path.lo else path.hi
            jet = self._edge[(name, edge)]
            m = jet.size // 3
            out = jet.copy()
            out[:m] = jet[:m] + jet[m:2 * m] * (x - edge)
            out[2 * m:] = 0.0
            return out
        return self._jet(name, x)

    def ss(self, x_m: float) -> np.ndarray:
        """Single stance reference ``[y_M, theta, r]`` (m, rad, m) and derivatives.

        Parameters
        ----------
        x_m : float
            Main mass x relative to the stance foot, m.

        Returns
        -------
        numpy.ndarray, shape (9,)
            Values, ``d/dx_M`` (1, rad/m, 1) and ``d^2/dx_M^2`` (1/m, rad/m^2, 1/m).
        """
        return self._eval("ss", float(x_m))

    def ds(self, x_com: float) -> np.ndarray:
        """Double stance reference ``[y_CoM, xdot_CoM]`` (m, m/s) and derivatives.

        Parameters
        ----------
        x_com : float
            CoM x relative to the trailing foot, m.

        Returns
        -------
        numpy.ndarray, shape (6,)
            Values, ``d/dx_CoM`` (1, 1/s), ``d^2/dx_CoM^2`` (1/m; the last entry, unused by
            the relative-degree-1 output ``h5``, is 0).
        """
        return self._eval("ds", float(x_com))


# ---------------------------------------------------------------------------- controller
def _adjugate3(A: ca.SX) -> ca.SX:
    """Adjugate of a 3x3 matrix (``adj(A) = det(A) A^-1``)."""
    C = ca.SX.zeros(3, 3)
    for i in range(3):
        for j in range(3):
            r = [k for k in range(3) if k != i]
            c = [k for k in range(3) if k != j]
            C[j, i] = (-1) ** (i + j) * (A[r[0], c[0]] * A[r[1], c[1]]
                                         - A[r[0], c[1]] * A[r[1], c[0]])
    return C


def _taylor(rho: ca.SX, n: int, dx: ca.SX) -> ca.SX:
    return rho[0:n] + rho[n:2 * n] * dx + 0.5 * rho[2 * n:3 * n] * dx**2


def build_functions(model: SLIPSLModel, gains: Gains) -> dict[str, ca.Function]:
    """CasADi functions of the controller and of the closed-loop dynamics.

    Parameters
    ----------
    model : SLIPSLModel
        A VSLIP-SL (``variable_stiffness=True``).
    gains : Gains
        Table 3.3 gains and the regularization numerator.

    Returns
    -------
    dict of str to casadi.Function
        ``ss(x[8], rho[9], p) -> (u[3], h[3], Lfh[3], detA)`` (eqs. 3.13-3.16, stance foot at
        ``x = 0``), ``ds(x[4], rho[6], feet[2], p) -> (u[2], h[2], Lfh4, detA)``
        (eqs. 3.18-3.20).
    """
    if not model.variable_stiffness:
        raise InputError("the VSLIP-SL controller needs the vslipsl model")
    fn = model.fn
    p = ca.SX.sym("p", len(model.p_names))
    kp, kd, kv = float(gains.kappa_p), float(gains.kappa_d), float(gains.kappa_v)

    # ---- single stance, eqs. 3.12-3.16 (stance foot at x = 0)
    z = ca.SX.sym("z", 8)
    q, qd = z[:4], z[4:]
    rho = ca.SX.sym("rho", 9)  # [y_M, theta, r]*, d/dx_M, d^2/dx_M^2
    x0 = ca.SX.sym("x0")
    f = ca.vertcat(qd, fn.forward_dynamics(q, qd, ca.DM.zeros(3), 0.0, p))  # drift, eq. 3.12
    Minv_Sbar = ca.solve(fn.mass_matrix(q, p), fn.stiffness_input_matrix(q, 0.0, p))
    g = ca.vertcat(ca.SX.zeros(4, 3), Minv_Sbar)  # g_ss = [g1, g2, g3], eq. 3.12
    ref = _taylor(rho, 3, q[0] - x0)
    q_ref = ca.vertcat(q[0], ref)
    foot = fn.swing_foot(q, p)
    foot_ref = fn.swing_foot(q_ref, p)
    h = ca.vertcat(q[1] - ref[0], foot[0] - foot_ref[0], foot[1] - foot_ref[1])  # eq. 3.13
    Lfh = ca.jtimes(h, z, f)
    dLfh = ca.jacobian(Lfh, z)
    Lf2h = dLfh @ f
    A = dLfh @ g  # eq. 3.15
    v = -Lf2h - kd * Lfh - kp * h
    detA = ca.det(A)
    # eq. 3.14 with eq. 3.16: E A^-1 v, E = I / (eps + 1), eps = eps_num / |det A|. Written as
    # sign(det) adj(A) v / (|det| + eps_num) (algebraically the same) so that it stays finite
    # at det A = 0 itself.
    u = ca.sign(detA) * (_adjugate3(A) @ v) / (ca.fabs(detA) + gains.eps_num)
    if gains.eps_num == 0:
        u = ca.solve(A, v)
    outs = [ca.substitute(e, x0, q[0]) for e in (u, h, Lfh, detA)]
    ss = ca.Function("vslipsl_ss", [z, rho, p], outs, ["x", "rho", "p"],
                     ["u", "h", "Lfh", "detA"])

    # ---- double stance, eqs. 3.17-3.20
    zd = ca.SX.sym("z", 4)
    rho_d = ca.SX.sym("rho", 6)  # [y_CoM, xdot_CoM]*, d/dx, d^2/dx^2
    feet = ca.SX.sym("feet", 2)
    fd = ca.vertcat(zd[2:], fn.ds_forward_dynamics(zd[:2], zd[2:], ca.DM.zeros(2), feet, p))
    gd = ca.vertcat(ca.SX.zeros(2, 2), fn.ds_input_matrix(zd[:2], feet, p) / model.mass)
    ref_d = _taylor(rho_d, 2, zd[0] - x0)
    h4 = zd[1] - ref_d[0]
    h5 = zd[2] - ref_d[1]  # eq. 3.18
    Lfh4 = ca.jtimes(h4, zd, fd)
    dLfh4 = ca.jacobian(Lfh4, zd)
    Lf2h4 = dLfh4 @ fd
    Lfh5 = ca.jtimes(h5, zd, fd)
    Ad = ca.vertcat(dLfh4 @ gd, ca.jacobian(h5, zd) @ gd)  # eq. 3.20
    vd = ca.vertcat(-Lf2h4 - kd * Lfh4 - kp * h4, -Lfh5 - kv * h5)
    ud = ca.solve(Ad, vd)  # eq. 3.19
    outs_d = [ca.substitute(e, x0, zd[0]) for e in (ud, ca.vertcat(h4, h5), Lfh4, ca.det(Ad))]
    ds = ca.Function("vslipsl_ds", [zd, rho_d, feet, p], outs_d, ["x", "rho", "feet", "p"],
                     ["u", "h", "Lfh4", "detA"])
    return {"ss": ss, "ds": ds}


class VSLIPSLController:
    """The VSLIP-SL stiffness controller of section 3.2.1 around a SLIP-SL gait.

    Parameters
    ----------
    model : SLIPSLModel
        The VSLIP-SL template (:func:`bipedcli.models.vslipsl`).
    reference : NaturalReference
        The natural trajectory to follow.
    gains : Gains, optional
        Default: Table 3.3 (``kappa_p = 200, kappa_d = 40, kappa_v = 40``), ``eps_num = 1e-7``.
    compiled : bool
        Evaluate :meth:`u_ss`/:meth:`u_ds` through generated C (:mod:`bipedcli.codegen`);
        False: through CasADi's interpreter (the previous engine, for comparisons). ``fns``
        are the CasADi functions either way.

    Examples
    --------
    >>> ctrl = VSLIPSLController(vslipsl(), NaturalReference(result))   # doctest: +SKIP
    >>> u, h = ctrl.u_ss(x8, x_st=0.0)                                    # doctest: +SKIP
    """

    name = "vslipsl"

    def __init__(self, model: SLIPSLModel, reference: NaturalReference,
                 gains: Gains | None = None, compiled: bool = True) -> None:
        self.model = model
        self.reference = reference
        self.gains = gains or Gains()
        self.p = np.asarray(reference.p, dtype=float)
        self.fns = build_functions(model, self.gains)
        self.compiled = compiled
        if compiled:
            from bipedcli.codegen import compile_functions

            self._fast = dict(zip(("ss", "ds"),
                                  compile_functions([self.fns["ss"], self.fns["ds"]]),
                                  strict=True))

    def u_ss(self, x: np.ndarray, x_st: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
        """Single stance stiffness inputs (eq. 3.14).

        Parameters
        ----------
        x : numpy.ndarray, shape (8,)
            ``[q; qdot]`` (m, rad; m/s, rad/s), world x.
        x_st : float
            Stance foot x, m.

        Returns
        -------
        u : numpy.ndarray, shape (3,)
            ``[u1 (N/m), u2 (N*m/rad), u3 (N/m)]``.
        h : numpy.ndarray, shape (3,)
            Outputs ``h1..h3`` (m).
        det_a : float
            ``det(A_ss)``.
        """
        z = np.array(x, dtype=float)
        z[0] -= x_st
        rho = self.reference.ss(z[0])
        if self.compiled:
            u, h, _, det_a = self._fast["ss"].fast(z, rho, self.p)
            return u.copy(), h.copy(), float(det_a[0])
        u, h, _, det_a = self.fns["ss"](z, rho, self.p)
        return np.asarray(u).reshape(-1), np.asarray(h).reshape(-1), float(det_a)

    def u_ds(self, x: np.ndarray, feet: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Double stance stiffness inputs (eq. 3.19).

        Parameters
        ----------
        x : numpy.ndarray, shape (4,)
            ``[x, y, xdot, ydot]_CoM`` (m, m/s), world x.
        feet : numpy.ndarray, shape (2,)
            ``[x_lead, x_trail]`` (m).

        Returns
        -------
        u : numpy.ndarray, shape (2,)
            ``[u4, u5]`` (N/m) of the leading and trailing leg.
        h : numpy.ndarray, shape (2,)
            Outputs ``h4`` (m), ``h5`` (m/s).
        det_a : float
            ``det(A_ds)``.
        """
        z = np.array(x, dtype=float)
        trail = float(feet[1])
        z[0] -= trail
        fl = np.array([float(feet[0]) - trail, 0.0])
        rho = self.reference.ds(z[0])
        if self.compiled:
            u, h, _, det_a = self._fast["ds"].fast(z, rho, fl, self.p)
            return u.copy(), h.copy(), float(det_a[0])
        u, h, _, det_a = self.fns["ds"](z, rho, fl, self.p)
        return np.asarray(u).reshape(-1), np.asarray(h).reshape(-1), float(det_a)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (for run specs)."""
        return {"name": self.name, **self.gains.describe()}


__all__ = ["DERIVATIVES", "EPS_NUM", "KAPPA_D", "KAPPA_P", "KAPPA_V", "Gains", "NaturalReference",
           "VSLIPSLController", "build_functions"]
