"""The encoder-decoder's pieces as CasADi expressions, for generated code (issue 18).

:class:`bipedcli.control.encdec.EncoderDecoder` solves its position equations by
Levenberg-Marquardt in Python and locates the natural trajectory
(:class:`bipedcli.control.vslipsl.NaturalReference`) by Newton's method in Python; at 1 kHz
that Python is most of a robot-on-template run. Here the same algorithms are written as
unrolled symbolic iterations, so a whole control instant compiles into one C function:

* :func:`lm_solve` - :func:`bipedcli.control.encdec.levenberg_marquardt` step for step (same
  damping, acceptance and stopping rules) for at most :data:`LM_ITER` iterations. It reports
  whether it stopped as the Python solver would with a residual below the tolerance and
  without a rejected step; otherwise the caller redoes the instant in Python, so the compiled
  result is only used where both solvers take the same iterates (to round-off of the small
  linear solves).
* :func:`path_point` - ``_PolyPath.locate`` (element by ``searchsorted``, then Newton on
  the element's ``x`` polynomial with the same stopping rules and cap) and the state there,
  continued past the ends as :func:`bipedcli.simulate.vslipsl_robot.natural_state` does.
* :func:`reference_jet` - ``NaturalReference.ss`` / ``.ds`` (``derivatives="dynamics"``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

#: Levenberg-Marquardt iterations unrolled (warm-started solves take 3-4, one in 2000 six).
LM_ITER = 5
#: Newton iterations of ``_PolyPath.locate`` (its own cap). On the double stance paths
#: Newton's round-off (about 2e-15 in ``s``) often exceeds the loop's 1e-15 test, so it ends
#: alternating between two neighbouring floats after all 40; unrolling all of them keeps
#: the lookup the Python one (about 1000 operations per lookup).
NEWTON_ITER = 40
#: ``_PolyPath.locate``'s iteration cap.
_LOCATE_CAP = 40

def _max_abs(v: ca.SX) -> ca.SX:
    return ca.mmax(ca.fabs(v))


def _spd_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """Solve ``M y = b`` for a symmetric positive definite ``M`` (Cholesky, no pivoting)."""
    n = M.shape[0]
    L = [[ca.SX(0)] * n for _ in range(n)]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    z = [ca.SX(0)] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - L[i][k] * z[k]
        z[i] = s / L[i][i]
    y = [ca.SX(0)] * n
    for i in reversed(range(n)):
        s = z[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * y[k]
        y[i] = s / L[i][i]
    return ca.vertcat(*y)


def lm_solve(res: Any, x0: ca.SX, target: ca.SX, tol: float,
             n_iter: int = LM_ITER, lam0: float = 1e-3
             ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Unrolled :func:`bipedcli.control.encdec.levenberg_marquardt` on ``res(x, target)``.

    Parameters
    ----------
    res : callable
        ``res(x, target) -> (F, J)``, residual (m or rad) and Jacobian (e.g. a
        :class:`casadi.Function`).
    x0 : casadi.SX
        Warm start.
    target : casadi.SX
        Second argument of ``res``.
    tol : float
        Residual tolerance (``max |F| < tol``), residual units.
    n_iter : int
        Iterations unrolled.
    lam0 : float
        Initial damping.

    Returns
    -------
    x : casadi.SX
        Last iterate.
    ok : casadi.SX
        1 when the iteration converged (``max |F| < tol``) within ``n_iter`` iterations
        without a rejected step (the Python solver's path), else 0.
    residual : casadi.SX
        ``max |F(x)|``.
    iterations : casadi.SX
        Iterations taken.
    """
    x = x0
    F, J = res(x, target)
    cost = ca.dot(F, F)
    lam = ca.SX(lam0)
    done = _max_abs(F) < tol
    ok = ca.SX(1)
    its = ca.SX(0)
    for _ in range(n_iter):
        JtJ = J.T @ J
        g = J.T @ F
        D = ca.diag(ca.fmax(ca.diag(JtJ), 1e-12))
        dx = -_spd_solve(JtJ + lam * D, g)
        x_new = x + dx
        F_new, J_new = res(x_new, target)
        c_new = ca.dot(F_new, F_new)
        accept = c_new < cost  # False for NaN: a rejected step
        active = ca.logic_not(done)
        ok = ca.if_else(ca.logic_and(active, ca.logic_not(accept)), 0, ok)
        take = ca.logic_and(active, accept)
        x = ca.if_else(take, x_new, x)
        F = ca.if_else(take, F_new, F)
        J = ca.if_else(take, J_new, J)
        cost = ca.if_else(take, c_new, cost)
        lam = ca.if_else(take, ca.fmax(lam / 10.0, 1e-12), lam)
        its = its + take
        stop = ca.logic_or(_max_abs(F) < tol, _max_abs(dx) < 1e-15)
        done = ca.logic_or(done, ca.logic_and(take, stop))
    r = _max_abs(F)
    ok = ca.logic_and(ok, r < tol)
    return x, ok, r, its


