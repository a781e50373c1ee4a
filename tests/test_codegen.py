"""Tests of bipedcli.codegen: compiled CasADi functions, their caches, fallback and pickling."""

from __future__ import annotations

import copy
import json
import os
import pickle
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from bipedcli.codegen import build, codegen_stats, compile_function
from bipedcli.codegen import function as cg_function
from bipedcli.errors import InputError

# ----------------------------------------------------------------------------- functions


def f_multi() -> ca.Function:
    """Two inputs, four outputs: a vector, a scalar, a 2x3 matrix, a matrix product."""
    x = ca.SX.sym("x", 3)
    A = ca.SX.sym("A", 2, 3)
    return ca.Function(
        "multi",
        [x, A],
        [ca.sin(x) * ca.exp(x[0]), ca.dot(x, x), A * x[1] + 1.0, ca.mtimes(A, x)],
        ["x", "A"],
        ["v", "s", "B", "Ax"],
    )


def f_sparse_out() -> ca.Function:
    """A diagonal (sparse) output and a sparse lower-triangular output."""
    x = ca.SX.sym("x", 4)
    L = ca.SX(ca.Sparsity.lower(3))
    for k, (i, j) in enumerate(zip(*ca.Sparsity.lower(3).get_triplet(), strict=True)):
        L[i, j] = x[k % 4] * (k + 1)
    return ca.Function("sparse_out", [x], [ca.diag(ca.cos(x)), L], ["x"], ["D", "L"])


def f_sparse_in() -> ca.Function:
    """A sparse (diagonal) matrix input."""
    D = ca.SX.sym("D", ca.Sparsity.diag(3))
    y = ca.SX.sym("y", 3)
    return ca.Function("sparse_in", [D, y], [ca.mtimes(D, y) + ca.sum1(y)], ["D", "y"], ["z"])


def f_mx_solve() -> ca.Function:
    """An MX function with a numeric linear solve (uses work vectors) and a nested call."""
    A = ca.MX.sym("A", 4, 4)
    b = ca.MX.sym("b", 4)
    inner = ca.Function("inner", [b], [ca.tanh(b)])
    return ca.Function("mx_solve", [A, b], [ca.solve(A + 5 * ca.MX.eye(4), inner(b))])


def _random_args(fn: ca.Function, rng: np.random.Generator) -> list[np.ndarray]:
    """Random dense values for each input (sparse inputs: dense values on the pattern)."""
    args = []
    for i in range(fn.n_in()):
        sp = fn.sparsity_in(i)
        dense = np.zeros(sp.shape)
        r, c = sp.get_triplet()
        dense[r, c] = rng.uniform(-1.0, 1.0, len(r))
        args.append(dense[:, 0] if sp.shape[1] == 1 else dense)
    return args


