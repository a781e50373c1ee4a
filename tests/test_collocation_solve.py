"""Real IPOPT solves of small problems with known answers (the engine, not the robot)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bipedcli.errors import InputError
from bipedcli.optimize import (
    BoundaryConstraint,
    Duration,
    Dynamics,
    Guess,
    Integrand,
    Link,
    PathConstraint,
    Phase,
    PhaseGuess,
    Problem,
    Solver,
    linear,
)

G = 9.81  # m/s^2
SCHEMES = ["legendre", "radau"]


def _double_integrator(N: int = 20, T: Duration | None = None, u_max: float = np.inf,
                       objective=None, target: float = 1.0) -> Problem:
    """x = [position m, velocity m/s], u = force per mass m/s^2, from rest at 0 to rest at 1."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], u)])
    effort = ca.Function("effort", [x, u, p], [u**2])
    ph = Phase(nx=2, nu=1, n_intervals=N, dynamics=Dynamics.explicit(f),
               duration=T or Duration(fixed=1.0), x0_lb=[0, 0], x0_ub=[0, 0],
               xT_lb=[target, 0], xT_ub=[target, 0], u_lb=-u_max, u_ub=u_max,
               integrals={"effort": Integrand(effort)})
    return Problem([ph], objective=objective, name="double_integrator")


@pytest.mark.parametrize("scheme", SCHEMES)
def test_min_effort_double_integrator_matches_analytic(scheme: str) -> None:
    res = Solver(_double_integrator(N=20), scheme=scheme, degree=3).solve()
    assert res.success, res.status
    assert res.violations["phase0/dynamics"] < 1e-9
    assert res.max_violation < 1e-8
    ph = res.phases[0]
    t_mid = 0.5 * (ph.t_grid[:-1] + ph.t_grid[1:])
    # u = 6 - 12 t; with element-wise constant inputs the error is O(h)
    np.testing.assert_allclose(ph.u[:, 0], 6 - 12 * t_mid, atol=0.03)
    assert res.objective == pytest.approx(12.0, rel=5e-3)  # int_0^1 (6 - 12 t)^2 dt = 12
    assert ph.integrals["effort"] == pytest.approx(res.objective)
    tt = np.linspace(0.0, 1.0, 31)
    np.testing.assert_allclose(res.evaluate(0, tt)[:, 0], 3 * tt**2 - 2 * tt**3, atol=2e-3)
    # independent check: SciPy re-integration with the stored inputs ends where collocation does
    sol = solve_ivp(lambda t, y: [y[1], float(ph.input_at(t)[0])], (0, 1), ph.x0,
                    max_step=0.01, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.y[:, -1], ph.xT, atol=1e-6)


def test_minimum_time_with_bounded_input() -> None:
    prob = _double_integrator(N=20, T=Duration(lb=0.1, ub=10.0, guess=1.0), u_max=1.0,
                              objective=lambda ep: ep.T[0])
    res = Solver(prob).solve()
    assert res.success, res.status
    assert res.durations[0] == pytest.approx(2.0, abs=1e-6)  # T = 2 sqrt(d / u_max)
    assert np.abs(res.phases[0].u).max() <= 1.0 + 1e-8


def _min_time_limited(limit: str) -> Problem:
    """Minimum-time double integrator, ``|u| <= c["u_max"]`` as a path row or a bound."""
    x, u, p, c = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0), ca.SX.sym("c")
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], u)])
    path = []
    if limit == "path":
        path = [PathConstraint(ca.Function("lim", [u, c], [ca.vertcat(c - u, c + u)]),
                               lb=0.0, ub=np.inf, args=("u", "c"), name="limit")]
    ph = Phase(nx=2, nu=1, n_intervals=20, dynamics=Dynamics.explicit(f),
               duration=Duration(lb=0.1, ub=10.0, guess=1.0), x0_lb=[0, 0], x0_ub=[0, 0],
               xT_lb=[1, 0], xT_ub=[1, 0], path=path,
               u_limits={0: "u_max"} if limit == "bound" else {})
    return Problem([ph], constants={"u_max": 1.0}, objective=lambda ep: ep.T[0])


