"""The engine's fast dense output equals the previous implementation bit for bit.

``RkDense.__call__`` got a scalar fast path (no ``np.ndim``, no list building) for the root
finder's calls; event times on a graze depend on the last digit, so the acceptance criterion
is identical arithmetic: the interpolant itself on random steps, and whole shipped-gait runs
(flat, rough, soft ground, a push; 2 s each) against the previous ``__call__``
(``bench/bench_engine.py``'s ``legacy_call``, restored for the reference run).
"""

from __future__ import annotations

import numpy as np
import pytest

from bipedcli.simulate import dense
from bipedcli.simulate.dense import RkDense


def legacy_call(self, t):
    """``RkDense.__call__`` before the fast path (SciPy's RkDenseOutput arithmetic)."""
    x = (t - self.t_old) / self.h
    if np.ndim(t) == 0:
        p = [x]
        for _ in range(self.n - 1):
            p.append(p[-1] * x)
        return self.y_old + self.h * self.Q.dot(p)
    p2 = np.cumprod(np.broadcast_to(x, (self.n, x.size)), axis=0)
    return self.y_old[:, None] + self.h * self.Q.dot(p2)


def test_interpolant_is_bit_identical_on_random_steps():
    rng = np.random.default_rng(0)
    for n_poly in (3, 4):
        for _ in range(300):
            d = RkDense(rng.random(), 1e-6 + 1e-2 * rng.random(), rng.random(14),
                        rng.standard_normal((14, n_poly)))
            t = d.t_old + d.h * rng.random()
            assert np.array_equal(d(t), legacy_call(d, t))
            assert np.array_equal(d(np.float64(t)), legacy_call(d, np.float64(t)))
            ts = d.t_old + d.h * rng.random(5)
            assert np.array_equal(d(ts), legacy_call(d, ts))


@pytest.mark.slow
@pytest.mark.parametrize("kw", [
    {}, {"terrain": "rough", "delta": 0.02, "seed": 0},
    {"ground": "soft", "k": 90e3, "d": 10.0}, {"pushes": ("1.0:1.1:150:0",)},
], ids=["flat", "rough", "soft", "push"])
def test_shipped_gait_runs_are_identical_to_the_previous_engine(shipped_library, monkeypatch,
                                                                kw):
    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.simulate.walker import ClosedLoop
    from bipedcli.store import open_library

    prep = prepare(RunRequest(gait="ch6-ba", controller="phase", duration=2.0, **kw),
                   open_library())
    ground = (prep.request.k, prep.request.d) if prep.request.ground == "soft" else None
    cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain, prep.pushes,
                    prep.options, ground=ground, engine="python")  # the engine RkDense serves
    new = cl.run(2.0)
    monkeypatch.setattr(dense.RkDense, "__call__", legacy_call)
    old = cl.run(2.0)
    assert new.fall == old.fall and new.sim.outcome == old.sim.outcome
    assert [(e.name, e.t) for e in new.sim.events] == [(e.name, e.t) for e in old.sim.events]
    assert len(new.sim.events) > 3  # touch-downs and knots were located
    np.testing.assert_array_equal(new.sim.x, old.sim.x)
    np.testing.assert_array_equal(new.sim.x_end, old.sim.x_end)
