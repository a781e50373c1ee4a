"""Per-call cost of 5-link single-stance forward dynamics, casadi call vs compiled path.

Measures ``m.fn.forward_dynamics(q, qdot, u, p)`` of several variants of
:func:`bipedcli.models.five_link`: the casadi ``Function`` called from Python, the numpy
method ``m.forward_dynamics``, ``Function.map`` per evaluation, and the compiled path of
:mod:`bipedcli.codegen` (``__call__``, ``fast``, ``call_into``); plus the model build time.

Run as a script for a table::

    .venv/bin/python bench/bench_models.py

or with pytest-benchmark: ``.venv/bin/python -m pytest bench/bench_models.py``.
"""

from __future__ import annotations

import importlib
import time
import timeit

import numpy as np

from bipedcli.codegen import compile_function
from bipedcli.models import five_link

five_link_module = importlib.import_module("bipedcli.models.biped")

VARIANTS = {
    "full (5 DOF, 5 u)": {},
    "under + BA (ch. 6)": {"actuation": "under", "biarticular": {"kappa_bar": 105.0, "r": 2.2}},
    "under + BA + active WM (6 DOF)": {"actuation": "under", "wobbling_mass": "active",
                                       "biarticular": {"kappa_bar": 332.0, "r": 2.17}},
    "floating base + BA (7 DOF)": {"floating_base": True, "actuation": "under",
                                   "biarticular": {"kappa_bar": 105.0, "r": 2.2}},
}


def _per_call_us(fn, number: int) -> float:
    fn()
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def _state(m, rng):
    q = rng.uniform(-0.5, 0.5, m.n_q)
    if m.wobbling_mass == "active":
        q[-1] = 0.2
    return q, rng.uniform(-1, 1, m.n_q), rng.uniform(-10, 10, m.n_u)


def _variant_rows(label: str, kw: dict, number: int) -> list[tuple[str, str, float]]:
    m = five_link(**kw)
    f = m.fn.forward_dynamics
    q, qd, u = _state(m, np.random.default_rng(0))
    p = m.p_default
    cf = compile_function(f)
    out = [np.zeros(m.n_q)]
    n_map = 1000
    fm = f.map(n_map)
    Q, QD, U = (np.tile(a.reshape(-1, 1), (1, n_map)) for a in (q, qd, u))
    return [
        (label, f"casadi Function call ({f.n_instructions()} SX instr.)",
         _per_call_us(lambda: f(q, qd, u, p), number // 10)),
        (label, "m.forward_dynamics (numpy in/out)",
         _per_call_us(lambda: m.forward_dynamics(q, qd, u), number // 10)),
        (label, f"Function.map({n_map}) per evaluation",
         _per_call_us(lambda: fm(Q, QD, U, p), 20) / n_map),
        (label, f"compiled __call__ [{cf.backend}]", _per_call_us(lambda: cf(q, qd, u, p), number)),
        (label, "compiled fast()", _per_call_us(lambda: cf.fast(q, qd, u, p), number)),
        (label, "compiled call_into()",
         _per_call_us(lambda: cf.call_into(out, q, qd, u, p), number)),
    ]


def measure(number: int = 20000) -> list[tuple[str, str, float]]:
    """Best-of-5 per-call cost [us] of each way to evaluate forward dynamics, per variant."""
    rows = []
    for label, kw in VARIANTS.items():
        rows += _variant_rows(label, kw, number)
    return rows


def measure_build() -> list[tuple[str, float]]:
    """Wall time [ms] to build each variant from scratch (symbolic derivation, no cache)."""
    rows = []
    for label, kw in VARIANTS.items():
        five_link_module._build.cache_clear()
        t0 = time.perf_counter()
        five_link(**kw)
        rows.append((label, (time.perf_counter() - t0) * 1e3))
    t0 = time.perf_counter()
    five_link(**kw)
    rows.append(("cached (same arguments again)", (time.perf_counter() - t0) * 1e3))
    return rows


def main() -> None:
    """Print the tables."""
    print(f"{'variant':<32} {'forward dynamics evaluation':<44} {'us/call':>9}")
    for label, how, us in measure():
        print(f"{label:<32} {how:<44} {us:9.2f}")
    print()
    print(f"{'model build':<32} {'ms':>9}")
    for label, ms in measure_build():
        print(f"{label:<32} {ms:9.1f}")


# ---------------------------------------------------------------- pytest-benchmark entry points
def _setup(kw):
    m = five_link(**kw)
    q, qd, u = _state(m, np.random.default_rng(0))
    return m, compile_function(m.fn.forward_dynamics), q, qd, u


def test_casadi_forward_dynamics(benchmark) -> None:
    m, _, q, qd, u = _setup(VARIANTS["under + BA (ch. 6)"])
    benchmark(lambda: np.asarray(m.fn.forward_dynamics(q, qd, u, m.p_default)).ravel())


def test_compiled_forward_dynamics(benchmark) -> None:
    m, cf, q, qd, u = _setup(VARIANTS["under + BA (ch. 6)"])
    benchmark(cf.fast, q, qd, u, m.p_default)


def test_model_build(benchmark) -> None:
    def build():
        five_link_module._build.cache_clear()
        five_link(actuation="under", biarticular={"kappa_bar": 105.0, "r": 2.2})

    benchmark(build)


if __name__ == "__main__":
    main()
