"""Closed-loop walking: touch-down and reset, energy, 10 s walks, falls, pushes, defaults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipedcli.control import FFPD, PhaseController
from bipedcli.simulate import Push, flat, sloped
from bipedcli.simulate.hybrid import SimOptions
from bipedcli.simulate.runs import RunRequest, gait_model, prepare, run_metrics
from bipedcli.simulate.walker import FALL_RULES, ClosedLoop
from bipedcli.store import open_library


@pytest.fixture
def gaits(sim_gaits, monkeypatch):
    """The session's coarse gaits, with the compiled-function cache of the session."""
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    monkeypatch.setenv("BIPEDCLI_CACHE", str(sim_gaits["cache"]))
    lib = open_library(sim_gaits["library"])
    return lib, sim_gaits


def _loop(lib, gid, controller="ffpd", terrain=None, pushes=(), options=None, gains=None,
          limits=None):
    walk = lib.get(gid)
    model, p_model = gait_model(walk)
    if controller == "ffpd":
        ctrl = FFPD(model, walk, gains)
    else:
        ctrl = PhaseController(model, p_model, walk, None, gains)
    cl = ClosedLoop(model, p_model, ctrl, terrain or flat(), pushes, options, limits=limits)
    return cl, walk, model, p_model


@pytest.mark.parametrize("terrain", [flat(), sloped(0.03)], ids=["flat", "slope"])
def test_touchdown_on_terrain_and_reset(gaits, terrain):
    lib, g = gaits
    cl, _, model, p_model = _loop(lib, g["ch4"], terrain=terrain)
    wr = cl.run(5.0, steps=2)
    assert wr.walked, wr.fall
    tds = [e for e in wr.sim.events if e.name == "touchdown"]
    assert len(tds) == 2
    n = model.n_q
    for k, ev in enumerate(tds):
        stance = wr.steps[k].stance
        sw = model.swing_foot(ev.x[:n], p=p_model)
        x_w, y_w = stance[0] + sw[0], stance[1] + sw[1]
        # the swing foot is on the terrain, ahead of the stance foot, moving down
        assert abs(y_w - terrain.height(x_w)) < 1e-7
        assert sw[0] > 0.1
        assert model.swing_foot_velocity(ev.x[:n], ev.x[n:], p=p_model)[1] < 0
        # reset map applied: impact + relabel; the new stance foot is the old swing foot
        q_p, qd_p = model.reset(ev.x[:n], ev.x[n:], p=p_model)
        np.testing.assert_allclose(ev.x_plus, np.concatenate([q_p, qd_p]), atol=1e-12)
        assert wr.steps[k + 1].stance == pytest.approx((x_w, y_w), abs=1e-12)
    if terrain.describe()["kind"] == "slope":
        assert wr.steps[2].stance[1] > 0.0  # walking uphill


def test_passive_model_conserves_energy_between_impacts(gaits):
    lib, g = gaits
    # no knee stop (the default set's is damped)
    cl, _, model, p_model = _loop(lib, g["ch4"], gains="0,0", limits=FALL_RULES["strict"])
    for seg in cl.ctrl.table.segments:
        seg.u_ff[:] = 0.0  # no feed-forward: a passive robot with springs
    opts = SimOptions(rtol=1e-10, atol=1e-10, max_step=math.inf, output_dt=1e-3)
    cl.options = opts
    wr = cl.run(1.0)
    smp = cl.samples(wr)
    assert np.all(smp["u"] == 0.0)
    first = smp["step"] == 0
    n = model.n_q
    E = np.array([model.total_energy(x[:n], x[n:], p=p_model) for x in smp["x"][first]])
    assert first.sum() > 50
    assert np.ptp(E) < 1e-6 * abs(E[0])
    # the passive robot does not walk: it falls, and says why
    assert not wr.walked and wr.fall


