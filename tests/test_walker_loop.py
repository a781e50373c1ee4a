"""The compiled closed loop (walker_loop.c) against the Python hybrid engine.

Both integrate the same problem with the same method (RK45C) and tolerances; the compiled
loop differs only in the summation order of the dense output and the first-step RMS norms,
so results agree to round-off: same outcome, same events, event times and samples within
1e-9 on 2 s shipped-gait runs (flat, rough, soft, push, thesis settings, FF+PD, a fall).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bipedcli.simulate.walker import ClosedLoop


def _pair(gait: str, controller: str, duration: float = 2.0, **kw):
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.store import open_library

    prep = prepare(RunRequest(gait=gait, controller=controller, duration=duration, **kw),
                   open_library())
    ground = (prep.request.k, prep.request.d) if prep.request.ground == "soft" else None
    out = {}
    for engine in ("python", "compiled"):
        cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                        prep.options, prep.request.limits, ground=ground, engine=engine)
        out[engine] = cl.run(duration)
    return out["python"], out["compiled"]


def _assert_equivalent(old, new, tol: float = 1e-9) -> None:
    assert new.info["engine"] == "compiled" and old.info["engine"] == "python"
    assert (new.fall, new.sim.outcome, new.info["fall_rule"]) == (
        old.fall, old.sim.outcome, old.info["fall_rule"])
    assert [e.name for e in new.sim.events] == [e.name for e in old.sim.events]
    t_old = np.array([e.t for e in old.sim.events])
    t_new = np.array([e.t for e in new.sim.events])
    np.testing.assert_allclose(t_new, t_old, rtol=0, atol=tol)
    assert [e.info for e in new.sim.events if e.name == "knot"][:50] == [
        e.info for e in old.sim.events if e.name == "knot"][:50]
    assert new.sim.x.shape == old.sim.x.shape
    np.testing.assert_allclose(new.sim.x, old.sim.x, rtol=0, atol=tol)
    assert new.sim.stats.n_steps == old.sim.stats.n_steps
    assert new.sim.stats.nfev == old.sim.stats.nfev
    assert [s.t for s in new.steps] == pytest.approx([s.t for s in old.steps], abs=tol)


@pytest.mark.slow
@pytest.mark.parametrize("kw", [
    {}, {"terrain": "rough", "delta": 0.02, "seed": 0},
    # soft ground with the torso outputs: there both engines make the same step-size
    # decisions; with the joint outputs one rejects a step the other accepts after the first
    # touch-down, and the loop amplifies it (test_phase_outputs checks that case)
    {"ground": "soft", "k": 90e3, "d": 10.0, "phase_outputs": "torso"},
    {"pushes": ("1.0:1.1:150:0",)},
    {"rtol": 1e-8, "atol": 1e-8, "max_step": 1e-3},
], ids=["flat", "rough", "soft", "push", "thesis-settings"])
def test_phase_runs_match_the_python_engine(shipped_library, kw):
    old, new = _pair("ch6-ba", "phase", **kw)
    assert sum(e.name == "knot" for e in new.sim.events) > 100  # knots handled in C
    assert sum(e.name == "touchdown" for e in new.sim.events) >= 3
    _assert_equivalent(old, new)


@pytest.mark.slow
def test_ffpd_run_with_vlo_records_matches(shipped_library):
    old, new = _pair("ch4-min-sr-ba", "ffpd")
    assert any(e.name == "vlo" and e.kind == "record" for e in new.sim.events)
    _assert_equivalent(old, new)


@pytest.mark.slow
def test_a_fall_is_the_same_fall(shipped_library):
    old, new = _pair("ch6-ba", "phase", duration=3.0, pushes=("1.0:1.2:-400:0",))
    assert old.fall is not None  # the push is strong enough to make it fall
    _assert_equivalent(old, new)
    assert new.sim.events[-1].kind == "stop"


def test_unsupported_configurations_fall_back_to_python(shipped_library, monkeypatch):
    from bipedcli.simulate import walker_loop
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.store import open_library

    lib = open_library()

    def loop(**kw):
        prep = prepare(RunRequest(gait="ch6-ba", controller="phase", duration=0.3, **kw), lib)
        return ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                          prep.options)

    assert walker_loop.unsupported(loop()) is None
    assert "method RK45" in walker_loop.unsupported(loop(method="RK45"))
    stepped = loop(terrain="steps", step_edges=(0.6,), step_heights=(-0.02,))
    assert "terrain" in walker_loop.unsupported(stepped)
    assert stepped.run(0.3).info["engine"] == "python"
    monkeypatch.setenv("BIPEDCLI_ENGINE", "python")
    assert loop().run(0.3).info["engine"] == "python"
    with pytest.raises(Exception, match="engine='c' unknown; allowed: compiled, python"):
        prep = prepare(RunRequest(gait="ch6-ba", controller="phase", duration=0.3), lib)
        ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, engine="c")


def test_cli_run_records_the_engine(shipped_library, run_cli):
    res = run_cli("simulate", "ch6-ba", "--duration", "1", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    run_id = data["id"]
    shown = run_cli("library", "show", run_id, "--json")
    assert shown.exit_code == 0, shown.output
    assert json.loads(shown.output)["solver"]["engine"] == "compiled"


@pytest.mark.parametrize("kw", [{}, {"ground": "soft", "k": 90e3, "d": 10.0}],
                         ids=["rigid", "soft"])
def test_batch_samples_equal_the_python_loop_bit_for_bit(shipped_library, kw):
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.store import open_library

    prep = prepare(RunRequest(gait="ch6-ba", controller="phase", duration=1.0, **kw),
                   open_library())
    ground = (prep.request.k, prep.request.d) if prep.request.ground == "soft" else None
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, ground=ground,
                    engine="compiled")
    wr = cl.run(1.0)
    fast = cl.samples(wr)
    cl.engine = "python"
    slow = cl.samples(wr)
    assert fast.keys() == slow.keys()
    for key in fast:
        np.testing.assert_array_equal(fast[key], slow[key], err_msg=key)
