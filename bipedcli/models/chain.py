"""Planar multibody Lagrangian builder in CasADi SX.

Given generalized coordinates ``q`` and, for every rigid body, the symbolic position of its
centre of mass and its absolute orientation, this module derives the terms of

    M(q) qddot + C(q, qdot) qdot + G(q) = generalized forces        (thesis eq. 2.7 / 4.1)

from the kinetic and potential energy (Lagrange's equations), so that every model variant is
built by the same few lines of algebra:

* ``T = sum_i 1/2 m_i |v_i|^2 + 1/2 I_i omega_i^2`` with ``v_i = (d p_i / d q) qdot`` (``jtimes``),
* ``M = d^2 T / d qdot^2``,
* ``C qdot = d/dq (M qdot) qdot - dT/dq`` (the velocity-product terms of Lagrange's equations),
* ``G = dV/dq`` with ``V = sum_i m_i g y_i``.

Nothing here knows about bipeds; :mod:`bipedcli.models.biped` supplies the geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


@dataclass(frozen=True)
class Body:
    """One rigid body (or point mass) of a planar mechanism.

    Parameters
    ----------
    name : str
        Label used in diagnostics.
    mass : float
        Mass [kg].
    inertia : float
        Moment of inertia about the centre of mass, out of the plane [kg m^2]. Zero for a point
        mass.
    com : casadi.SX
        2x1 symbolic position of the centre of mass in the world frame [m].
    angle : casadi.SX or None
        Absolute orientation of the body [rad] (any fixed offset is irrelevant); ``None`` for a
        point mass.
    """

    name: str
    mass: float
    inertia: float
    com: ca.SX
    angle: ca.SX | None = None


@dataclass(frozen=True)
class Lagrangian:
    """Symbolic dynamic terms of a planar mechanism (all CasADi SX expressions).

    Attributes
    ----------
    M : casadi.SX
        Mass matrix (n x n) [kg m^2 or kg, per coordinate].
    Cqdot : casadi.SX
        Velocity-product (Coriolis and centrifugal) generalized forces C(q, qdot) qdot (n x 1).
    G : casadi.SX
        Gravity generalized forces dV_g/dq (n x 1).
    T : casadi.SX
        Kinetic energy [J].
    V : casadi.SX
        Gravitational potential energy [J] (zero at height y = 0).
    com : casadi.SX
        2x1 position of the whole-system centre of mass [m].
    mass : float
        Total mass [kg].
    """

    M: ca.SX
    Cqdot: ca.SX
    G: ca.SX
    T: ca.SX
    V: ca.SX
    com: ca.SX
    mass: float


def build_lagrangian(q: ca.SX, qdot: ca.SX, bodies: list[Body], g: float) -> Lagrangian:
    """Derive M, C qdot, G, the energies and the centre of mass of a planar mechanism.

    Parameters
    ----------
    q, qdot : casadi.SX
        Generalized coordinates and velocities (n x 1 column symbols).
    bodies : list of Body
        The bodies; their ``com`` and ``angle`` must be expressions of ``q`` only.
    g : float
        Gravitational acceleration [m/s^2], acting along -y.

    Returns
    -------
    Lagrangian
        The symbolic terms.
    """
    T = ca.SX(0)
    V = ca.SX(0)
    mass = 0.0
    weighted = ca.SX.zeros(2, 1)
    for b in bodies:
        v = ca.jtimes(b.com, q, qdot)
        T += 0.5 * b.mass * ca.dot(v, v)
        if b.angle is not None and b.inertia != 0.0:
            w = ca.jtimes(b.angle, q, qdot)
            T += 0.5 * b.inertia * w * w
        V += b.mass * g * b.com[1]
        weighted += b.mass * b.com
        mass += b.mass
    dT_dqdot = ca.gradient(T, qdot)
    M = ca.jacobian(dT_dqdot, qdot)
    M = 0.5 * (M + M.T)  # exact symmetry for downstream solves
    # d/dt(dT/dqdot) = M qddot + d(M qdot)/dq qdot ; Lagrange: ... - dT/dq
    Cqdot = ca.jtimes(ca.mtimes(M, qdot), q, qdot) - ca.gradient(T, q)
    G = ca.gradient(V, q)
    return Lagrangian(M=M, Cqdot=Cqdot, G=G, T=T, V=V, com=weighted / mass, mass=mass)


def spd_solve(M: ca.SX, B: ca.SX) -> ca.SX:
    """Solve ``M X = B`` for a symmetric positive definite SX matrix by symbolic LDL^T.

    About 15 % fewer SX instructions than ``casadi.solve`` (symbolic QR) for the 5-link mass
    matrix, and no pivoting is needed because a mass matrix is positive definite.

    Parameters
    ----------
    M : casadi.SX
        Symmetric positive definite (n x n) matrix; only its lower triangle is read.
    B : casadi.SX
        Right-hand side (n x k).

    Returns
    -------
    casadi.SX
        The solution X (n x k).
    """
    n = M.shape[0]
    L = [[ca.SX(0)] * n for _ in range(n)]
    D = [ca.SX(0)] * n
    for j in range(n):
        D[j] = M[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            s = sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
            L[i][j] = (M[i, j] - s) / D[j]
    y: list = [None] * n
    for i in range(n):
        y[i] = B[i, :] - sum((L[i][k] * y[k] for k in range(i)), ca.SX.zeros(1, B.shape[1]))
    x: list = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)),
                                 ca.SX.zeros(1, B.shape[1]))
    return ca.vertcat(*x)
