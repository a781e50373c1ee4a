"""Small dense QPs solved in generated code by enumerating their small active sets.

The torque allocations of the task-fl robot (:func:`bipedcli.control.task_fl.cop_allocation`,
:func:`bipedcli.control.task_fl.contact_allocation`) and vs-ba's contact torques
(:func:`bipedcli.control.vs_ba.contact_torques`) solve, at every right-hand-side evaluation,
a strictly convex QP

    ``min 0.5 z^T H z + g^T z  s.t.  G z <= h``

with 2, 4 or 5 variables and 9-18 rows, whose solution has no or one active row most of the
time (every evaluation of the shipped trajectory-A walk). :func:`enumerate_qp` writes that
solution as a CasADi expression (so it is compiled with the dynamics by
:mod:`bipedcli.codegen`, no Python per call): for every candidate active set ``a`` with at
most ``max_active`` rows, the equality-constrained minimum

    ``z_a = z0 - H^-1 G_a^T lam_a``,  ``lam_a = (G_a H^-1 G_a^T)^-1 (G_a z0 - h_a)``

(``z0 = -H^-1 g`` the unconstrained minimum), and the first candidate (empty set, then single
rows, then pairs, in row order) that is feasible with ``lam_a >= 0`` (checked on
``G z_a - h = G z0 - h - G H^-1 G_a^T lam_a``, no ``z`` per candidate) -- the KKT conditions,
which for a strictly convex QP only its minimizer satisfies. ``ok = 0`` when no candidate
qualifies (more than ``max_active`` active rows, or inconsistent rows); the caller then falls
back to the exact Python solver (:func:`bipedcli.control.task_fl.qp_small`). In two variables
``max_active = 2`` is complete (a vertex's normal cone is spanned by two of its rows); the
allocations compile ``max_active = 1`` (pairs multiply the C code by 5-10, see
:data:`bipedcli.control.task_fl.MAX_ACTIVE`).

The tolerances are those of :func:`~bipedcli.control.task_fl.qp_small`: a row counts as
satisfied within ``tol (1 + |h_i|)``, a multiplier as non-negative down to ``-tol (1 +
max |lam|)``.
"""

from __future__ import annotations

from itertools import combinations

import casadi as ca

#: Relative size of a candidate's Gram determinant below which it counts as singular.
SINGULAR = 1e-12


def enumerate_qp(H: ca.SX, g: ca.SX, G: ca.SX, h: ca.SX, z0: ca.SX | None = None,
                 max_active: int = 2, tol: float = 1e-9) -> tuple[ca.SX, ca.SX]:
    """Minimizer of ``0.5 z^T H z + g^T z`` s.t. ``G z <= h`` as a CasADi expression.

    Parameters
    ----------
    H : casadi.SX, shape (n, n)
        Symmetric positive definite.
    g : casadi.SX, shape (n, 1)
    G : casadi.SX, shape (m, n)
    h : casadi.SX, shape (m, 1)
    z0 : casadi.SX, optional
        The unconstrained minimum ``-H^-1 g`` when the caller has a better-conditioned form
        of it (default: solved here).
    max_active : {1, 2}
        Largest active set tried.
    tol : float
        Feasibility and multiplier tolerance (module docstring).

    Returns
    -------
    z : casadi.SX, shape (n, 1)
        The minimizer when ``ok``; ``z0`` otherwise.
    ok : casadi.SX
        1 if a candidate satisfied the KKT conditions, else 0.
    """
    if max_active not in (1, 2):
        raise ValueError(f"max_active={max_active}: 1 or 2")
    m = G.size1()
    if z0 is None:
        z0 = -ca.solve(H, g)
    HiGt = ca.solve(H, G.T)  # H^-1 G^T (n x m)
    K = ca.mtimes(G, HiGt)  # G H^-1 G^T
    r = ca.mtimes(G, z0) - h  # > 0: violated by the unconstrained minimum
    slack_tol = tol * (1.0 + ca.fabs(h))
    # a candidate's rows: G z_a - h = r - K[:, a] lam_a (no n-vector z per candidate)
    oks: list[ca.SX] = [ca.mmax(r - slack_tol) <= 0]
    lams: list[list[tuple[int, ca.SX]]] = [[]]
    for i in range(m):
        d = K[i, i]
        good = d > SINGULAR
        lam = r[i] / ca.if_else(good, d, 1.0)
        res = r - K[:, i] * lam
        oks.append(ca.logic_and(ca.logic_and(good, lam >= -tol * (1.0 + ca.fabs(lam))),
                                ca.mmax(res - slack_tol) <= 0))
        lams.append([(i, lam)])
    if max_active == 2:
        for i, j in combinations(range(m), 2):
            a, b, c = K[i, i], K[i, j], K[j, j]
            det = a * c - b * b
            good = det > SINGULAR * a * c
            det_s = ca.if_else(good, det, 1.0)
            li = (c * r[i] - b * r[j]) / det_s
            lj = (a * r[j] - b * r[i]) / det_s
            res = r - K[:, i] * li - K[:, j] * lj
            lmin = -tol * (1.0 + ca.fmax(ca.fabs(li), ca.fabs(lj)))
            oks.append(ca.logic_and(ca.logic_and(good, ca.logic_and(li >= lmin, lj >= lmin)),
                                    ca.mmax(res - slack_tol) <= 0))
            lams.append([(i, li), (j, lj)])
    # the first qualifying candidate's multipliers, scattered into one m-vector
    lam_all = [ca.SX(0) for _ in range(m)]
    none_yet = ca.SX(1)
    for ok, terms in zip(oks, lams, strict=True):
        pick = ca.logic_and(none_yet, ok)
        for i, lam in terms:
            lam_all[i] = lam_all[i] + ca.if_else(pick, lam, 0.0)
        none_yet = ca.logic_and(none_yet, ca.logic_not(ok))
    z_out = z0 - ca.mtimes(HiGt, ca.vertcat(*lam_all))
    ok_out = ca.logic_not(none_yet)
    return z_out, ok_out


__all__ = ["SINGULAR", "enumerate_qp"]