def test_input_limits_from_constants_are_bounds_and_change_without_rebuild() -> None:
    bound, path = Solver(_min_time_limited("bound")), Solver(_min_time_limited("path"))
    assert bound.nlp.n_g == path.nlp.n_g - 2 * 20 * 3  # no rows: bounds on the 20 inputs
    for u_max in (1.0, 4.0):
        rb = bound.solve(constants={"u_max": u_max})
        rp = path.solve(constants={"u_max": u_max})
        assert rb.success and rp.success, (rb.status, rp.status)
        assert rb.durations[0] == pytest.approx(2.0 / np.sqrt(u_max), abs=1e-6)
        assert rb.durations[0] == pytest.approx(rp.durations[0], abs=1e-6)
        assert np.abs(rb.phases[0].u).max() <= u_max + 1e-8
        assert rb.violations["bounds"] < 1e-8
    # a warm start from the looser limit is clipped into the tighter one, and solves
    loose = bound.solve(constants={"u_max": 4.0})
    tight = bound.solve(constants={"u_max": 1.0}, warm_start=loose)
    assert tight.success and tight.durations[0] == pytest.approx(2.0, abs=1e-6)
    lbx, ubx = bound.nlp.bounds(np.array([0.5]))
    iu = bound.nlp.phases[0].u[:, 0]
    assert np.all(lbx[iu] == -0.5) and np.all(ubx[iu] == 0.5)


def test_input_limits_name_known_constants_and_inputs() -> None:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], u)])
    with pytest.raises(InputError, match=r"u_limits index 1 outside 0\.\.0"):
        Phase(nx=2, nu=1, n_intervals=4, dynamics=Dynamics.explicit(f), u_limits={1: "a"})
    ph = Phase(nx=2, nu=1, n_intervals=4, dynamics=Dynamics.explicit(f), u_limits={0: "a"},
               name="one")
    with pytest.raises(InputError, match="u_limits constant 'a' unknown; allowed: b"):
        Problem([ph], constants={"b": 1.0})


def test_parameter_optimized_with_the_trajectory_spring_stiffness() -> None:
    """x'' = -(k/m) x with x(0) = 1, v(0) = 0 and period T: k = m (2 pi / T)^2."""
    m, T = 2.0, 1.5  # kg, s
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 0), ca.SX.sym("k")
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], -p / m * x[0])])
    ph = Phase(nx=2, nu=0, n_intervals=12, dynamics=Dynamics.explicit(f),
               duration=Duration(fixed=T), x0_lb=[1, 0], x0_ub=[1, 0])
    k_true = m * (2 * np.pi / T) ** 2
    prob = Problem([ph], param_names=["k"], p_lb=[1.0], p_ub=[80.0], p_guess=[25.0],
                   links=[Link(0, 0)], objective=lambda ep: ep.param("k"))
    w = 2 * np.pi / T
    guess = Guess([PhaseGuess(x=lambda s: [np.cos(w * s * T), -w * np.sin(w * s * T)])])
    res = Solver(prob, degree=4).solve(guess=guess)
    assert res.success, res.status
    assert res.params["k"] == pytest.approx(k_true, rel=1e-6)
    assert res.violations["link0"] < 1e-9
    tt = np.linspace(0, T, 17)
    np.testing.assert_allclose(res.evaluate(0, tt)[:, 0], np.cos(w * tt), atol=1e-5)


