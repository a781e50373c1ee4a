"""The template loop's compiled engine equals the previous Python one (issue "scale").

``bipedcli simulate <slipsl-gait> --model vslipsl|slipsl`` with the reference lookup inside
the compiled right-hand side and RK45 as RK45C on a compiled Dormand–Prince step
(:mod:`bipedcli.simulate.template_fns`) against ``BIPEDCLI_ENGINE=python`` (the lookup in
Python, SciPy's RK45): same run id, outcome, events and states; and the template lift-off
map's Jacobian (the Floquet multipliers) from both. Timings: bench/bench_template.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from bipedcli.store import open_library


@pytest.fixture(scope="module")
def template_fns_built(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Compile both templates' functions once (about 6 s and 3 s with a cold cache), so that
    the tests below time only their runs."""
    import os

    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.simulate.template import TemplateLoop
    from bipedcli.store.paths import shipped_library_path

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE",
                                                   str(tmp_path_factory.mktemp("cache"))))
        mp.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
        mp.delenv("BIPEDCLI_ENGINE", raising=False)
        ref = NaturalReference(result_from_entry(
            find_gait(open_library(shipped_library_path()), "slipsl-A")))
        for model in ("vslipsl", "slipsl"):
            assert TemplateLoop(ref, model).engine == "compiled"


@pytest.mark.parametrize("model", ["vslipsl", "slipsl"])
def test_template_run_with_a_push_equals_the_python_engine(shipped_library,
                                                           template_fns_built,
                                                           simulate_both_engines, model):
    """slipsl-A, 2.3 s with the 50 N push at 2.0-2.1 s: same outcome, steps and events
    (times to 1e-9 s), states to 1e-9 (measured: 1e-11 vslipsl, 1e-12 slipsl), the inputs,
    outputs and CoM to 1e-9 of their scale (inputs measured 1.4e-6 N/m of 7.9e5) and the
    metrics to 1e-8 relative."""
    new, old = simulate_both_engines("slipsl-A", "--model", model, "--duration", "2.3",
                                     "--push", "2.0:2.1:50:50")
    assert (new.solver["engine"], old.solver["engine"]) == ("compiled", "python")
    for key in ("outcome", "fall_reason", "steps"):
        assert new.metrics[key] == old.metrics[key], key
    assert old.metrics["steps"] >= 6
    ev_new, ev_old = new.meta["events"], old.meta["events"]
    assert [e["kind"] for e in ev_new] == [e["kind"] for e in ev_old]
    assert {"push_start", "push_end"} <= {e["kind"] for e in ev_old}
    np.testing.assert_allclose([e["t"] for e in ev_new], [e["t"] for e in ev_old],
                               rtol=0, atol=1e-9)
    np.testing.assert_array_equal(new.array("t"), old.array("t"))
    np.testing.assert_array_equal(new.array("phase"), old.array("phase"))
    np.testing.assert_allclose(new.array("x"), old.array("x"), rtol=0, atol=1e-9)
    for name in ("u", "stiffness", "error", "com"):
        a, b = new.array(name), old.array(name)
        scale = max(float(np.nanmax(np.abs(b))), 1e-12)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * scale, err_msg=name)
    for key in ("distance", "cot", "tracking_rms", "tracking_max", "max_abs_u", "t_end"):
        np.testing.assert_allclose(new.metrics[key], old.metrics[key], rtol=1e-8,
                                   atol=1e-12, err_msg=key)
    if model == "vslipsl":
        assert old.metrics["max_abs_u"] > 0  # the controller acted


@pytest.mark.parametrize(("model", "atol_map", "atol"), [("slipsl", 1e-9, 1e-9),
                                                        ("vslipsl", 5e-8, 2e-3)])
def test_lift_off_map_multipliers_agree_between_engines(shipped_library, template_fns_built,
                                                        monkeypatch, model, atol_map, atol):
    """The Jacobian of the lift-off map at the gait's lift-off state (the Floquet
    multipliers' matrix, central differences as ``bipedcli poincare``) from both engines.
    SLIP-SL: equal to round-off (measured: identical). VSLIP-SL: its map is only piecewise
    smooth (the inputs jump where ``det A_ss`` changes sign), and a relative change of 1e-13
    in the start state already moves the Python engine's multipliers by 3e-4; the engines
    differ by 2e-4, within the analysis' own ``refinement`` (about 1e-3); the map itself by
    2.6e-9 (its own sensitivity to that 1e-13: 4.5e-9 Python, 1.2e-8 compiled)."""
    from bipedcli.analysis.poincare import jacobian
    from bipedcli.analysis.template_poincare import TemplateStepMap
    from bipedcli.simulate.gaits import find_gait

    gait = find_gait(open_library(shipped_library), "slipsl-A")
    moduli, maps = {}, {}
    for engine in ("compiled", "python"):
        monkeypatch.setenv("BIPEDCLI_ENGINE", engine)
        P = TemplateStepMap(gait, model)
        assert P.loop.engine == engine
        maps[engine] = P(P.z0)
        moduli[engine] = np.sort(np.abs(np.linalg.eigvals(jacobian(P, P.z0, 1e-4))))[::-1]
    np.testing.assert_allclose(maps["compiled"], maps["python"], rtol=0, atol=atol_map)
    np.testing.assert_allclose(moduli["compiled"], moduli["python"], rtol=0, atol=atol)
    assert (moduli["python"][0] > 1) == (model == "slipsl")  # the verdicts


def test_lift_off_map_is_the_same_without_output_samples(shipped_library, template_fns_built):
    """The map takes no output samples within its step (each is a dense output: three more
    right-hand-side calls for DOP853); the samples never changed the steps, so the map is
    bit for bit the one with the simulation's 1 ms samples."""
    from dataclasses import replace

    from bipedcli.analysis.template_poincare import TemplateStepMap
    from bipedcli.simulate.gaits import find_gait

    P = TemplateStepMap(find_gait(open_library(shipped_library), "slipsl-A"), "vslipsl")
    assert P.loop.options.output_dt == P.horizon
    z = P.z0 * (1 + 1e-3)
    fast = P(z)
    P.loop.options = replace(P.loop.options, output_dt=1e-3)
    assert fast is not None
    np.testing.assert_array_equal(fast, P(z))
