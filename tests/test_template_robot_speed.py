"""The template-driven robots' faster engines equal the previous ones (issue 18).

* task-fl: the allocation QPs in generated code (:mod:`bipedcli.control.qp_enum`) and the
  closed loop as one compiled Dormand–Prince step (:mod:`bipedcli.simulate.tracking_fns`)
  against the Python allocation with SciPy's RK45 (``compiled_allocation=False``);
* the robot on VSLIP-SL and vs-ba: the VSLIP-SL controller through generated C against
  CasADi's interpreter (``VSLIPSLController(compiled=False)``).

Short runs of the shipped gaits (timings live in bench/bench_template_robots.py).
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from bipedcli.control.qp_enum import enumerate_qp
from bipedcli.control.task_fl import qp_small
from bipedcli.store import open_library


@pytest.mark.parametrize(("n", "m", "max_active", "least"), [(2, 14, 2, 300), (5, 13, 1, 20),
                                                            (5, 13, 2, 100)])
def test_enumerated_qp_is_the_exact_minimizer_or_says_it_is_not(n: int, m: int,
                                                                max_active: int, least: int):
    """Where the enumeration claims a solution it is qp_small's to 1e-9; in two variables
    with pairs it claims every feasible QP and no infeasible one."""
    H, g = ca.SX.sym("H", n, n), ca.SX.sym("g", n)
    G, h = ca.SX.sym("G", m, n), ca.SX.sym("h", m)
    f = ca.Function("f", [H, g, G, h], list(enumerate_qp(H, g, G, h,
                                                            max_active=max_active)))
    rng = np.random.default_rng(3)
    claimed = 0
    for _ in range(400):
        A = rng.normal(size=(n, n))
        HH, gg = A @ A.T + 0.1 * np.eye(n), 3 * rng.normal(size=n)
        GG, hh = rng.normal(size=(m, n)), rng.normal(size=m) + 2.0
        z_ref = qp_small(HH, gg, GG, hh)
        z, ok = (np.asarray(v).ravel() for v in f(HH, gg, GG, hh))
        if ok[0] == 1:
            claimed += 1
            assert z_ref is not None
            assert np.max(np.abs(z - z_ref)) <= 1e-9 * (1 + np.max(np.abs(z_ref)))
        elif n == 2:
            assert z_ref is None  # two variables: a vertex is two rows
    assert claimed >= least


def _taskfl(gait: str, duration: float, compiled: bool):
    from bipedcli.models import five_link
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.tracking import SlipslReference, TrackingLoop, prepare_taskfl

    req = RunRequest(gait=gait, controller="task-fl", duration=duration, torque_limit=200.0)
    _, entry, settings, options = prepare_taskfl(req, open_library())
    loop = TrackingLoop(five_link(preset="table_2_3", actuation="full"),
                        SlipslReference(entry), settings, options,
                        compiled_allocation=compiled)
    return loop, loop.run(duration)


def test_taskfl_cli_run_equals_the_previous_engine(shipped_library, tmp_library, run_cli):
    """``simulate slipsl-A --controller task-fl`` (compiled step) and the previous engine:
    same outcome and events, states within 1e-9 (measured 6e-13 over 10 s)."""
    res = run_cli("--library", str(tmp_library), "--json", "simulate", "slipsl-A",
                  "--controller", "task-fl", "--duration", "0.6")
    assert res.exit_code == 0, res.output
    entry = open_library(tmp_library).get(json.loads(res.stdout)["id"])
    loop, old = _taskfl("slipsl-A", 0.6, compiled=False)
    assert loop.alloc_counts["python"] > 0 and not loop.compiled_step
    assert entry.metrics["outcome"] == "walked" and old.walked
    assert [e["name"] for e in entry.meta["events"]] == [e["name"] for e in old.events]
    np.testing.assert_allclose([e["t"] for e in entry.meta["events"]],
                               [e["t"] for e in old.events], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(entry.array("t"), old.sim.t)
    np.testing.assert_allclose(entry.array("x"), old.sim.x, rtol=0, atol=1e-9)


def test_taskfl_compiled_step_runs_compiled_and_matches(shipped_library):
    """Every Dormand–Prince attempt of the slow trajectory-A walk is one compiled call, and
    the walk is the previous engine's."""
    new_loop, new = _taskfl("slipsl-A-slow", 0.6, compiled=True)
    _, old = _taskfl("slipsl-A-slow", 0.6, compiled=False)
    assert new_loop.compiled_step and new_loop.step_counts["compiled"] > 100
    assert new_loop.step_counts["python"] == 0
    assert new.sim.outcome == old.sim.outcome
    np.testing.assert_allclose(new.sim.x, old.sim.x, rtol=0, atol=1e-9)


