"""The two evaluation back ends behind :class:`bipedcli.codegen.CompiledFunction`.

Both work on *nonzero buffers*: one contiguous float64 vector per input and output holding the
entries of the CasADi sparsity pattern in CasADi's (column-major, CCS) order. A kernel is bound
to buffers once (:meth:`bind_in` / :meth:`bind_out`) and then :meth:`run` evaluates the
function from the bound inputs into the bound outputs without allocating.
"""

from __future__ import annotations

import ctypes
import weakref

import casadi
import numpy as np

from bipedcli.codegen.build import LoadedLibrary
from bipedcli.errors import JobFailedError

_c_ll = ctypes.c_longlong
_c_vp = ctypes.c_void_p


def _address(buf: np.ndarray | None) -> int | None:
    return None if buf is None else buf.ctypes.data


class CKernel:
    """Calls the generated ``int name(const double** arg, double** res, long long* iw,
    double* w, int mem)`` through ctypes with preallocated pointer and work arrays.

    Parameters
    ----------
    lib : LoadedLibrary
        The loaded shared library.
    symbol : str
        Name of the function in the library.
    n_in, n_out : int
        Number of inputs and outputs of the function.
    """

    backend = "c"

    def __init__(self, lib: LoadedLibrary, symbol: str, n_in: int, n_out: int) -> None:
        cdll = lib.cdll
        name = symbol
        self._fun = cdll[name]
        self._fun.restype = ctypes.c_int
        self._fun.argtypes = None  # arguments are passed as prebuilt ctypes objects (fastest)
        work = cdll[f"{name}_work"]
        work.restype = ctypes.c_int
        work.argtypes = [ctypes.POINTER(_c_ll)] * 4
        sizes = [_c_ll(0) for _ in range(4)]
        if work(*(ctypes.byref(s) for s in sizes)) != 0:
            raise RuntimeError(f"{name}_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (max(int(s.value), 1) for s in sizes)
        self._arg = (_c_vp * max(sz_arg, n_in))()
        self._res = (_c_vp * max(sz_res, n_out))()
        self._iw = np.zeros(sz_iw, dtype=np.int64)
        self._w = np.zeros(sz_w, dtype=np.float64)
        # memory management entry points (no-ops for most functions, required for some)
        for suffix in ("incref", "checkout", "release", "decref"):
            getattr(cdll, f"{name}_{suffix}").restype = (
                ctypes.c_int if suffix == "checkout" else None
            )
        cdll[f"{name}_incref"]()
        mem = int(cdll[f"{name}_checkout"]())
        self._finalizer = weakref.finalize(
            self, _release, cdll[f"{name}_release"], cdll[f"{name}_decref"], mem
        )
        self._cargs = (
            _c_vp(ctypes.addressof(self._arg)),
            _c_vp(ctypes.addressof(self._res)),
            _c_vp(self._iw.ctypes.data),
            _c_vp(self._w.ctypes.data),
            ctypes.c_int(mem),
        )
        self._name = name

    def bind_in(self, i: int, buf: np.ndarray | None) -> None:
        """Point input ``i`` at ``buf`` (``None`` means all zeros)."""
        self._arg[i] = _address(buf)

    def bind_out(self, i: int, buf: np.ndarray | None) -> None:
        """Point output ``i`` at ``buf`` (``None`` means not computed)."""
        self._res[i] = _address(buf)

    def run(self) -> None:
        """Evaluate from the bound inputs into the bound outputs."""
        if self._fun(*self._cargs) != 0:
            raise JobFailedError(f"compiled function {self._name!r} returned an error status")


def _release(release, decref, mem: int) -> None:
    release(mem)
    decref()


class CasadiKernel:
    """Fallback with the same contract: calls the :class:`casadi.Function` itself.

    Parameters
    ----------
    fn : casadi.Function
        The function to evaluate.
    """

    backend = "casadi"

    def __init__(self, fn: casadi.Function) -> None:
        self._fn = fn
        self._sp_in = [fn.sparsity_in(i) for i in range(fn.n_in())]
        self._ins: list[np.ndarray | None] = [None] * fn.n_in()
        self._outs: list[np.ndarray | None] = [None] * fn.n_out()

    def bind_in(self, i: int, buf: np.ndarray | None) -> None:
        """Use ``buf`` as input ``i`` (``None`` means all zeros)."""
        self._ins[i] = buf

    def bind_out(self, i: int, buf: np.ndarray | None) -> None:
        """Write output ``i`` into ``buf`` (``None`` means discard)."""
        self._outs[i] = buf

    def run(self) -> None:
        """Evaluate from the bound inputs into the bound outputs."""
        args = [
            casadi.DM(sp, 0.0)
            if buf is None
            else (buf.reshape(sp.shape, order="F") if sp.is_dense() else casadi.DM(sp, buf))
            for sp, buf in zip(self._sp_in, self._ins, strict=True)
        ]
        res = self._fn.call(args)
        for buf, value in zip(self._outs, res, strict=True):
            if buf is not None:
                buf[:] = np.asarray(value.nonzeros(), dtype=np.float64)