def _hopping_ball(implicit: bool, e: float = 0.6, N: int = 8, mode: str = "sx") -> Problem:
    """Rise from the ground to apex height H, fall back; at impact v+ = -e v- + dv (kick dv).

    The periodic link constrains the velocity only: the height is already fixed to 0 at both
    ends by bounds (a second equality would be redundant and break LICQ).
    """
    x, xdot, u, p = ca.SX.sym("x", 2), ca.SX.sym("xdot", 2), ca.SX.sym("u", 0), ca.SX.sym("p")
    rhs = ca.vertcat(x[1], -G)
    if implicit:
        dyn = Dynamics.residual(ca.Function("F", [x, xdot, u, p], [xdot - rhs]))
    else:
        dyn = Dynamics.explicit(ca.Function("f", [x, u, p], [rhs]))
    impact = ca.Function("impact", [x, p], [ca.vertcat(x[0], -e * x[1] + p)])
    rise = Phase(nx=2, nu=0, n_intervals=N, dynamics=dyn, name="rise",
                 duration=Duration(lb=0.05, ub=3.0, guess=0.5), x0_lb=[0, 0], x0_ub=[0, np.inf],
                 xT_lb=[-np.inf, 0], xT_ub=[np.inf, 0])
    fall = Phase(nx=2, nu=0, n_intervals=N, dynamics=dyn, name="fall",
                 duration=Duration(lb=0.05, ub=3.0, guess=0.5), xT_lb=[0, -np.inf],
                 xT_ub=[0, 0])
    apex = BoundaryConstraint(lambda ep: ep.xT[0][0] - ep.const("H"), name="apex")
    return Problem(
        [rise, fall], param_names=["dv"], p_lb=[0.0], p_ub=[50.0], p_guess=[5.0],
        constants={"H": 1.0}, links=[Link(0, 1), Link(1, 0, reset=impact, indices=[1])],
        boundary=[apex],
        objective=lambda ep: ep.param("dv") ** 2, name="hopping_ball",
    )


def _ball_guess(H: float = 1.0) -> Guess:
    v0 = np.sqrt(2 * G * H)
    return Guess([PhaseGuess(x=linear([0, v0], [H, 0])), PhaseGuess(x=linear([H, 0], [0, -v0]))])


@pytest.mark.parametrize(("implicit", "mode"),
                         [(False, "sx"), (True, "sx"), (False, "blocks"), (True, "blocks"),
                          (False, "map"), (True, "map"), (True, "mx")])
def test_two_phase_hop_with_reset_and_periodicity(implicit: bool, mode: str) -> None:
    e, H = 0.6, 1.0
    solver = Solver(_hopping_ball(implicit, e), mode=mode)
    res = solver.solve(guess=_ball_guess(H))
    assert res.success, res.status
    assert res.max_violation < 1e-8
    t_half = np.sqrt(2 * H / G)
    assert res.durations == pytest.approx([t_half, t_half], abs=1e-8)
    assert sum(res.durations) == pytest.approx(2 * t_half, abs=1e-8)  # the hopping period
    # v- = -sqrt(2 g H) and v+ = +sqrt(2 g H): dv = (1 - e) sqrt(2 g H)
    assert res.params["dv"] == pytest.approx((1 - e) * np.sqrt(2 * G * H), rel=1e-8)
    # phases chain in absolute time; the apex is continuous; periodicity through the reset
    assert res.phases[1].t0 == pytest.approx(res.phases[0].T)
    np.testing.assert_allclose(res.phases[1].x0, res.phases[0].xT, atol=1e-9)
    v_minus = res.phases[1].xT[1]
    assert res.phases[0].x0[1] == pytest.approx(-e * v_minus + res.params["dv"], abs=1e-8)


def _pendulum(N: int = 30) -> Problem:
    """Damped pendulum swing-up, min int u^2 in 4 s with |u| <= u_max (a constant)."""
    x, u, c = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("c", 2)
    f = ca.Function("f", [x, u, c], [ca.vertcat(x[1], -c[0] * ca.sin(x[0]) - 0.1 * x[1] + u)])
    lim = ca.Function("lim", [u, c], [ca.vertcat(u - c[1], -u - c[1])])
    effort = ca.Function("effort", [x, u], [u**2])
    ph = Phase(nx=2, nu=1, n_intervals=N, dynamics=Dynamics.explicit(f, args=("x", "u", "c")),
               duration=Duration(fixed=4.0), x0_lb=[0, 0], x0_ub=[0, 0],
               xT_lb=[np.pi, 0], xT_ub=[np.pi, 0],
               path=[PathConstraint(lim, ub=0.0, args=("u", "c"), name="torque")],
               integrals={"effort": Integrand(effort, args=("x", "u"))})
    return Problem([ph], constants={"g_over_l": 9.81, "u_max": 6.0}, name="pendulum")


