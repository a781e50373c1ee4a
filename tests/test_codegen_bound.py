"""``CompiledFunction.bound``: buffers bound once, a zero-argument evaluation."""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pytest

from bipedcli.codegen import compile_function
from bipedcli.errors import InputError


@pytest.fixture(scope="module")
def fn():
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p")
    return compile_function(ca.Function("bound_test_f", [x, p], [ca.sin(x) * p, ca.sumsqr(x)]))


def test_bound_run_reads_and_writes_the_bound_buffers(fn):
    f = copy.copy(fn)
    x, p, y, s = np.zeros(3), np.zeros(1), np.zeros(3), np.zeros(1)
    run = f.bound([y, s], x, p)
    for k in range(3):
        x[:] = [0.1 * k, 0.2, -0.3]
        p[0] = 2.0 + k
        run()
        np.testing.assert_allclose(y, np.sin(x) * p[0], rtol=1e-15)
        assert s[0] == pytest.approx(float(x @ x), rel=1e-15)
    # the original instance is untouched by the private copy's binding
    np.testing.assert_allclose(fn([1.0, 2.0, 3.0], 1.0)[0], np.sin([1.0, 2.0, 3.0]))


def test_bound_checks_buffers_once(fn):
    f = copy.copy(fn)
    with pytest.raises(InputError, match="needs 2 output and 2 input"):
        f.bound([np.zeros(3)], np.zeros(3), np.zeros(1))
    with pytest.raises(InputError, match="float64 buffer of 3 nonzeros"):
        f.bound([np.zeros(3), np.zeros(1)], np.zeros(4), np.zeros(1))
    with pytest.raises(InputError, match="writable"):
        ro = np.zeros(3)
        ro.flags.writeable = False
        f.bound([ro, np.zeros(1)], np.zeros(3), np.zeros(1))
