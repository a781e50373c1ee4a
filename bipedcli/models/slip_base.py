"""Shared machinery of the SLIP family: symbolic function set and numpy wrappers.

Each model builds its physics once as CasADi SX expressions and stores one
:class:`casadi.Function` per quantity in :attr:`SymbolicModel.fn`. By convention the **last**
input of every function is the parameter vector ``p`` (:attr:`SymbolicModel.p_names`), so that
direct collocation can optimize the parameters together with the trajectory. The numeric
methods of the models are thin wrappers: numpy in, numpy out, ``p`` defaulting to
:attr:`SymbolicModel.p_default`.

Batched evaluation: pass 2-D arrays whose rows are samples (shape ``(N, n)``) for the state
arguments; the call goes through ``Function.map(N)`` and the outputs gain a leading axis ``N``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from types import SimpleNamespace
from typing import Any, TypeVar

import casadi as ca
import numpy as np
import numpy.typing as npt

from bipedcli.errors import InputError

Arr = npt.ArrayLike
"""Array argument: numpy array, sequence or scalar (SI units as documented)."""
PArg = npt.ArrayLike | Mapping[str, float] | None
"""Parameter argument: full vector, mapping of some names, or None for ``p_default``."""
F = TypeVar("F", bound=Callable[..., Any])


GLOSSARY: dict[str, str] = {
    "q": "array_like, (n_q,) or (N, n_q)\n    Single stance coordinates (m, rad), see the "
    "model class; rows of a 2-D array are a batch.",
    "qdot": "array_like, (n_q,) or (N, n_q)\n    Generalized velocities (m/s, rad/s).",
    "qddot": "array_like, (n_q,) or (N, n_q)\n    Generalized accelerations (m/s^2, rad/s^2).",
    "x": "array_like, (2 n,) or (N, 2 n)\n    State ``[q, qdot]`` (single stance) or "
    "``[z, zdot]`` (double stance).",
    "x_st": "float\n    Horizontal position of the stance foot on the ground (m).",
    "z": "array_like, (2,) or (N, 2)\n    CoM position ``[x_CoM, y_CoM]`` (m) in double stance.",
    "zdot": "array_like, (2,) or (N, 2)\n    CoM velocity (m/s) in double stance.",
    "feet": "array_like, (2,)\n    ``[x_st, x_sw]`` (m): leading foot (new stance foot) and "
    "trailing foot (lifts off).",
    "u": "array_like, optional\n    Variable stiffness inputs (VSLIP-SL only): ``[u1, u2, u3]`` "
    "(N/m, N*m/rad, N/m) in single stance, ``[u4, u5]`` (N/m) in double stance; None = zeros.",
    "p": "array_like or mapping, optional\n    Parameter vector in ``p_names`` order, or a "
    "mapping of some names; None = ``p_default``.",
}


def numpydoc(returns: str) -> Callable[[F], F]:
    """Decorator: append numpydoc Parameters (from :data:`GLOSSARY`) and Returns sections.

    Parameters
    ----------
    returns : str
        Text of the Returns section, ``"type\n    description"``.

    Returns
    -------
    callable
        The decorator.
    """

    def deco(func: F) -> F:
        names = [n for n in inspect.signature(func).parameters if n != "self"]
        lines = [inspect.cleandoc(func.__doc__ or ""), "", "Parameters", "----------"]
        lines += [f"{n} : {GLOSSARY[n]}" for n in names]
        lines += ["", "Returns", "-------", returns]
        func.__doc__ = "\n".join(lines)
        return func

    return deco


class FunctionSet(SimpleNamespace):
    """Attribute namespace of named :class:`casadi.Function` objects (``m.fn.mass_matrix``)."""

    def names(self) -> list[str]:
        """Return the sorted names of the functions in the set."""
        return sorted(vars(self))

    def __getitem__(self, name: str) -> ca.Function:
        return getattr(self, name)


class SymbolicModel:
    """Base class: parameter vector handling and numeric evaluation of ``fn`` entries.

    Subclasses set ``name``, ``constants``, ``p_names``, ``p_default`` and fill ``fn``.
    """

    name: str = "model"

    def __init__(self, constants: Mapping[str, float], params: Mapping[str, float]) -> None:
        self.constants: dict[str, float] = dict(constants)
        self.p_names: tuple[str, ...] = tuple(params)
        self.p_default: np.ndarray = np.array([params[n] for n in self.p_names], dtype=float)
        self.p_default.setflags(write=False)
        self.p_sym: ca.SX = ca.SX.sym("p", len(self.p_names))
        self.fn = FunctionSet()
        self._maps: dict[tuple[str, int], ca.Function] = {}
        self._meta: dict[str, tuple[ca.Function, tuple, tuple]] = {}

    def spec(self) -> dict[str, Any]:
        """Return a JSON-able description ``{model, constants, p}`` (for provenance/cache keys).

        Returns
        -------
        dict
            ``model`` name, ``constants`` (SI) and default parameters ``p`` by name.
        """
        return {
            "model": self.name,
            "constants": dict(self.constants),
            "p": dict(zip(self.p_names, self.p_default.tolist(), strict=True)),
        }

    def __reduce__(self) -> tuple:
        """Pickle by rebuilding from constants and default parameters (SX do not pickle)."""
        return (self.__class__, self._init_args())

    def _init_args(self) -> tuple:
        return (dict(self.constants), dict(zip(self.p_names, self.p_default.tolist(), strict=True)))

    # ------------------------------------------------------------------ parameters
    def p_of(
        self, p: Sequence[float] | np.ndarray | Mapping[str, float] | None = None, **changes: float
    ) -> np.ndarray:
        """Return a full parameter vector.

        Parameters
        ----------
        p : array_like or mapping, optional
            Full vector in :attr:`p_names` order, or a mapping name -> value of some
            parameters (the others from :attr:`p_default`). None: :attr:`p_default`.
        **changes : float
            Individual parameter values replacing entries of ``p``.

        Returns
        -------
        numpy.ndarray
            Shape ``(len(p_names),)``.
        """
        if p is None:
            vec = self.p_default.copy()
        elif isinstance(p, Mapping):
            vec = self.p_default.copy()
            changes = {**dict(p), **changes}
        else:
            vec = np.asarray(p, dtype=float).reshape(-1).copy()
            if vec.shape != self.p_default.shape:
                raise InputError(
                    f"{self.name} parameter vector has {vec.size} entries; expected "
                    f"{self.p_default.size} ({', '.join(self.p_names)})"
                )
        for key, value in changes.items():
            if key not in self.p_names:
                raise InputError(
                    f"unknown {self.name} parameter {key!r}; allowed: {', '.join(self.p_names)}"
                )
            vec[self.p_names.index(key)] = float(value)
        return vec

    def _pi(self, name: str) -> ca.SX:
        """Symbolic entry ``name`` of the parameter vector."""
        return self.p_sym[self.p_names.index(name)]

    # ------------------------------------------------------------------ building
    def _add(
        self, name: str, inputs: Sequence[tuple[str, ca.SX]], outputs: Sequence[tuple[str, ca.SX]]
    ) -> None:
        """Create ``fn.<name>`` with inputs ``(..., p)`` and the given outputs."""
        ins = [s for _, s in inputs] + [self.p_sym]
        in_names = [n for n, _ in inputs] + ["p"]
        f = ca.Function(name, ins, [e for _, e in outputs], in_names, [n for n, _ in outputs])
        setattr(self.fn, name, f)
        self._meta[name] = (
            f,
            tuple((f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in() - 1)),
            tuple((f.size1_out(j), f.size2_out(j)) for j in range(f.n_out())),
        )

    # ------------------------------------------------------------------ evaluation
    def _eval(self, name: str, *args: Any, p: Any = None) -> Any:
        """Evaluate ``fn.<name>`` on numpy arguments; see module docstring for batching."""
        f, in_meta, out_meta = self._meta[name]
        pv = self.p_default if p is None else self.p_of(p)
        arrays = []
        batch = None
        for a, (in_name, rows, cols) in zip(args, in_meta, strict=True):
            arr = np.asarray(a, dtype=float)
            size = rows * cols
            if arr.size == size and arr.ndim <= 1:
                arrays.append(arr)
            elif arr.ndim == 2 and arr.shape[1] == size and cols == 1:
                if batch is not None and batch != arr.shape[0]:
                    raise InputError(
                        f"{self.name}.{name}: batched arguments have {batch} and "
                        f"{arr.shape[0]} rows; they must match"
                    )
                batch = arr.shape[0]
                arrays.append(arr.T)
            elif arr.size == size:
                arrays.append(arr.reshape(rows, cols, order="F"))
            else:
                raise InputError(
                    f"{self.name}.{name}: argument {in_name!r} has shape {arr.shape}; "
                    f"expected {size} values (or rows of {size} values)"
                )
        if batch is None:
            res = f(*arrays, pv)
            if len(out_meta) == 1:
                return _shape(np.asarray(res), *out_meta[0])
            return tuple(_shape(np.asarray(r), *m) for r, m in zip(res, out_meta, strict=True))
        key = (name, batch)
        if key not in self._maps:
            self._maps[key] = f.map(batch)
        res = _as_tuple(self._maps[key](*arrays, pv))
        outs = [_shape_batch(np.asarray(r), *m, batch) for r, m in zip(res, out_meta, strict=True)]
        return outs[0] if len(outs) == 1 else tuple(outs)


def _shape(r: np.ndarray, rows: int, cols: int) -> Any:
    if rows * cols == 1:
        return float(r.reshape(-1)[0])
    if cols == 1:
        return r.reshape(rows)
    return r.reshape(rows, cols)


def _shape_batch(r: np.ndarray, rows: int, cols: int, n: int) -> np.ndarray:
    out = r.reshape(rows, n, cols).transpose(1, 0, 2)
    if rows * cols == 1:
        return out.reshape(n)
    if cols == 1:
        return out.reshape(n, rows)
    return out


def _as_tuple(res: Any) -> tuple:
    if isinstance(res, tuple | list):
        return tuple(res)
    return (res,)
