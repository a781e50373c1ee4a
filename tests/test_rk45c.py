"""``RK45C``: SciPy RK45's step control around a one-call (compiled) Dormand–Prince step.

Checks it against ``scipy.integrate.RK45`` step by step and through the hybrid engine with
events (to round-off), the compiled closed loop against the default path on a shipped gait,
and that a bad method name is refused clearly.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import RK45

from bipedcli.codegen import compile_function
from bipedcli.errors import InputError
from bipedcli.simulate import Event, HybridSystem, Mode, SimOptions, simulate
from bipedcli.simulate.dopri import dopri_step_function
from bipedcli.simulate.rk45c import RK45C, numpy_stepper

G = 9.81


def _pendulum_casadi() -> ca.Function:
    """Damped, driven pendulum ``rhs(t, x, P)``, P = (g/l, damping, drive amplitude)."""
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2)
    P = ca.SX.sym("P", 3)
    xdot = ca.vertcat(x[1], -P[0] * ca.sin(x[0]) - P[1] * x[1] + P[2] * ca.cos(2.0 * t))
    return ca.Function("rk45c_test_pendulum", [t, x, P], [xdot], ["t", "x", "P"], ["xdot"])


PARAMS = np.array([G, 0.3, 2.0])


def _np_rhs(t: float, x: np.ndarray) -> np.ndarray:
    return np.array([x[1], -PARAMS[0] * math.sin(x[0]) - PARAMS[1] * x[1]
                     + PARAMS[2] * math.cos(2.0 * t)])


@pytest.fixture(scope="module")
def compiled_step():
    """The compiled Dormand–Prince step of the test pendulum (a CompiledFunction)."""
    return compile_function(dopri_step_function(_pendulum_casadi()))


def _stepper_factory(step_fn):
    """``Mode.stepper`` of the test pendulum on its compiled step."""

    def factory(rtol: float, atol: float, w: np.ndarray):
        tol = np.array([rtol, atol])

        def step(t, x, f, h):
            x_new, K, Q, err = step_fn(t, x, f, h, PARAMS, tol)
            return x_new, K.T, Q.T, float(np.reshape(err, -1)[0])

        return step

    return factory


def _trace(solver, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ts, ys, dense = [solver.t], [solver.y.copy()], []
    while solver.status == "running" and solver.t < t_end:
        solver.step()
        ts.append(solver.t)
        ys.append(solver.y.copy())
        dense.append(solver.dense_output()(0.5 * (solver.t_old + solver.t)))
    return np.array(ts), np.array(ys), np.array(dense)


@pytest.mark.parametrize("which", ["compiled", "numpy"])
def test_steps_match_scipy_rk45(compiled_step, which):
    """Same accepted steps (times, states, dense output) as SciPy's RK45, to round-off."""
    kw = {"rtol": 1e-6, "atol": 1e-8, "max_step": 0.5}
    x0 = np.array([2.5, 0.0])
    ref = RK45(_np_rhs, 0.0, x0, 20.0, **kw)
    stepper = (_stepper_factory(compiled_step)(kw["rtol"], kw["atol"], np.zeros(2))
               if which == "compiled" else None)
    new = RK45C(_np_rhs, 0.0, x0, 20.0, stepper=stepper, **kw)
    t_ref, y_ref, d_ref = _trace(ref, 20.0)
    t_new, y_new, d_new = _trace(new, 20.0)
    assert ref.status == new.status == "finished"
    assert t_new.size == t_ref.size > 100  # every step accepted and rejected alike
    assert new.nfev == ref.nfev
    # the compiled step rounds differently; the error estimate (a sum with heavy
    # cancellation) amplifies that to ~1e-11 relative in the step sizes
    tol = 1e-13 if which == "numpy" else 1e-9
    np.testing.assert_allclose(t_new, t_ref, rtol=0, atol=tol)
    np.testing.assert_allclose(y_new, y_ref, rtol=0, atol=tol)
    np.testing.assert_allclose(d_new, d_ref, rtol=0, atol=tol)


def _system(stepper) -> HybridSystem:
    """Pendulum with a section event (x0 = 0 moving up) and a stop at 12 rad total swing."""
    events = [
        Event("section", lambda t, x, w: x[0], "record", 1.0),
        Event("apex", lambda t, x, w: x[1], "record", -1.0),
        Event("over", lambda t, x, w: x[0] - 12.0, "stop", 1.0),
    ]
    return HybridSystem([Mode("swing", lambda t, x, w: _np_rhs(t, x), events,
                              stepper=stepper)])


