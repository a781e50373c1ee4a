"""Phase controller logic (section 6.3): eq. 6.14 remapping, failure above the range, the
switch to the stepping-down gait, and the engine features the closed loop relies on."""

from __future__ import annotations

import numpy as np
import pytest

from bipedcli.control import PhaseController
from bipedcli.simulate import Event, HybridSystem, Mode, SimOptions, simulate
from bipedcli.simulate.runs import RunRequest, gait_model, prepare, simulate_prepared
from bipedcli.store import open_library


@pytest.fixture
def lib(sim_gaits, monkeypatch):
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    monkeypatch.setenv("BIPEDCLI_CACHE", str(sim_gaits["cache"]))
    return open_library(sim_gaits["library"])


def test_eq_6_14_remap_and_failure_above_range(lib, sim_gaits):
    walk = lib.get(sim_gaits["ch6"])
    model, p_model = gait_model(walk)
    ctrl = PhaseController(model, p_model, walk)
    lo, hi = ctrl.table.range
    merge = ctrl.alpha_merge
    assert lo < merge < hi
    a_lo = lo - 0.05
    plan = ctrl.begin_step(a_lo)
    a, b, m = plan.remap
    assert m == merge and plan.failure is None
    assert a == pytest.approx((lo - a_lo) / (a_lo - merge)) and b == pytest.approx(-a * merge)
    # alpha_hat(alpha_LO) = alpha*(0), alpha_hat(alpha_merge) = alpha_merge, linear between
    assert ctrl.phase_numeric(0, 0, a_lo, plan.remap) == pytest.approx(lo, abs=1e-12)
    assert ctrl.phase_numeric(0, 0, merge - 1e-12, plan.remap) == pytest.approx(merge, abs=1e-9)
    mid = 0.5 * (a_lo + merge)
    assert ctrl.phase_numeric(0, 0, mid, plan.remap) == pytest.approx(0.5 * (lo + merge))
    assert ctrl.phase_numeric(0, 0, merge + 0.01, plan.remap) == merge + 0.01
    # inside the range: no remapping; above it: the step fails (section 6.3)
    assert ctrl.begin_step(0.5 * (lo + hi)).remap[:2] == (0.0, 0.0)
    assert "above the gait's range" in ctrl.begin_step(hi + 0.01).failure


def test_switch_to_stepdown_gait_when_the_ground_drops(lib, sim_gaits):
    req = RunRequest(gait=sim_gaits["ch6"], controller="phase", duration=3.0, terrain="steps",
                     step_edges=(0.6,), step_heights=(-0.05,))
    prep = prepare(req, lib)
    assert prep.spec["controller"]["stepdown"] == sim_gaits["ch6_stepdown"]  # found: auto
    wr, smp = simulate_prepared(prep)
    tds = [e for e in wr.events if e["kind"] == "touchdown"]
    low = [k for k, e in enumerate(tds) if abs(e["y"] + 0.05) < 1e-7]
    assert low, "never landed on the lower level"
    k = low[0]
    assert all(abs(e["y"]) < 1e-7 for e in tds[:k])
    t_prev = tds[k - 1]["t"] if k else 0.0
    switches = [e for e in wr.events if e["kind"] == "reference_switch"
                and t_prev < e["t"] < tds[k]["t"]]
    assert [e["switch"] for e in switches] == ["walk->stepdown"]
    assert np.any(smp["reference"] == 1) and smp["reference"][0] == 0
    # without a stepping-down gait there is no switch
    prep2 = prepare(RunRequest(**{**req.__dict__, "stepdown": "none"}), lib)
    wr2, _ = simulate_prepared(prep2)
    assert "reference_switch" not in [e["kind"] for e in wr2.events]


def _bouncer(keep_step: bool, locate: bool):
    """x' = 1 with a continuous 'knot' transition every 0.1 (identity reset) and a counter."""
    hits: list[float] = []
    k = [1]

    def reset(t, x):
        hits.append(t)
        k[0] += 1
        return "m", x

    def guards(t, x, w):
        return np.array([x[0] - 0.1 * k[0]])

    loc = (lambda t, x: x[0] - 0.1 * k[0]) if locate else None
    ev = Event("knot", 0, "transition", 1.0, reset=reset, keep_step=keep_step, locate=loc)
    mode = Mode("m", lambda t, x, w: np.ones(1), [ev], guards=guards)
    return HybridSystem([mode]), hits


@pytest.mark.parametrize("locate", [False, True])
def test_engine_keep_step_and_locate(locate):
    system, hits = _bouncer(keep_step=True, locate=locate)
    res = simulate(system, "m", [0.0], 1.05, options=SimOptions(rtol=1e-8, atol=1e-10))
    assert res.outcome == "completed"
    np.testing.assert_allclose(hits, 0.1 * np.arange(1, 11), atol=1e-12)


def test_keep_step_transitions_are_exempt_from_the_zeno_check():
    k = [1]

    def knot(t, x):
        k[0] += 1
        return "m", x

    def guards(t, x, w):
        return np.array([x[0] - 0.5 * k[0], x[0] - 0.5])

    evs = [Event("knot", 0, "transition", 1.0, reset=knot, keep_step=True),
           Event("touch", 1, "transition", 1.0, reset=lambda t, x: ("n", x))]
    system = HybridSystem([Mode("m", lambda t, x, w: np.ones(1), evs, guards=guards),
                           Mode("n", lambda t, x, w: np.ones(1))])
    res = simulate(system, "m", [0.0], 1.0)
    # both fire at x = 0.5: the knot first (index order), then the touch-down, same instant
    assert res.outcome == "completed", res.reason
    assert [e.name for e in res.transitions] == ["knot", "touch"]


def test_keep_step_reset_that_never_clears_its_guard_fails_clearly():
    ev = Event("knot", 0, "transition", 1.0, reset=lambda t, x: ("m", x), keep_step=True)
    mode = Mode("m", lambda t, x, w: np.ones(1), [ev], guards=lambda t, x, w: x - 0.5)
    res = simulate(HybridSystem([mode]), "m", [0.0], 1.0)
    assert res.outcome == "failed" and "zeno" in res.reason
    assert res.t_end == pytest.approx(0.5)