def _reference(fn: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    res = fn.call([ca.DM(a) for a in args])
    return [np.array(r.full()) for r in res]


def _as_tuple(value) -> tuple:
    return value if isinstance(value, tuple) else (value,)


FUNCTIONS = [f_multi, f_sparse_out, f_sparse_in, f_mx_solve]


# ----------------------------------------------------------------------------- agreement


@pytest.mark.parametrize("make", FUNCTIONS, ids=lambda m: m.__name__)
def test_agrees_with_casadi_on_random_inputs(make) -> None:
    fn = make()
    cf = compile_function(fn)
    assert cf.backend == "c"
    assert (cf.n_in, cf.n_out, cf.name) == (fn.n_in(), fn.n_out(), fn.name())
    rng = np.random.default_rng(1)
    for _ in range(5):
        args = _random_args(fn, rng)
        ref = _reference(fn, args)
        for got in (_as_tuple(cf(*args)), _as_tuple(cf.fast(*args))):
            assert len(got) == fn.n_out()
            for j, (g, r) in enumerate(zip(got, ref, strict=True)):
                assert cf.size_out(j) == r.shape
                assert g.shape == (r.shape[0],) if r.shape[1] == 1 else g.shape == r.shape
                np.testing.assert_allclose(g.reshape(r.shape), r, rtol=1e-12, atol=1e-14)


def test_matrix_output_is_column_major_correct() -> None:
    """Entries land where they belong: M[i, j] = 10 i + j + 100 t, checked without casadi."""
    t = ca.SX.sym("t")
    M = ca.SX(3, 4)
    for i in range(3):
        for j in range(4):
            M[i, j] = 10 * i + j + 100 * t
    cf = compile_function(ca.Function("grid", [t], [M]))
    expected = 10.0 * np.arange(3)[:, None] + np.arange(4)[None, :] + 100 * 0.5
    np.testing.assert_array_equal(cf(0.5), expected)
    np.testing.assert_array_equal(cf.fast(0.5), expected)
    buf = np.zeros(12)
    cf.call_into([buf], np.array([0.5]))
    np.testing.assert_array_equal(buf, expected.ravel(order="F"))


def test_matrix_input_is_column_major_correct() -> None:
    """A 2x3 input read as the caller wrote it: out = [A[0,2], A[1,0]]."""
    A = ca.SX.sym("A", 2, 3)
    cf = compile_function(ca.Function("pick", [A], [ca.vertcat(A[0, 2], A[1, 0])]))
    a = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    np.testing.assert_array_equal(cf(a), [3.0, 4.0])
    np.testing.assert_array_equal(cf.fast(a), [3.0, 4.0])
    np.testing.assert_array_equal(cf.fast(np.asfortranarray(a)), [3.0, 4.0])


def test_sparse_output_densified_with_zeros_off_pattern() -> None:
    cf = compile_function(f_sparse_out())
    x = np.array([0.1, 0.2, 0.3, 0.4])
    D, L = cf(x)
    np.testing.assert_allclose(D, np.diag(np.cos(x)), rtol=1e-15)
    expected = np.zeros((3, 3))
    for k, (i, j) in enumerate(zip(*ca.Sparsity.lower(3).get_triplet(), strict=True)):
        expected[i, j] = x[k % 4] * (k + 1)
    np.testing.assert_array_equal(L, expected)
    assert np.all(L[np.tril_indices(3)] != 0.0)
    assert cf.nnz_out(0) == 4 and cf.nnz_out(1) == 6
    # nonzero buffers through call_into match the casadi nonzeros
    bufs = [np.zeros(4), np.zeros(6)]
    cf.call_into(bufs, x)
    ref = f_sparse_out()(x)
    np.testing.assert_allclose(bufs[1], np.array(ref[1].nonzeros()), rtol=1e-15)


def test_scalars_lists_and_keywords_accepted() -> None:
    cf = compile_function(f_multi())
    x = [0.1, -0.2, 0.3]
    A = np.arange(6.0).reshape(2, 3)
    ref = _as_tuple(cf(np.array(x), A))
    for got in (cf(x, A), cf(A=A, x=x), cf(np.array(x)[:, None], A), cf(np.array([x]), A)):
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(g, r)
    assert ref[1].shape == (1,)


def test_call_into_skips_none_outputs_and_zero_inputs() -> None:
    cf = compile_function(f_multi())
    x = np.array([0.3, 0.1, -0.5])
    v = np.zeros(3)
    s = np.full(1, np.nan)
    cf.call_into([v, None, None, None], x, None)
    np.testing.assert_allclose(v, np.sin(x) * np.exp(x[0]), rtol=1e-14)
    B = np.zeros((2, 3), order="F")
    cf.call_into([None, s, B, None], x, None)  # A = 0
    assert s[0] == pytest.approx(float(x @ x)) and np.all(B == 1.0)


def test_buffers_are_reused_and_copies_independent() -> None:
    cf = compile_function(f_multi())
    x1, x2 = np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0])
    A = np.ones((2, 3), order="F")
    first = cf.fast(x1, A)[0]
    kept = cf(x1, A)[0]
    second = cf.fast(x2, A)[0]
    assert first is second  # the fast path hands out its own buffer...
    assert not np.allclose(kept, second)  # ...while __call__ returned a fresh copy
    other = copy.copy(cf)
    np.testing.assert_array_equal(other.fast(x1, A)[0], kept)
    np.testing.assert_array_equal(cf.fast(x2, A)[0], second)  # not clobbered by the copy
    # after call_into with caller buffers, fast() uses its own buffers again
    out = [np.zeros(3), None, None, None]
    cf.call_into(out, x1, A)
    np.testing.assert_array_equal(cf.fast(x2, A)[0], cf(x2, A)[0])
    np.testing.assert_array_equal(out[0], kept)


