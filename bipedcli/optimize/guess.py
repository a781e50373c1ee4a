"""Initial guesses: constants, linear interpolation, samples, or a previous result.

A per-phase guess for ``x``, ``u`` or ``z`` is one of

* ``None``: the midpoint of finite bounds (a finite bound if only one, else 0);
* a vector (or scalar) used at every point;
* a callable ``g(s) -> vector`` of the normalised phase time ``s`` in [0, 1];

:func:`linear` and :func:`samples` build such callables. :meth:`Guess.from_result`
re-interpolates a previous solution onto any grid (a different N or degree).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from bipedcli.errors import InputError

if TYPE_CHECKING:
    from bipedcli.optimize.problem import Problem
    from bipedcli.optimize.result import Result
    from bipedcli.optimize.transcribe import NLP

GuessSpec = Any  # None | float | array_like | Callable[[float], array_like]


def linear(start: Sequence[float], end: Sequence[float]) -> Callable[[float], np.ndarray]:
    """Straight line from ``start`` (s = 0) to ``end`` (s = 1).

    Parameters
    ----------
    start, end : array_like
        Values at the phase start and end (caller's units).

    Returns
    -------
    callable
        ``g(s) -> (1 - s) start + s end``.
    """
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    return lambda s: (1.0 - s) * a + s * b


def samples(s: Sequence[float], values: np.ndarray) -> Callable[[float], np.ndarray]:
    """Piecewise-linear interpolation of sampled values.

    Parameters
    ----------
    s : array_like, shape (m,)
        Increasing normalised times in [0, 1].
    values : array_like, shape (m, n)
        Values at those times.

    Returns
    -------
    callable
        ``g(s) -> (n,)`` (held constant outside the samples).
    """
    s_arr = np.asarray(s, dtype=float)
    v = np.asarray(values, dtype=float).reshape(s_arr.size, -1)
    return lambda t: np.array([np.interp(t, s_arr, v[:, i]) for i in range(v.shape[1])])


@dataclass
class PhaseGuess:
    """Guess of one phase (see the module docstring for the accepted forms).

    Attributes
    ----------
    x, u, z : guess spec
        States, inputs and algebraic variables.
    T : float, optional
        Duration, s (default: the phase's :class:`~bipedcli.optimize.problem.Duration` guess).
    """

    x: GuessSpec = None
    u: GuessSpec = None
    z: GuessSpec = None
    T: float | None = None


@dataclass
class Guess:
    """Guess for the whole problem.

    Attributes
    ----------
    phases : sequence of PhaseGuess
        One per phase (missing phases use defaults).
    p : array_like, optional
        Global parameters (default: the problem's ``p_guess``).
    """

    phases: Sequence[PhaseGuess] = field(default_factory=tuple)
    p: Any = None

    @classmethod
    def from_result(cls, result: Result) -> Guess:
        """Guess that re-interpolates a previous result (any grid, same phase structure).

        Parameters
        ----------
        result : Result
            A previous solution.

        Returns
        -------
        Guess
            States from the collocation polynomials, inputs from the element values,
            algebraic variables linearly interpolated, the durations and ``p``.
        """
        phases = []
        for ph in result.phases:
            def xg(s: float, ph=ph) -> np.ndarray:
                return ph.evaluate(ph.t0 + s * ph.T)

            def ug(s: float, ph=ph) -> np.ndarray:
                return ph.input_at(ph.t0 + min(s, 1.0 - 1e-12) * ph.T)

            zg = None
            if ph.z.size:
                zg = samples((ph.t_z - ph.t0) / ph.T, ph.z)
            phases.append(PhaseGuess(x=xg, u=ug, z=zg, T=ph.T))
        return cls(phases=tuple(phases), p=np.array(result.p))


def _default(lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    lo_f, hi_f = np.isfinite(lb), np.isfinite(ub)
    out = np.zeros(lb.size)
    both = lo_f & hi_f
    out[both] = 0.5 * (lb[both] + ub[both])
    out[lo_f & ~hi_f] = np.maximum(lb[lo_f & ~hi_f], 0.0)
    out[hi_f & ~lo_f] = np.minimum(ub[hi_f & ~lo_f], 0.0)
    return out


def _eval(spec: GuessSpec, s: float, n: int, lb: np.ndarray, ub: np.ndarray,
          what: str) -> np.ndarray:
    if n == 0:
        return np.zeros(0)
    if spec is None:
        val = _default(lb, ub)
    elif callable(spec):
        val = np.asarray(spec(float(s)), dtype=float).reshape(-1)
    else:
        val = np.asarray(spec, dtype=float).reshape(-1)
    if val.size == 1 and n != 1:
        val = np.full(n, float(val[0]))
    if val.size != n:
        raise InputError(f"guess for {what} has {val.size} entries, expected {n}")
    return val


def build_initial(problem: Problem, nlp: NLP, guess: Guess | None,
                  constants: np.ndarray | None = None) -> np.ndarray:
    """Assemble the initial decision vector from a guess (clipped into the bounds).

    Parameters
    ----------
    problem : Problem
        The problem description.
    nlp : NLP
        Its transcription (index maps, bounds).
    guess : Guess, optional
        The guess; defaults everywhere when None.
    constants : numpy.ndarray, optional
        NLP parameter values (for the integral variables' start values); defaults if None.

    Returns
    -------
    numpy.ndarray
        Initial decision vector of length ``nlp.n_w``.
    """
    guess = guess or Guess()
    w0 = np.zeros(nlp.n_w)
    p = problem.p_guess if guess.p is None else np.asarray(guess.p, dtype=float).reshape(-1)
    if p.size != problem.n_params:
        raise InputError(f"guess for p has {p.size} entries, expected {problem.n_params}")
    w0[nlp.ip] = p
    tau = nlp.scheme.tau
    for k, (ph, idx) in enumerate(zip(problem.phases, nlp.phases, strict=True)):
        pg = guess.phases[k] if k < len(guess.phases) else PhaseGuess()
        N = ph.n_intervals
        if idx.T is not None:
            w0[idx.T] = ph.duration.initial() if pg.T is None else float(pg.T)
        for e in range(N + 1):
            w0[idx.x_start[e]] = _eval(pg.x, e / N, ph.nx, ph.x_lb, ph.x_ub, f"phase {k} x")
        for e in range(N):
            w0[idx.u[e]] = _eval(pg.u, (e + 0.5) / N, ph.nu, ph.u_lb, ph.u_ub, f"phase {k} u")
            for j in range(nlp.scheme.degree):
                s = (e + tau[j + 1]) / N
                w0[idx.x_col[e, j]] = _eval(pg.x, s, ph.nx, ph.x_lb, ph.x_ub, f"phase {k} x")
                w0[idx.z[e, j]] = _eval(pg.z, s, ph.nz, ph.z_lb, ph.z_ub, f"phase {k} z")
    cvec = problem.constant_vector() if constants is None else constants
    w0 = np.clip(w0, *nlp.bounds(cvec))
    # integral variables: their quadrature sums at the guess
    sums = np.asarray(nlp.integrals(w0, cvec)).reshape(-1)
    names = iter(sums.tolist())
    for idx in nlp.phases:
        for i in idx.integrals.values():
            w0[i] = next(names)
    return w0
