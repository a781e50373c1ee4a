"""The template-driven robots' faster engines equal the previous ones (issue 18).

* task-fl: the allocation QPs in generated code (:mod:`bipedcli.control.qp_enum`) and the
  closed loop as one compiled Dormand–Prince step (:mod:`bipedcli.simulate.tracking_fns`)
  against the Python allocation with SciPy's RK45 (``compiled_allocation=False``);
* the robot on VSLIP-SL and vs-ba: the VSLIP-SL controller through generated C against
  CasADi's interpreter (``VSLIPSLController(compiled=False)``), and the whole control period
  in one generated-C call (:mod:`bipedcli.simulate.vslipsl_fns`, :mod:`~.vsba_fns`) against
  the Python loop (``BIPEDCLI_ENGINE=python``) through the CLI.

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
        loop.compiled_loop = False  # the Python loop: the controller is what differs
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


# ---------------------------------------------------------------------- fused control periods
@pytest.fixture(scope="module")
def fused_built(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Compile the fused periods of both loops once (about 20 s each with a cold cache, so
    that the tests below time only their runs)."""
    import os

    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.vsba_robot import VSBALoop, prepare_vsba
    from bipedcli.simulate.vslipsl_robot import RobotLoop, prepare_vslipsl_robot
    from bipedcli.store.paths import shipped_library_path

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE",
                                                   str(tmp_path_factory.mktemp("cache"))))
        mp.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
        mp.setenv("HOME", str(tmp_path_factory.mktemp("home")))
        lib = open_library(tmp_path_factory.mktemp("fusedlib") / "lib")
        assert shipped_library_path() is not None
        for Loop, prepare, ctl, gait in ((RobotLoop, prepare_vslipsl_robot, "vslipsl",
                                          "slipsl-ch3"),
                                         (VSBALoop, prepare_vsba, "vs-ba", "slipsl-vsba")):
            prep = prepare(RunRequest(gait=gait, controller=ctl, duration=0.1,
                                      torque_limit=200.0), lib)
            Loop(NaturalReference(result_from_entry(prep.gait)), prep.settings
                 )._fused_functions()


def _assert_same_run(new, old, names: tuple[str, ...], rtol: float = 1e-6) -> None:
    """Same outcome, fall reason, steps and events (times within 1e-9 s); datasets equal to
    ``rtol`` relative to their own scale; the physical metrics too."""
    for key in ("outcome", "fall_reason", "steps", "double_stance_fraction"):
        if key in old.metrics:
            assert new.metrics[key] == old.metrics[key], key
    ev_new, ev_old = new.meta["events"], old.meta["events"]
    assert [e["name"] for e in ev_new] == [e["name"] for e in ev_old]
    np.testing.assert_allclose([e["t"] for e in ev_new], [e["t"] for e in ev_old],
                               rtol=0, atol=1e-9)
    for name in ("t", *names):
        a, b = new.array(name), old.array(name)
        assert a.shape == b.shape, name
        scale = max(float(np.nanmax(np.abs(b))), 1e-12) if b.size else 1.0
        np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale, err_msg=name)
    for key in ("distance", "cot", "sr", "max_abs_u", "tracking_rms", "t_end"):
        if key in old.metrics:
            np.testing.assert_allclose(new.metrics[key], old.metrics[key], rtol=rtol,
                                       atol=1e-12, err_msg=key)


def test_vslipsl_fused_period_equals_the_python_loop(shipped_library, fused_built,
                                                     simulate_both_engines):
    """The robot on VSLIP-SL (slipsl-ch3: touch-down at 0.94 s, lift-off at 1.24 s): the
    fused control period and the Python loop give the same run (measured: states to 3e-14,
    torques to 2e-10 relative)."""
    new, old = simulate_both_engines("slipsl-ch3",
                                 "--controller", "vslipsl", "--duration", "1.35")
    assert old.metrics["outcome"] == "walked"
    assert [e["name"] for e in old.meta["events"]] == ["touchdown", "liftoff"]
    _assert_same_run(new, old, ("x", "u", "grf_stance", "grf_front", "q_ref", "qd_ref",
                                "qdd_ref", "zmp", "com", "swing_foot"))


