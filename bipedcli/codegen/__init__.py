"""Compiled CasADi functions: the fast numeric path used by simulation.

``compile_function(fn)`` generates C for a :class:`casadi.Function`, compiles it once into a
shared library cached on disk (content addressed) and in memory, and returns a
:class:`CompiledFunction` called from numpy through ctypes with preallocated buffers::

    from bipedcli.codegen import compile_function
    rhs = compile_function(casadi_rhs)       # casadi.Function (x, u) -> xdot
    xdot = rhs(x, u)                         # validated, fresh arrays
    xdot = rhs.fast(x, u)                    # internal buffer, overwritten next call
    rhs.call_into([xdot_buf], x_buf, u_buf)  # caller buffers, no copies

Without a C compiler (or with ``BIPEDCLI_NO_CODEGEN=1``) the same interface calls casadi.
"""

from __future__ import annotations

from bipedcli.codegen.build import STATS, default_cache_dir
from bipedcli.codegen.function import (
    ArgSpec,
    CompiledFunction,
    compile_function,
    compile_functions,
)

__all__ = [
    "ArgSpec",
    "CompiledFunction",
    "codegen_stats",
    "compile_function",
    "compile_functions",
    "default_cache_dir",
]


def codegen_stats() -> dict[str, int]:
    """Counters of this process: ``compiles``, ``disk_hits``, ``memory_hits``, ``fallbacks``."""
    return dict(STATS)
