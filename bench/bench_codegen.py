"""Per-call cost of a compiled CasADi function vs calling the casadi Function from Python.

Representative function: a 5-DOF mechanical right-hand side ``(x, u) -> xdot`` with
``x = [q; qdot]`` (10 states), 5 inputs, a configuration-dependent 5x5 mass matrix and a 5x5
linear solve for ``qddot`` (built here from SX, not from the models package).

Run as a script for a table::

    .venv/bin/python bench/bench_codegen.py

or with pytest-benchmark: ``.venv/bin/python -m pytest bench/bench_codegen.py``.
"""

from __future__ import annotations

import os
import tempfile
import time
import timeit

import casadi as ca
import numpy as np

from bipedcli.codegen import compile_function


def representative_function() -> ca.Function:
    """``rhs(x[10], u[5]) -> xdot[10]``: ``qddot = M(q)^-1 (u - c(q, qdot) - g(q))``."""
    n = 5
    x = ca.SX.sym("x", 2 * n)
    u = ca.SX.sym("u", n)
    q, qdot = x[:n], x[n:]
    M = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            M[i, j] = (2.0 if i == j else 0.0) + ca.cos(q[i] - q[j]) / (1.0 + i + j)
    bias = ca.vertcat(
        *[
            9.81 * ca.sin(q[i]) * (n - i)
            + sum(ca.sin(q[i] - q[j]) * qdot[j] ** 2 / (1.0 + i + j) for j in range(n))
            for i in range(n)
        ]
    )
    qddot = ca.solve(M, u - bias)
    return ca.Function("rhs5", [x, u], [ca.vertcat(qdot, qddot)], ["x", "u"], ["xdot"])


def _per_call_us(fn, number: int) -> tuple[float, float]:
    """Best of 5 per-call cost in microseconds: (wall clock, process CPU time).

    The CPU figure is robust to other processes competing for the cores; on an idle machine
    the two agree.
    """
    fn()  # warm up
    wall = min(timeit.repeat(fn, number=number, repeat=5, timer=time.perf_counter))
    cpu = min(timeit.repeat(fn, number=number, repeat=5, timer=time.process_time))
    return wall / number * 1e6, cpu / number * 1e6


def measure(number: int = 20000) -> list[tuple[str, tuple[float, float]]]:
    """Per-call CPU cost in microseconds of each way to evaluate the function."""
    f = representative_function()
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, 10)
    u = rng.uniform(-1, 1, 5)
    cf = compile_function(f)
    assert cf.backend == "c", "no C compiler: the benchmark needs one"
    out = np.zeros(10)
    outs = [out]
    os.environ["BIPEDCLI_NO_CODEGEN"] = "1"
    try:
        fallback = compile_function(f)
    finally:
        del os.environ["BIPEDCLI_NO_CODEGEN"]
    rows = [
        ("casadi Function f(x, u) -> DM", _per_call_us(lambda: f(x, u), number // 4)),
        (
            "casadi Function, numpy result",
            _per_call_us(lambda: np.asarray(f(x, u)).ravel(), number // 4),
        ),
        ("fallback wrapper __call__", _per_call_us(lambda: fallback(x, u), number // 4)),
        ("compiled __call__ (validated)", _per_call_us(lambda: cf(x, u), number)),
        ("compiled fast(x, u)", _per_call_us(lambda: cf.fast(x, u), number)),
        ("compiled call_into(outs, x, u)", _per_call_us(lambda: cf.call_into(outs, x, u), number)),
    ]
    return rows


def measure_build() -> list[tuple[str, float]]:
    """Wall time in milliseconds of a first compile, a disk-cache hit, a memory-cache hit."""
    f = representative_function()
    from bipedcli.codegen import build

    with tempfile.TemporaryDirectory() as tmp:
        build._LOADED.clear()  # start cold: nothing loaded, empty cache folder
        t0 = time.perf_counter()
        compile_function(f, cache_dir=tmp)
        t1 = time.perf_counter()
        build._LOADED.clear()  # forget the loaded library: next call reads the disk cache
        compile_function(f, cache_dir=tmp)
        t2 = time.perf_counter()
        compile_function(f, cache_dir=tmp)
        t3 = time.perf_counter()
    return [
        ("first compile (codegen + gcc -O2)", (t1 - t0) * 1e3),
        ("disk cache hit (codegen + dlopen)", (t2 - t1) * 1e3),
        ("memory cache hit (codegen + hash)", (t3 - t2) * 1e3),
    ]


def main() -> None:
    """Print the tables."""
    print(f"{'evaluation of rhs5(x[10], u[5])':<36} {'wall us':>9} {'CPU us':>9}")
    for name, (wall, cpu) in measure():
        print(f"{name:<36} {wall:9.2f} {cpu:9.2f}")
    print()
    print(f"{'building':<36} {'ms':>9}")
    for name, ms in measure_build():
        print(f"{name:<36} {ms:9.1f}")


# ---------------------------------------------------------------- pytest-benchmark entry points
def _setup():
    f = representative_function()
    rng = np.random.default_rng(0)
    return f, compile_function(f), rng.uniform(-1, 1, 10), rng.uniform(-1, 1, 5)


def test_casadi_call(benchmark) -> None:
    f, _, x, u = _setup()
    benchmark(lambda: np.asarray(f(x, u)).ravel())


def test_compiled_call(benchmark) -> None:
    _, cf, x, u = _setup()
    benchmark(cf, x, u)


def test_compiled_fast(benchmark) -> None:
    _, cf, x, u = _setup()
    benchmark(cf.fast, x, u)


def test_compiled_call_into(benchmark) -> None:
    _, cf, x, u = _setup()
    outs = [np.zeros(10)]
    benchmark(cf.call_into, outs, x, u)


if __name__ == "__main__":
    main()