def test_ffpd_walks_10s_on_flat_ground(gaits):
    lib, g = gaits
    req = RunRequest(gait=g["ch4"], controller="ffpd", duration=10.0)
    prep = prepare(req, lib)
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain)
    wr = cl.run(10.0)
    m = run_metrics(prep, wr, cl.samples(wr))
    gait = lib.get(g["ch4"]).metrics
    assert wr.walked, wr.fall
    assert m["outcome"] == "walked" and wr.sim.t_end == pytest.approx(10.0)
    assert abs(m["steps"] - 10.0 / gait["step_time"]) <= 2
    assert m["avg_speed"] == pytest.approx(gait["avg_speed"], rel=0.15)
    assert 0 < m["sr"] < 1 and m["tracking_rms"] < 0.05
    assert m["zmp_min"] <= m["zmp_max"]


def test_phase_walks_10s_on_flat_ground(gaits):
    lib, g = gaits
    cl, walk, _, _ = _loop(lib, g["ch6"], controller="phase")
    wr = cl.run(10.0)
    assert wr.walked, wr.fall
    tds = [e for e in wr.events if e["kind"] == "touchdown"]
    # about the gait's cadence: the coarse (N = 8) 0.41 s gait steps about 10 % slower in
    # closed loop (22 instead of 24.4 steps), as the 0.41 s solve e347c361d580 does (14 %)
    assert abs(len(tds) * walk.metrics["step_time"] / 10.0 - 1.0) <= 0.15
    lengths = np.diff([0.0] + [e["x"] for e in tds])
    assert np.all(np.abs(lengths - 0.25) < 0.03)


def test_fall_is_detected_with_its_reason(gaits):
    lib, g = gaits
    cl, *_ = _loop(lib, g["ch6"], controller="phase", pushes=[Push(1.0, 1.3, -600.0, 0.0)])
    wr = cl.run(10.0)
    assert not wr.walked
    assert wr.sim.t_end < 10.0
    falls = [e for e in wr.events if e["kind"] == "fall"]
    assert len(falls) == 1 and falls[0]["reason"] == wr.fall
    assert falls[0]["t"] > 1.0


def test_push_acts_only_in_its_window(gaits):
    lib, g = gaits
    # same window with zero force: same integration segments, so samples must agree exactly
    base, *_ = _loop(lib, g["ch4"], pushes=[Push(0.5, 0.6, 0.0, 0.0)])
    r0 = base.run(2.0)
    x0 = r0.sim.x.copy()
    pushed, *_ = _loop(lib, g["ch4"], pushes=[Push(0.5, 0.6, 80.0, 0.0)])
    r1 = pushed.run(2.0)
    t = r1.sim.t
    before = t < 0.5
    np.testing.assert_allclose(r1.sim.x[before], x0[before], rtol=0, atol=1e-12)
    assert np.max(np.abs(r1.sim.x[t > 0.62] - x0[t > 0.62])) > 1e-3
    kinds = [(e["kind"], e["t"]) for e in r1.events if e["kind"].startswith("push")]
    assert kinds == [("push_start", 0.5), ("push_end", 0.6)]


@pytest.mark.parametrize("key,controller", [("ch4", "ffpd"), ("ch6", "phase")])
def test_defaults_reproduce_tight_reference(gaits, key, controller):
    """Default integrator settings vs the thesis's rtol = atol = 1e-8, 1 ms max step."""
    lib, g = gaits
    out = {}
    for label, kw in (("default", {}), ("ref", {"rtol": 1e-8, "atol": 1e-8, "max_step": 1e-3})):
        prep = prepare(RunRequest(gait=g[key], controller=controller, duration=10.0, **kw), lib)
        cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain,
                        options=prep.options)
        wr = cl.run(10.0)
        out[label] = (wr, run_metrics(prep, wr, cl.samples(wr)))
    (wd, md), (wrf, mr) = out["default"], out["ref"]
    assert wd.walked == wrf.walked and md["outcome"] == mr["outcome"] == "walked"
    assert md["steps"] == mr["steps"]
    assert md["avg_speed"] == pytest.approx(mr["avg_speed"], rel=0.01)
    assert md["sr"] == pytest.approx(mr["sr"], rel=0.01)