PENDULUM_GUESS = Guess([PhaseGuess(x=linear([0, 0], [np.pi, 0]))])


def test_constants_change_without_rebuild_and_warm_start_pays() -> None:
    solver = Solver(_pendulum())
    nlpsol = solver.nlpsol
    first = solver.solve(guess=PENDULUM_GUESS)
    assert first.success and first.t_build > 0
    cold = solver.solve(guess=PENDULUM_GUESS, constants={"u_max": 5.0})
    warm = solver.solve(constants={"u_max": 5.0}, warm_start=first)
    assert solver.nlpsol is nlpsol  # the same solver object: not rebuilt
    assert cold.t_build == 0.0  # construction was paid for by the first solve
    assert cold.success and warm.success
    assert np.abs(cold.phases[0].u).max() <= 5.0 + 1e-7  # the new bound is in force
    assert warm.objective == pytest.approx(cold.objective, rel=1e-6)
    assert warm.objective > first.objective  # a tighter bound cannot cost less
    assert warm.iterations < cold.iterations
    # the multiplier warm start uses a second solver object, built once (its construction is
    # charged to the first warm solve) and then reused; primal-only uses the cold object
    assert warm.t_build > 0
    warm_obj = solver.warm_nlpsol
    primal = solver.solve(constants={"u_max": 5.0}, warm_start=first, multipliers=False)
    assert primal.success and primal.t_build == 0.0
    assert primal.iterations < cold.iterations
    results = solver.continuation("u_max", [5.0, 4.5], first=first, multipliers=True)
    assert solver.warm_nlpsol is warm_obj and solver.nlpsol is nlpsol
    assert [r.success for r in results] == [True, True]
    assert [r.constants["u_max"] for r in results] == [5.0, 4.5]
    assert results[0].objective == pytest.approx(cold.objective, rel=1e-6)
    assert results[1].objective > results[0].objective


def test_hop_height_is_an_nlp_constant() -> None:
    solver = Solver(_hopping_ball(False))
    results = solver.continuation("H", [1.0, 1.5, 2.0], guess=_ball_guess())
    for H, r in zip([1.0, 1.5, 2.0], results, strict=True):
        assert r.success and r.constants["H"] == H
        assert r.phases[0].xT[0] == pytest.approx(H, abs=1e-9)
        assert r.durations[0] == pytest.approx(np.sqrt(2 * H / G), abs=1e-8)


def test_warm_start_from_a_different_grid_reinterpolates() -> None:
    coarse = Solver(_hopping_ball(False, N=4)).solve(guess=_ball_guess())
    fine = Solver(_hopping_ball(False, N=10), degree=4).solve(warm_start=coarse)
    assert fine.success
    assert fine.durations[0] == pytest.approx(np.sqrt(2 / G), abs=1e-8)


def test_infeasible_problem_reports_failure_without_raising() -> None:
    # rest to rest over 1 m in 1 s needs |u| >= 4 m/s^2; allow only 1
    prob = _double_integrator(N=10, u_max=1.0)
    res = Solver(prob, max_iter=300).solve()
    assert not res.success
    assert res.status != "Solve_Succeeded"
    assert res.max_violation > 1e-3


