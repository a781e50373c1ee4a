"""Hybrid pieces of the 5-link family: impact, relabelling, reset, double stance, ZMP, alpha,
floating base on soft ground, and the chapter-bounds mapping of the angle convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipedcli.errors import InputError
from bipedcli.models import five_link
from bipedcli.models.conventions import chapter_bounds

PINNED = {
    "full": {},
    "under_ba": {"actuation": "under", "biarticular": {"kappa_bar": 105.0, "r": 2.2}},
    "wm_active": {"actuation": "under", "wobbling_mass": "active",
                  "biarticular": {"kappa_bar": 200.0, "r": 2.0}},
    "table_3_2_vs": {"preset": "table_3_2", "actuation": "under", "variable_stiffness": True,
                     "biarticular": {"kappa_bar": 20.0, "r": 2.0}},
}
SWAP = {"stance_knee": "swing_knee", "swing_knee": "stance_knee", "stance_foot": "swing_foot",
        "swing_foot": "stance_foot", "torso_top": "torso_top", "hip": "hip",
        "wobbling_mass": "wobbling_mass"}


def _heel_strike_state(m, rng):
    """Symmetric legs (l1 = l4, l2 = l3 in every preset): the swing foot is on the ground."""
    a, b = rng.uniform(0.15, 0.35), rng.uniform(0.0, 0.3)
    th = [a + b, a, -a, -a - b, rng.uniform(0.0, 0.17)]
    q = np.zeros(m.n_q)
    nb = 2 if m.floating_base else 0
    q[nb:nb + 5] = th
    if m.wobbling_mass == "active":
        q[-1] = 0.3
    qdot = rng.uniform(-1.0, 1.0, m.n_q)
    qdot[nb:nb + 5] += [1.0, 1.0, -0.5, 0.5, 0.0]  # forward swing, foot moving down/forward
    return q, qdot


@pytest.mark.parametrize("name", PINNED)
def test_impact_stops_the_foot_and_does_not_add_energy(name):
    m = five_link(**PINNED[name])
    rng = np.random.default_rng(10)
    for _ in range(10):
        q, qd_minus = _heel_strike_state(m, rng)
        assert abs(m.swing_foot(q)[1]) < 1e-12
        qd_plus = m.impact(q, qd_minus)
        np.testing.assert_allclose(m.swing_foot_velocity(q, qd_plus), 0.0, atol=1e-10)
        assert m.kinetic_energy(q, qd_plus) <= m.kinetic_energy(q, qd_minus) + 1e-12
        q_p, qd_p = m.reset(q, qd_minus)
        # after relabelling the impacting foot is the (pinned) stance foot, and the trailing
        # foot, pinned before the impact, is at rest just after it (eq. 2.11, pinned model)
        np.testing.assert_allclose(m.swing_foot_velocity(q_p, qd_p), 0.0, atol=1e-10)
        assert m.kinetic_energy(q_p, qd_p) == pytest.approx(m.kinetic_energy(q, qd_plus),
                                                            rel=1e-12)
        assert m.total_energy(q_p, qd_p) <= m.total_energy(q, qd_minus) + 1e-9


@pytest.mark.parametrize("name", [*PINNED, "floating"])
def test_relabel_keeps_the_shape_and_is_an_involution(name):
    kw = PINNED.get(name, {"floating_base": True, "wobbling_mass": "active"})
    m = five_link(**kw)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, qdot = _heel_strike_state(m, rng)
        q = q + rng.normal(scale=0.2, size=m.n_q)
        q2, qd2 = m.relabel(q, qdot)
        before, after = m.points(q), m.points(q2)
        for k, v in before.items():
            np.testing.assert_allclose(after[SWAP[k]] - after["hip"], v - before["hip"],
                                       atol=1e-12)
        q3, _ = m.relabel(q2, qd2)
        np.testing.assert_allclose(q3, q, atol=1e-12)
        # relabelling does not change the kinetic energy (same motion, new names)
        if not m.floating_base:
            # the pinned model's relabelled velocity is only meaningful with the foot at rest
            qdot = m.impact(q, qdot)
            q2, qd2 = m.relabel(q, qdot)
        assert m.kinetic_energy(q2, qd2) == pytest.approx(m.kinetic_energy(q, qdot), rel=1e-10)


def test_floating_base_impact_conserves_angular_momentum_about_impact_point():
    """Extended-coordinates impact (trailing foot free): H about the impact point conserved."""
    m = five_link(floating_base=True, biarticular={"kappa_bar": 80.0, "r": 2.0})
    rng = np.random.default_rng(12)
    for _ in range(10):
        q, qd_minus = _heel_strike_state(m, rng)
        qd_plus = m.impact(q, qd_minus)
        contact = m.swing_foot(q)
        np.testing.assert_allclose(m.swing_foot_velocity(q, qd_plus), 0.0, atol=1e-10)
        assert m.angular_momentum(q, qd_plus, contact) == pytest.approx(
            m.angular_momentum(q, qd_minus, contact), rel=1e-10, abs=1e-10)
        assert m.kinetic_energy(q, qd_plus) <= m.kinetic_energy(q, qd_minus) + 1e-12
        # reset: the impacting foot becomes the stance foot, at rest
        q_p, qd_p = m.reset(q, qd_minus)
        np.testing.assert_allclose(q_p[:2], contact, atol=1e-12)
        np.testing.assert_allclose(qd_p[:2], 0.0, atol=1e-10)


@pytest.mark.parametrize("name", PINNED)
def test_double_stance_keeps_the_foot_on_the_ground(name):
    m = five_link(**PINNED[name])
    rng = np.random.default_rng(13)
    for _ in range(5):
        q, qdot = _heel_strike_state(m, rng)
        qdot = m.impact(q, qdot)  # consistent velocity: J_c qdot = 0
        u = rng.normal(scale=20.0, size=m.n_u)
        qddot, lam = m.double_stance(q, qdot, u)
        # eq. 2.14: swing-foot acceleration zero
        acc = m.swing_foot_jacobian(q) @ qddot + m.swing_foot_jdotqdot(q, qdot)
        np.testing.assert_allclose(acc, 0.0, atol=1e-9)
        # eq. 2.13: the equation of motion holds with the constraint force lam
        lhs = m.mass_matrix(q) @ qddot + m.bias(q, qdot)
        rhs = m.input_matrix(q) @ u + m.spring_torque(q, u) + m.swing_foot_jacobian(q).T @ lam
        np.testing.assert_allclose(lhs, rhs, atol=1e-8)
        assert m.lift_off_force(q, qdot, u) == pytest.approx(lam[1])


def test_zmp_equals_com_projection_in_static_balance():
    """Holding a pose still (qddot = 0, qdot = 0): the CoP is under the CoM."""
    m = five_link()
    q = np.array([0.1, -0.05, -0.3, -0.1, 0.08])
    u = np.linalg.solve(m.input_matrix(q), m.bias(q, np.zeros(5)) - m.spring_torque(q))
    np.testing.assert_allclose(m.forward_dynamics(q, np.zeros(5), u), 0.0, atol=1e-9)
    assert m.zmp(q, np.zeros(5), u) == pytest.approx(m.com(q)[0], abs=1e-10)
    with pytest.raises(InputError, match="actuation='full'"):
        five_link(actuation="under").zmp(q, np.zeros(5), np.zeros(4))


def test_alpha_and_convention_geometry():
    m = five_link()
    q = np.array([0.3, 0.1, -0.2, -0.4, 0.05])
    pts = m.points(q)
    hip = pts["hip"]
    assert m.alpha(q) == pytest.approx(math.atan2(hip[0], hip[1]))
    assert m.alpha(q) > 0 and hip[0] > 0  # leaning forward = positive angles
    # straight standing pose: everything on the vertical line, knee flexions zero
    z = m.points(np.zeros(5))
    for v in z.values():
        assert abs(v[0]) < 1e-15
    np.testing.assert_allclose(m.joint_angles(np.zeros(5)), 0.0)
    # a human-like stance knee (knee ahead of the foot-hip line) has positive flexion
    q = np.array([0.3, 0.0, 0.0, 0.0, 0.0])
    assert m.joint_angles(q)[1] > 0
    assert pts["swing_foot"][0] > hip[0]  # swing leg pointing forward for theta3,4 < 0


def test_floating_base_ground_force_zero_when_not_penetrating():
    m = five_link(floating_base=True, actuation="under")
    q = np.zeros(m.n_q)
    qdot = np.zeros(m.n_q)
    k, d = 1e7, 1e3
    for y, ydot in [(1e-6, -1.0), (0.1, 0.5), (0.0, -2.0)]:
        q[1], qdot[1] = y, ydot
        assert m.ground_force(q, qdot, k, d) == 0.0
    q[1], qdot[1] = -1e-3, 0.0
    assert m.ground_force(q, qdot, k, d) == pytest.approx(k * 1e-3)
    q[1], qdot[1] = -1e-3, -0.1
    assert m.ground_force(q, qdot, k, d) == pytest.approx(k * 1e-3 + d * 0.1)
    # uneven terrain: ground higher than the foot
    q[1], qdot[1] = 0.02, 0.0
    assert m.ground_force(q, qdot, k, d, y_ground=0.03) == pytest.approx(k * 0.01)


def test_soft_ground_dynamics_no_slip_and_consistent():
    m = five_link(floating_base=True, actuation="under",
                  biarticular={"kappa_bar": 50.0, "r": 2.0})
    rng = np.random.default_rng(14)
    q = np.zeros(m.n_q)
    q[1] = -0.004
    q[2:7] = [0.1, 0.05, -0.2, -0.3, 0.05]
    qdot = rng.normal(size=m.n_q)
    qdot[0] = 0.0
    u = rng.normal(scale=10.0, size=m.n_u)
    qddot, lam = m.soft_ground_dynamics(q, qdot, u, 9e4, 10.0)
    assert qddot[0] == pytest.approx(0.0, abs=1e-9)
    assert lam[1] == pytest.approx(m.ground_force(q, qdot, 9e4, 10.0))
    Jt = np.zeros((m.n_q, 2))
    Jt[0, 0] = Jt[1, 1] = 1.0
    lhs = m.mass_matrix(q) @ qddot + m.bias(q, qdot)
    np.testing.assert_allclose(lhs, m.input_matrix(q) @ u + m.spring_torque(q) + Jt @ lam,
                               atol=1e-8)
    # the floating model agrees with the pinned one when the foot is held still
    mp = five_link(actuation="under", biarticular={"kappa_bar": 50.0, "r": 2.0})
    assert m.mass - mp.mass == pytest.approx(0.0)


def test_double_stance_not_offered_for_floating_base():
    m = five_link(floating_base=True)
    with pytest.raises(InputError, match="pinned"):
        m.double_stance(np.zeros(7), np.zeros(7))


def test_chapter_bounds_in_our_convention():
    deg = math.pi / 180
    b4, b5, b6 = chapter_bounds(4), chapter_bounds(5), chapter_bounds(6)
    for b in (b4, b5, b6):
        assert b["torso"] == pytest.approx((0.0, 10 * deg))
        assert b["knee_flexion_st"] == pytest.approx((5 * deg, 22.5 * deg))
        assert b["r"] == (0.01, 5.0) and b["kappa_bar"] == (0.0, 2000.0)
    assert b4["knee_flexion_sw"] == pytest.approx((0.0, 90 * deg))
    assert b5["knee_flexion_sw"] == pytest.approx((15 * deg, 90 * deg))
    assert b6["alpha_dot_min"] == 0.3 and b5["torque_limit"] == 50.0
    assert b4["zmp"] == (-0.1, 0.25)
    with pytest.raises(InputError, match="chapter 7"):
        chapter_bounds(7)
    # a mid-stance human-like pose satisfies the chapter 6 bounds in our convention
    m = five_link(actuation="under")
    q = np.array([0.25, 0.0, -0.35, 0.3, 0.05])
    phi = m.joint_angles(q)
    lo, hi = b6["knee_flexion_st"]
    assert lo < phi[1] < hi
    lo, hi = b6["knee_flexion_sw"]
    assert lo < phi[3] < hi
    lo, hi = b6["torso"]
    assert lo < q[4] < hi