#: Trial steps of :func:`lm_machine` (accepted plus rejected; the decoder's failing solves
#: near the robot's reach take up to about 100).
LM_MACHINE_STEPS = 160


def lm_machine(res: ca.Function, tol: float, max_iter: int = 50, lam0: float = 1e-3,
               steps: int = LM_MACHINE_STEPS) -> ca.Function:
    """:func:`bipedcli.control.encdec.levenberg_marquardt` as a fold of trial steps.

    Each step is one trial of the Python solver (solve with the current damping, evaluate,
    accept and divide the damping by 10, or reject and multiply it by 10), with its stopping
    rules (``max |F| < tol``, ``max_iter`` iterations, a step below 1e-15, damping above
    1e12), so the result is the Python solver's (to round-off of the linear solves) whenever
    it stops within ``steps`` trials; unlike :func:`lm_solve` it follows rejected steps and
    unconverged solves.

    Parameters
    ----------
    res : casadi.Function
        ``(x, target) -> (F, J)``.
    tol : float
        Residual tolerance, residual units.
    max_iter : int
        The Python solver's iteration limit.
    lam0 : float
        Initial damping.
    steps : int
        Trials folded.

    Returns
    -------
    casadi.Function
        ``(x0, target) -> (x, iterations, residual, done)``; ``done = 0``: the Python solver
        would take more than ``steps`` trials.
    """
    n = res.numel_in(0)
    target = ca.SX.sym("target", res.numel_in(1))
    x = ca.SX.sym("x", n)
    F0, J0 = res(x, target)
    nf = F0.numel()
    # state: x, F, J, cost, lam, it, done
    st = ca.SX.sym("st", n + nf + nf * n + 4)
    xs, F = st[:n], st[n:n + nf]
    J = ca.reshape(st[n + nf:n + nf + nf * n], nf, n)
    cost, lam, it, done = (st[n + nf + nf * n + i] for i in range(4))
    JtJ = J.T @ J
    g = J.T @ F
    D = ca.diag(ca.fmax(ca.diag(JtJ), 1e-12))
    dx = -_spd_solve(JtJ + lam * D, g)
    x_new = xs + dx
    F_new, J_new = res(x_new, target)
    c_new = ca.dot(F_new, F_new)
    accept = c_new < cost
    stop = ca.logic_or(ca.logic_or(_max_abs(dx) < 1e-15, _max_abs(F_new) < tol),
                       it >= max_iter)
    lam_rej = lam * 10.0
    acc_state = ca.vertcat(x_new, F_new, ca.vec(J_new), c_new, ca.fmax(lam / 10.0, 1e-12),
                           ca.if_else(stop, it, it + 1), stop)
    rej_state = ca.vertcat(xs, F, ca.vec(J), cost, lam_rej, it, lam_rej > 1e12)
    nxt = ca.if_else(done > 0.5, st, ca.if_else(accept, acc_state, rej_state))
    step = ca.Function("lm_trial", [st, target], [nxt]).fold(steps)
    cost0 = ca.dot(F0, F0)
    runs = _max_abs(F0) >= tol if max_iter > 0 else ca.SX(0)  # the while loop's first test
    st0 = ca.vertcat(x, F0, ca.vec(J0), cost0, lam0, runs, ca.logic_not(runs))
    xm, tm = ca.MX.sym("x0", n), ca.MX.sym("target", target.numel())
    init = ca.Function("lm_init", [x, target], [st0])
    out = step(init(xm, tm), tm)
    Ff = out[n:n + nf]
    return ca.Function(f"{res.name()}_lm", [xm, tm], [
        out[:n], out[n + nf + nf * n + 2], ca.mmax(ca.fabs(Ff)), out[n + nf + nf * n + 3]],
        ["x0", "target"], ["x", "iterations", "residual", "done"])


