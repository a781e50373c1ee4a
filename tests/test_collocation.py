"""Collocation points and matrices, option validation (no IPOPT solves)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from bipedcli.errors import InputError
from bipedcli.optimize import (
    Duration,
    Dynamics,
    Phase,
    Problem,
    Solver,
    SolverOptions,
    make_scheme,
    validate_linear_solver,
)
from bipedcli.optimize.collocation import lagrange_basis

CASES = [(s, d) for s in ("legendre", "radau") for d in range(1, 7)]


def _exact_degree(scheme: str, d: int) -> int:
    return 2 * d - 1 if scheme == "legendre" else 2 * d - 2


@pytest.mark.parametrize(("scheme", "d"), CASES)
def test_quadrature_exact_up_to_its_degree(scheme: str, d: int) -> None:
    col = make_scheme(scheme, d)
    assert col.B[0] == 0.0
    assert col.B.sum() == pytest.approx(1.0, abs=1e-13)
    for m in range(_exact_degree(scheme, d) + 1):
        approx = float(col.B @ col.tau**m)
        assert approx == pytest.approx(1.0 / (m + 1), abs=1e-12), f"monomial s^{m}"
    # one degree higher is NOT integrated exactly (the rule is sharp)
    m = _exact_degree(scheme, d) + 1
    assert abs(float(col.B @ col.tau**m) - 1.0 / (m + 1)) > 1e-8


@pytest.mark.parametrize(("scheme", "d"), CASES)
def test_differentiation_and_continuity_exact_on_polynomials(scheme: str, d: int) -> None:
    col = make_scheme(scheme, d)
    rng = np.random.default_rng(d)
    for m in range(d + 1):  # the interpolant reproduces every polynomial of degree <= d
        coeff = rng.normal(size=m + 1)
        p = np.poly1d(coeff)
        vals = p(col.tau)
        deriv = vals @ col.C  # C[r, j] = L_r'(tau_j)
        np.testing.assert_allclose(deriv, np.polyder(p)(col.tau), atol=1e-10)
        assert float(col.D @ vals) == pytest.approx(float(p(1.0)), abs=1e-11)
        s = np.linspace(-0.2, 1.3, 9)
        np.testing.assert_allclose(lagrange_basis(col.tau, s) @ vals, p(s), atol=1e-10)


def test_points_match_the_scheme_definitions() -> None:
    leg = make_scheme("legendre", 3)
    np.testing.assert_allclose(leg.tau[1:], 0.5 + 0.5 * np.polynomial.legendre.leggauss(3)[0],
                               atol=1e-12)
    rad = make_scheme("radau", 3)
    assert rad.tau[-1] == pytest.approx(1.0)
    assert rad.D[-1] == pytest.approx(1.0) and np.allclose(rad.D[:-1], 0.0, atol=1e-12)
    # collocation matrices are cached and read-only
    assert make_scheme("legendre", 3) is leg
    with pytest.raises(ValueError):
        leg.C[0, 0] = 1.0


@pytest.mark.parametrize(("scheme", "degree", "needle"), [
    ("chebyshev", 3, "chebyshev"),
    ("legendre", 0, "0"),
    ("radau", -2, "-2"),
    ("legendre", 2.5, "2.5"),
    ("legendre", 12, "12"),
])
def test_bad_scheme_or_degree_is_an_input_error(scheme: str, degree, needle: str) -> None:
    with pytest.raises(InputError, match="allowed") as exc:
        make_scheme(scheme, degree)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def _tiny_phase(**kw) -> Phase:
    x = ca.SX.sym("x")
    f = ca.Function("f", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [-x])
    return Phase(nx=1, nu=0, n_intervals=kw.pop("N", 2), dynamics=Dynamics.explicit(f), **kw)


@pytest.mark.parametrize("N", [0, -3, 1.5])
def test_bad_interval_count_is_an_input_error(N) -> None:
    with pytest.raises(InputError, match=f"N = {N}"):
        _tiny_phase(N=N)


@pytest.mark.parametrize("name", ["ma27", "ma57", "ma77", "ma86", "MA97"])
def test_hsl_solvers_are_refused_with_a_reason(name: str) -> None:
    with pytest.raises(InputError, match="libhsl") as exc:
        SolverOptions(linear_solver=name)
    assert name in str(exc.value)
    with pytest.raises(InputError, match="libhsl"):
        SolverOptions(ipopt={"linear_solver": name})


def test_unknown_linear_solver_and_mode() -> None:
    with pytest.raises(InputError, match="pardiso"):
        validate_linear_solver("pardiso")
    assert validate_linear_solver("SPRAL") == "spral"
    with pytest.raises(InputError, match="'tx'"):
        Solver(Problem([_tiny_phase()]), mode="tx")
    with pytest.raises(InputError, match="unknown solver option"):
        Solver(Problem([_tiny_phase()]), degre=3)


def test_bad_durations_and_sizes() -> None:
    with pytest.raises(InputError, match="-1"):
        Duration(fixed=-1.0)
    with pytest.raises(InputError, match="lower bound 0"):
        Duration(lb=0.0, ub=1.0)
    with pytest.raises(InputError, match="x_lb has 3 entries, expected 1"):
        _tiny_phase(x_lb=[0, 0, 0])
    x = ca.SX.sym("x", 2)
    wrong = ca.Function("f", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [x])
    ph = Phase(nx=1, nu=0, n_intervals=2, dynamics=Dynamics.explicit(wrong))
    with pytest.raises(InputError, match="size 2"):
        Solver(Problem([ph]))
    with pytest.raises(InputError, match="'q'"):
        Dynamics.explicit(wrong, args=("q", "u", "p"))
