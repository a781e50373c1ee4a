"""Physics invariants of the SLIP family (bipedal SLIP, SLIP-SL, VSLIP-SL)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bipedcli.models import slip, slipsl, vslipsl

RNG = np.random.default_rng(20261213)
G = 9.81


def random_ss_state(rng: np.random.Generator, n: int | None = None) -> tuple[np.ndarray, ...]:
    """Plausible single stance states: mass above ground, leg pointing down-ish."""
    shape = (4,) if n is None else (n, 4)
    lo = np.array([-0.3, 0.85, 3 * np.pi / 2 - 0.6, 0.1])
    hi = np.array([0.3, 1.05, 3 * np.pi / 2 + 0.6, 0.45])
    q = lo + (hi - lo) * rng.random(shape)
    qdot = rng.normal(0.0, [0.8, 0.3, 2.0, 0.5], size=shape)
    return q, qdot


def fd_grad(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


# ----------------------------------------------------------------------------- SLIP-SL terms
def test_mass_matrix_symmetric_positive_definite() -> None:
    m = slipsl()
    q, _ = random_ss_state(RNG, 50)
    Ms = m.mass_matrix(q)
    assert Ms.shape == (50, 4, 4)
    for M in Ms:
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 1e-3


def test_kinetic_energy_equals_sum_over_bodies() -> None:
    """qdot^T M qdot / 2 against point velocities from finite differences of `points`."""
    m = slipsl()
    c = m.constants
    for _ in range(10):
        q, qdot = random_ss_state(RNG)
        h = 1e-6
        pp, pm = m.points(q + h * qdot), m.points(q - h * qdot)
        v = {k: (pp[k] - pm[k]) / (2 * h) for k in pp}
        T = 0.5 * (
            c["m_M"] * v["main_mass"] @ v["main_mass"]
            + c["m_swLeg"] * v["swing_leg_com"] @ v["swing_leg_com"]
            + c["I_swLeg"] * qdot[2] ** 2
            + c["m_swFoot"] * v["swing_foot"] @ v["swing_foot"]
        )
        assert m.kinetic_energy(q, qdot) == pytest.approx(T, rel=1e-7)
        assert m.kinetic_energy(q, qdot) == pytest.approx(0.5 * qdot @ m.mass_matrix(q) @ qdot)


def test_gravity_is_gradient_of_gravity_potential() -> None:
    m = slipsl()
    for x_st in (0.0, 0.37):
        for _ in range(5):
            q, _ = random_ss_state(RNG)

            def v_grav(qq: np.ndarray, x_st: float = x_st) -> float:
                return m.potential_energy(qq, x_st) - m.spring_energy(qq, x_st)

            np.testing.assert_allclose(m.gravity(q), fd_grad(v_grav, q), rtol=1e-6, atol=1e-6)


def test_spring_forces_are_minus_gradient_of_spring_energy() -> None:
    m = slipsl()
    for x_st in (0.0, -0.21):
        for _ in range(5):
            q, _ = random_ss_state(RNG)
            Q = m.spring_force(q, x_st)
            np.testing.assert_allclose(
                Q, -fd_grad(lambda qq, x=x_st: m.spring_energy(qq, x), q), rtol=1e-6, atol=1e-4
            )
            np.testing.assert_allclose(Q, m.input_matrix(q, x_st) @ m.tau(q, x_st), atol=1e-9)


def test_tau_is_eq_2_2() -> None:
    m = slipsl()
    P = dict(zip(m.p_names, m.p_default, strict=True))
    q = np.array([0.1, 0.97, 4.5, 0.28])
    L_st = np.hypot(0.1 - 0.05, 0.97)
    expected = [
        P["k0_ss"] * (P["L0_ss"] - L_st),
        P["k_swLeg"] * (P["theta0"] - q[2]),
        P["k_swFoot"] * (P["r0"] - q[3]),
    ]
    np.testing.assert_allclose(m.tau(q, 0.05), expected, rtol=1e-12)
    assert m.stance_leg_length(q, 0.05) == pytest.approx(L_st)


def test_dynamics_satisfy_equation_of_motion() -> None:
    """M qddot + C + G = S tau (eq. 2.1) with qddot from forward_dynamics."""
    m = slipsl()
    q, qdot = random_ss_state(RNG)
    qdd = m.forward_dynamics(q, qdot, 0.1)
    lhs = m.mass_matrix(q) @ qdd + m.bias(q, qdot)
    np.testing.assert_allclose(lhs, m.spring_force(q, 0.1), rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(m.bias(q, qdot), m.coriolis(q, qdot) + m.gravity(q))


def test_single_stance_grf_is_total_external_force() -> None:
    """Newton for the whole body: m a_CoM = GRF + m g, since the stance leg is the only contact."""
    for model, u in ((slipsl(), None), (vslipsl(), np.array([800.0, -300.0, 1200.0]))):
        for _ in range(5):
            q, qdot = random_ss_state(RNG)
            qdd = model.forward_dynamics(q, qdot, 0.02, u=u)
            a = model.com_acceleration(q, qdot, qdd)
            F = model.grf(q, 0.02, u=u)
            np.testing.assert_allclose(
                model.mass * a, F + model.mass * np.array([0, -G]), rtol=1e-9, atol=1e-8
            )


def test_double_stance_forces_sum_to_acceleration() -> None:
    m = slipsl()
    z, zd, feet = np.array([0.12, 0.93]), np.array([0.9, -0.1]), np.array([0.3, -0.15])
    F = m.ds_leg_forces(z, feet)
    np.testing.assert_allclose(
        m.mass * m.ds_forward_dynamics(z, zd, feet), F.sum(axis=0) + np.array([0, -m.mass * G])
    )
    L = m.ds_leg_lengths(z, feet)
    k0, L0 = m.p_default[m.p_names.index("k0_ds")], m.p_default[m.p_names.index("L0_ds")]
    # eq. 2.5: magnitude k (L0 - L), direction foot -> CoM
    np.testing.assert_allclose(np.linalg.norm(F, axis=1), k0 * np.abs(L0 - L))


# ----------------------------------------------------------------------------- energy
def _drift(energy: np.ndarray) -> float:
    return float(np.max(np.abs(energy - energy[0])) / abs(energy[0]))


def test_slipsl_single_stance_conserves_energy() -> None:
    m = slipsl()
    q0 = np.array([0.0, 0.98, 3 * np.pi / 2 - 0.3, 0.3])
    qd0 = np.array([0.7, 0.0, 1.5, 0.0])
    x0 = np.concatenate([q0, qd0])
    f = m.fn.rhs
    p = m.p_default
    sol = solve_ivp(
        lambda t, x: np.asarray(f(x, 0.05, p)).ravel(),
        (0, 0.6),
        x0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-11,
        dense_output=False,
    )
    assert sol.success
    E = np.array([m.energy(x[:4], x[4:], 0.05) for x in sol.y.T])
    assert _drift(E) < 1e-8
    # the motion is not trivial: the swing leg swings, springs exchange energy
    assert np.ptp(sol.y[2]) > 0.05
    assert np.ptp([m.spring_energy(x[:4], 0.05) for x in sol.y.T]) > 1.0


def test_double_stance_conserves_energy() -> None:
    for m in (slipsl(), slip()):
        feet = np.array([0.25, -0.2])
        x0 = np.array([0.02, 0.96, 1.0, 0.0])
        sol = solve_ivp(
            lambda t, x, m=m, feet=feet: m.ds_rhs(x, feet),
            (0, 0.3),
            x0,
            method="DOP853",
            rtol=1e-11,
            atol=1e-11,
        )
        E = np.array([m.ds_energy(x[:2], x[2:], feet) for x in sol.y.T])
        assert _drift(E) < 1e-8


def test_bipedal_slip_hybrid_stride_conserves_energy() -> None:
    """SS -> touch-down -> DS -> lift-off -> SS with events: transitions keep the energy."""
    m = slip()
    x_st = 0.0
    x = np.array([-0.2, 0.97, 1.1, 0.0])
    E0 = m.energy(x[:2], x[2:], x_st)
    phases = 0

    def td(t: float, x: np.ndarray) -> float:
        return m.touchdown_guard(x[:2]) if x[3] < 0 or x[0] > x_st else 1.0

    td.terminal, td.direction = True, -1

    for _ in range(2):
        sol = solve_ivp(
            lambda t, x, x_st=x_st: m.rhs(x, x_st),
            (0, 2.0),
            x,
            method="DOP853",
            events=td,
            rtol=1e-11,
            atol=1e-12,
        )
        assert sol.status == 1, "no touch-down"
        xe = sol.y_events[0][0]
        z, zd, feet = m.touchdown(xe[:2], xe[2:], x_st)
        assert m.ds_energy(z, zd, feet) == pytest.approx(E0, rel=1e-8)

        def lo(t: float, x: np.ndarray, feet: np.ndarray = feet) -> float:
            return m.liftoff_guard(x[:2], feet)

        lo.terminal, lo.direction = True, 1
        sol = solve_ivp(
            lambda t, x, feet=feet: m.ds_rhs(x, feet),
            (0, 2.0),
            np.concatenate([z, zd]),
            method="DOP853",
            events=lo,
            rtol=1e-11,
            atol=1e-12,
        )
        assert sol.status == 1, "no lift-off"
        xe = sol.y_events[0][0]
        q, qd, x_st = m.liftoff(xe[:2], xe[2:], feet)
        x = np.concatenate([q, qd])
        assert m.energy(q, qd, x_st) == pytest.approx(E0, rel=1e-8)
        phases += 2
    assert phases == 4
    assert x_st > 0.3  # it walked forward


# ----------------------------------------------------------------------------- transitions
def test_touchdown_conserves_com_state_and_relabels() -> None:
    m = slipsl()
    for _ in range(5):
        q, qd = random_ss_state(RNG)
        z, zd, feet = m.touchdown(q, qd, -0.1)
        np.testing.assert_allclose(z, m.com(q))
        np.testing.assert_allclose(zd, m.com_velocity(q, qd))
        np.testing.assert_allclose(feet, [m.swing_foot(q)[0], -0.1])


@pytest.mark.parametrize("model", [slipsl, vslipsl])
def test_liftoff_conserves_com_state_and_places_resting_swing_foot(model) -> None:
    m = model()
    th0 = m.p_default[m.p_names.index("theta0")]
    for _ in range(10):
        z = np.array([RNG.uniform(-0.2, 0.2), RNG.uniform(0.85, 0.98)])
        zd = RNG.normal(0, [0.8, 0.2])
        feet = np.array([z[0] + RNG.uniform(0.0, 0.4), z[0] - RNG.uniform(0.05, 0.4)])
        q, qd, x_st = m.liftoff(z, zd, feet)
        np.testing.assert_allclose(m.com(q), z, atol=1e-12)
        np.testing.assert_allclose(m.com_velocity(q, qd), zd, atol=1e-12)
        np.testing.assert_allclose(m.swing_foot(q), [feet[1], 0.0], atol=1e-12)
        np.testing.assert_allclose(m.swing_foot_velocity(q, qd), [0.0, 0.0], atol=1e-12)
        assert x_st == feet[0]
        assert abs(q[2] - th0) <= np.pi
        assert q[3] + m.constants["L_thigh"] > 0
        # and back: touch-down of that state gives the same CoM state
        z2, zd2, _ = m.touchdown(q, qd, x_st)
        np.testing.assert_allclose(z2, z, atol=1e-12)
        np.testing.assert_allclose(zd2, zd, atol=1e-12)


def test_liftoff_at_guard_has_trailing_leg_at_free_length() -> None:
    m = slipsl()
    L0 = m.p_default[m.p_names.index("L0_ds")]
    feet = np.array([0.2, -0.3])
    y = np.sqrt(L0**2 - 0.3**2)
    z = np.array([0.0, y])
    assert m.liftoff_guard(z, feet) == pytest.approx(0.0, abs=1e-12)
    q, _qd, _ = m.liftoff(z, np.array([0.8, 0.05]), feet)
    # the leg P_M -> foot is longer than CoM -> foot: CoM lies between them
    assert np.linalg.norm(m.swing_foot(q) - q[:2]) > L0


# ----------------------------------------------------------------------------- VSLIP-SL
def test_vslipsl_with_zero_inputs_equals_slipsl_exactly() -> None:
    s, v = slipsl(), vslipsl()
    q, qd = random_ss_state(RNG, 20)
    zeros3 = np.zeros(3)
    np.testing.assert_array_equal(
        v.forward_dynamics(q, qd, 0.1, u=zeros3), s.forward_dynamics(q, qd, 0.1)
    )
    for qi, qdi in zip(q, qd, strict=True):
        np.testing.assert_array_equal(
            v.forward_dynamics(qi, qdi, u=zeros3), s.forward_dynamics(qi, qdi)
        )
        np.testing.assert_array_equal(v.grf(qi, u=zeros3), s.grf(qi))
        np.testing.assert_array_equal(v.forward_dynamics(qi, qdi), s.forward_dynamics(qi, qdi))
    z, zd, feet = np.array([0.1, 0.92]), np.array([1.0, 0.1]), np.array([0.35, -0.1])
    np.testing.assert_array_equal(
        v.ds_forward_dynamics(z, zd, feet, u=np.zeros(2)), s.ds_forward_dynamics(z, zd, feet)
    )


def test_vslipsl_inputs_change_stiffness() -> None:
    """k = k_nominal + u: VSLIP-SL(u) equals SLIP-SL with the stiffness parameters shifted."""
    s, v = slipsl(), vslipsl()
    u = np.array([700.0, -4000.0, 2500.0])
    q, qd = random_ss_state(RNG)
    p_shift = s.p_of(k0_ss=15000 + u[0], k_swLeg=21321 + u[1], k_swFoot=19330 + u[2])
    np.testing.assert_allclose(
        v.forward_dynamics(q, qd, u=u), s.forward_dynamics(q, qd, p=p_shift), rtol=1e-12, atol=1e-9
    )
    S_bar = v.stiffness_input_matrix(q)
    np.testing.assert_allclose(v.spring_force(q, u=u), v.spring_force(q) + S_bar @ u, atol=1e-8)
    z, zd, feet = np.array([0.1, 0.92]), np.array([1.0, 0.1]), np.array([0.35, -0.1])
    np.testing.assert_allclose(
        v.ds_forward_dynamics(z, zd, feet, u=[300.0, 300.0]),
        s.ds_forward_dynamics(z, zd, feet, p=s.p_of(k0_ds=16300.0)),
        rtol=1e-12,
    )
    B = v.ds_input_matrix(z, feet)
    u_ds = np.array([500.0, -200.0])
    np.testing.assert_allclose(
        v.mass * (v.ds_forward_dynamics(z, zd, feet, u=u_ds) - v.ds_forward_dynamics(z, zd, feet)),
        B @ u_ds,
        rtol=1e-9,
    )


def test_stiffness_input_matrix_singular_at_free_lengths() -> None:
    """As the thesis notes after eq. 3.15: columns 2, 3 vanish at theta = theta0, r = r0."""
    v = vslipsl()
    P = dict(zip(v.p_names, v.p_default, strict=True))
    q = np.array([0.0, 0.95, P["theta0"], P["r0"]])
    S_bar = v.stiffness_input_matrix(q)
    np.testing.assert_allclose(S_bar[:, 1:], 0.0, atol=1e-12)


def test_slipsl_hybrid_phase_sequence_with_events() -> None:
    """Lift-off -> single stance (swing foot rises, lands) -> touch-down -> double stance."""
    m = slipsl()
    L0 = m.p_default[m.p_names.index("L0_ds")]
    feet = np.array([0.125, -0.125])
    z, zd = np.array([0.0, np.sqrt(L0**2 - 0.125**2)]), np.array([0.8, 0.0])
    q, qd, x_st = m.liftoff(z, zd, feet)
    E_ss = m.energy(q, qd, x_st)

    def td(t: float, x: np.ndarray) -> float:
        return m.touchdown_guard(x[:4]) if t > 1e-3 else 1.0

    td.terminal, td.direction = True, -1
    sol = solve_ivp(
        lambda t, x: m.rhs(x, x_st),
        (0, 1.0),
        np.concatenate([q, qd]),
        method="DOP853",
        events=td,
        rtol=1e-10,
        atol=1e-10,
        max_step=0.005,
    )
    assert sol.status == 1, "swing foot never landed"
    heights = np.array([m.touchdown_guard(x[:4]) for x in sol.y.T])
    assert heights.max() > 0.01  # it swung above the ground
    xe = sol.y_events[0][0]
    assert m.energy(xe[:4], xe[4:], x_st) == pytest.approx(E_ss, rel=1e-7)
    z2, _zd2, feet2 = m.touchdown(xe[:4], xe[4:], x_st)
    assert feet2[1] == x_st and feet2[0] == pytest.approx(m.swing_foot(xe[:4])[0])
    assert np.all(m.ds_leg_lengths(z2, feet2) > 0)