def _select(values: list[Any], ind: list[ca.SX]) -> ca.SX:
    """``values[k]`` for the one ``k`` whose indicator is 1 (exact: the rest add zeros)."""
    out = 0
    for k, w in enumerate(ind):
        out = out + ca.if_else(w, values[k], 0)
    return out


class SymPath:
    """A ``_PolyPath``'s numbers as symbols: the slice ``sym`` of a gait vector.

    Parameters
    ----------
    path : _PolyPath
        Gives the sizes (elements, degree, state length) and, by :meth:`values`, the numbers.
    sym : casadi.SX
        :meth:`size` symbols: coefficients ``c`` (element-major), ``x_nodes``, the two edge
        jets (``NaturalReference._edge``, low then high).
    n_jet : int
        Length of a jet (9 single, 6 double stance).
    """

    def __init__(self, path: Any, sym: ca.SX, n_jet: int) -> None:
        self.n, self.d1, self.m = path.c.shape
        nc = self.n * self.d1 * self.m
        c = sym[:nc]
        #: c[k][j]: the coefficient vector of s^j on element k
        self.c = [[c[(k * self.d1 + j) * self.m:(k * self.d1 + j + 1) * self.m]
                   for j in range(self.d1)] for k in range(self.n)]
        self.x_nodes = [sym[nc + k] for k in range(self.n + 1)]
        self.lo, self.hi = self.x_nodes[0], self.x_nodes[-1]
        off = nc + self.n + 1
        self.edges = (sym[off:off + n_jet], sym[off + n_jet:off + 2 * n_jet])

    @staticmethod
    def size(path: Any, n_jet: int) -> int:
        """Symbols a path takes."""
        n, d1, m = path.c.shape
        return n * d1 * m + n + 1 + 2 * n_jet

    @staticmethod
    def values(ref: Any, name: str) -> np.ndarray:
        """The numbers of ``ref``'s ``name`` (``"ss"``/``"ds"``) path in :meth:`size` order."""
        path = ref.ss_path if name == "ss" else ref.ds_path
        return np.concatenate([path.c.reshape(-1), path.x_nodes,
                               ref._edge[(name, path.lo)], ref._edge[(name, path.hi)]])


class GaitSymbols:
    """The gait's numbers a fused period needs, as one symbolic vector ``sym``.

    Layout: the template parameters ``p`` (the gait's ``p_model``), the step length ``L``
    (m), the single and double stance paths (:class:`SymPath`), then ``extra`` loop
    constants (e.g. the natural touch-down speed, m/s). :meth:`values` gives the numbers, so
    one compiled library serves every gait with the same collocation sizes.
    """

    def __init__(self, ref: Any, extra: tuple[str, ...] = ()) -> None:
        n_p = len(ref.p)
        jets = {k: ref._edge[(k, path.lo)].size
                for k, path in (("ss", ref.ss_path), ("ds", ref.ds_path))}
        sizes = [n_p, 1, SymPath.size(ref.ss_path, jets["ss"]),
                 SymPath.size(ref.ds_path, jets["ds"]), len(extra)]
        self.sym = ca.SX.sym("gait", sum(sizes))
        off = np.cumsum([0, *sizes])
        v = self.sym
        self.p = v[off[0]:off[1]]
        self.L = v[off[1]]
        self.ss = SymPath(ref.ss_path, v[off[2]:off[3]], jets["ss"])
        self.ds = SymPath(ref.ds_path, v[off[3]:off[4]], jets["ds"])
        self.extra = {name: v[off[4] + i] for i, name in enumerate(extra)}
        #: where each extra constant sits in the vector
        self.extra_at = {name: int(off[4]) + i for i, name in enumerate(extra)}
        self.extra_names = extra

    def values(self, ref: Any, extra: dict[str, float]) -> np.ndarray:
        """The numbers of ``ref`` (and the ``extra`` constants by name)."""
        return np.concatenate([np.asarray(ref.p, dtype=float), [float(ref.L)],
                               SymPath.values(ref, "ss"), SymPath.values(ref, "ds"),
                               [float(extra[k]) for k in self.extra_names]])


