"""API of the SLIP family: presets, parameter vector, symbolic functions, errors, batching."""

from __future__ import annotations

import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from bipedcli.errors import InputError, NotFoundError
from bipedcli.models import slip, slipsl, vslipsl
from bipedcli.models.slip_family import presets

SLIPSL_P = ("k0_ss", "k0_ds", "k_swLeg", "k_swFoot", "L0_ss", "L0_ds", "r0", "theta0")


def test_table_2_1_preset() -> None:
    m = slipsl()
    assert m.p_names == SLIPSL_P
    assert m.constants["m_M"] == 70.0 and m.constants["m_swLeg"] == 7.0
    assert m.constants["m_swFoot"] == 3.0 and m.constants["L_thigh"] == 0.7
    assert m.constants["I_swLeg"] == pytest.approx(7.0 * 0.7**2 / 12)
    assert m.mass == 80.0  # eq. 2.4
    assert (m.n_q, m.n_u, m.n_u_ds) == (4, 0, 0)
    v = vslipsl()
    assert (v.n_q, v.n_u, v.n_u_ds) == (4, 3, 2)
    np.testing.assert_array_equal(v.p_default, m.p_default)


def test_every_preset_constructs() -> None:
    for name in presets("slip"):
        assert slip(name).n_q == 2
    for name in presets("slipsl"):
        slipsl(name)
        vslipsl(name)


def test_overrides_change_constants_and_default_p() -> None:
    m = slipsl(m_M=60.0, k0_ss=15500.0, L_thigh=0.6)
    assert m.mass == 70.0
    assert m.constants["I_swLeg"] == pytest.approx(7.0 * 0.36 / 12)
    assert m.p_default[0] == 15500.0
    assert slipsl(I_swLeg=0.5).constants["I_swLeg"] == 0.5


def test_symbolic_functions_take_p_last_and_are_differentiable() -> None:
    for m in (slip(), slipsl(), vslipsl()):
        assert m.fn.names()
        for name in m.fn.names():
            f = m.fn[name]
            assert f.name_in(f.n_in() - 1) == "p", name
            assert f.size1_in(f.n_in() - 1) == len(m.p_names)
    # symbolic use, as the collocation of issue 6 will: d qddot / d p
    m = slipsl()
    q, qd, p = ca.SX.sym("q", 4), ca.SX.sym("qd", 4), ca.SX.sym("p", 8)
    dq = ca.jacobian(m.fn.forward_dynamics(q, qd, 0.0, p), p)
    J = ca.Function("J", [q, qd, p], [dq])([0.0, 0.95, 4.6, 0.3], [0.5, 0.0, 0.0, 0.0], m.p_default)
    assert np.all(np.isfinite(np.asarray(J)))
    assert np.abs(np.asarray(J)).max() > 0


def test_numeric_p_argument_matches_rebuilt_model() -> None:
    m = slipsl()
    q, qd = np.array([0.05, 0.96, 4.5, 0.3]), np.array([0.6, 0.0, 0.5, 0.1])
    rebuilt = slipsl(k_swLeg=400.0, r0=0.23)
    expected = rebuilt.forward_dynamics(q, qd)
    np.testing.assert_allclose(
        m.forward_dynamics(q, qd, p=m.p_of(k_swLeg=400.0, r0=0.23)), expected
    )
    np.testing.assert_allclose(
        m.forward_dynamics(q, qd, p={"k_swLeg": 400.0, "r0": 0.23}), expected
    )
    vec = m.p_default.copy()
    vec[2], vec[6] = 400.0, 0.23
    np.testing.assert_allclose(m.forward_dynamics(q, qd, p=vec), expected)
    assert not np.allclose(m.forward_dynamics(q, qd), expected)


def test_batched_evaluation_equals_loop() -> None:
    m = slipsl()
    rng = np.random.default_rng(3)
    q = np.column_stack(
        [
            rng.uniform(-0.1, 0.1, 7),
            rng.uniform(0.9, 1.0, 7),
            rng.uniform(4.2, 5.2, 7),
            rng.uniform(0.2, 0.4, 7),
        ]
    )
    qd = rng.normal(size=(7, 4))
    batch = m.forward_dynamics(q, qd, 0.1)
    assert batch.shape == (7, 4)
    for i in range(7):
        np.testing.assert_allclose(batch[i], m.forward_dynamics(q[i], qd[i], 0.1))
    E = m.energy(q, qd, 0.1)
    assert E.shape == (7,)
    assert E[3] == pytest.approx(m.energy(q[3], qd[3], 0.1))
    pts = m.points(q)
    assert pts["swing_foot"].shape == (7, 2)


def test_points_geometry() -> None:
    m = slipsl()
    L = m.constants["L_thigh"]
    q = np.array([0.2, 0.9, 3 * np.pi / 2, 0.3])  # leg straight down
    pts = m.points(q, x_st=-0.1)
    np.testing.assert_allclose(pts["stance_foot"], [-0.1, 0.0])
    np.testing.assert_allclose(pts["hip"], [0.2, 0.9])
    np.testing.assert_allclose(pts["swing_leg_end"], [0.2, 0.9 - L], atol=1e-12)
    np.testing.assert_allclose(pts["swing_foot"], [0.2, 0.9 - L - 0.3], atol=1e-12)
    np.testing.assert_allclose(m.touchdown_guard(q), 0.9 - L - 0.3, atol=1e-12)
    c = m.constants
    y_com = (c["m_M"] * 0.9 + c["m_swLeg"] * (0.9 - L / 2) + c["m_swFoot"] * (0.9 - L - 0.3)) / 80
    np.testing.assert_allclose(pts["com"], [0.2, y_com], atol=1e-12)


