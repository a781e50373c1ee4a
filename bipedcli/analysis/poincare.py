"""Step-to-step (Poincaré) return maps: fixed points, Floquet multipliers, basin probes.

The thesis judges stability by eye from section points converging over a few steps (Figs.
2.12, 4.9). Here a closed-loop gait is a map ``P: z_k -> z_{k+1}`` between consecutive
crossings of a section (e.g. vertical leg orientation, x_CoM = x_stance_foot), ``z`` the
reduced state on the section. Stability becomes a number:

* the fixed point z* = P(z*) by Newton's method on ``G(z) = P(z) - z`` with a finite-
  difference Jacobian, falling back to least squares (``scipy.optimize.least_squares``);
* the Jacobian ``DP(z*)`` by central differences with per-coordinate steps
  ``h_i = h * max(|z*_i|, scale_i)`` (default ``h = 1e-4``), recomputed with ``h / 2``: the
  multipliers of both must agree within ``refine_tol`` (reported either way);
* the Floquet multipliers (eigenvalues of ``DP``), their moduli and a verdict: ``stable`` if
  every modulus is below ``1 - marginal_tol``, ``unstable`` if any exceeds ``1 + marginal_tol``,
  else ``marginal``; the margin is ``1 - max |lambda|``.

The map may fail (the walker falls before the next crossing): it then returns ``None``.

Nothing here knows about bipeds; :mod:`bipedcli.analysis` wires walkers to it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from bipedcli.errors import InputError, JobFailedError

#: A return map: z -> P(z), or None when the trajectory does not reach the section again.
ReturnMap = Callable[[NDArray[np.float64]], "NDArray[np.float64] | None"]

Verdict = str  # "stable" | "unstable" | "marginal"


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point of a return map.

    Attributes
    ----------
    z : ndarray
        The fixed point (section coordinates, their units).
    residual : float
        ``max |P(z) - z|`` at it.
    iterations : int
        Newton (or least-squares) iterations used.
    method : str
        ``"newton"`` or ``"least_squares"``.
    """

    z: NDArray[np.float64]
    residual: float
    iterations: int
    method: str


