"""Construction and IPOPT time of the collocation engine on a 5-link-sized gait problem.

The problem is a stand-in built here (the engine must not depend on ``bipedcli.models``): a
planar 5-link tree (stance shank, stance thigh, torso, swing thigh, swing shank; absolute
angles ``q``, ``x = [q; qdot]``, 10 states), a pinned unactuated stance foot and 4 relative
joint torques; one step of fixed duration 0.7 s with N = 24, d = 3 (the chapter-6 grid),
minimum ``int u'u dt``, the swing foot landing at ``step_length`` (an NLP constant), swing-foot
clearance as a path constraint and periodicity through the leg-swap relabelling (no impact, so
it is a benchmark, not a gait). Dynamics from the Lagrangian with CasADi AD, either implicit
``M(q) qddot - rhs = 0`` or explicit ``qddot = M^-1 rhs`` (symbolic 5x5 solve).

Run as a script for a table::

    .venv/bin/python bench/bench_collocation.py

or with pytest-benchmark: ``.venv/bin/python -m pytest bench/bench_collocation.py``.
"""

from __future__ import annotations

import statistics
import time

import casadi as ca
import numpy as np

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
LENGTH = np.array([0.4, 0.4, 0.6, 0.4, 0.4])  # m: shank, thigh, torso, thigh, shank
MASS = np.array([3.2, 6.8, 20.0, 6.8, 3.2])  # kg
PARENT = [-1, 0, 1, 1, 3]  # link i starts at the far end of link PARENT[i] (or the foot)


def _direction(q: ca.SX) -> ca.SX:
    return ca.vertcat(ca.sin(q), ca.cos(q))  # q = 0: pointing up


def chain_functions() -> tuple[ca.Function, ca.Function, ca.Function]:
    """Implicit residual, explicit rhs and swing-foot position of the 5-link tree.

    Returns
    -------
    tuple of casadi.Function
        ``F(x, xdot, u) -> residual (10)``, ``f(x, u) -> xdot (10)``,
        ``foot(x) -> swing-foot position (2), m``.
    """
    n = 5
    x = ca.SX.sym("x", 2 * n)
    xdot = ca.SX.sym("xdot", 2 * n)
    u = ca.SX.sym("u", n - 1)
    q, qd = x[:n], x[n:]
    start = [ca.SX.zeros(2) for _ in range(n)]
    end = [ca.SX.zeros(2) for _ in range(n)]
    com = []
    for i in range(n):
        start[i] = ca.SX.zeros(2) if PARENT[i] < 0 else end[PARENT[i]]
        end[i] = start[i] + LENGTH[i] * _direction(q[i])
        com.append(start[i] + 0.5 * LENGTH[i] * _direction(q[i]))
    kin, pot = 0, 0
    for i in range(n):
        v = ca.jtimes(com[i], q, qd)
        inertia = MASS[i] * LENGTH[i] ** 2 / 12.0
        kin += 0.5 * MASS[i] * ca.dot(v, v) + 0.5 * inertia * qd[i] ** 2
        pot += MASS[i] * G * com[i][1]
    M = ca.hessian(kin, qd)[0]
    # M qdd + d/dq(M qd) qd - dK/dq + dV/dq = S u, torques between neighbouring links
    h = ca.jtimes(ca.gradient(kin, qd), q, qd) - ca.gradient(kin, q) + ca.gradient(pot, q)
    S = ca.SX.zeros(n, n - 1)
    for j, i in enumerate(range(1, n)):  # joint between link i and its parent
        S[i, j] = 1.0
        S[PARENT[i], j] = -1.0
    rhs = S @ u - h
    F = ca.Function("F", [x, xdot, u], [ca.vertcat(xdot[:n] - qd, M @ xdot[n:] - rhs)])
    f = ca.Function("f", [x, u], [ca.vertcat(qd, ca.solve(M, rhs))])
    foot = ca.Function("foot", [x], [end[4]])
    return F, f, foot


def relabel() -> ca.Function:
    """Leg swap at the end of the step: the swing leg becomes the stance leg."""
    x = ca.SX.sym("x", 10)
    q, qd = x[:5], x[5:]
    qn = ca.vertcat(q[4] - np.pi, q[3] - np.pi, q[2], q[1] + np.pi, q[0] + np.pi)
    return ca.Function("relabel", [x], [ca.vertcat(qn, qd[4], qd[3], qd[2], qd[1], qd[0])])