# ----------------------------------------------------------------------------- bad input


def test_bad_sizes_and_arguments_rejected() -> None:
    cf = compile_function(f_multi())
    x, A = np.zeros(3), np.zeros((2, 3))
    cases = [
        ((np.zeros(4), A), {}, "'x' (#0): expected 3"),
        ((x, np.zeros((3, 2))), {}, "'A' (#1): expected 6"),
        ((x, np.zeros(6)), {}, "'A' (#1)"),
        ((x,), {}, "missing argument(s) A"),
        ((x, A, x), {}, "takes 2 argument(s)"),
        ((x,), {"B": A}, "no argument 'B'"),
        ((x, A), {"x": x}, "given twice"),
        (("abc", A), {}, "'x' (#0): expected 3 real value(s) of shape 3x1, got non-numeric str"),
        ((np.array(["a", "b", "c"]), A), {}, "got non-numeric ndarray"),
        ((x + 1j, A), {}, "got complex values"),
        ((x, [[1, 2], [3]]), {}, "'A' (#1)"),
    ]
    for args, kwargs, fragment in cases:
        with pytest.raises(InputError, match="multi") as info:
            cf(*args, **kwargs)
        assert fragment in str(info.value)
        assert "\n" not in str(info.value)
    with pytest.raises(InputError, match=r"'x' .*expected 3"):
        cf.fast(np.zeros(2), A)
    with pytest.raises(InputError, match=r"'x' .*expected 3"):
        cf.fast(1.0, A)  # a scalar is never broadcast into a vector
    with pytest.raises(InputError, match="missing"):
        cf.fast(x)
    with pytest.raises(InputError, match="complex"):
        cf.fast(x + 1j, A)


def test_call_into_bad_buffers_rejected() -> None:
    cf = compile_function(f_multi())
    x, A = np.zeros(3), np.zeros((2, 3), order="F")
    outs = [np.zeros(3), np.zeros(1), np.zeros(6), np.zeros(2)]
    cf.call_into(outs, x, A)
    bad = [
        ([np.zeros(3, dtype=np.float32), *outs[1:]], (x, A), "output 'v'"),
        ([np.zeros(4), *outs[1:]], (x, A), "output 'v'"),
        (outs, (np.zeros(6)[::2], A), "input 'x'"),
        (outs, (x, np.zeros((2, 3))), "input 'A'"),  # C order is not column-major
        (outs, (x,), "2 input"),
        (outs[:2], (x, A), "4 output"),
    ]
    ro = np.zeros(3)
    ro.flags.writeable = False
    bad.append(([ro, *outs[1:]], (x, A), "writable"))
    for o, ins, fragment in bad:
        with pytest.raises(InputError, match="multi") as info:
            cf.call_into(o, *ins)
        assert fragment in str(info.value)


def test_names_clashing_with_c_are_compiled() -> None:
    """Functions named like C keywords or libm symbols still compile (prefixed entry point)."""
    x = ca.SX.sym("x", 2)
    for name in ("const", "sin", "main"):
        cf = compile_function(ca.Function(name, [x], [2 * x + 1]))
        assert cf.backend == "c" and cf.name == name
        np.testing.assert_array_equal(cf([1.0, 2.0]), [3.0, 5.0])


def test_not_a_function_or_free_variables_rejected() -> None:
    with pytest.raises(InputError, match=r"casadi\.Function"):
        compile_function(lambda x: x)  # type: ignore[arg-type]
    x, p = ca.MX.sym("x"), ca.MX.sym("p")
    free = ca.Function("has_free", [x], [x * p], {"allow_free": True})
    with pytest.raises(InputError, match=r"has_free.*free variables"):
        compile_function(free)


