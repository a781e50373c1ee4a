"""Orthogonal collocation: Legendre/Radau points, the C/D/B matrices and Lagrange evaluation.

On one finite element of length ``h`` the state is the interpolating polynomial

    x(t_k + s h) = sum_{r=0}^{d} L_r(s) X_{k,r},   s in [0, 1],

through the element start ``tau_0 = 0`` and the ``d`` collocation points ``tau_1..tau_d``
(roots of the shifted Legendre polynomial, or the Radau IIA points with ``tau_d = 1``).
With that polynomial

* ``C[r, j] = dL_r/ds (tau_j)``, so ``h xdot(tau_j) = sum_r C[r, j] X_{k,r}``;
* ``D[r] = L_r(1)``, so the element end state is ``sum_r D[r] X_{k,r}``;
* ``B[j] = int_0^1 L_j(s) ds``, so ``int_elem f dt ~= h sum_j B[j] f(tau_j)``.

Quadrature with the ``d`` collocation points is exact for polynomials of degree ``2d - 1``
(Legendre, Gauss points) and ``2d - 2`` (Radau).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from bipedcli.errors import InputError

#: Collocation schemes the engine accepts.
SCHEMES = ("legendre", "radau")
#: Largest degree offered (the point formulas lose accuracy beyond this).
MAX_DEGREE = 9


def validate_scheme(scheme: str, degree: int) -> tuple[str, int]:
    """Check a scheme name and degree; return them normalised.

    Parameters
    ----------
    scheme : str
        ``"legendre"`` or ``"radau"`` (case-insensitive).
    degree : int
        Number of collocation points per element, ``1 <= degree <= 9``.

    Returns
    -------
    tuple of (str, int)
        Lower-case scheme name and the degree as int.

    Raises
    ------
    InputError
        If the scheme is unknown or the degree is out of range.
    """
    name = str(scheme).strip().lower()
    if name not in SCHEMES:
        raise InputError(
            f"unknown collocation scheme {scheme!r}: allowed are {', '.join(SCHEMES)}"
        )
    if isinstance(degree, bool) or int(degree) != degree:
        raise InputError(f"collocation degree {degree!r} is not an integer (allowed 1..9)")
    degree = int(degree)
    if not 1 <= degree <= MAX_DEGREE:
        raise InputError(f"collocation degree {degree} out of range: allowed 1..{MAX_DEGREE}")
    return name, degree


@dataclass(frozen=True)
class CollocationScheme:
    """Collocation points and matrices of one scheme and degree.

    Attributes
    ----------
    scheme : str
        ``"legendre"`` or ``"radau"``.
    degree : int
        Number of collocation points ``d`` per element.
    tau : numpy.ndarray, shape (d + 1,)
        Normalised times ``[0, tau_1, ..., tau_d]`` in [0, 1] (dimensionless).
    C : numpy.ndarray, shape (d + 1, d + 1)
        ``C[r, j] = L_r'(tau_j)``; only columns ``j >= 1`` are used as collocation equations.
    D : numpy.ndarray, shape (d + 1,)
        ``D[r] = L_r(1)``, continuity coefficients.
    B : numpy.ndarray, shape (d + 1,)
        Quadrature weights; ``B[0] = 0`` (the element start carries no weight).
    """

    scheme: str
    degree: int
    tau: np.ndarray
    C: np.ndarray
    D: np.ndarray
    B: np.ndarray

    def basis(self, s: np.ndarray | float) -> np.ndarray:
        """Lagrange basis values ``L_r(s)`` at normalised times ``s``.

        Parameters
        ----------
        s : float or array_like
            Normalised times inside an element (dimensionless, usually in [0, 1]).

        Returns
        -------
        numpy.ndarray, shape (len(s), d + 1)
            Row ``i`` holds ``L_0(s_i) .. L_d(s_i)``.
        """
        return lagrange_basis(self.tau, np.atleast_1d(np.asarray(s, dtype=float)))


def lagrange_basis(tau: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Evaluate the Lagrange basis through nodes ``tau`` at points ``s``.

    Parameters
    ----------
    tau : numpy.ndarray, shape (m,)
        Distinct interpolation nodes.
    s : numpy.ndarray, shape (n,)
        Evaluation points.

    Returns
    -------
    numpy.ndarray, shape (n, m)
        ``out[i, r] = prod_{q != r} (s_i - tau_q) / (tau_r - tau_q)``.
    """
    tau = np.asarray(tau, dtype=float)
    s = np.asarray(s, dtype=float).reshape(-1)
    out = np.ones((s.size, tau.size))
    for r in range(tau.size):
        for q in range(tau.size):
            if q != r:
                out[:, r] *= (s - tau[q]) / (tau[r] - tau[q])
    return out


@lru_cache(maxsize=32)
def make_scheme(scheme: str = "legendre", degree: int = 3) -> CollocationScheme:
    """Build (and cache) the collocation data of a scheme.

    Parameters
    ----------
    scheme : str
        ``"legendre"`` or ``"radau"``.
    degree : int
        Number of collocation points per element (1..9).

    Returns
    -------
    CollocationScheme
        Points and the C, D, B matrices (see the module docstring).

    Raises
    ------
    InputError
        For an unknown scheme or a degree out of range.
    """
    scheme, degree = validate_scheme(scheme, degree)
    tau = np.array([0.0, *ca.collocation_points(degree, scheme)])
    d = degree
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for r in range(d + 1):
        # coefficients of L_r as a numpy polynomial
        coeff = np.poly1d([1.0])
        for q in range(d + 1):
            if q != r:
                coeff *= np.poly1d([1.0, -tau[q]]) / (tau[r] - tau[q])
        D[r] = coeff(1.0)
        dcoeff = np.polyder(coeff)
        for j in range(d + 1):
            C[r, j] = dcoeff(tau[j])
    # The quadrature uses the d collocation points only (Gauss or Radau rule on tau_1..tau_d);
    # the element start carries no weight (B[0] = 0), which keeps integrands off tau_0 where
    # inputs/algebraic variables are not defined.
    B[1:] = quadrature_weights(tau[1:])
    for arr in (tau, C, D, B):
        arr.setflags(write=False)
    return CollocationScheme(scheme=scheme, degree=d, tau=tau, C=C, D=D, B=B)


def quadrature_weights(nodes: np.ndarray) -> np.ndarray:
    """Interpolatory quadrature weights on [0, 1] for the given nodes.

    Parameters
    ----------
    nodes : numpy.ndarray, shape (m,)
        Distinct nodes in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (m,)
        Weights ``w`` with ``int_0^1 p(s) ds = sum w_i p(nodes_i)`` for every polynomial of
        degree < m (and up to 2m - 1 for Gauss nodes).
    """
    nodes = np.asarray(nodes, dtype=float)
    m = nodes.size
    w = np.zeros(m)
    for i in range(m):
        poly = np.poly1d([1.0])
        for q in range(m):
            if q != i:
                poly *= np.poly1d([1.0, -nodes[q]]) / (nodes[i] - nodes[q])
        w[i] = np.polyint(poly)(1.0)
    return w