def test_algebraic_slacks_give_the_absolute_value() -> None:
    """min int |u| through z = (s+, s-) >= 0 with u = s+ - s-: the slacks do not overlap."""
    x, u, z, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("z", 2), ca.SX.sym("p", 0)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], u)])
    split = ca.Function("split", [u, z], [u - (z[0] - z[1])])
    absu = ca.Function("absu", [z], [z[0] + z[1]])
    ph = Phase(nx=2, nu=1, nz=2, n_intervals=20, dynamics=Dynamics.explicit(f),
               x0_lb=[0, 0], x0_ub=[0, 0], xT_lb=[1, 0], xT_ub=[1, 0], u_lb=-8, u_ub=8,
               z_lb=[0, 0], path=[PathConstraint(split, 0, 0, args=("u", "z"), name="split"),
                                  PathConstraint(ca.Function("v", [x], [x[1]]), lb=0,
                                                 args=("x",), name="forward")],
               integrals={"abs_u": Integrand(absu, args=("z",))})
    res = Solver(Problem([ph]), tol=1e-10).solve()
    assert res.success, res.status
    r = res.phases[0]
    h = r.T / r.n_intervals
    assert res.objective == pytest.approx(h * np.abs(r.u).sum(), rel=1e-5)
    assert np.minimum(r.z[:, 0], r.z[:, 1]).max() < 1e-6
    assert r.x[:, 1].min() > -1e-8  # one-sided path constraint respected
    # bang-off-bang optimum: 2 u_max t1 with u_max t1 (1 - t1) = 1
    t1 = (1 - np.sqrt(1 - 4 / 8)) / 2
    assert res.objective == pytest.approx(2 * 8 * t1, rel=0.03)


def test_progress_callback_and_its_exceptions() -> None:
    calls: list[tuple[int, float, float, float]] = []
    solver = Solver(_pendulum(N=12))
    res = solver.solve(guess=PENDULUM_GUESS, progress=lambda *a: calls.append(a))
    assert [c[0] for c in calls] == list(range(res.iterations + 1))
    assert calls[-1][1] == pytest.approx(res.objective)
    assert calls[-1][2] < 1e-8  # inf_pr at the solution

    class StopError(RuntimeError):
        pass

    def boom(it, *_):
        if it == 2:
            raise StopError("user abort")

    with pytest.raises(StopError):
        solver.solve(guess=PENDULUM_GUESS, progress=boom)
    assert solver.solve(guess=PENDULUM_GUESS).success  # the solver is still usable


def test_result_to_arrays_names_and_units() -> None:
    res = Solver(_hopping_ball(False)).solve(guess=_ball_guess())
    arrays = res.to_arrays(units={"x": ["m", "m/s"], "p": "m/s"})
    for k in (0, 1):
        t, unit_t = arrays[f"phases/{k}/t"]
        assert unit_t == "s" and np.all(np.diff(t) >= 0)
        assert arrays[f"phases/{k}/x"][1] == ["m", "m/s"]
        assert arrays[f"phases/{k}/x"][0].shape == (t.size, 2)
        assert arrays[f"phases/{k}/x_coeff"][0].shape == (8, 4, 2)
    assert arrays["p"] == (pytest.approx(res.p), "m/s")
    assert arrays["tau"][0][0] == 0.0


@pytest.mark.parametrize("mode", ["sx", "blocks", "map"])
def test_free_time_with_an_integral_and_time_in_the_objective(mode: str) -> None:
    """min int u^2 dt + T, rest to rest over 1 m: int u^2 = 12 / T^3, so T = 36^(1/4)."""
    prob = _double_integrator(N=24, T=Duration(lb=0.5, ub=5.0, guess=1.0),
                              objective=lambda ep: ep.integrals[0]["effort"] + ep.T[0])
    res = Solver(prob, mode=mode).solve()
    assert res.success, res.status
    assert res.violations["phase0/integral/effort"] < 1e-9
    r = res.phases[0]
    h = r.T / r.n_intervals
    assert r.integrals["effort"] == pytest.approx(h * np.sum(r.u**2), rel=1e-9)
    assert pytest.approx(36 ** 0.25, rel=2e-3) == r.T
    assert res.objective == pytest.approx(12 / 36 ** 0.75 + 36 ** 0.25, rel=2e-3)


def test_transcription_modes_agree() -> None:
    base = Solver(_double_integrator(N=8), mode="sx").solve()
    for mode, extra in (("blocks", {}), ("map", {}), ("map", {"parallel": 2}),
                        ("mx", {"expand": True}),
                        ("mx", {"expand": False})):
        other = Solver(_double_integrator(N=8), mode=mode, **extra).solve()
        assert other.success
        np.testing.assert_allclose(other.w, base.w, atol=1e-8, err_msg=f"{mode} {extra}")


