"""Return-map analysis on systems with known answers (bipedcli.analysis.poincare)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipedcli.analysis.poincare import (
    basin_probe,
    convergence,
    find_fixed_point,
    iterate,
    jacobian,
    stability,
)
from bipedcli.errors import InputError, JobFailedError
from bipedcli.simulate import Event, HybridSystem, Mode, simulate


class AffineMap:
    """z -> A (z - c) + c + small quadratic term: fixed point c, multipliers eig(A)."""

    def __init__(self, A, c, quad=0.0):
        self.A, self.c, self.quad = np.asarray(A, float), np.asarray(c, float), quad

    def __call__(self, z):
        d = z - self.c
        return self.c + self.A @ d + self.quad * d**2


def stable_map():
    # rotation-scaling block (0.6 +- 0.3i, modulus 0.67) and a real 0.2
    return AffineMap([[0.6, -0.3, 0.0], [0.3, 0.6, 0.0], [0.0, 0.0, 0.2]], [1.0, -2.0, 0.5],
                     quad=0.4)


def test_affine_map_fixed_point_and_multipliers():
    P = stable_map()
    fp = find_fixed_point(P, [1.3, -1.6, 0.1])
    assert fp.z == pytest.approx([1.0, -2.0, 0.5], abs=1e-9) and fp.residual <= 1e-10
    st = stability(P, fp.z)
    expect = sorted(np.linalg.eigvals(P.A), key=lambda v: (-abs(v), v.real, v.imag))
    assert np.allclose(st.multipliers, expect, atol=1e-7)
    assert st.verdict == "stable" and st.margin == pytest.approx(1 - math.hypot(0.6, 0.3))
    assert st.refined and st.refinement < 1e-6
    assert len(st.to_dict()["multipliers"]) == 3


@pytest.mark.parametrize(("a", "verdict"), [(1.5, "unstable"), (-1.0002, "marginal"),
                                            (0.999, "stable")])
def test_verdicts(a, verdict):
    P = AffineMap([[a, 0.0], [0.0, 0.1]], [0.0, 0.0])
    assert stability(P, [0.0, 0.0], marginal_tol=5e-4).verdict == verdict


def test_jacobian_of_nonlinear_map_matches_analytic():
    def P(z):
        return np.array([np.sin(z[0]) * z[1], z[0] ** 2 + np.exp(z[1])])

    z = np.array([0.7, -0.4])
    exact = np.array([[np.cos(0.7) * -0.4, np.sin(0.7)], [1.4, np.exp(-0.4)]])
    assert jacobian(P, z, h=1e-5) == pytest.approx(exact, abs=1e-8)


# -- a hybrid system with a known multiplier: the rimless wheel -----------------------------
G_OVER_L = 9.81  # 1/s^2 (g / spoke length 1 m)
ALPHA, GAMMA = math.pi / 8, 0.08  # half inter-spoke angle, slope [rad]


def rimless_wheel_map(z):
    """Post-impact stance rate -> next post-impact rate, simulated through the engine."""
    def rhs(t, x, w):
        return np.array([x[1], G_OVER_L * math.sin(x[0])])

    def reset(t, x):
        return "stance", np.array([GAMMA - ALPHA, math.cos(2 * ALPHA) * x[1]])

    impact = Event("impact", lambda t, x, w: x[0] - (GAMMA + ALPHA), "transition",
                   direction=1.0, reset=reset)
    fallback = Event("fell back", lambda t, x, w: x[0] - (GAMMA - ALPHA) + 1e-3, "stop",
                     direction=-1.0)
    system = HybridSystem([Mode("stance", rhs, [impact, fallback])],
                          on_event=lambda rec: "section" if rec.name == "impact" else None)
    res = simulate(system, "stance", [GAMMA - ALPHA, float(z[0])], 5.0, rtol=1e-11,
                   atol=1e-11, max_step=math.inf)
    hits = [e for e in res.events if e.name == "impact"]
    return None if not hits else np.array([hits[0].x_plus[1]])


def test_rimless_wheel_multiplier_is_cos_squared_of_two_alpha():
    c2 = math.cos(2 * ALPHA) ** 2
    K = 4 * G_OVER_L * math.sin(ALPHA) * math.sin(GAMMA)
    z_exact = math.sqrt(c2 * K / (1 - c2))
    points = iterate(rimless_wheel_map, [2.0], 12)
    dist = convergence(points)
    assert dist[0] > dist[6] > dist[11]  # converging, as in the thesis's plots
    fp = find_fixed_point(rimless_wheel_map, points[-1], tol=1e-9)
    assert fp.z[0] == pytest.approx(z_exact, rel=1e-7)
    st = stability(rimless_wheel_map, fp.z, h=1e-4)
    assert st.multipliers[0].real == pytest.approx(c2, abs=1e-5) and st.verdict == "stable"
    assert st.refined


def test_failing_map_is_reported_not_hidden():
    assert rimless_wheel_map([0.1]) is None  # too slow to pass over the top: falls back
    with pytest.raises(JobFailedError, match="walker fell"):
        find_fixed_point(rimless_wheel_map, [0.1])


def _stable_factory():
    return stable_map()


def test_basin_probe_in_processes_is_reproducible_and_counts_falls():
    z_star = np.array([1.0, -2.0, 0.5])
    serial = basin_probe(_stable_factory, z_star, n=6, scale=0.2, steps=40, seed=3)
    parallel = basin_probe(_stable_factory, z_star, n=6, scale=0.2, steps=40, seed=3, workers=2)
    assert serial.final_distance == parallel.final_distance
    assert serial.fraction == 1.0
    far = basin_probe(_stable_factory, z_star, n=4, scale=50.0, steps=4, seed=1)
    assert far.fraction < 1.0  # the quadratic term throws large perturbations away
    with pytest.raises(InputError):
        basin_probe(_stable_factory, z_star, n=0, scale=0.1)
    with pytest.raises(InputError):
        basin_probe(_stable_factory, z_star, n=3, scale=-1.0)