def gait_problem(implicit: bool = True, N: int = 24) -> Problem:
    """The benchmark problem (see the module docstring)."""
    F, f, foot = chain_functions()
    if implicit:
        dyn = Dynamics.residual(F, args=("x", "xdot", "u"))
    else:
        dyn = Dynamics.explicit(f, args=("x", "u"))
    uu = ca.SX.sym("u", 4)
    effort = ca.Function("effort", [uu], [ca.dot(uu, uu)])
    xs = ca.SX.sym("x", 10)
    clearance = ca.Function("clear", [xs], [foot(xs)[1]])
    q_lb = [-1.0, -1.0, -0.5, np.pi - 1.0, np.pi - 1.0]
    q_ub = [1.0, 1.0, 0.5, np.pi + 1.0, np.pi + 1.0]
    ph = Phase(
        nx=10, nu=4, n_intervals=N, dynamics=dyn, duration=Duration(fixed=0.7),
        x_lb=q_lb + [-10.0] * 5, x_ub=q_ub + [10.0] * 5, u_lb=-80.0, u_ub=80.0,
        path=[PathConstraint(clearance, lb=0.0, args=("x",), name="clearance")],
        integrals={"effort": Integrand(effort, args=("u",))},
    )
    landing = BoundaryConstraint(
        lambda ep: foot(ep.xT[0]) - ca.vertcat(ep.const("step_length"), 0.0), name="landing"
    )
    return Problem([ph], constants={"step_length": 0.25}, links=[Link(0, 0, reset=relabel(),
                   args=("x",))], boundary=[landing], name="bench5")


def default_guess(step: float = 0.25) -> Guess:
    """Straight-line joint motion between a double-support pose and its mirror image, s."""
    a = np.arcsin(step / 2 / 0.8)
    q_start = np.array([a, a, 0.0, np.pi + a, np.pi + a])
    q_end = np.array([-a, -a, 0.0, np.pi - a, np.pi - a])
    qd = (q_end - q_start) / 0.7
    return Guess([PhaseGuess(x=linear(np.r_[q_start, qd], np.r_[q_end, qd]))])


CONFIGS = {
    "blocks, implicit": {"implicit": True, "mode": "blocks"},
    "blocks, implicit, mumps_scaling 0": {"implicit": True, "mode": "blocks",
                                          "ipopt": {"mumps_scaling": 0}},
    "blocks, explicit": {"implicit": False, "mode": "blocks"},
    "blocks, implicit, radau": {"implicit": True, "mode": "blocks", "scheme": "radau"},
    "sx, implicit": {"implicit": True, "mode": "sx"},
    "map, implicit": {"implicit": True, "mode": "map"},
    "mx + expand, implicit": {"implicit": True, "mode": "mx", "expand": True},
}


def measure(repeats: int = 3) -> list[dict[str, object]]:
    """Median construction and solve times of each configuration.

    Returns
    -------
    list of dict
        ``name, build_s, solve_s, total_s, iterations, status, warm_iterations,
        warm_solve_s, warm_mult_iterations`` (the warm starts solve step_length 0.27 from
        the 0.25 solution, primal only and with multipliers; the cold reference for them is
        ``cold_iterations``).
    """
    rows = []
    for name, cfg in CONFIGS.items():
        builds, solves = [], []
        res = None
        solver = None
        for _ in range(repeats):
            t0 = time.perf_counter()
            solver = Solver(gait_problem(cfg["implicit"]), mode=cfg["mode"],
                            expand=cfg.get("expand"), parallel=cfg.get("parallel", 1),
                            scheme=cfg.get("scheme", "legendre"), ipopt=cfg.get("ipopt", {}))
            builds.append(time.perf_counter() - t0)
            res = solver.solve(guess=default_guess())
            solves.append(res.t_solve)
        assert res is not None and solver is not None
        cold = solver.solve(guess=default_guess(), constants={"step_length": 0.27})
        warm = solver.solve(warm_start=res, constants={"step_length": 0.27})
        warm_m = solver.solve(warm_start=res, constants={"step_length": 0.27}, multipliers=True)
        rows.append({
            "name": name, "build_s": statistics.median(builds),
            "solve_s": statistics.median(solves),
            "total_s": statistics.median(b + s for b, s in zip(builds, solves, strict=True)),
            "iterations": res.iterations, "status": res.status,
            "max_violation": res.max_violation,
            "cold_iterations": cold.iterations, "warm_iterations": warm.iterations,
            "warm_solve_s": warm.t_solve, "warm_mult_iterations": warm_m.iterations,
        })
    return rows


def main() -> None:
    """Print the table (flushed line by line)."""
    print(f"5-link-sized step, N = 24, d = 3 (nx = 10, nu = 4); median of 3; "
          f"{Solver(gait_problem()).nlp.n_w} variables")
    head = (f"{'configuration':<34} {'build s':>8} {'ipopt s':>8} {'total s':>8} {'iter':>5} "
            f"{'viol':>8} {'0.27 m: cold/warm/warm+lam iter':>32} {'warm s':>7}  status")
    print(head, flush=True)
    for r in measure():
        print(f"{r['name']:<34} {r['build_s']:8.3f} {r['solve_s']:8.3f} {r['total_s']:8.3f} "
              f"{r['iterations']:5d} {r['max_violation']:8.1e} "
              f"{r['cold_iterations']:>16d}/{r['warm_iterations']}/"
              f"{r['warm_mult_iterations']:<8d} "
              f"{r['warm_solve_s']:7.3f}  {r['status']}", flush=True)


# ---------------------------------------------------------------- pytest-benchmark entry points
def test_build_blocks_implicit(benchmark) -> None:
    benchmark(lambda: Solver(gait_problem(True)))


def test_solve_blocks_implicit(benchmark) -> None:
    solver = Solver(gait_problem(True))
    res = benchmark(lambda: solver.solve(guess=default_guess()))
    assert res.success, res.status


if __name__ == "__main__":
    main()
