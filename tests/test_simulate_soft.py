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