def test_vslipsl_fused_period_keeps_a_fall(shipped_library, fused_built,
                                           simulate_both_engines):
    """slipsl-A under --controller vslipsl falls (front foot pulled in double stance at
    0.2 s) with either engine, at the same instant for the same reason."""
    new, old = simulate_both_engines("slipsl-A",
                                 "--controller", "vslipsl", "--duration", "0.5")
    assert old.metrics["outcome"] == "fell"
    _assert_same_run(new, old, ("x", "u", "grf_stance", "q_ref"))


@pytest.mark.parametrize("extra", [(), ("--no-stiffness-control", "--push", "0.2:0.3:-100:0")],
                         ids=["stiffness-control", "no-stiffness-control-push"])
def test_vsba_fused_period_equals_the_python_loop(shipped_library, fused_built,
                                                  simulate_both_engines, extra):
    """vs-ba on slipsl-vsba with and without stiffness control (the latter with a 100 N
    push): the fused control period and the Python loop give the same run (a touch-down at
    0.52 s, the controller's and the foot's lift-off at 0.89 s)."""
    new, old = simulate_both_engines("slipsl-vsba",
                                 "--controller", "vs-ba", "--duration", "1.0", *extra)
    assert old.metrics["outcome"] == "walked"
    if extra:
        assert np.all(old.array("u_ba") == 0)
        assert any(e["name"] == "push_start" for e in old.meta["events"])
    else:
        assert np.max(np.abs(old.array("u_ba"))) > 0
    _assert_same_run(new, old, ("x", "u", "u_ba", "p_ratio", "tau_spring", "grf_stance",
                                "grf_rear", "q_ref", "qd_ref", "error", "com"))


def test_fused_periods_run_compiled_and_fall_back_per_period(shipped_library, fused_built):
    """Almost every period of a vs-ba walk is one compiled call; the first after a lift-off
    (no encoder warm start) and any whose solver leaves the unrolled iterations run in
    Python, and the run is still the Python loop's."""
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.vsba_robot import VSBALoop, prepare_vsba

    # the first chapter 7 gait lifts off within the first second (0.61 s single stance)
    prep = prepare_vsba(RunRequest(gait="slipsl-vsba-first", controller="vs-ba", duration=1.0,
                                   torque_limit=200.0), open_library())
    ref = NaturalReference(result_from_entry(prep.gait))
    loops, runs = [], []
    for fused in (True, False):
        loop = VSBALoop(ref, prep.settings)
        loop.compiled_loop = fused
        runs.append(loop.run(1.0, prep.pushes))
        loops.append(loop)
    counts = loops[0].tick_counts
    assert counts["compiled"] > 0.95 * 1000 and counts["python"] >= 2
    assert loops[1].tick_counts == {"compiled": 0, "python": 0}
    assert sum(e["name"] == "liftoff" for e in runs[0].events) >= 1
    np.testing.assert_allclose(runs[0].samples["x"], runs[1].samples["x"], rtol=0, atol=1e-9)


