"""Direct-collocation trajectory optimization (multi-phase, free times, parameters, resets).

The engine is problem-agnostic: describe a :class:`Problem` (phases with explicit or implicit
dynamics, bounds, path constraints, integrals, algebraic variables; global parameters;
constants that change between solves; links/periodicity; boundary constraints; objective),
build a :class:`Solver` once and call :meth:`Solver.solve` / :meth:`Solver.continuation`.

Modules: :mod:`~bipedcli.optimize.collocation` (points and matrices),
:mod:`~bipedcli.optimize.problem` (the description), :mod:`~bipedcli.optimize.transcribe`
(the NLP), :mod:`~bipedcli.optimize.guess` (initial guesses), :mod:`~bipedcli.optimize.solve`
(IPOPT), :mod:`~bipedcli.optimize.result` (results).
"""

from bipedcli.optimize.collocation import CollocationScheme, make_scheme
from bipedcli.optimize.guess import Guess, PhaseGuess, linear, samples
from bipedcli.optimize.problem import (
    BoundaryConstraint,
    Duration,
    Dynamics,
    Endpoints,
    Integrand,
    Link,
    PathConstraint,
    Phase,
    Problem,
)
from bipedcli.optimize.result import PhaseResult, Result
from bipedcli.optimize.solve import (
    HSL_SOLVERS,
    LINEAR_SOLVERS,
    Solver,
    SolverOptions,
    cached_solver,
    solve,
    validate_linear_solver,
)
from bipedcli.optimize.transcribe import NLP, transcribe

__all__ = [
    "HSL_SOLVERS",
    "LINEAR_SOLVERS",
    "NLP",
    "BoundaryConstraint",
    "CollocationScheme",
    "Duration",
    "Dynamics",
    "Endpoints",
    "Guess",
    "Integrand",
    "Link",
    "PathConstraint",
    "Phase",
    "PhaseGuess",
    "PhaseResult",
    "Problem",
    "Result",
    "Solver",
    "SolverOptions",
    "cached_solver",
    "linear",
    "make_scheme",
    "samples",
    "solve",
    "transcribe",
    "validate_linear_solver",
]