def path_locate(path: SymPath, x: ca.SX) -> tuple[list[ca.SX], ca.SX, ca.SX]:
    """``_PolyPath.locate(x)``: element indicators, normalised time ``s`` and a flag.

    Returns
    -------
    ind : list of casadi.SX
        One 0/1 indicator per element (exactly one is 1).
    s : casadi.SX
        Normalised time in [0, 1].
    ok : casadi.SX
        1 when ``s`` is the Python loop's: Newton stopped by its rules within
        :data:`NEWTON_ITER` iterations, or these are all of the loop's iterations.
    """
    xc = ca.fmin(ca.fmax(x, path.lo), path.hi)
    nodes = path.x_nodes
    n = path.n
    ind = [ca.logic_and(xc >= nodes[k], xc < nodes[k + 1]) for k in range(n - 1)]
    ind.append(xc >= nodes[n - 1])
    a = _select(nodes[:-1], ind)
    b = _select(nodes[1:], ind)
    c = [_select([path.c[k][j][0] for k in range(n)], ind) for j in range(path.d1)]
    s = (xc - a) / (b - a)
    done = ca.SX(0)
    for _ in range(NEWTON_ITER):
        v, dv = ca.SX(0), ca.SX(0)
        for j in range(len(c) - 1, -1, -1):
            dv = dv * s + v
            v = v * s + c[j]
        flat = dv <= 0
        s_new = ca.fmin(ca.fmax(s - (v - xc) / dv, 0.0), 1.0)
        conv = ca.fabs(s_new - s) < 1e-15
        move = ca.logic_and(ca.logic_not(done), ca.logic_not(flat))
        s = ca.if_else(move, s_new, s)
        done = ca.logic_or(done, ca.logic_or(flat, conv))
    return ind, s, (ca.SX(1) if NEWTON_ITER >= _LOCATE_CAP else done)


def path_value(path: SymPath, ind: list[ca.SX], s: ca.SX) -> ca.SX:
    """``_PolyPath.value(k, s)`` for the element of ``ind``."""
    out = 0
    for j in range(path.d1):
        sj = s ** j if j > 1 else (s if j == 1 else ca.SX(1))
        out = out + sj * _select([path.c[k][j] for k in range(path.n)], ind)
    return out


