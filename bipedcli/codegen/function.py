"""``CompiledFunction``: a CasADi Function evaluated through generated C (or casadi itself).

Three ways to call it, from convenient to fast:

``f(x, u)``
    Validates every argument (Python floats, lists, 1-D or 2-D arrays), returns fresh dense
    numpy arrays: a column vector output of shape ``(n, 1)`` comes back 1-D ``(n,)``, other
    shapes 2-D. One output gives an array, several give a tuple.
``f.fast(x, u)``
    Copies the arguments into preallocated buffers and returns the function's *own* output
    arrays (same shapes as above), overwritten by the next call: copy them if you keep them.
    This is what a simulator's right-hand side should call every step. Note that
    ``scipy.integrate.solve_ivp`` keeps the array its ``fun`` returns (RK45 reuses it after a
    rejected step), so return ``f.fast(...).copy()`` there (about 0.3 µs).
``f.call_into(outs, *ins)``
    No copies at all: ``ins`` and ``outs`` are the caller's float64 buffers of nonzeros (for a
    dense argument: the column-major flattening, i.e. a 1-D contiguous vector or an
    F-contiguous 2-D array). Buffers are checked when first seen; reusing the same buffer
    objects costs nothing extra. ``None`` as an output skips computing it.
``run = f.bound(outs, *ins)``
    Binds the caller's buffers once and returns a zero-argument ``run()`` (for the hottest
    loops; valid until the instance is called with other buffers, so bind a private
    ``copy.copy(f)``).

An instance owns its buffers and is not thread-safe; use one per thread (``copy.copy`` works).
Pickling stores the casadi Function and recompiles (from the disk cache) when unpickled.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi
import numpy as np

from bipedcli import notices
from bipedcli.codegen.build import (
    STATS,
    CodegenUnavailable,
    LoadedLibrary,
    export_name,
    load_library,
)
from bipedcli.codegen.kernels import CasadiKernel, CKernel
from bipedcli.errors import InputError

_warned_fallback = False


@dataclass(frozen=True)
class ArgSpec:
    """Shape and sparsity of one input or output.

    Attributes
    ----------
    name : str
        CasADi name of the argument.
    shape : tuple of int
        Dense shape ``(rows, cols)``.
    nnz : int
        Number of structural nonzeros.
    index : numpy.ndarray
        Position of each nonzero in the column-major flattened dense array.
    """

    name: str
    shape: tuple[int, int]
    nnz: int
    index: np.ndarray

    @property
    def dense(self) -> bool:
        """True when every entry is a structural nonzero."""
        return self.nnz == self.shape[0] * self.shape[1]

    @property
    def size(self) -> int:
        """Number of dense entries."""
        return self.shape[0] * self.shape[1]

    @property
    def out_shape(self) -> tuple[int, ...]:
        """Shape of the numpy array handed out: 1-D for column vectors."""
        rows, cols = self.shape
        return (rows,) if cols == 1 else (rows, cols)


def _spec(name: str, sp: casadi.Sparsity) -> ArgSpec:
    rows, cols = sp.shape
    r, c = sp.get_triplet()
    index = np.asarray(r, dtype=np.intp) + rows * np.asarray(c, dtype=np.intp)
    return ArgSpec(name, (int(rows), int(cols)), int(sp.nnz()), index)


def _warn_once(reason: str) -> None:
    global _warned_fallback
    STATS["fallbacks"] += 1
    if _warned_fallback:
        return
    _warned_fallback = True
    notices.warn(f"compiled functions unavailable ({reason}); using casadi directly (slower)")


class CompiledFunction:
    """A :class:`casadi.Function` evaluated through generated, compiled C.

    Build with :func:`bipedcli.codegen.compile_function`, not directly.

    Parameters
    ----------
    fn : casadi.Function
        The function (no free variables).
    lib : LoadedLibrary or None
        Loaded compiled code; ``None`` selects the casadi fallback.
    opt : str
        Compiler optimisation flags used (kept for pickling).
    cache_dir : path or None
        Disk cache folder requested (kept for pickling; ``None`` is the default folder).
    group : tuple of casadi.Function, optional
        All functions compiled into the same library (kept for pickling).
    specs : tuple of (list of ArgSpec, list of ArgSpec), optional
        The inputs' and outputs' layouts when already known (a copy shares them; they are
        never written).
    """

    def __init__(
        self,
        fn: casadi.Function,
        lib: LoadedLibrary | None,
        *,
        opt: str = "-O2",
        cache_dir: Path | str | None = None,
        group: tuple[casadi.Function, ...] | None = None,
        specs: tuple[list[ArgSpec], list[ArgSpec]] | None = None,
    ) -> None:
        self._fn = fn
        self._group = group if group is not None else (fn,)
        self._lib = lib
        self._opt = opt
        self._cache_dir = cache_dir
        self._name = fn.name()
        if specs is None:
            specs = ([_spec(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())],
                     [_spec(fn.name_out(i), fn.sparsity_out(i)) for i in range(fn.n_out())])
        self._in, self._out = specs
        self._in_index = {s.name: i for i, s in enumerate(self._in)}
        self._kernel: CKernel | CasadiKernel = (
            CKernel(lib, export_name(fn), len(self._in), len(self._out))
            if lib is not None
            else CasadiKernel(fn)
        )
        # internal nonzero buffers, dense views handed out by fast(), and the copy-in targets
        self._in_nz = [np.zeros(s.nnz) for s in self._in]
        self._out_nz = [np.zeros(s.nnz) for s in self._out]
        self._out_dense = [
            nz.reshape(s.out_shape, order="F") if s.dense else np.zeros(s.out_shape, order="F")
            for s, nz in zip(self._out, self._out_nz, strict=True)
        ]
        self._out_flat = [d.reshape(-1, order="F") for d in self._out_dense]  # views
        self._sparse_out = [j for j, s in enumerate(self._out) if not s.dense]
        self._in_target = [
            nz.reshape(s.out_shape, order="F") if s.dense else None
            for s, nz in zip(self._in, self._in_nz, strict=True)
        ]
        self._bound_in: list[Any] = [None] * len(self._in)
        self._bound_out: list[Any] = [None] * len(self._out)
        self._external = True
        self._bind_internal()
        if len(self._out) == 1:
            self._fast_result: Any = self._out_dense[0]
        else:
            self._fast_result = tuple(self._out_dense)

    # ------------------------------------------------------------------ description
    @property
    def name(self) -> str:
        """Name of the CasADi function."""
        return self._name

    @property
    def n_in(self) -> int:
        """Number of inputs."""
        return len(self._in)

    @property
    def n_out(self) -> int:
        """Number of outputs."""
        return len(self._out)

    @property
    def function(self) -> casadi.Function:
        """The wrapped :class:`casadi.Function`."""
        return self._fn

    @property
    def backend(self) -> str:
        """``"c"`` for compiled code, ``"casadi"`` for the fallback."""
        return self._kernel.backend

    @property
    def library_path(self) -> Path | None:
        """File of the loaded shared library (``None`` for the fallback)."""
        return None if self._lib is None else self._lib.path

    def size_in(self, i: int) -> tuple[int, int]:
        """Dense shape of input ``i``.

        Parameters
        ----------
        i : int
            Index of the input, ``0 <= i < n_in``.

        Returns
        -------
        tuple of int
            ``(rows, cols)``.
        """
        return self._in[i].shape

    def size_out(self, i: int) -> tuple[int, int]:
        """Dense shape of output ``i``.

        Parameters
        ----------
        i : int
            Index of the output, ``0 <= i < n_out``.

        Returns
        -------
        tuple of int
            ``(rows, cols)``.
        """
        return self._out[i].shape

    def nnz_in(self, i: int) -> int:
        """Number of structural nonzeros of input ``i``.

        Parameters
        ----------
        i : int
            Index of the input, ``0 <= i < n_in``.

        Returns
        -------
        int
            Length of its ``call_into`` buffer.
        """
        return self._in[i].nnz

    def nnz_out(self, i: int) -> int:
        """Number of structural nonzeros of output ``i``.

        Parameters
        ----------
        i : int
            Index of the output, ``0 <= i < n_out``.

        Returns
        -------
        int
            Length of its ``call_into`` buffer.
        """
        return self._out[i].nnz

    def name_in(self, i: int) -> str:
        """CasADi name of input ``i``.

        Parameters
        ----------
        i : int
            Index of the input, ``0 <= i < n_in``.

        Returns
        -------
        str
            The name.
        """
        return self._in[i].name

    def name_out(self, i: int) -> str:
        """CasADi name of output ``i``.

        Parameters
        ----------
        i : int
            Index of the output, ``0 <= i < n_out``.

        Returns
        -------
        str
            The name.
        """
        return self._out[i].name

    def __repr__(self) -> str:
        return f"CompiledFunction({self._fn!s}, backend={self.backend!r})"

    # ------------------------------------------------------------------ binding
    def _bind_internal(self) -> None:
        if not self._external:
            return
        for i, buf in enumerate(self._in_nz):
            self._kernel.bind_in(i, buf)
            self._bound_in[i] = buf
        for j, buf in enumerate(self._out_nz):
            self._kernel.bind_out(j, buf)
            self._bound_out[j] = buf
        self._external = False

    def _check_buffer(self, spec: ArgSpec, buf: Any, what: str, writable: bool) -> None:
        ok = (
            isinstance(buf, np.ndarray)
            and buf.dtype == np.float64
            and buf.size == spec.nnz
            and (buf.flags.c_contiguous if buf.ndim <= 1 else buf.flags.f_contiguous)
            and (buf.ndim <= 1 or (spec.dense and buf.shape == spec.shape))
            and (buf.flags.writeable or not writable)
        )
        if not ok:
            got = (
                f"{buf.dtype} array of shape {buf.shape}"
                if isinstance(buf, np.ndarray)
                else type(buf).__name__
            )
            raise InputError(
                f"function {self._name!r} {what} {spec.name!r}: call_into needs a contiguous "
                f"{'writable ' if writable else ''}float64 buffer of {spec.nnz} nonzeros "
                f"(column-major), got {got}"
            )

    # ------------------------------------------------------------------ argument handling
    def _size_error(self, i: int, value: Any, got: str | None = None) -> InputError:
        spec = self._in[i]
        if got is None:
            got = f"shape {np.shape(value)}"
        return InputError(
            f"function {self._name!r} argument {spec.name!r} (#{i}): expected "
            f"{spec.size} real value(s) of shape {spec.shape[0]}x{spec.shape[1]}, got {got}"
        )

    def _load_input(self, i: int, value: Any) -> None:
        """Validate ``value`` and write its nonzeros into the internal buffer of input ``i``."""
        spec = self._in[i]
        try:
            a = np.asarray(value)
            if a.dtype.kind == "c":
                raise self._size_error(i, value, "complex values")
            a = a.astype(np.float64, copy=False)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            raise self._size_error(i, value, f"non-numeric {type(value).__name__}") from exc
        rows, cols = spec.shape
        if a.shape == spec.shape:
            flat = a.reshape(-1, order="F")
        elif min(rows, cols) <= 1 and a.size == spec.size and sum(d > 1 for d in a.shape) <= 1:
            flat = a.reshape(-1)  # a vector given in any orientation, or a scalar
        else:
            raise self._size_error(i, value)
        if spec.dense:
            self._in_nz[i][:] = flat
        else:
            np.take(flat, spec.index, out=self._in_nz[i])

    def _collect(self, args: tuple[Any, ...], kwargs: dict[str, Any]) -> list[Any]:
        n = len(self._in)
        if len(args) > n:
            raise InputError(
                f"function {self._name!r} takes {n} argument(s) "
                f"({', '.join(s.name for s in self._in)}), got {len(args)}"
            )
        values: list[Any] = list(args) + [None] * (n - len(args))
        for key, value in kwargs.items():
            i = self._in_index.get(key)
            if i is None:
                raise InputError(
                    f"function {self._name!r} has no argument {key!r}; "
                    f"arguments are {', '.join(s.name for s in self._in)}"
                )
            if i < len(args):
                raise InputError(f"function {self._name!r} argument {key!r} given twice")
            values[i] = value
        missing = [self._in[i].name for i, v in enumerate(values) if v is None]
        if missing:
            raise InputError(f"function {self._name!r} is missing argument(s) {', '.join(missing)}")
        return values

    def _set_inputs(self, args: Sequence[Any]) -> None:
        """Copy one value per input into the internal buffers (validated)."""
        targets = self._in_target
        for i, x in enumerate(args):
            t = targets[i]
            try:  # fast path: a real array of exactly the dense shape (1-D for column vectors)
                if t is None or x.shape != t.shape or x.dtype.kind not in "fiu":
                    raise AttributeError
                t[...] = x
            except (AttributeError, TypeError, ValueError):
                self._load_input(i, x)  # anything else: convert, check the size, or raise

    def _scatter_sparse(self) -> None:
        for j in self._sparse_out:
            self._out_flat[j][self._out[j].index] = self._out_nz[j]

    # ------------------------------------------------------------------ calls
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Evaluate with full validation; returns fresh dense arrays.

        Parameters
        ----------
        *args, **kwargs
            One value per input, positionally or by the CasADi input name: floats, sequences
            or arrays of the input's dense shape (vectors in any orientation).

        Returns
        -------
        numpy.ndarray or tuple of numpy.ndarray
            Dense outputs (column vectors 1-D); a tuple when there are several outputs.

        Raises
        ------
        InputError
            Wrong number, name or size of arguments; the message names the function, the
            argument and the expected size.
        """
        if kwargs or len(args) != len(self._in):
            args = tuple(self._collect(args, kwargs))
        self._set_inputs(args)
        self._bind_internal()
        self._kernel.run()
        self._scatter_sparse()
        outs = tuple(d.copy() for d in self._out_dense)
        return outs[0] if len(outs) == 1 else outs

    def fast(self, *args: Any) -> Any:
        """Evaluate into the function's own output arrays (overwritten by the next call).

        Parameters
        ----------
        *args
            One value per input, positionally. Arrays of the input's dense shape (1-D for
            column vectors) take the fast path; anything else goes through full validation.

        Returns
        -------
        numpy.ndarray or tuple of numpy.ndarray
            The internal dense output arrays (column vectors 1-D). Do not modify them; copy
            them if you keep them past the next call.
        """
        if len(args) != len(self._in):
            self._collect(args, {})  # raises the right message
        self._set_inputs(args)
        if self._external:
            self._bind_internal()
        self._kernel.run()
        if self._sparse_out:
            self._scatter_sparse()
        return self._fast_result

    def call_into(self, outs: Sequence[np.ndarray | None], *ins: np.ndarray | None) -> None:
        """Evaluate from caller buffers of nonzeros into caller buffers, without copies.

        Parameters
        ----------
        outs : sequence of numpy.ndarray or None
            One writable float64 buffer per output holding ``nnz_out(j)`` values in
            column-major order (1-D contiguous, or F-contiguous of the dense shape); ``None``
            skips that output.
        *ins : numpy.ndarray or None
            One float64 buffer per input holding ``nnz_in(i)`` values in column-major order;
            ``None`` means all zeros.

        Raises
        ------
        InputError
            A wrong count, dtype, size or memory layout of a buffer.
        """
        self._check_counts("call_into", outs, ins)
        kernel = self._kernel
        bound = self._bound_in
        for i, buf in enumerate(ins):
            if buf is not bound[i]:
                if buf is not None:
                    self._check_buffer(self._in[i], buf, "input", writable=False)
                kernel.bind_in(i, buf)
                bound[i] = buf
                self._external = True
        bound = self._bound_out
        for j, buf in enumerate(outs):
            if buf is not bound[j]:
                if buf is not None:
                    self._check_buffer(self._out[j], buf, "output", writable=True)
                kernel.bind_out(j, buf)
                bound[j] = buf
                self._external = True
        kernel.run()

    def _check_counts(self, what: str, outs: Sequence[np.ndarray | None],
                      ins: Sequence[np.ndarray | None]) -> None:
        """One buffer per output and per input, or a clear error naming ``what``."""
        if len(ins) != len(self._in) or len(outs) != len(self._out):
            raise InputError(
                f"function {self._name!r}: {what} needs {len(self._out)} output and "
                f"{len(self._in)} input buffer(s), got {len(outs)} and {len(ins)}"
            )

    def bound(self, outs: Sequence[np.ndarray | None], *ins: np.ndarray | None
              ) -> Callable[[], None]:
        """Bind caller buffers once; return a zero-argument evaluation (the fastest call).

        The returned callable evaluates from ``ins`` into ``outs`` (buffers as for
        :meth:`call_into`, checked here once) with no per-call checks. It is valid until the
        next :meth:`call_into`, :meth:`fast` or call of this instance with other buffers
        rebinds them, so use it on a private instance (``copy.copy(f)``).

        Parameters
        ----------
        outs : sequence of numpy.ndarray or None
            One writable output buffer per output (``None`` skips it).
        *ins : numpy.ndarray or None
            One input buffer per input (``None`` means all zeros).

        Returns
        -------
        callable
            ``run()`` evaluating the function in place.

        Raises
        ------
        InputError
            A wrong count, dtype, size or memory layout of a buffer.
        """
        self._check_counts("bound", outs, ins)
        for i, buf in enumerate(ins):
            if buf is not None:
                self._check_buffer(self._in[i], buf, "input", writable=False)
        for j, buf in enumerate(outs):
            if buf is not None:
                self._check_buffer(self._out[j], buf, "output", writable=True)
        for i, buf in enumerate(ins):
            self._kernel.bind_in(i, buf)
            self._bound_in[i] = buf
        for j, buf in enumerate(outs):
            self._kernel.bind_out(j, buf)
            self._bound_out[j] = buf
        self._external = True
        return self._kernel.run

    # ------------------------------------------------------------------ copying, pickling
    def __copy__(self) -> CompiledFunction:
        return CompiledFunction(
            self._fn, self._lib, opt=self._opt, cache_dir=self._cache_dir, group=self._group,
            specs=(self._in, self._out),
        )

    def __reduce__(self) -> tuple[Any, ...]:
        index = next(k for k, g in enumerate(self._group) if g is self._fn)
        return (_rebuild, (self._group, index, self._opt, self._cache_dir))