def test_engine_with_events_matches_rk45(compiled_step):
    """Through the hybrid engine: same steps, same events at the same times, same samples."""
    out = {}
    for method in ("RK45", "RK45C"):
        sysm = _system(_stepper_factory(compiled_step))
        out[method] = simulate(sysm, "swing", [2.5, 0.0], 15.0, method=method, rtol=1e-7,
                               atol=1e-9, max_step=math.inf, output_dt=0.01)
    a, b = out["RK45"], out["RK45C"]
    assert len(a.events) > 10
    assert [e.name for e in a.events] == [e.name for e in b.events]
    np.testing.assert_allclose([e.t for e in b.events], [e.t for e in a.events], rtol=0,
                               atol=1e-9)
    assert (a.stats.n_steps, a.stats.nfev) == (b.stats.n_steps, b.stats.nfev)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-8)


def test_rk45c_without_a_stepper_falls_back_to_numpy():
    """A mode without ``stepper`` runs RK45C on its right-hand side (SciPy's arithmetic)."""
    a = simulate(_system(None), "swing", [2.5, 0.0], 5.0, method="RK45", rtol=1e-7, atol=1e-9)
    b = simulate(_system(None), "swing", [2.5, 0.0], 5.0, method="RK45C", rtol=1e-7, atol=1e-9)
    assert a.stats.n_steps == b.stats.n_steps
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)


def test_unknown_method_rejected_with_allowed_list():
    with pytest.raises(InputError, match=r"'RK45X' is unknown; allowed: .*RK45C"):
        SimOptions(method="RK45X")
    assert SimOptions(method="RK45C").describe()["method"] == "RK45C"


def test_closed_loop_on_shipped_gait_matches_rk45(shipped_library):
    """ch6-ba, phase controller, 3 s: the default (RK45C) and SciPy's RK45 take the same
    steps and events; outcome the same, metrics to 1e-6."""
    from bipedcli.simulate.runs import RunRequest, prepare, run_metrics
    from bipedcli.simulate.walker import ClosedLoop
    from bipedcli.store import open_library

    lib = open_library(shipped_library)
    out = {}
    for method in ("RK45", None):
        prep = prepare(RunRequest(gait="ch6-ba", controller="phase", duration=3.0,
                                  method=method), lib)
        cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain,
                        options=prep.options)
        wr = cl.run(3.0)
        out[method] = (wr, run_metrics(prep, wr, cl.samples(wr)))
    assert prep.options.method == "RK45C"  # the default
    (wa, ma), (wb, mb) = out["RK45"], out[None]
    assert wa.walked and wb.walked
    sa, sb = wa.sim.stats, wb.sim.stats
    assert (sa.n_steps, sa.nfev, sa.n_segments) == (sb.n_steps, sb.nfev, sb.n_segments)
    assert [e.name for e in wa.sim.events] == [e.name for e in wb.sim.events]
    np.testing.assert_allclose([e.t for e in wb.sim.events], [e.t for e in wa.sim.events],
                               rtol=0, atol=1e-9)
    for key in ("steps", "distance", "avg_speed", "sr", "cot", "tracking_rms"):
        assert mb[key] == pytest.approx(ma[key], rel=1e-6, abs=1e-12), key


def test_bad_rhs_shape_rejected():
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2)
    with pytest.raises(ValueError, match="must be"):
        dopri_step_function(ca.Function("f", [t, x], [x]))


def test_numpy_stepper_error_norm_is_scipys():
    """The stepper's error norm is SciPy's scaled RMS of h K^T E."""
    y, h = np.array([0.3, -1.0]), 0.05
    f = _np_rhs(0.0, y)
    y_new, K, _, err = numpy_stepper(_np_rhs, 1e-6, 1e-8)(0.0, y, f, h)
    ref = RK45(_np_rhs, 0.0, y, 1.0, rtol=1e-6, atol=1e-8, first_step=h)
    ref.step()
    np.testing.assert_array_equal(y_new, ref.y)
    np.testing.assert_array_equal(K, ref.K)
    scale = 1e-8 + np.maximum(np.abs(y), np.abs(y_new)) * 1e-6
    expect = np.linalg.norm(K.T.dot(RK45.E) * h / scale) / math.sqrt(2)
    assert err == pytest.approx(expect, rel=1e-14)