@dataclass(frozen=True)
class Stability:
    """Floquet analysis at a fixed point.

    Attributes
    ----------
    jacobian : ndarray, shape (n, n)
        ``DP(z*)`` by central differences with step ``h``.
    multipliers : ndarray of complex
        Eigenvalues of the Jacobian, sorted by decreasing modulus.
    moduli : ndarray
        Their moduli.
    verdict : str
        ``stable``, ``unstable`` or ``marginal``.
    margin : float
        ``1 - max |lambda|`` (positive: stable).
    h : float
        Relative finite-difference step used.
    refinement : float
        Largest change of a multiplier when the step is halved.
    refined : bool
        Whether ``refinement <= refine_tol``.
    """

    jacobian: NDArray[np.float64]
    multipliers: NDArray[np.complex128]
    moduli: NDArray[np.float64]
    verdict: Verdict
    margin: float
    h: float
    refinement: float
    refined: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (complex multipliers as [re, im] pairs)."""
        d = asdict(self)
        d["jacobian"] = self.jacobian.tolist()
        d["multipliers"] = [[float(m.real), float(m.imag)] for m in self.multipliers]
        d["moduli"] = self.moduli.tolist()
        return d


def _call(P: ReturnMap, z: NDArray[np.float64]) -> NDArray[np.float64]:
    out = P(np.array(z, dtype=float))
    if out is None:
        raise JobFailedError(f"the return map failed at z = {np.array2string(z, precision=6)} "
                             "(no next section crossing: the walker fell)")
    out = np.asarray(out, dtype=float)
    if out.shape != np.shape(z) or not np.all(np.isfinite(out)):
        raise JobFailedError(f"the return map gave {out!r} for a state of shape {np.shape(z)}")
    return out


def _steps(z: NDArray[np.float64], h: float, scale: NDArray[np.float64]) -> NDArray[np.float64]:
    return h * np.maximum(np.abs(z), scale)


def jacobian(P: ReturnMap, z: ArrayLike, h: float = 1e-4,
             scale: ArrayLike | None = None) -> NDArray[np.float64]:
    """Central-difference Jacobian of ``P`` at ``z``.

    Parameters
    ----------
    P : callable
        The return map.
    z : array_like
        Where to differentiate.
    h : float
        Relative step: coordinate i moves by ``h * max(|z_i|, scale_i)``.
    scale : array_like, optional
        Floor of the step scale per coordinate (default 1).

    Returns
    -------
    ndarray, shape (n, n)
        ``J[i, j] = dP_i / dz_j``.
    """
    z = np.asarray(z, dtype=float)
    sc = np.ones_like(z) if scale is None else np.broadcast_to(np.asarray(scale, float), z.shape)
    dz = _steps(z, h, sc)
    cols = []
    for j in range(z.size):
        e = np.zeros_like(z)
        e[j] = dz[j]
        cols.append((_call(P, z + e) - _call(P, z - e)) / (2.0 * dz[j]))
    return np.column_stack(cols)


def find_fixed_point(P: ReturnMap, z0: ArrayLike, tol: float = 1e-10, max_iter: int = 20,
                     h: float = 1e-5, scale: ArrayLike | None = None) -> FixedPoint:
    """Fixed point of ``P`` near ``z0``: Newton on ``P(z) - z``, least squares as fallback.

    Parameters
    ----------
    P : callable
        The return map.
    z0 : array_like
        Start (e.g. the section point after the transient of a run).
    tol : float
        Stop when ``max |P(z) - z| <= tol`` (section coordinates' units).
    max_iter : int
        Newton iterations before the fallback.
    h : float
        Relative finite-difference step for the Newton Jacobian.
    scale : array_like, optional
        Step floor per coordinate (see :func:`jacobian`).

    Returns
    -------
    FixedPoint

    Raises
    ------
    JobFailedError
        Neither method reached ``tol`` within 100 x ``tol`` (the map may have no fixed point
        nearby), or the map failed.
    """
    z = np.asarray(z0, dtype=float).copy()
    n = z.size
    r = _call(P, z) - z
    for it in range(1, max_iter + 1):
        if np.max(np.abs(r)) <= tol:
            return FixedPoint(z, float(np.max(np.abs(r))), it - 1, "newton")
        J = jacobian(P, z, h, scale) - np.eye(n)
        try:
            step = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            break
        # backtrack so that a wild step (or a fall) does not end the search
        for alpha in (1.0, 0.5, 0.25, 0.125):
            try:
                trial = z + alpha * step
                r_trial = _call(P, trial) - trial
            except JobFailedError:
                continue
            if np.max(np.abs(r_trial)) < np.max(np.abs(r)):
                z, r = trial, r_trial
                break
        else:
            break
    if np.max(np.abs(r)) <= tol:
        return FixedPoint(z, float(np.max(np.abs(r))), max_iter, "newton")
    sol = least_squares(lambda v: _call(P, v) - v, z, xtol=1e-14, ftol=1e-14, gtol=1e-14,
                        max_nfev=200 * n)
    res = float(np.max(np.abs(sol.fun)))
    if res > 100.0 * tol:
        raise JobFailedError(f"no fixed point found near the start: best residual {res:.3g} "
                             f"(tolerance {tol:g})")
    return FixedPoint(np.asarray(sol.x), res, int(sol.nfev), "least_squares")


def _sorted_eig(J: NDArray[np.float64]) -> NDArray[np.complex128]:
    lam = np.linalg.eigvals(J).astype(complex)
    return lam[np.lexsort((lam.imag, lam.real, -np.abs(lam)))]


def _match_distance(a: NDArray[np.complex128], b: NDArray[np.complex128]) -> float:
    """Largest distance between two multiplier sets, matched greedily by nearest neighbour."""
    left = list(b)
    worst = 0.0
    for lam in a:
        k = int(np.argmin([abs(lam - m) for m in left]))
        worst = max(worst, abs(lam - left.pop(k)))
    return float(worst)


def stability(P: ReturnMap, z_star: ArrayLike, h: float = 1e-4,
              scale: ArrayLike | None = None, marginal_tol: float = 1e-3,
              refine_tol: float = 1e-3) -> Stability:
    """Floquet multipliers of ``P`` at a fixed point, with a step-refinement check.

    Parameters
    ----------
    P : callable
        The return map.
    z_star : array_like
        The fixed point.
    h : float
        Relative finite-difference step (see :func:`jacobian`).
    scale : array_like, optional
        Step floor per coordinate.
    marginal_tol : float
        Moduli within this of 1 give the verdict ``marginal``.
    refine_tol : float
        Allowed change of the multipliers when ``h`` is halved.

    Returns
    -------
    Stability
    """
    if not (0.0 < h < 1.0):
        raise InputError(f"finite-difference step h = {h!r} out of range; allowed 0 < h < 1")
    J = jacobian(P, z_star, h, scale)
    lam = _sorted_eig(J)
    lam_half = _sorted_eig(jacobian(P, z_star, h / 2.0, scale))
    refinement = _match_distance(lam, lam_half)
    moduli = np.abs(lam)
    top = float(moduli.max()) if moduli.size else 0.0
    if top < 1.0 - marginal_tol:
        verdict = "stable"
    elif top > 1.0 + marginal_tol:
        verdict = "unstable"
    else:
        verdict = "marginal"
    return Stability(J, lam, moduli, verdict, 1.0 - top, h, refinement,
                     refinement <= refine_tol)


def iterate(P: ReturnMap, z0: ArrayLike, steps: int) -> list[NDArray[np.float64]]:
    """``[z0, P(z0), P(P(z0)), ...]`` up to ``steps`` applications, shorter if the map fails."""
    out = [np.asarray(z0, dtype=float)]
    for _ in range(steps):
        nxt = P(out[-1])
        if nxt is None:
            break
        out.append(np.asarray(nxt, dtype=float))
    return out


@dataclass(frozen=True)
class BasinProbe:
    """Fraction of random perturbations of a fixed point that converge back to it.

    Attributes
    ----------
    n : int
        Samples.
    scale : float
        Relative perturbation size: coordinate i is perturbed uniformly in
        ``±scale * max(|z*_i|, floor_i)``.
    converged : int
        Samples within ``tol`` of z* after ``steps`` map applications.
    fraction : float
        ``converged / n``.
    final_distance : list of float
        ``max |z_k - z*|`` per sample (inf when the map failed: a fall).
    """

    n: int
    scale: float
    steps: int
    tol: float
    converged: int
    fraction: float
    final_distance: list[float]


def _probe_one(args: tuple[Callable[[], ReturnMap], NDArray[np.float64],
                           NDArray[np.float64], int]) -> float:
    factory, z_star, z0, steps = args
    path = iterate(factory(), z0, steps)
    if len(path) < steps + 1:
        return float("inf")
    d = float(np.max(np.abs(path[-1] - z_star)))
    return d if np.isfinite(d) else float("inf")


def basin_probe(map_factory: Callable[[], ReturnMap], z_star: ArrayLike, n: int, scale: float,
                steps: int = 10, tol: float = 1e-3, floor: ArrayLike | None = None,
                seed: int = 0, workers: int = 1) -> BasinProbe:
    """Sample ``n`` perturbations of ``z_star`` and count those that return to it.

    Parameters
    ----------
    map_factory : callable
        Picklable, argument-free callable returning the return map (each worker process
        builds its own map, e.g. its compiled functions).
    z_star : array_like
        The fixed point.
    n : int
        Number of samples (>= 1).
    scale : float
        Relative perturbation size (> 0).
    steps : int
        Map applications per sample.
    tol : float
        Convergence threshold on ``max |z_steps - z*|``.
    floor : array_like, optional
        Scale floor per coordinate (default 1).
    seed : int
        Random seed: the samples are reproducible.
    workers : int
        Local processes (1: in this process; :mod:`bipedcli.analysis.executors`, spawn start
        method, results in sample order).

    Returns
    -------
    BasinProbe
    """
    if n < 1:
        raise InputError(f"--perturb {n!r}: need at least 1 sample")
    if not scale > 0:
        raise InputError(f"--scale {scale!r}: need a positive perturbation size")
    z_star = np.asarray(z_star, dtype=float)
    fl = np.ones_like(z_star) if floor is None else np.broadcast_to(np.asarray(floor, float),
                                                                     z_star.shape)
    rng = np.random.default_rng(seed)
    width = scale * np.maximum(np.abs(z_star), fl)
    starts = [z_star + rng.uniform(-1.0, 1.0, z_star.size) * width for _ in range(n)]
    jobs = [(map_factory, z_star, z0, steps) for z0 in starts]
    from bipedcli.analysis.executors import executor_spec, open_executor

    with open_executor(executor_spec("processes", workers)) as ex:  # spawned processes
        dist = ex.map(_probe_one, jobs)
    ok = sum(d <= tol for d in dist)
    return BasinProbe(n, float(scale), int(steps), float(tol), int(ok), ok / n, dist)


def convergence(points: Sequence[ArrayLike]) -> list[float]:
    """Distance of each section point to the last one (``max`` norm), as the thesis plots."""
    pts = [np.asarray(p, dtype=float) for p in points]
    if not pts:
        return []
    return [float(np.max(np.abs(p - pts[-1]))) for p in pts]


def restricted_multiplier(P: ReturnMap, z_star: ArrayLike, n_q: int, h: float = 1e-4
                          ) -> tuple[float, float]:
    """Multiplier of the step map restricted to the hybrid zero dynamics (1-DOF underactuation).

    On the zero-dynamics manifold of an underactuated gait under virtual constraints, the
    post-impact configuration is fixed and the post-impact velocity is a multiple of one
    direction, so the restricted map is scalar: with ``z(s) = [q*, s qdot*]``,
    ``rho(s) = <qdot(P(z(s))), qdot*> / |qdot*|^2`` (rho(1) = 1 at the fixed point) and the
    multiplier is ``rho'(1)``, by central differences (step ``h``, checked against ``h/2``).

    Parameters
    ----------
    P : callable
        The full step map on ``[q; qdot]``.
    z_star : array_like
        Its fixed point.
    n_q : int
        Number of configuration coordinates.
    h : float
        Finite-difference step in ``s``.

    Returns
    -------
    tuple of float
        ``(rho'(1), |rho'(1) at h - rho'(1) at h/2|)``.
    """
    z_star = np.asarray(z_star, dtype=float)
    q, qd = z_star[:n_q], z_star[n_q:]
    norm2 = float(qd @ qd)
    if norm2 == 0.0:
        raise InputError("the fixed point has zero velocity: no zero dynamics to restrict to")

    def rho(s: float) -> float:
        out = _call(P, np.concatenate([q, s * qd]))
        return float(out[n_q:] @ qd) / norm2

    def slope(step: float) -> float:
        return (rho(1.0 + step) - rho(1.0 - step)) / (2.0 * step)

    full, half = slope(h), slope(h / 2.0)
    return full, abs(full - half)