def _rebuild(
    group: tuple[casadi.Function, ...], index: int, opt: str, cache_dir: Path | str | None
) -> CompiledFunction:
    """Unpickling: compile again, which loads the library from the disk cache when present."""
    return compile_functions(group, cache_dir=cache_dir, opt=opt)[index]


def _check_function(fn: Any) -> None:
    if not isinstance(fn, casadi.Function):
        raise InputError(f"compile_function needs a casadi.Function, got {type(fn).__name__}")
    if fn.has_free():
        raise InputError(
            f"function {fn.name()!r} has free variables {fn.get_free()}; make them inputs"
        )


def compile_functions(
    fns: Sequence[casadi.Function], *, cache_dir: Path | str | None = None, opt: str = "-O2"
) -> list[CompiledFunction]:
    """Compile several functions into one shared library (one compiler run), wrap each.

    Same caching and fallback as :func:`compile_function`; use it for the handful of
    functions a simulation needs together (right-hand side, events, reset map) to pay for one
    compiler run instead of several.

    Parameters
    ----------
    fns : sequence of casadi.Function
        Functions with distinct names (their C entry points), no free variables.
    cache_dir : path, optional
        Disk cache folder; default as in :func:`compile_function`.
    opt : str
        Compiler optimisation flags, default ``"-O2"``.

    Returns
    -------
    list of CompiledFunction
        One wrapper per function, in the given order.

    Raises
    ------
    InputError
        If an item is not a casadi Function, has free variables, or two names coincide.
    """
    group = tuple(fns)
    for fn in group:
        _check_function(fn)
    names = [fn.name() for fn in group]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise InputError(f"functions compiled together need distinct names; repeated: {dupes}")
    lib: LoadedLibrary | None = None
    if group:
        try:
            lib = load_library(group, cache_dir=cache_dir, opt=opt)
        except CodegenUnavailable as exc:
            _warn_once(str(exc))
    return [CompiledFunction(fn, lib, opt=opt, cache_dir=cache_dir, group=group) for fn in group]


