"""Soft ground (floating base, eq. 6.10): penetration bounded, stance foot does not slip."""

from __future__ import annotations

import numpy as np
import pytest

from bipedcli.simulate.runs import RunRequest, prepare, run_metrics
from bipedcli.simulate.walker import ClosedLoop
from bipedcli.store import open_library


@pytest.fixture
def lib(sim_gaits, monkeypatch):
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    monkeypatch.setenv("BIPEDCLI_CACHE", str(sim_gaits["cache"]))
    return open_library(sim_gaits["library"])


@pytest.mark.parametrize("k", [90e3, 1e6])
def test_soft_ground_penetration_bounded_and_no_slip(lib, sim_gaits, k):
    prep = prepare(RunRequest(gait=sim_gaits["ch6"], controller="phase", duration=3.0,
                              ground="soft", k=k, d=10.0), lib)
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain,
                    options=prep.options, ground=(k, 10.0))
    wr = cl.run(3.0)
    smp = cl.samples(wr)
    pen = smp["contact"][:, 0]
    weight = prep.model.mass * prep.model.params["g"]
    static = weight / k
    # on average the ground carries the robot's weight (no impulses vertically: elastic
    # contact), so the mean spring compression is about m g / k (the stance foot also
    # bounces off the lightly damped ground: negative penetration, no force); the peaks
    # stay within a few times it
    lam_y = smp["contact"][:, 2]
    assert lam_y.mean() == pytest.approx(weight, rel=0.1)
    assert np.clip(pen, 0, None).mean() == pytest.approx(static, rel=0.3)
    assert pen.max() < 6 * static
    # the stance foot does not slip between touch-downs (lambda_x, eq. 6.9, and the
    # horizontal touch-down impulse)
    X = smp["x"]
    n = prep.model.n_q
    same_step = np.diff(smp["step"]) == 0
    assert np.max(np.abs(X[1:, n + 2][same_step])) < 1e-6  # x_st velocity
    assert np.max(np.abs(np.diff(X[:, 0])[same_step])) < 1e-8
    assert len(wr.steps) >= 3  # it takes steps on the soft ground
    m = run_metrics(prep, wr, smp)
    assert m["max_penetration"] == pytest.approx(pen.max())


def test_bad_ground_options(run_cli, sim_gaits, monkeypatch):
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    for extra, needle in ((("--ground", "mud"), "--ground 'mud'"),
                          (("--ground", "soft", "--k", "-5"), "--k")):
        res = run_cli("--library", str(sim_gaits["library"]), "simulate", sim_gaits["ch6"][:10],
                      *extra)
        assert res.exit_code == 2 and needle in res.stderr


def _first_steps(lib, sim_gaits, **kw):
    prep = prepare(RunRequest(gait=sim_gaits["ch6"], controller="phase", duration=1.5,
                              ground="soft", k=90e3, d=10.0, **kw), lib)
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain,
                    options=prep.options, ground=(90e3, 10.0),
                    soft_damping=prep.request.soft_damping,
                    soft_touchdown=prep.request.soft_touchdown)
    wr = cl.run(1.5)
    return prep, cl, wr, cl.samples(wr)


def test_soft_touchdown_readings_act_on_the_new_stance_foot(lib, sim_gaits):
    """stop-x zeroes the new stance foot's horizontal rate at touch-down, stop both rates,
    keep neither (the foot's velocity is the old swing foot's); the readings are in the key
    only when not the default."""
    n = 5
    seen = {}
    for td in ("stop-x", "stop", "keep"):
        prep, _cl, wr, smp = _first_steps(lib, sim_gaits, soft_touchdown=td)
        assert len(wr.steps) >= 2
        t1 = wr.steps[1].t
        i = int(np.searchsorted(smp["t"], t1, side="right"))  # first sample after impact
        X = smp["x"]
        seen[td] = (abs(X[i, n + 2]), abs(X[i, n + 3]))
        assert ("touchdown" in prep.spec["ground"]) == (td != "stop-x")
    assert seen["stop-x"][0] < 1e-6 and seen["stop"][0] < 1e-6 and seen["stop"][1] < 0.05
    assert seen["keep"][0] > 1e-3  # it slides on after a touch-down without impulse
    assert seen["stop-x"][1] > seen["stop"][1]


def test_soft_damping_always_acts_in_the_air(lib, sim_gaits):
    """With damping 'always' eq. 6.10's -d ydot acts with the foot off the ground: the
    ground force is not zero at samples without penetration; with 'contact' it is."""
    for damping, nonzero in (("contact", False), ("always", True)):
        *_, smp = _first_steps(lib, sim_gaits, soft_damping=damping)
        pen, lam_y = smp["contact"][:, 0], smp["contact"][:, 2]
        air = pen < 0
        moving = np.abs(smp["x"][:, 5 + 3]) > 1e-3
        if nonzero:
            assert np.any(np.abs(lam_y[air & moving]) > 1e-3)
        else:
            assert np.all(lam_y[air] == 0.0)


def test_soft_readings_refused_on_rigid_ground(run_cli, sim_gaits, monkeypatch):
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    for extra, needle in ((("--soft-touchdown", "keep"), "only with --ground soft"),
                          (("--ground", "soft", "--soft-damping", "x"), "--soft-damping 'x'")):
        res = run_cli("--library", str(sim_gaits["library"]), "simulate", sim_gaits["ch6"][:10],
                      *extra)
        assert res.exit_code == 2 and needle in res.stderr