def _slack_problem() -> Problem:
    x, u, z, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("z", 2), ca.SX.sym("p", 0)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], u * (1 + 0.1 * ca.sin(x[0])))])
    split = ca.Function("split", [u, z], [u - (z[0] - z[1])])
    ph = Phase(nx=2, nu=1, nz=2, n_intervals=5, dynamics=Dynamics.explicit(f),
               duration=Duration(lb=0.5, ub=2.0), z_lb=[0, 0],
               path=[PathConstraint(split, 0, 0, args=("u", "z"), name="split")],
               integrals={"a": Integrand(ca.Function("a", [z], [(z[0] + z[1]) ** 2]),
                                         args=("z",)),
                          "b": Integrand(ca.Function("b", [x, u], [x[0] ** 2 * u**2]),
                                         args=("x", "u"))})
    return Problem([ph], objective=lambda ep: ep.integrals[0]["a"] / ep.integrals[0]["b"]
                   + ep.T[0] ** 2)


@pytest.mark.parametrize("make", [
    lambda: _hopping_ball(False), lambda: _hopping_ball(True), lambda: _pendulum(N=4),
    _slack_problem, lambda: _double_integrator(N=3),
])
def test_block_derivatives_equal_automatic_differentiation(make) -> None:
    """The hand-assembled Jacobian and Hessian ("blocks") equal CasADi's AD of the NLP."""
    from bipedcli.optimize import transcribe

    prob = make()
    blocks, plain = transcribe(prob, mode="blocks"), transcribe(prob, mode="sx")
    W, g, f, c = (plain.nlp[k] for k in ("x", "g", "f", "p"))
    lam, lam_f = ca.SX.sym("lam", g.numel()), ca.SX.sym("lam_f")
    H = ca.Function("H", [W, c, lam_f, lam], [ca.triu(ca.hessian(lam_f * f + ca.dot(lam, g),
                                                                 W)[0])])
    J = ca.Function("J", [W, c], [ca.jacobian(g, W)])
    rng = np.random.default_rng(1)
    for _ in range(3):
        w = rng.uniform(0.5, 1.5, W.numel())
        cv = prob.constant_vector()
        lv, lf = rng.normal(size=g.numel()), rng.uniform(0.5, 2)
        Hb = blocks.derivatives["hess_lag"](w, cv, lf, lv)
        Jb = blocks.derivatives["jac_g"](w, cv)[1]
        np.testing.assert_allclose(np.array(Hb), np.array(H(w, cv, lf, lv)), atol=1e-9)
        np.testing.assert_allclose(np.array(Jb), np.array(J(w, cv)), atol=1e-9)


def test_mx_functions_are_accepted_and_integrals_are_exported() -> None:
    x, u, p = ca.MX.sym("x", 2), ca.MX.sym("u"), ca.MX.sym("p", 0)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], u)])  # an MX function
    effort = ca.Function("effort", [x, u, p], [u**2])
    ph = Phase(nx=2, nu=1, n_intervals=6, dynamics=Dynamics.explicit(f),
               x0_lb=[0, 0], x0_ub=[0, 0], xT_lb=[1, 0], xT_ub=[1, 0],
               integrals={"effort": Integrand(effort)})
    res = Solver(Problem([ph])).solve()
    assert res.success
    arrays = res.to_arrays(units={"effort": "m^2/s^3"})
    value, unit = arrays["phases/0/integrals/effort"]
    assert float(value) == pytest.approx(res.objective) and unit == "m^2/s^3"


def test_cached_solver_builds_once_per_key() -> None:
    from bipedcli.optimize import cached_solver

    built = []

    def build() -> Solver:
        built.append(1)
        return Solver(_double_integrator(N=4))

    a = cached_solver(("di", 4), build)
    b = cached_solver(("di", 4), build)
    assert a is b and len(built) == 1
    assert cached_solver(("di", 5), build) is not a and len(built) == 2