def compile_function(
    fn: casadi.Function, *, cache_dir: Path | str | None = None, opt: str = "-O2"
) -> CompiledFunction:
    """Compile a :class:`casadi.Function` to C, load it, and wrap it for fast numpy calls.

    The library is cached on disk (see :func:`bipedcli.codegen.default_cache_dir`) by the
    sha256 of the generated source and the compiler flags, and in memory for this process.
    Without a C compiler, with ``BIPEDCLI_NO_CODEGEN=1``, or if compilation fails, the result
    has the same interface but calls casadi directly, and a warning is printed once.

    Parameters
    ----------
    fn : casadi.Function
        Function to compile (SX or MX, no free variables).
    cache_dir : path, optional
        Disk cache folder; default ``$BIPEDCLI_CACHE/codegen`` or ``~/.cache/bipedcli/codegen``.
    opt : str
        Compiler optimisation flags, default ``"-O2"`` (``"-O1"`` compiles huge functions
        much faster).

    Returns
    -------
    CompiledFunction
        A new wrapper (its own buffers) around the shared loaded library.

    Raises
    ------
    InputError
        If ``fn`` is not a casadi Function or has free variables.

    Examples
    --------
    >>> import casadi as ca
    >>> x = ca.SX.sym("x", 2)
    >>> f = compile_function(ca.Function("f", [x], [ca.sin(x)]))
    >>> f([0.0, 1.0]).shape
    (2,)
    """
    _check_function(fn)
    return compile_functions([fn], cache_dir=cache_dir, opt=opt)[0]