def path_point(path: SymPath, x: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """:func:`bipedcli.simulate.vslipsl_robot.natural_state` and the located value.

    Returns
    -------
    state : casadi.SX
        The natural state at ``x`` (continued past the ends at the end velocity).
    value : casadi.SX
        The polynomial's value at the clamped ``x`` (what ``NaturalReference`` jets use).
    ok : casadi.SX
        :func:`path_locate`'s flag.
    """
    ind, s, ok = path_locate(path, x)
    v = path_value(path, ind, s)
    edge = ca.fmin(ca.fmax(x, path.lo), path.hi)
    m = v.shape[0] // 2
    dt = (x - edge) / v[m]
    moved = ca.vertcat(v[:m] + v[m:] * dt, v[m:])
    return ca.if_else(x != edge, moved, v), v, ok


def _jet(gs: GaitSymbols, name: str, value: ca.SX) -> ca.SX:
    """``NaturalReference``'s ``nat_jet_ss`` / ``nat_jet_ds`` ("dynamics" derivatives)."""
    from bipedcli.models import slipsl

    fn = slipsl().fn
    if name == "ss":
        q, qd = value[:4], value[4:]
        a = fn.forward_dynamics(q, qd, 0.0, gs.p)
        return ca.vertcat(q[1:4], qd[1:4] / qd[0],
                          (a[1:4] * qd[0] - qd[1:4] * a[0]) / qd[0] ** 3)
    z, zd = value[:2], value[2:]
    ad = fn.ds_forward_dynamics(z, zd, ca.vertcat(gs.L, 0.0), gs.p)
    return ca.vertcat(z[1], zd[0], zd[1] / zd[0], ad[0] / zd[0],
                      (ad[1] * zd[0] - zd[1] * ad[0]) / zd[0] ** 3, 0.0)


def reference_jet(gs: GaitSymbols, name: str, x: ca.SX, value: ca.SX) -> ca.SX:
    """``NaturalReference.ss(x)`` (``name="ss"``) or ``.ds(x)`` from the located value.

    Parameters
    ----------
    gs : GaitSymbols
        The gait (a reference with ``derivatives="dynamics"``).
    name : {"ss", "ds"}
        Phase.
    x : casadi.SX
        ``x_M`` (single stance) or ``x_CoM`` (double stance), m.
    value : casadi.SX
        :func:`path_point`'s ``value`` at ``x``.
    """
    path = gs.ss if name == "ss" else gs.ds
    inside = _jet(gs, name, value)
    outs = []
    for edge, jet in zip((path.lo, path.hi), path.edges, strict=True):
        m = jet.shape[0] // 3
        outs.append(ca.vertcat(jet[:m] + jet[m:2 * m] * (x - edge), jet[m:2 * m],
                               ca.DM.zeros(m)))
    below = x < path.lo - 1e-9
    above = x > path.hi + 1e-9
    return ca.if_else(below, outs[0], ca.if_else(above, outs[1], inside))


def _template_kin(ed: Any) -> ca.Function:
    """``EncoderDecoder._tmpl_kin`` with the template parameters as a fourth input."""
    ft = ed.template.fn
    qb, qbd = ca.SX.sym("qb", 4), ca.SX.sym("qbd", 4)
    u, p = ca.SX.sym("u", 3), ca.SX.sym("p", len(ed.p_t))
    pos = ca.vertcat(ft.com(qb, p), ft.swing_foot(qb, p))
    J = ca.jacobian(pos, qb)
    qbdd = ft.forward_dynamics(qb, qbd, u, 0.0, p)  # eq. 3.1 with the inputs u_ss
    return ca.Function("encdec_tmpl_kin_p", [qb, qbd, u, p],
                       [pos, J @ qbd, J, J @ qbdd + ca.jtimes(J @ qbd, qb, qbd)])


def template_kin(ed: Any, p: ca.SX, qb: ca.SX, qbd: ca.SX, u: ca.SX) -> list[ca.SX]:
    """``EncoderDecoder._tmpl`` with the template parameters ``p``: CoM and swing foot,
    velocity, Jacobian and acceleration under the stiffness inputs ``u``."""
    return _template_kin(ed)(qb, qbd, u, p)


def ds_acc(ed: Any, p: ca.SX, z: ca.SX, zd: ca.SX, u: ca.SX, feet: ca.SX) -> ca.SX:
    """``EncoderDecoder._ds_acc`` with the template parameters ``p`` (eq. 3.2), m/s^2."""
    return ed.template.fn.ds_forward_dynamics(z, zd, u, feet, p)


def robot_kin(ed: Any, q: ca.SX, qd: ca.SX) -> list[ca.SX]:
    """``EncoderDecoder._robot``: robot CoM and swing foot, their velocity, Jacobian and
    ``Jdot qdot`` (m, m/s, m/rad, m/s^2)."""
    return ed._robot_kin.function(q, qd)


def _enc_res(ed: Any) -> ca.Function:
    """``EncoderDecoder._enc_res`` with the template parameters as a third input."""
    ft = ed.template.fn
    qb = ca.SX.sym("qb", 4)
    target = ca.SX.sym("target", 4)
    p = ca.SX.sym("p", len(ed.p_t))
    res = ca.vertcat(ft.com(qb, p), ft.swing_foot(qb, p)) - target  # eq. 3.29
    return ca.Function("encdec_enc_res_p", [qb, target, p], [res, ca.jacobian(res, qb)])


def machines(ed: Any) -> list[ca.Function]:
    """:func:`lm_machine` of the encoder (target: CoM and swing foot, then the template
    parameters) and the decoder, for :attr:`EncoderDecoder.lm_compiled`."""
    enc = _enc_res(ed)
    x = ca.SX.sym("qb", 4)
    tp = ca.SX.sym("target_p", 4 + enc.numel_in(2))
    F, J = enc(x, tp[:4], tp[4:])
    enc_t = ca.Function("encdec_enc_res_t", [x, tp], [F, J])
    return [lm_machine(enc_t, ed.tol), lm_machine(ed._dec_res.function, ed.tol)]


def encode(ed: Any, p: ca.SX, q: ca.SX, qd: ca.SX, qbar_prev: ca.SX
           ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """``EncoderDecoder.encode`` from the warm start ``qbar_prev`` (template parameters
    ``p``).

    Returns
    -------
    qbar, qbar_dot : casadi.SX
        Template state (m, rad; m/s, rad/s).
    ok : casadi.SX
        :func:`lm_solve`'s flag.
    iterations : casadi.SX
    """
    pos, vel, _, _ = robot_kin(ed, q, qd)
    res = _enc_res(ed)
    qb, ok, _, its = lm_solve(lambda x, tg: res(x, tg, p), qbar_prev, pos, ed.tol)
    J_t = template_kin(ed, p, qb, ca.DM.zeros(4), ca.DM.zeros(3))[2]
    return qb, ca.solve(J_t, vel), ok, its


def decode_targets(ed: Any, pos: ca.SX, vel: ca.SX, acc: ca.SX | None, q_prev: ca.SX
                   ) -> tuple[ca.SX, ca.SX, ca.SX | None, ca.SX, ca.SX, ca.SX]:
    """``EncoderDecoder._decode_targets`` from the warm start ``q_prev``.

    Parameters
    ----------
    pos, vel : casadi.SX
        CoM and swing foot targets (m) and velocities (m/s).
    acc : casadi.SX or None
        Their accelerations (m/s^2); None: ``qddot*`` not formed.
    q_prev : casadi.SX
        Warm start (rad).

    Returns
    -------
    q, qdot, qddot : casadi.SX
        ``q*`` (rad), ``qdot*`` (rad/s), ``qddot*`` (rad/s^2; None without ``acc``).
    ok, residual, iterations : casadi.SX
        :func:`lm_solve`'s flag, residual (m) and iterations.
    """
    target = ca.vertcat(pos, 0.0)
    q, ok, r, its = lm_solve(ed._dec_res.function, q_prev, target, ed.tol)
    J_r = robot_kin(ed, q, ca.DM.zeros(5))[2]
    A = ca.vertcat(J_r, ca.DM([[0, 0, 0, 0, 1]]))
    qd = ca.solve(A, ca.vertcat(vel, 0.0))
    if acc is None:
        return q, qd, None, ok, r, its
    jdqd = robot_kin(ed, q, qd)[3]
    qdd = J_r.T @ _spd_solve(J_r @ J_r.T, acc - jdqd)  # pinv(J_r) (acc - jdqd)
    return q, qd, qdd, ok, r, its


__all__ = ["LM_ITER", "LM_MACHINE_STEPS", "NEWTON_ITER", "GaitSymbols", "SymPath",
           "decode_targets", "ds_acc", "encode", "lm_machine", "lm_solve", "machines",
           "path_locate", "path_point", "path_value", "reference_jet", "robot_kin",
           "template_kin"]