def test_unrolled_solvers_follow_the_python_ones(shipped_library):
    """The unrolled natural-trajectory lookup, reference jets and encoder are the Python
    code's to round-off, and flag what they cannot follow."""
    import casadi as ca

    from bipedcli.control import encdec_fns as ef
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.vslipsl_robot import RobotLoop, natural_state, prepare_vslipsl_robot

    prep = prepare_vslipsl_robot(RunRequest(gait="slipsl-ch3", controller="vslipsl",
                                            duration=0.1, torque_limit=200.0), open_library())
    ref = NaturalReference(result_from_entry(prep.gait))
    loop = RobotLoop(ref, prep.settings)
    gs = ef.GaitSymbols(ref)
    gait = gs.values(ref, {})
    x = ca.SX.sym("x")
    for name, path, sym in (("ss", ref.ss_path, gs.ss), ("ds", ref.ds_path, gs.ds)):
        st, val, ok = ef.path_point(sym, x)
        f = ca.Function("f", [x, gs.sym], [st, ef.reference_jet(gs, name, x, val), ok])
        for xv in np.linspace(path.lo - 0.05, path.hi + 0.05, 41):
            a, b, o = (np.asarray(v).ravel() for v in f(xv, gait))
            assert o[0] == 1
            np.testing.assert_allclose(a, natural_state(path, xv), rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(b, ref._eval(name, xv), rtol=1e-9, atol=1e-12)
    ed = loop.ed
    x0 = loop.initial_state()
    q, qd, warm = ca.SX.sym("q", 5), ca.SX.sym("qd", 5), ca.SX.sym("w", 4)
    fe = ca.Function("fe", [q, qd, warm, gs.sym], list(ef.encode(ed, gs.p, q, qd, warm)))
    qb0, _ = ed.encode(x0[:5], x0[5:])
    flags = []
    for shift in (1e-4, 1e-3, 1e-2, 0.1, 0.3, 1.0, 3.0):
        ed._qbar_prev = qb0 + shift
        qb, qbd, ok, its = (np.asarray(v).ravel() for v in fe(x0[:5], x0[5:], qb0 + shift,
                                                               gait))
        qb_py, qbd_py = ed.encode(x0[:5], x0[5:])
        flags.append(bool(ok[0]))
        if ok[0]:  # the Python solver's iterations, so its solution
            assert int(its[0]) == ed.last_iterations["encode"] <= ef.LM_ITER
            np.testing.assert_allclose(qb, qb_py, rtol=0, atol=1e-13)
            np.testing.assert_allclose(qbd, qbd_py, rtol=0, atol=1e-11)
        else:  # the Python solver needed more iterations (or rejected a step)
            assert ed.last_iterations["encode"] >= ef.LM_ITER
    assert flags[0] and not all(flags)


def test_levenberg_marquardt_fold_is_the_python_solver(shipped_library):
    """The decoder's Levenberg-Marquardt as a fold of trial steps in generated code (used in
    the periods the fused loops leave to Python) is the Python solver: the same iterations
    where it converges; on unreachable targets (50 iterations, rejected steps) the same
    least-squares point, the iteration count equal unless the steps' cost changes there are
    round-off (measured 15 against 19, the points 9e-9 apart)."""
    from bipedcli.codegen import compile_functions
    from bipedcli.control import encdec_fns as ef
    from bipedcli.control.encdec import EncoderDecoder, levenberg_marquardt

    ed = EncoderDecoder()
    fold = compile_functions([ef.lm_machine(ed._dec_res.function, ed.tol)])[0]
    q = np.array([0.1, -0.1, 0.1, 0.3, 0.0])
    pos = np.asarray(ed._robot_kin.fast(q, np.zeros(5))[0]).ravel().copy()
    rng = np.random.default_rng(0)
    unconverged = matched = 0
    for k in range(10):
        target = np.concatenate([pos + (0.01 if k < 5 else 0.4) * rng.normal(size=4), [0.0]])
        q0 = q + 0.05 * rng.normal(size=5)

        def fun(x, target=target):
            F, J = ed._dec_res.fast(x, target)
            return F.ravel().copy(), J.copy()

        x_py, it_py, r_py = levenberg_marquardt(fun, q0, ed.tol)
        x, it, r, done = (np.asarray(v).ravel() for v in fold(q0, target))
        assert done[0] == 1
        if r_py < 1e-9:
            assert int(it[0]) == it_py
            np.testing.assert_allclose(x, x_py, rtol=0, atol=1e-13)
        else:
            unconverged += 1
            matched += int(it[0]) == it_py
            np.testing.assert_allclose(x, x_py, rtol=0, atol=1e-7)
            np.testing.assert_allclose(r[0], r_py, rtol=1e-7)
    assert unconverged >= 5 and matched >= 4
