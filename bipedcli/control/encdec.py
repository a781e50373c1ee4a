"""Encoder-decoder between the 5-link robot and the VSLIP-SL template (thesis section 3.2.3).

*Encoding* (eqs. 3.29-3.30) finds the VSLIP-SL single stance state equivalent to the robot's
state: the template configuration ``qbar = [x_M, y_M, theta, r]`` with the robot's CoM and
swing foot position (eq. 3.29, four equations, four unknowns), then ``qbar_dot`` with the
robot's CoM and swing foot velocity (eq. 3.30, linear in ``qbar_dot``).

*Decoding* (eqs. 3.31-3.34) finds the robot's joint references from the template's:

* ``q*`` with the template's CoM and swing foot position and the torso upright (eq. 3.31; the
  thesis's ``theta5* = pi/2`` is from the horizontal, ``theta5* = 0`` in this package's
  convention, docs/conventions.md);
* ``qdot*`` with the template's CoM and swing foot velocity and ``thetadot5* = 0`` (eq. 3.32,
  whose last row ``(thetadot5*)^2 = 0`` has the same root; solved as the linear system it is);
* ``qddot*`` with the template's CoM and swing foot acceleration (eq. 3.33), the template's
  accelerations computed from its dynamics with the stiffness inputs ``u`` (eq. 3.1). The last
  row of eq. 3.33, ``(qddot*)^T qddot* = 0``, is the thesis's effort-minimising row: the four
  kinematic rows leave one degree of freedom, and a residual ``qddot^T qddot`` cannot vanish, so
  we solve its intent exactly: the minimum-norm ``qddot*`` satisfying the four rows
  (pseudo-inverse), instead of a least-squares compromise between the rows.

In double stance (eq. 3.31-3.33 with the remark after eq. 3.34) the swing foot targets are the
robot's foot on the ground, with zero velocity and acceleration, and the CoM targets come from
the double stance template (eq. 3.2).

The nonlinear position equations (3.29, 3.31) are solved by Levenberg-Marquardt (as the
thesis's ``fsolve``), warm-started from the previous solution, on compiled residual and Jacobian
functions; ``timing()`` reports the time per call (the thesis: 3.3e-5 s mean / 1.9e-4 s max per
encoding, 4.6e-4 / 2.1e-3 s per decoding in MATLAB).

Frames: both models stand on their stance foot at ``x = 0`` (the template's ``x_st = 0``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError, JobFailedError


@dataclass
class _Timer:
    samples: list[float] = field(default_factory=list)

    def stats(self) -> dict[str, float]:
        a = np.asarray(self.samples)
        if a.size == 0:
            return {"calls": 0, "mean_s": float("nan"), "max_s": float("nan")}
        return {"calls": int(a.size), "mean_s": float(a.mean()), "max_s": float(a.max())}


def levenberg_marquardt(fun: Any, x0: np.ndarray, tol: float = 1e-12, max_iter: int = 50,
                        lam0: float = 1e-3) -> tuple[np.ndarray, int, float]:
    """Solve ``F(x) = 0`` (square or overdetermined) by Levenberg-Marquardt.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (F, J)``, residual and its Jacobian (numpy arrays).
    x0 : numpy.ndarray
        Initial guess (warm start).
    tol : float
        Stop when ``max |F| < tol`` (residual units).
    max_iter : int
        Iteration limit.
    lam0 : float
        Initial damping (Marquardt's scaling by ``diag(J^T J)``; divided by 10 after an
        accepted step, multiplied by 10 after a rejected one).

    Returns
    -------
    x : numpy.ndarray
        Solution.
    iterations : int
        Iterations used.
    residual : float
        ``max |F(x)|`` at the solution.
    """
    x = np.array(x0, dtype=float)
    F, J = fun(x)
    cost = float(F @ F)
    lam = lam0
    it = 0
    # ``abs(v).max()``: np.max's value (NaN included) without its dispatch overhead (this
    # runs a few times per control instant)
    while it < max_iter and abs(F).max() >= tol:
        it += 1
        JtJ = J.T @ J
        g = J.T @ F
        D = np.diag(np.maximum(JtJ.diagonal(), 1e-12))
        while True:
            if lam > 1e12:
                return x, it, float(abs(F).max())
            try:
                dx = -np.linalg.solve(JtJ + lam * D, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            x_new = x + dx
            F_new, J_new = fun(x_new)
            c_new = float(F_new @ F_new)
            if math.isfinite(c_new) and c_new < cost:
                x, F, J, cost = x_new, F_new, J_new, c_new
                lam = max(lam / 10.0, 1e-12)
                break
            lam *= 10.0
        if abs(dx).max() < 1e-15:
            break
    return x, it, float(abs(F).max())


class EncoderDecoder:
    """Encoder (eqs. 3.29-3.30) and decoder (eqs. 3.31-3.34) of section 3.2.3.

    Parameters
    ----------
    robot : FiveLinkModel, optional
        Default ``five_link(preset="table_3_2")`` (Table 3.2, fully actuated).
    template : SLIPSLModel, optional
        Default :func:`bipedcli.models.vslipsl` (Table 2.1 masses: 80 kg like the robot).
    p_template : array_like, optional
        Template parameters (a gait's ``p_model``); default the template's ``p_default``.
    q_guess : array_like, optional
        Robot configuration the first decoding starts from (rad); default a bent-knee
        posture ``[0.1, -0.1, 0.1, 0.3, 0.0]`` (both knees flexed forward by 0.2 rad, torso
        upright); later decodings start from the previous solution, which keeps the branch.
    tol : float
        Levenberg-Marquardt residual tolerance, m.
    decoder_accept : float, optional
        Decoder failure handling (a reading: the thesis's ``fsolve`` returns its last iterate
        whether or not it converged and says nothing about failures): a decoding whose
        residual stays above ``tol`` is still used when the residual is at most this [m]
        (the least-squares posture closest to a template slightly out of reach); above it
        the decoder fails. Default None: strict, fail unless ``max(1e3 tol, 1e-9)`` m.

    Examples
    --------
    >>> ed = EncoderDecoder()                                    # doctest: +SKIP
    >>> q, qd, qdd = ed.decode(qbar, qbar_dot, u=[0, 0, 0])      # doctest: +SKIP
    >>> qbar2, qbar_dot2 = ed.encode(q, qd)                      # doctest: +SKIP
    """

    def __init__(self, robot: Any = None, template: Any = None, p_template: Any = None,
                 q_guess: Any = None, tol: float = 1e-12,
                 decoder_accept: float | None = None) -> None:
        from bipedcli.codegen import compile_functions
        from bipedcli.models import five_link, vslipsl

        self.robot = robot if robot is not None else five_link(preset="table_3_2")
        if self.robot.n_q != 5:
            raise InputError("the encoder-decoder needs the pinned 5-link robot (5 angles)")
        self.template = template if template is not None else vslipsl()
        if not self.template.variable_stiffness:
            raise InputError("the encoder-decoder needs the vslipsl template")
        self.p_t = np.asarray(p_template if p_template is not None
                              else self.template.p_default, dtype=float)
        self.p_r = np.asarray(self.robot.p_default, dtype=float)
        self.tol = float(tol)
        self.decoder_accept = (max(1e3 * self.tol, 1e-9) if decoder_accept is None
                               else float(decoder_accept))
        #: largest residual of an accepted decoding (m) and how many were above the strict
        #: tolerance (``decoder_accept``)
        self.decoder_residual_max = 0.0
        self.decoder_inexact = 0
        self.q_guess = np.asarray(q_guess if q_guess is not None
                                  else [0.1, -0.1, 0.1, 0.3, 0.0], dtype=float)
        self._qbar_prev: np.ndarray | None = None
        self._q_prev: np.ndarray | None = None
        self.enc_timer, self.dec_timer = _Timer(), _Timer()
        self.last_iterations = {"encode": 0, "decode": 0}
        #: Levenberg-Marquardt in generated code for ``"encode"`` (target: CoM and swing
        #: foot, then the template parameters) and ``"decode"``
        #: (:func:`bipedcli.control.encdec_fns.lm_machine`); empty: NumPy (the default; the
        #: fused robot loops set it)
        self.lm_compiled: dict[str, Any] = {}
        fr, ft = self.robot.fn, self.template.fn
        pr, pt = ca.DM(self.p_r), ca.DM(self.p_t)

        # ---- robot kinematics
        q = ca.SX.sym("q", 5)
        qd = ca.SX.sym("qd", 5)
        c_r = fr.com(q, pr)
        f_r = fr.swing_foot(q, pr)
        pos_r = ca.vertcat(c_r, f_r)
        J_r = ca.jacobian(pos_r, q)
        Jdqd_r = ca.jtimes(J_r @ qd, q, qd)
        target5 = ca.SX.sym("target", 5)
        res_dec = pos_r - target5[:4]
        res_dec = ca.vertcat(res_dec, q[4] - target5[4])  # eq. 3.31 (theta5* = target[4])
        robot_kin = ca.Function("encdec_robot_kin", [q, qd],
                                [pos_r, J_r @ qd, J_r, Jdqd_r])
        dec_res = ca.Function("encdec_dec_res", [q, target5],
                              [res_dec, ca.jacobian(res_dec, q)])
        # ---- template kinematics (stance foot at x = 0)
        qb = ca.SX.sym("qb", 4)
        qbd = ca.SX.sym("qbd", 4)
        u = ca.SX.sym("u", 3)
        pos_t = ca.vertcat(ft.com(qb, pt), ft.swing_foot(qb, pt))
        J_t = ca.jacobian(pos_t, qb)
        qbdd = ft.forward_dynamics(qb, qbd, u, 0.0, pt)  # eq. 3.1 with the inputs u_ss
        acc_t = J_t @ qbdd + ca.jtimes(J_t @ qbd, qb, qbd)
        target4 = ca.SX.sym("target", 4)
        res_enc = pos_t - target4  # eq. 3.29
        tmpl_kin = ca.Function("encdec_tmpl_kin", [qb, qbd, u],
                               [pos_t, J_t @ qbd, J_t, acc_t])
        enc_res = ca.Function("encdec_enc_res", [qb, target4],
                              [res_enc, ca.jacobian(res_enc, qb)])
        # ---- double stance template (eq. 3.2): CoM acceleration with u_ds
        z = ca.SX.sym("z", 2)
        zd = ca.SX.sym("zd", 2)
        uds = ca.SX.sym("u_ds", 2)
        feet = ca.SX.sym("feet", 2)
        ds_acc = ca.Function("encdec_ds_acc", [z, zd, uds, feet],
                             [ft.ds_forward_dynamics(z, zd, uds, feet, pt)])
        fns = compile_functions([robot_kin, dec_res, tmpl_kin, enc_res, ds_acc])
        self._robot_kin, self._dec_res, self._tmpl_kin, self._enc_res, self._ds_acc = fns
        c = self.template.constants
        self._m = (c["m_M"], c["m_swLeg"], c["m_swFoot"], c["L_thigh"])
        self._theta0 = float(self.p_t[list(self.template.p_names).index("theta0")])

    # ------------------------------------------------------------------ helpers
    def _solve(self, which: str, fun: Any, x0: np.ndarray, target: np.ndarray
               ) -> tuple[np.ndarray, int, float]:
        """:func:`levenberg_marquardt` on ``fun``, or the same solver in generated code
        (:attr:`lm_compiled`, ``(x0, target) -> (x, iterations, residual, done)``) when
        set and it finishes."""
        fast = self.lm_compiled.get(which)
        if fast is not None:
            x, it, r, done = fast.fast(x0, target)
            if done[0] > 0.5:
                return x.copy(), int(it[0]), float(r[0])
        return levenberg_marquardt(fun, x0, self.tol)

    def _robot(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
        pos, vel, J, jdqd = self._robot_kin.fast(q, qd)
        return pos.ravel().copy(), vel.ravel().copy(), J.copy(), jdqd.ravel().copy()

    def _tmpl(self, qb: np.ndarray, qbd: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        pos, vel, J, acc = self._tmpl_kin.fast(qb, qbd, u)
        return pos.ravel().copy(), vel.ravel().copy(), J.copy(), acc.ravel().copy()

    def template_from_points(self, com: np.ndarray, foot: np.ndarray) -> np.ndarray:
        """Closed-form solution of eq. 3.29 (the template's masses lie on one line).

        Parameters
        ----------
        com, foot : numpy.ndarray, shape (2,)
            CoM and swing foot (m).

        Returns
        -------
        numpy.ndarray, shape (4,)
            ``qbar = [x_M, y_M, theta, r]`` with ``theta`` in the 2 pi window about
            ``theta0``.
        """
        m_m, m_l, m_f, L = self._m
        m = m_m + m_l + m_f
        d = np.asarray(foot, dtype=float) - np.asarray(com, dtype=float)
        dist = math.hypot(d[0], d[1])
        raw = math.atan2(d[1], d[0])
        th = self._theta0 + math.atan2(math.sin(raw - self._theta0), math.cos(raw - self._theta0))
        Lr = (m * dist + 0.5 * m_l * L) / (m_m + m_l)
        pm = np.asarray(foot, dtype=float) - Lr * np.array([math.cos(th), math.sin(th)])
        return np.array([pm[0], pm[1], th, Lr - L])

    # ------------------------------------------------------------------ encoder
    def encode(self, q: Any, qdot: Any) -> tuple[np.ndarray, np.ndarray]:
        """VSLIP-SL single stance state equivalent to the robot's (eqs. 3.29-3.30).

        Parameters
        ----------
        q, qdot : array_like, shape (5,)
            Robot angles (rad) and rates (rad/s), stance foot at the origin.

        Returns
        -------
        qbar : numpy.ndarray, shape (4,)
            ``[x_M, y_M, theta, r]`` (m, m, rad, m).
        qbar_dot : numpy.ndarray, shape (4,)
            Its rates (m/s, rad/s).

        Raises
        ------
        JobFailedError
            Levenberg-Marquardt did not reach the tolerance.
        """
        t0 = time.perf_counter()
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qdot, dtype=float)
        pos, vel, _, _ = self._robot(q, qd)
        x0 = (self._qbar_prev if self._qbar_prev is not None
              else self.template_from_points(pos[:2], pos[2:]))
        res = self._enc_res.fast

        def fun(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            F, J = res(x, pos)
            return F.ravel().copy(), J.copy()

        qb, it, r = self._solve("encode", fun, x0, np.concatenate([pos, self.p_t]))
        if not r < max(1e3 * self.tol, 1e-9):
            raise JobFailedError(f"encoder did not converge (residual {r:.3g} m)")
        _, _, J_t, _ = self._tmpl(qb, np.zeros(4), np.zeros(3))
        qbd = np.linalg.solve(J_t, vel)  # eq. 3.30, linear in qbar_dot
        self._qbar_prev = qb
        self.last_iterations["encode"] = it
        self.enc_timer.samples.append(time.perf_counter() - t0)
        return qb, qbd

    # ------------------------------------------------------------------ decoder
    def _decode_targets(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x0 = self._q_prev if self._q_prev is not None else self.q_guess
        target = np.concatenate([pos, [0.0]])  # theta5* = 0: upright torso (eq. 3.31)
        res = self._dec_res.fast

        def fun(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            F, J = res(x, target)
            return F.ravel().copy(), J.copy()

        q, it, r = self._solve("decode", fun, x0, target)
        if not r < max(1e3 * self.tol, 1e-9):
            if not r <= self.decoder_accept:
                raise JobFailedError(f"decoder did not converge (residual {r:.3g} m): the "
                                     "template's CoM and swing foot are out of the robot's "
                                     "reach")
            self.decoder_inexact += 1
        self.decoder_residual_max = max(self.decoder_residual_max, float(r))
        _, _, J_r, _ = self._robot(q, np.zeros(5))
        A = np.vstack([J_r, np.eye(5)[4]])
        qd = np.linalg.solve(A, np.concatenate([vel, [0.0]]))  # eq. 3.32
        _, _, _, jdqd = self._robot(q, qd)
        qdd = np.linalg.pinv(J_r) @ (acc - jdqd)  # eq. 3.33: min-norm (effort row)
        self._q_prev = q
        self.last_iterations["decode"] = it
        return q, qd, qdd

    def decode(self, qbar: Any, qbar_dot: Any, u: Any = (0.0, 0.0, 0.0)
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot joint references from the template in single stance (eqs. 3.31-3.34).

        Parameters
        ----------
        qbar, qbar_dot : array_like, shape (4,)
            Template state (m, rad; m/s, rad/s), stance foot at ``x = 0``.
        u : array_like, shape (3,)
            Template stiffness inputs ``u_ss`` (N/m, N*m/rad, N/m) whose response enters
            ``qddot*`` through the template accelerations.

        Returns
        -------
        q, qdot, qddot : numpy.ndarray, shape (5,)
            ``q*`` (rad), ``qdot*`` (rad/s), ``qddot*`` (rad/s^2).

        Raises
        ------
        JobFailedError
            Levenberg-Marquardt did not reach the tolerance (target out of reach).
        """
        t0 = time.perf_counter()
        pos, vel, _, acc = self._tmpl(np.asarray(qbar, dtype=float),
                                      np.asarray(qbar_dot, dtype=float),
                                      np.asarray(u, dtype=float))
        out = self._decode_targets(pos, vel, acc)
        self.dec_timer.samples.append(time.perf_counter() - t0)
        return out

    def decode_ds(self, z: Any, zdot: Any, feet: Any, foot: Any, u: Any = (0.0, 0.0)
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot joint references from the template in double stance.

        Parameters
        ----------
        z, zdot : array_like, shape (2,)
            Template CoM (m) and velocity (m/s), stance foot at ``x = 0``.
        feet : array_like, shape (2,)
            Template feet ``[x_lead, x_trail]`` (m).
        foot : array_like, shape (2,)
            The robot's second foot on the ground (m): the swing foot targets (remark after
            eq. 3.34; velocity and acceleration zero).
        u : array_like, shape (2,)
            Template inputs ``u_ds`` (N/m).

        Returns
        -------
        q, qdot, qddot : numpy.ndarray, shape (5,)
        """
        t0 = time.perf_counter()
        z = np.asarray(z, dtype=float)
        a = np.asarray(self._ds_acc.fast(z, np.asarray(zdot, dtype=float), np.asarray(u, float),
                                         np.asarray(feet, dtype=float))).ravel().copy()
        pos = np.concatenate([z, np.asarray(foot, dtype=float)])
        vel = np.concatenate([np.asarray(zdot, dtype=float), [0.0, 0.0]])
        acc = np.concatenate([a, [0.0, 0.0]])
        out = self._decode_targets(pos, vel, acc)
        self.dec_timer.samples.append(time.perf_counter() - t0)
        return out

    def decode_split(self, qbar_ref: Any, qbar_dot_ref: Any, qbar: Any, qbar_dot: Any,
                     u: Any = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Single stance decoding as eqs. 3.31-3.33 are written: ``q*``, ``qdot*`` from a
        reference template state, ``qddot*`` from the template's accelerations at another.

        Eqs. 3.31-3.32 match the robot's CoM and swing foot to the *reference* (natural)
        template state; eq. 3.33 matches its accelerations to the template's
        ``xddot(qbar, qbar_dot, u)`` at the *encoded* state under the VSLIP-SL inputs ``u``
        (the "variable stiffness response"). :meth:`decode` is the case of equal states.

        Parameters
        ----------
        qbar_ref, qbar_dot_ref : array_like, shape (4,)
            Reference template state (m, rad; m/s, rad/s), stance foot at ``x = 0``.
        qbar, qbar_dot : array_like, shape (4,)
            Template state whose accelerations are decoded.
        u : array_like, shape (3,)
            Stiffness inputs ``u_ss`` (N/m, N*m/rad, N/m).

        Returns
        -------
        q, qdot, qddot : numpy.ndarray, shape (5,)
            rad, rad/s, rad/s^2.

        Raises
        ------
        JobFailedError
            Target out of reach.
        """
        t0 = time.perf_counter()
        pos, vel, _, _ = self._tmpl(np.asarray(qbar_ref, dtype=float),
                                    np.asarray(qbar_dot_ref, dtype=float), np.zeros(3))
        acc = self._tmpl(np.asarray(qbar, dtype=float), np.asarray(qbar_dot, dtype=float),
                         np.asarray(u, dtype=float))[3]
        out = self._decode_targets(pos, vel, acc)
        self.dec_timer.samples.append(time.perf_counter() - t0)
        return out

    def decode_ds_split(self, z_ref: Any, zdot_ref: Any, z: Any, zdot: Any, feet: Any,
                        foot: Any, u: Any = (0.0, 0.0)
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Double stance decoding with the CoM targets from a reference state and the
        accelerations of the double stance template (eq. 3.2) at ``(z, zdot)`` with ``u``.

        Parameters
        ----------
        z_ref, zdot_ref : array_like, shape (2,)
            Reference CoM (m) and velocity (m/s), trailing foot at ``x = 0``.
        z, zdot : array_like, shape (2,)
            Template CoM state whose accelerations are decoded.
        feet : array_like, shape (2,)
            Template feet ``[x_lead, x_trail]`` (m).
        foot : array_like, shape (2,)
            The robot's second foot on the ground (m), the swing foot targets (zero velocity
            and acceleration).
        u : array_like, shape (2,)
            Template inputs ``u_ds`` (N/m).

        Returns
        -------
        q, qdot, qddot : numpy.ndarray, shape (5,)
        """
        t0 = time.perf_counter()
        a = np.asarray(self._ds_acc.fast(np.asarray(z, dtype=float),
                                         np.asarray(zdot, dtype=float), np.asarray(u, float),
                                         np.asarray(feet, dtype=float))).ravel().copy()
        pos = np.concatenate([np.asarray(z_ref, dtype=float), np.asarray(foot, dtype=float)])
        vel = np.concatenate([np.asarray(zdot_ref, dtype=float), [0.0, 0.0]])
        acc = np.concatenate([a, [0.0, 0.0]])
        out = self._decode_targets(pos, vel, acc)
        self.dec_timer.samples.append(time.perf_counter() - t0)
        return out

    def restart(self, q_guess: Any = None) -> None:
        """Drop the warm starts (keep the timings): after a relabelling the previous
        solutions belong to the other leg.

        Parameters
        ----------
        q_guess : array_like, shape (5,), optional
            Where the next decoding starts (rad), e.g. the robot's own posture; default
            :attr:`q_guess`.
        """
        self._qbar_prev = None
        self._q_prev = (np.asarray(q_guess, dtype=float).copy() if q_guess is not None
                        else None)

    def timing(self) -> dict[str, dict[str, float]]:
        """Calls, mean and max wall time per call (s) of :meth:`encode` and the decoders."""
        return {"encode": self.enc_timer.stats(), "decode": self.dec_timer.stats()}

    def reset(self) -> None:
        """Forget the warm starts, the timings and the residual statistics."""
        self._qbar_prev = self._q_prev = None
        self.decoder_residual_max, self.decoder_inexact = 0.0, 0
        self.enc_timer, self.dec_timer = _Timer(), _Timer()


__all__ = ["EncoderDecoder", "levenberg_marquardt"]
