"""Physics invariants of the 5-link biped family (issue 3): mass matrix, gravity, springs,
kinetic energy from the geometry, passive energy conservation, construction and errors."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bipedcli.errors import InputError
from bipedcli.models import FiveLinkModel, five_link
from bipedcli.models.presets import preset_names

VARIANTS = {
    "full": {},
    "under": {"actuation": "under"},
    "table_3_2": {"preset": "table_3_2"},
    "ba": {"actuation": "under", "biarticular": {"kappa_bar": 105.0, "r": 2.2,
                                                 "phi_h0": 0.1, "phi_k0": 0.2}},
    "vs": {"actuation": "under", "biarticular": {"kappa_bar": 30.0, "r": 2.0},
           "variable_stiffness": True},
    "wm_active": {"actuation": "under", "wobbling_mass": "active",
                  "biarticular": {"kappa_bar": 332.0, "r": 2.17}},
    "wm_locked": {"preset": "ch5", "wobbling_mass": "locked"},
    "floating": {"floating_base": True, "biarticular": {"kappa_bar": 50.0, "r": 1.5}},
    "floating_wm": {"floating_base": True, "wobbling_mass": "active"},
}

LINKS = (("stance_foot", "stance_knee"), ("stance_knee", "hip"), ("swing_knee", "hip"),
         ("swing_foot", "swing_knee"), ("hip", "torso_top"))


def _model(name: str) -> FiveLinkModel:
    return five_link(**VARIANTS[name])


def _random_state(m: FiveLinkModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(-1.0, 1.0, m.n_q)
    qdot = rng.uniform(-2.0, 2.0, m.n_q)
    if m.wobbling_mass == "active":
        q[-1] = rng.uniform(0.0, m.params["l5"])
        qdot[-1] = rng.uniform(-0.5, 0.5)
    return q, qdot


def _fd_grad(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    g = np.zeros_like(q)
    for i in range(q.size):
        d = np.zeros_like(q)
        d[i] = h
        g[i] = (f(q + d) - f(q - d)) / (2 * h)
    return g


@pytest.mark.parametrize("name", VARIANTS)
def test_mass_matrix_symmetric_positive_definite(name):
    m = _model(name)
    rng = np.random.default_rng(1)
    Q = np.array([_random_state(m, rng)[0] for _ in range(50)])
    Ms = m.mass_matrix(Q)
    assert Ms.shape == (50, m.n_q, m.n_q)
    for M in Ms:
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 1e-6


@pytest.mark.parametrize("name", VARIANTS)
def test_gravity_is_gradient_of_potential(name):
    m = _model(name)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, _ = _random_state(m, rng)

        def v_grav(x):
            return m.potential_energy(x) - float(m.fn.spring_energy(x, m.p_default))

        np.testing.assert_allclose(m.gravity(q), _fd_grad(v_grav, q), rtol=1e-6, atol=1e-6)
        # bias at zero velocity is gravity alone
        np.testing.assert_allclose(m.bias(q, np.zeros(m.n_q)), m.gravity(q), atol=1e-10)


@pytest.mark.parametrize("name", ["ba", "vs", "wm_active", "floating"])
def test_spring_torque_is_minus_gradient_of_spring_energy(name):
    m = _model(name)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, _ = _random_state(m, rng)
        tau = m.spring_torque(q)
        assert np.abs(tau).max() > 1e-3  # the springs are really there

        def v_spring(x):
            return float(m.fn.spring_energy(x, m.p_default))

        np.testing.assert_allclose(tau, -_fd_grad(v_spring, q), rtol=1e-6, atol=1e-6)


def test_variable_stiffness_input_adds_stiffness():
    """Eq. 7.6: stiffness input u [N/m] acts as kappa + u, i.e. kappa_bar + u r_k^2."""
    m = _model("vs")
    r, r_h = m.params["r"], m.params["r_h"]
    r_k = r_h / r
    q = np.array([0.2, 0.1, -0.3, -0.1, 0.05])
    u = np.zeros(m.n_u)
    u[m.u_names.index("u_ba_st")] = 2000.0
    u[m.u_names.index("u_ba_sw")] = 2000.0
    p_stiffer = m.p_default.copy()
    p_stiffer[m.p_names.index("kappa_bar")] += 2000.0 * r_k**2
    np.testing.assert_allclose(m.spring_torque(q, u), m.spring_torque(q, p=p_stiffer),
                               rtol=1e-12, atol=1e-12)
    S = m.input_matrix(q)
    assert np.all(S[:, m.u_names.index("u_ba_st")] == 0.0)


@pytest.mark.parametrize("name", VARIANTS)
def test_kinetic_energy_matches_link_energies_from_points(name):
    """T = sum 1/2 m v^2 + 1/2 I w^2 with velocities finite-differenced from `points`."""
    m = _model(name)
    prm = m.params
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(5):
        q, qdot = _random_state(m, rng)
        pa, pb = m.points(q + h * qdot), m.points(q - h * qdot)
        T = 0.0
        for i, (a, b) in enumerate(LINKS):
            ca_ = 0.5 * (pa[a] + pa[b])
            cb_ = 0.5 * (pb[a] + pb[b])
            v = (ca_ - cb_) / (2 * h)
            da, db = pa[b] - pa[a], pb[b] - pb[a]
            w = (np.arctan2(da[0], da[1]) - np.arctan2(db[0], db[1])) / (2 * h)
            T += 0.5 * prm[f"m{i + 1}"] * v @ v + 0.5 * prm[f"I{i + 1}"] * w * w
        if "wobbling_mass" in pa:
            v = (pa["wobbling_mass"] - pb["wobbling_mass"]) / (2 * h)
            T += 0.5 * prm["m_wm"] * v @ v
        np.testing.assert_allclose(m.kinetic_energy(q, qdot), T, rtol=1e-6)


def _passive_energy_drift(m: FiveLinkModel, q0: np.ndarray, qd0: np.ndarray) -> float:
    n = m.n_q
    x = ca.SX.sym("x", 2 * n)
    qdd = m.fn.forward_dynamics(x[:n], x[n:], np.zeros(m.n_u), m.p_default)
    f = ca.Function("rhs", [x], [ca.vertcat(x[n:], qdd)])  # one argument: cheap calls

    def rhs(_t, xv):
        return np.asarray(f(xv)).ravel()

    sol = solve_ivp(rhs, (0.0, 2.0), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-10, atol=1e-10)
    assert sol.success, sol.message
    E = m.total_energy(sol.y[:n].T, sol.y[n:].T)  # batched evaluation
    return float(np.abs(E - E[0]).max() / abs(E[0]))


@pytest.mark.parametrize("name", VARIANTS)
def test_passive_motion_conserves_energy(name):
    m = _model(name)
    nb = 2 if m.floating_base else 0
    q0 = np.zeros(m.n_q)
    q0[nb:nb + 5] = [0.15, 0.05, -0.1, -0.25, 0.1]
    if nb:
        q0[1] = 0.5
    qd0 = np.zeros(m.n_q)
    qd0[nb:nb + 5] = [0.3, -0.2, 0.8, -0.5, 0.1]
    if m.wobbling_mass == "active":
        q0[-1] = 0.5 * m.params["l5"]
        qd0[-1] = 0.2
    drift = _passive_energy_drift(m, q0, qd0)
    assert drift < 1e-6, f"{name}: relative energy drift {drift:.2e}"


def test_zero_stiffness_gives_the_default_model_exactly():
    m0 = five_link(actuation="under")
    m1 = five_link(actuation="under", biarticular={"kappa_bar": 0.0, "r": 2.2,
                                                   "phi_h0": 0.3, "phi_k0": -0.2})
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qdot = _random_state(m0, rng)
        u = rng.normal(size=m0.n_u)
        assert np.all(m1.spring_torque(q) == 0.0)
        np.testing.assert_allclose(m1.forward_dynamics(q, qdot, u),
                                   m0.forward_dynamics(q, qdot, u), rtol=1e-13, atol=1e-12)
        assert m1.potential_energy(q) == pytest.approx(m0.potential_energy(q), rel=1e-14)


def test_parameter_vector_overrides_defaults():
    m = _model("ba")
    q = np.array([0.2, 0.1, -0.3, -0.1, 0.05])
    p = m.p_default.copy()
    p[m.p_names.index("kappa_bar")] = 0.0
    assert np.all(m.spring_torque(q, p=p) == 0.0)
    with pytest.raises(InputError, match="expected 5"):
        m.spring_torque(q, p=[1.0, 2.0])


def test_symbolic_functions_embed_in_sx_and_expose_p():
    """fn.* are SX Functions with p last: d(qddot)/d(kappa_bar, r) is available."""
    m = _model("ba")
    q, qd, u = ca.SX.sym("q", 5), ca.SX.sym("qd", 5), ca.SX.sym("u", 4)
    p = ca.SX.sym("p", len(m.p_names))
    assert m.fn.forward_dynamics.name_in()[-1] == "p"
    qdd = m.fn.forward_dynamics(q, qd, u, p)
    dp = ca.Function("dp", [q, qd, u, p], [ca.jacobian(qdd, p)])
    val = np.array(dp([0.2, 0.1, -0.3, -0.1, 0.05], np.zeros(5), np.zeros(4), m.p_default))
    assert np.abs(val[:, m.p_names.index("kappa_bar")]).max() > 0
    assert np.abs(val[:, m.p_names.index("r")]).max() > 0
    assert isinstance(m.fn.forward_dynamics.expand(), ca.Function)


def test_batched_evaluation_equals_single_calls():
    m = _model("wm_active")
    rng = np.random.default_rng(6)
    X = [_random_state(m, rng) for _ in range(7)]
    Q = np.array([x[0] for x in X])
    QD = np.array([x[1] for x in X])
    U = rng.normal(size=(7, m.n_u))
    batch = m.forward_dynamics(Q, QD, U)
    assert batch.shape == (7, m.n_q)
    for i in range(7):
        np.testing.assert_allclose(batch[i], m.forward_dynamics(Q[i], QD[i], U[i]), rtol=1e-12)
    assert m.kinetic_energy(Q, QD).shape == (7,)
    assert m.points(Q)["hip"].shape == (7, 2)


def test_model_cache_returns_same_object():
    assert five_link(actuation="under") is five_link(actuation="under")
    assert five_link(l1=0.5) is not five_link()


@pytest.mark.parametrize(
    "preset,actuation,wm,vs,floating",
    list(itertools.product(preset_names(), ("full", "under"), (None, "locked", "active"),
                           (False, True), (False, True))),
)
def test_every_variant_and_preset_constructs(preset, actuation, wm, vs, floating):
    m = five_link(preset=preset, actuation=actuation, wobbling_mass=wm,
                  variable_stiffness=vs, floating_base=floating)
    n_q = 5 + (1 if wm == "active" else 0) + (2 if floating else 0)
    n_u = (5 if actuation == "full" else 4) + (1 if wm == "active" else 0) + (2 if vs else 0)
    assert (m.n_q, m.n_u) == (n_q, n_u)
    assert len(m.q_names) == n_q and len(m.u_names) == n_u
    assert m.input_matrix(np.zeros(n_q)).shape == (n_q, n_u)
    assert set(m.points(np.zeros(n_q))) >= {"stance_foot", "stance_knee", "hip", "swing_knee",
                                            "swing_foot", "torso_top"}


def test_presets_and_overrides():
    m = five_link("table_3_2")
    assert m.params["l1"] == 0.55 and m.params["m5"] == 60.0
    assert m.params["I2"] == pytest.approx(5.25 * 0.5**2 / 12)
    m2 = five_link("table_2_3", l1=0.5, m5=55.0)
    assert m2.params["l1"] == 0.5 and m2.params["I1"] == pytest.approx(5.0 * 0.25 / 12)
    assert m2.mass == pytest.approx(75.0)
    assert five_link("ch5", wobbling_mass="locked").mass == pytest.approx(85.0)
    # standing straight: the hip is l1 + l2 above the stance foot
    pts = m2.points(np.zeros(5))
    np.testing.assert_allclose(pts["hip"], [0.0, 0.98], atol=1e-15)


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"preset": "table_9_9"}, "table_9_9"),
        ({"actuation": "half"}, "half"),
        ({"wobbling_mass": "floppy"}, "floppy"),
        ({"m5": -1.0}, "m5=-1.0"),
        ({"l2": 0.0}, "l2=0.0"),
        ({"biarticular": {"kappa_bar": 10.0, "r": 0.0}}, "r=0.0"),
        ({"biarticular": {"kappa_bar": 10.0, "r": -2.0}}, "r=-2.0"),
        ({"biarticular": {"kappa_bar": -1.0, "r": 2.0}}, "kappa_bar=-1.0"),
        ({"biarticular": {"stiffness": 1.0}}, "stiffness"),
        ({"lx": 1.0}, "lx"),
        ({"x_wm0": 2.0}, "x_wm0=2.0"),
    ],
)
def test_bad_names_and_values_raise_input_error(kwargs, needle):
    with pytest.raises(InputError) as exc:
        five_link(**kwargs)
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg


def test_ode_packs_state():
    m = _model("wm_active")
    rng = np.random.default_rng(7)
    q, qdot = _random_state(m, rng)
    u = rng.normal(size=m.n_u)
    xdot = m.ode(np.concatenate([q, qdot]), u)
    np.testing.assert_allclose(xdot[: m.n_q], qdot)
    np.testing.assert_allclose(xdot[m.n_q:], m.forward_dynamics(q, qdot, u), rtol=1e-12)