# ----------------------------------------------------------------------------- caches


def test_memory_cache_shares_the_loaded_library(tmp_path: Path) -> None:
    before = codegen_stats()
    a = compile_function(f_multi(), cache_dir=tmp_path)
    b = compile_function(f_multi(), cache_dir=tmp_path)  # a new but identical Function
    after = codegen_stats()
    assert a.library_path == b.library_path
    assert a is not b  # separate buffers
    assert after["memory_hits"] >= before["memory_hits"] + 1


def _run_python(code: str, cache: Path, **env: str) -> subprocess.CompletedProcess:
    full_env = {k: v for k, v in os.environ.items() if k not in ("BIPEDCLI_NO_CODEGEN", "CC")}
    full_env.update(BIPEDCLI_CACHE=str(cache), **env)
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=full_env,
        timeout=120,
        check=False,
    )


_COMPILE_AND_REPORT = """
    import json, sys, time
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_codegen import f_multi
    from bipedcli.codegen import compile_function, codegen_stats
    start = float(sys.argv[1]) if len(sys.argv) > 1 else 0.0
    while time.time() < start:
        time.sleep(0.001)
    cf = compile_function(f_multi())
    v = cf(np.array([0.1, 0.2, 0.3]), np.ones((2, 3)))[0]
    print(json.dumps({{"stats": codegen_stats(), "backend": cf.backend,
                      "path": str(cf.library_path), "v": v.tolist()}}))
"""


def _report(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_disk_cache_reused_by_a_new_process(tmp_path: Path) -> None:
    code = _COMPILE_AND_REPORT.format(tests=str(Path(__file__).parent))
    first = _report(_run_python(code, tmp_path))
    assert first["backend"] == "c" and first["stats"]["compiles"] == 1
    lib = Path(first["path"])
    assert lib.parent == tmp_path / "codegen" and lib.suffix == ".so"
    mtime = lib.stat().st_mtime_ns
    second = _report(_run_python(code, tmp_path))
    assert second["stats"]["compiles"] == 0 and second["stats"]["disk_hits"] == 1
    assert second["path"] == first["path"] and lib.stat().st_mtime_ns == mtime
    assert second["v"] == first["v"]
    # only the library and its source, no temporary files left behind
    assert sorted(p.suffix for p in lib.parent.iterdir()) == [".c", ".so"]


def test_damaged_cache_file_is_rebuilt(tmp_path: Path) -> None:
    code = _COMPILE_AND_REPORT.format(tests=str(Path(__file__).parent))
    lib = Path(_report(_run_python(code, tmp_path))["path"])
    lib.write_bytes(b"not a shared library")
    again = _report(_run_python(code, tmp_path))
    assert again["backend"] == "c" and again["stats"]["compiles"] == 1
    assert lib.read_bytes()[:4] == b"\x7fELF"


@pytest.mark.slow
def test_concurrent_compiles_of_the_same_function_both_succeed(tmp_path: Path) -> None:
    code = textwrap.dedent(_COMPILE_AND_REPORT.format(tests=str(Path(__file__).parent)))
    # a compiler that takes over a second guarantees that the two compilations overlap
    slow_cc = tmp_path / "slow_cc.sh"
    slow_cc.write_text('#!/bin/sh\nsleep 1\nexec cc "$@"\n')
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k != "BIPEDCLI_NO_CODEGEN"}
    env.update(BIPEDCLI_CACHE=str(cache), CC=f"sh {slow_cc}")
    start = f"{time.time() + 2.0:.3f}"  # both processes start compiling at the same instant
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, start],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for _ in range(2)
    ]
    reports = []
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        reports.append(json.loads(out.strip().splitlines()[-1]))
    assert all(r["backend"] == "c" and r["stats"]["compiles"] == 1 for r in reports)
    assert reports[0]["path"] == reports[1]["path"] and reports[0]["v"] == reports[1]["v"]
    x = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(reports[0]["v"], np.sin(x) * np.exp(x[0]), rtol=1e-14)
    folder = Path(reports[0]["path"]).parent
    assert sorted(p.suffix for p in folder.iterdir()) == [".c", ".so"]