def test_taskfl_python_fallback_keeps_the_outcome(shipped_library):
    """On slipsl-ch3 some allocations need two active rows: those attempts are redone in
    Python, and the run is the previous one within the previous engine's own round-off
    sensitivity (a 1e-13 change of the initial state moves it by 1e-3 there)."""
    new_loop, new = _taskfl("slipsl-ch3", 0.8, compiled=True)
    _, old = _taskfl("slipsl-ch3", 0.8, compiled=False)
    assert new_loop.step_counts["python"] > 0 and new_loop.step_counts["compiled"] > 0
    assert new.sim.outcome == old.sim.outcome
    assert [e["name"] for e in new.events] == [e["name"] for e in old.events]
    np.testing.assert_allclose([e["t"] for e in new.events], [e["t"] for e in old.events],
                               rtol=0, atol=1e-4)
    n = min(new.sim.t.size, old.sim.t.size)
    assert np.max(np.abs(new.sim.x[:n] - old.sim.x[:n])) < 1e-2


@pytest.mark.parametrize(("controller", "gait"), [("vslipsl", "slipsl-ch3"),
                                                  ("vs-ba", "slipsl-vsba")])
def test_robots_on_vslipsl_compiled_controller_is_bit_identical(shipped_library,
                                                                 controller: str, gait: str):
    """The VSLIP-SL controller through generated C gives the interpreter's run exactly."""
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import RunRequest

    if controller == "vslipsl":
        from bipedcli.simulate.vslipsl_robot import RobotLoop as Loop
        from bipedcli.simulate.vslipsl_robot import prepare_vslipsl_robot as prepare
    else:
        from bipedcli.simulate.vsba_robot import VSBALoop as Loop
        from bipedcli.simulate.vsba_robot import prepare_vsba as prepare
    prep = prepare(RunRequest(gait=gait, controller=controller, duration=0.25,
                              torque_limit=200.0), open_library())
    ref = NaturalReference(result_from_entry(prep.gait))
    runs = []
    for compiled in (False, True):
        loop = Loop(ref, prep.settings)
        loop.ctrl.compiled = compiled
        runs.append(loop.run(0.25, prep.pushes))
    assert runs[0].walked and runs[1].walked
    for key in ("t", "x", "u", "u_template"):
        np.testing.assert_array_equal(runs[0].samples[key], runs[1].samples[key])


def test_vsba_contact_qp_in_generated_code_matches_python(shipped_library):
    """vs-ba with contact limits: the contact QP through the enumeration (Python only where
    it needs two active rows) gives the Python QP's run to round-off."""
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.vsba_robot import VSBALoop, prepare_vsba

    prep = prepare_vsba(RunRequest(gait="slipsl-vsba", controller="vs-ba", duration=0.3,
                                   torque_limit=200.0, contact_limits=True,
                                   ds_control="pd-gravity"), open_library())
    ref = NaturalReference(result_from_entry(prep.gait))
    runs, wrapped = [], []
    for compiled in (False, True):
        loop = VSBALoop(ref, prep.settings)
        fns = [fn for fn in loop._rhs.values() if hasattr(fn, "alloc")]
        for fn in fns:
            fn.compiled = compiled
        wrapped.append(len(fns))
        runs.append(loop.run(0.3, prep.pushes))
    assert wrapped[0] > 0 and runs[0].walked == runs[1].walked
    np.testing.assert_allclose(runs[1].samples["x"], runs[0].samples["x"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[1].samples["u"], runs[0].samples["u"], rtol=0, atol=1e-6)