def test_slip_touchdown_places_foot_at_angle_of_attack() -> None:
    m = slip(alpha0=math.radians(60.0), L0=1.0)
    q = np.array([0.3, math.sin(math.radians(60.0))])
    assert m.touchdown_guard(q) == pytest.approx(0.0, abs=1e-12)
    z, _zd, feet = m.touchdown(q, [1.0, -0.1], 0.0)
    np.testing.assert_allclose(feet, [0.3 + 0.5, 0.0])
    np.testing.assert_allclose(z, q)
    np.testing.assert_allclose(m.ds_leg_lengths(z, feet)[0], 1.0)


@pytest.mark.parametrize(
    ("factory", "kwargs", "needle"),
    [
        (slipsl, {"preset": "table_9_9"}, "table_9_9"),
        (slip, {"preset": "nope"}, "nope"),
        (slipsl, {"k0_sss": 1.0}, "k0_sss"),
        (slipsl, {"m_M": -70.0}, "m_M=-70.0"),
        (vslipsl, {"m_swFoot": 0.0}, "m_swFoot=0.0"),
        (slipsl, {"k_swLeg": -1.0}, "k_swLeg=-1.0"),
        (slip, {"k": -20.0}, "k=-20.0"),
        (slip, {"alpha0": 4.0}, "alpha0=4.0"),
        (slipsl, {"L0_ds": float("nan")}, "L0_ds=nan"),
        (slipsl, {"r0": "big"}, "r0='big'"),
    ],
)
def test_bad_construction_raises_one_line_input_error(factory, kwargs, needle) -> None:
    with pytest.raises(InputError) as info:
        factory(**kwargs)
    msg = str(info.value)
    assert needle in msg
    assert "\n" not in msg
    assert "allowed" in msg or "must be" in msg or "not a number" in msg


def test_unknown_preset_is_not_found() -> None:
    with pytest.raises(NotFoundError, match="allowed: table_2_1"):
        slipsl("table_2_2")


def test_bad_call_arguments_raise_input_error() -> None:
    m = slipsl()
    q, qd = np.array([0, 0.9, 4.7, 0.3]), np.zeros(4)
    with pytest.raises(InputError, match="8"):
        m.forward_dynamics(q, qd, p=[1.0, 2.0])
    with pytest.raises(InputError, match="k0_sss"):
        m.p_of(k0_sss=1.0)
    with pytest.raises(InputError, match="vslipsl"):
        m.forward_dynamics(q, qd, u=[0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="shape"):
        m.forward_dynamics(q[:3], qd)
    with pytest.raises(InputError, match="slip, slipsl, vslipsl"):
        presets("five_link")


@pytest.mark.parametrize("names", ["slip, slipsl", "slipsl, slip", "vslipsl, slip"])
def test_slip_factory_callable_in_any_import_order(names: str) -> None:
    """`bipedcli.models.slip` is also a submodule name; the factory must still work."""
    code = (
        f"from bipedcli.models import {names}\n"
        "m = slip(k=15000.0)\n"
        "assert type(m).__name__ == 'SLIPModel', type(m)\n"
        "from bipedcli.models import slipsl\n"
        "assert type(slipsl()).__name__ == 'SLIPSLModel'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_models_pickle_for_worker_processes() -> None:
    import pickle

    q, qd = np.array([0.0, 0.95, 4.6, 0.3]), np.array([0.5, 0.0, 0.3, 0.0])
    for m in (slipsl(m_M=60.0), vslipsl(k0_ss=15100.0)):
        m2 = pickle.loads(pickle.dumps(m))
        assert type(m2) is type(m)
        assert m2.constants == m.constants
        np.testing.assert_array_equal(m2.forward_dynamics(q, qd), m.forward_dynamics(q, qd))
    s2 = pickle.loads(pickle.dumps(slip(k=1234.0)))
    assert s2.p_default[s2.p_names.index("k")] == 1234.0


def test_public_methods_documented_and_backed_by_symbolic_functions() -> None:
    import inspect

    for m in (slip(), slipsl(), vslipsl()):
        fn_names = set(m.fn.names())
        for name, meth in inspect.getmembers(type(m), inspect.isfunction):
            if name.startswith("_") or name in {"p_of", "spec"}:
                continue
            doc = meth.__doc__ or ""
            assert "Parameters" in doc and "Returns" in doc, f"{m.name}.{name} undocumented"
            if name in {"ds_input_matrix", "stiffness_input_matrix"} and not m.variable_stiffness:
                with pytest.raises(InputError, match="vslipsl"):
                    getattr(m, name)(np.zeros(m.n_q if name[0] == "s" else 2), np.zeros(2))
                continue
            assert name in fn_names, f"{m.name}.{name} has no m.fn.{name}"
        spec = m.spec()
        assert spec["model"] == m.name and set(spec["p"]) == set(m.p_names)