def test_unwritable_cache_folder_still_compiles(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(build.tempfile, "tempdir", str(tmp_path))
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    build._LOADED.clear()
    cf = compile_function(f_sparse_in(), cache_dir=blocker / "codegen")
    assert cf.backend == "c" and not cf.library_path.is_relative_to(blocker)
    np.testing.assert_allclose(cf(np.eye(3), np.ones(3)), np.full(3, 4.0))
    assert not list(tmp_path.glob("bipedcli-codegen-*"))  # private folder removed after loading


# ----------------------------------------------------------------------------- fallback


@pytest.fixture
def fresh_warning(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(cg_function, "_warned_fallback", False)


@pytest.mark.parametrize("make", FUNCTIONS, ids=lambda m: m.__name__)
def test_fallback_matches_compiled(make, monkeypatch, fresh_warning) -> None:
    fn = make()
    compiled = compile_function(fn)
    monkeypatch.setenv("BIPEDCLI_NO_CODEGEN", "1")
    slow = compile_function(fn)
    assert (compiled.backend, slow.backend, slow.library_path) == ("c", "casadi", None)
    rng = np.random.default_rng(7)
    args = _random_args(fn, rng)
    for a, b in zip(_as_tuple(compiled(*args)), _as_tuple(slow(*args)), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    for a, b in zip(_as_tuple(compiled.fast(*args)), _as_tuple(slow.fast(*args)), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    nz_in = [np.asarray(a, dtype=float).reshape(-1, order="F") for a in args]
    nz_in = [v[compiled._in[i].index] for i, v in enumerate(nz_in)]
    outs_c = [np.zeros(compiled.nnz_out(j)) for j in range(fn.n_out())]
    outs_s = [np.zeros(compiled.nnz_out(j)) for j in range(fn.n_out())]
    compiled.call_into(outs_c, *nz_in)
    slow.call_into(outs_s, *nz_in)
    for a, b in zip(outs_c, outs_s, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_fallback_warns_once(monkeypatch, capsys, fresh_warning) -> None:
    monkeypatch.setenv("BIPEDCLI_NO_CODEGEN", "1")
    compile_function(f_multi())
    compile_function(f_sparse_in())
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "BIPEDCLI_NO_CODEGEN" in err


def test_failed_compilation_falls_back(tmp_path, capsys, fresh_warning) -> None:
    build._LOADED.clear()
    cf = compile_function(f_sparse_in(), cache_dir=tmp_path, opt="-O2 -fno-such-flag-exists")
    assert cf.backend == "casadi"
    assert "compiling with" in capsys.readouterr().err
    np.testing.assert_allclose(cf(np.eye(3), np.ones(3)), np.full(3, 4.0))
    assert not any(tmp_path.rglob("*.so"))


def test_no_compiler_falls_back_in_a_real_process(tmp_path: Path) -> None:
    code = _COMPILE_AND_REPORT.format(tests=str(Path(__file__).parent))
    proc = _run_python(code, tmp_path, CC="/nonexistent/cc")
    report = _report(proc)
    assert report["backend"] == "casadi" and report["stats"]["fallbacks"] == 1
    assert "warning:" in proc.stderr and "/nonexistent/cc" in proc.stderr
    x = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(report["v"], np.sin(x) * np.exp(x[0]), rtol=1e-14)


# ----------------------------------------------------------------------------- pickling


def test_pickle_round_trip_in_process(tmp_path: Path) -> None:
    cf = compile_function(f_mx_solve(), cache_dir=tmp_path)
    back = pickle.loads(pickle.dumps(cf))
    assert back.backend == "c" and back.library_path == cf.library_path
    args = _random_args(f_mx_solve(), np.random.default_rng(3))
    np.testing.assert_array_equal(back(*args), cf(*args))


def test_pickle_loads_from_disk_cache_in_a_new_process(tmp_path: Path) -> None:
    cf = compile_function(f_multi(), cache_dir=tmp_path / "mine")
    blob = tmp_path / "cf.pkl"
    blob.write_bytes(pickle.dumps(cf))
    code = f"""
        import json, pickle
        import numpy as np
        from bipedcli.codegen import codegen_stats
        cf = pickle.loads(open({str(blob)!r}, "rb").read())
        v = cf(np.array([0.1, 0.2, 0.3]), np.ones((2, 3)))[0]
        print(json.dumps({{"stats": codegen_stats(), "backend": cf.backend,
                          "path": str(cf.library_path), "v": v.tolist()}}))
    """
    report = _report(_run_python(code, tmp_path / "unused"))
    assert report["backend"] == "c" and report["stats"]["compiles"] == 0
    assert report["path"] == str(cf.library_path)
    np.testing.assert_array_equal(report["v"], cf(np.array([0.1, 0.2, 0.3]), np.ones((2, 3)))[0])


def test_pickle_of_fallback(monkeypatch, fresh_warning) -> None:
    monkeypatch.setenv("BIPEDCLI_NO_CODEGEN", "1")
    cf = compile_function(f_sparse_in())
    back = pickle.loads(pickle.dumps(cf))
    assert back.backend == "casadi"
    np.testing.assert_allclose(back(np.eye(3), np.ones(3)), np.full(3, 4.0))


# ----------------------------------------------------------------------------- groups


def test_functions_compiled_together_share_one_library(tmp_path: Path) -> None:
    from bipedcli.codegen import compile_functions

    fns = [f_multi(), f_sparse_out(), f_mx_solve()]
    before = codegen_stats()["compiles"]
    group = compile_functions(fns, cache_dir=tmp_path)
    assert codegen_stats()["compiles"] <= before + 1
    assert len({g.library_path for g in group}) == 1 and group[0].backend == "c"
    assert len(list((tmp_path).glob("*.so"))) == 1
    rng = np.random.default_rng(5)
    for fn, cf in zip(fns, group, strict=True):
        args = _random_args(fn, rng)
        for g, r in zip(_as_tuple(cf(*args)), _reference(fn, args), strict=True):
            np.testing.assert_allclose(g.reshape(r.shape), r, rtol=1e-12, atol=1e-14)
    back = pickle.loads(pickle.dumps(group[1]))
    assert back.name == "sparse_out" and back.library_path == group[1].library_path
    x = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(back(x)[1], group[1](x)[1])


def test_functions_compiled_together_need_distinct_names() -> None:
    from bipedcli.codegen import compile_functions

    with pytest.raises(InputError, match=r"distinct names.*'multi'"):
        compile_functions([f_multi(), f_multi()])


def test_solve_ivp_recipe_fast_copy_matches_validated_call() -> None:
    """The documented recipe for solve_ivp (``fast(...).copy()``) gives the same integration."""
    from scipy.integrate import solve_ivp

    q, qdot = ca.SX.sym("q", 2), ca.SX.sym("qdot", 2)
    M = ca.vertcat(ca.horzcat(2.0 + ca.cos(q[1]), 0.3), ca.horzcat(0.3, 1.0))
    qddot = ca.solve(M, -9.81 * ca.sin(q) - 0.1 * qdot)
    x = ca.vertcat(q, qdot)
    cf = compile_function(ca.Function("pend2", [x], [ca.vertcat(qdot, qddot)]))
    y0 = np.array([0.4, -0.3, 0.0, 0.0])
    a = solve_ivp(lambda t, y: cf(y), (0.0, 2.0), y0, rtol=1e-9, atol=1e-9)
    b = solve_ivp(lambda t, y: cf.fast(y).copy(), (0.0, 2.0), y0, rtol=1e-9, atol=1e-9)
    assert a.nfev == b.nfev
    np.testing.assert_array_equal(a.y, b.y)


def test_default_cache_folder(monkeypatch, tmp_path: Path) -> None:
    from bipedcli.codegen import default_cache_dir

    monkeypatch.setenv("BIPEDCLI_CACHE", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c" / "codegen"
    monkeypatch.delenv("BIPEDCLI_CACHE")
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "bipedcli" / "codegen"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "bipedcli" / "codegen"
