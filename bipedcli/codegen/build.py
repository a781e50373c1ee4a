"""Generate C for a CasADi Function, compile it into a cached shared library, load it.

The disk cache lives in ``$BIPEDCLI_CACHE/codegen`` (default ``~/.cache/bipedcli/codegen``,
``$XDG_CACHE_HOME`` honoured). Each library is named by the sha256 of the generated C source,
the compiler command and the machine type, so identical functions share one file and any change
to the function, the flags or the compiler gives a new file. Libraries are compiled under a
temporary name and moved into place with :func:`os.replace`, so concurrent processes compiling
the same function both succeed and nobody ever loads a half-written file.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import platform
import secrets
import shlex
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi

#: Name given to the code generator: the prefix of the generated file's internal symbols.
#: Fixed so that the source (and hence the cache key) does not depend on where it is written.
_GENERATOR_NAME = "bipedcg"

#: Options of :class:`casadi.CodeGenerator` (casadi 3.8): a standalone C file, double
#: precision, 64-bit integers (``casadi_int`` is ``long long``, matching ``ctypes.c_longlong``).
_GENERATOR_OPTIONS = {"with_header": False, "casadi_real": "double", "casadi_int": "long long"}

#: Seconds allowed for one compiler run before giving up (and falling back to casadi).
COMPILE_TIMEOUT_S = 600.0

#: Counters of this process, for tests and diagnostics (see :func:`codegen_stats`).
STATS: dict[str, int] = {"compiles": 0, "disk_hits": 0, "memory_hits": 0, "fallbacks": 0}

_LOADED: dict[str, LoadedLibrary] = {}
_LOCK = threading.Lock()


class CodegenUnavailable(Exception):  # noqa: N818 - internal signal, not an error for users
    """The compiled path cannot be used here; the message says why (caller falls back)."""


@dataclass(frozen=True)
class LoadedLibrary:
    """A loaded shared library holding one or more generated CasADi functions.

    Attributes
    ----------
    key : str
        sha256 hex digest naming the library in the cache.
    path : pathlib.Path
        File the library was loaded from.
    cdll : ctypes.CDLL
        The loaded library (kept alive for the life of the process).
    symbols : tuple of str
        Entry points it holds (see :func:`export_name`).
    """

    key: str
    path: Path
    cdll: ctypes.CDLL
    symbols: tuple[str, ...]


def default_cache_dir() -> Path:
    """Folder of the compiled-function disk cache.

    Returns
    -------
    pathlib.Path
        ``$BIPEDCLI_CACHE/codegen`` if ``BIPEDCLI_CACHE`` is set, else
        ``$XDG_CACHE_HOME/bipedcli/codegen``, else ``~/.cache/bipedcli/codegen``.
    """
    from bipedcli.store.paths import cache_root

    return cache_root() / "codegen"


def codegen_disabled() -> bool:
    """True when ``BIPEDCLI_NO_CODEGEN`` asks for the casadi path (``1``, ``true``, ``yes``)."""
    return os.environ.get("BIPEDCLI_NO_CODEGEN", "").strip().lower() in {"1", "true", "yes", "on"}


def compiler_command() -> list[str]:
    """The C compiler command: ``$CC`` split like a shell would, else ``cc``.

    Raises
    ------
    CodegenUnavailable
        If the compiler executable is not found on ``PATH``.
    """
    cmd = shlex.split(os.environ.get("CC", "").strip() or "cc")
    if shutil.which(cmd[0]) is None:
        raise CodegenUnavailable(f"no C compiler {cmd[0]!r} found on PATH (set CC)")
    return cmd


def generate_source(fns: Sequence[casadi.Function]) -> str:
    """Standalone C source of the functions as written by :class:`casadi.CodeGenerator`.

    Parameters
    ----------
    fns : sequence of casadi.Function
        Functions to put in one file; each is exported as :func:`export_name`.

    Returns
    -------
    str
        The C source (deterministic for a given function graph).

    Raises
    ------
    CodegenUnavailable
        If CasADi cannot generate code for one of them (e.g. it embeds a Python callback).
    """
    gen = casadi.CodeGenerator(f"{_GENERATOR_NAME}.c", dict(_GENERATOR_OPTIONS))
    for fn in fns:
        try:
            # export under a prefixed name: a function called e.g. "const" or "sin" would
            # otherwise clash with a C keyword or a libm symbol
            gen.add(fn.wrap(export_name(fn)))
        except RuntimeError as exc:
            msg = str(exc).strip()
            first = msg.splitlines()[0] if msg else type(exc).__name__
            raise CodegenUnavailable(
                f"casadi cannot generate C for {fn.name()!r}: {first}"
            ) from exc
    return gen.dump()


def export_name(fn: casadi.Function) -> str:
    """Name of the C entry point generated for ``fn`` (its name with a fixed prefix).

    Parameters
    ----------
    fn : casadi.Function
        The function.

    Returns
    -------
    str
        ``"bipedcg_" + fn.name()``.
    """
    return f"{_GENERATOR_NAME}_{fn.name()}"


def compile_flags(opt: str) -> list[str]:
    """Flags passed to the compiler besides the file names.

    Parameters
    ----------
    opt : str
        Optimisation flags, split like a shell would (e.g. ``"-O2 -march=native"``).

    Returns
    -------
    list of str
        ``["-shared", "-fPIC", *opt]``.
    """
    return ["-shared", "-fPIC", *shlex.split(opt)]


def cache_key(source: str, cc: list[str], flags: list[str]) -> str:
    """sha256 of the C source, the compiler command, the flags and the machine type.

    Parameters
    ----------
    source : str
        Generated C source.
    cc : list of str
        Compiler command.
    flags : list of str
        Compiler flags.

    Returns
    -------
    str
        Hex digest naming the library in the cache.
    """
    h = hashlib.sha256()
    for part in (source, " ".join(cc), " ".join(flags), platform.machine(), platform.system()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _compile(source: str, target: Path, cc: list[str], flags: list[str]) -> None:
    """Compile ``source`` into ``target`` atomically (temporary name, then :func:`os.replace`)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    token = f"{os.getpid()}.{secrets.token_hex(4)}"
    tmp_c = target.with_name(f"{target.stem}.{token}.c")
    tmp_so = target.with_name(f"{target.stem}.{token}.so.tmp")
    try:
        tmp_c.write_text(source)
        cmd = [*cc, *flags, "-o", str(tmp_so), str(tmp_c), "-lm"]
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S, check=False
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CodegenUnavailable(f"compiler {cc[0]!r} could not run: {exc}") from exc
        if proc.returncode != 0:
            lines = (proc.stderr or proc.stdout or "").strip().splitlines()
            why = lines[0] if lines else f"exit status {proc.returncode}"
            raise CodegenUnavailable(f"compiling with {' '.join(cc)} failed: {why}")
        STATS["compiles"] += 1
        # keep the source beside the library for inspection (also replaced atomically)
        os.replace(tmp_c, target.with_suffix(".c"))
        os.replace(tmp_so, target)
    finally:
        for tmp in (tmp_c, tmp_so):
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


def _private_cache_dir() -> Path:
    """A per-process temporary folder, used when the cache folder cannot be written."""
    return Path(tempfile.mkdtemp(prefix="bipedcli-codegen-"))


#: The entry points CasADi generates for each function besides the function itself.
CASADI_SUFFIXES = ("", "_work", "_checkout", "_release", "_incref", "_decref")


def _load(key: str, path: Path, symbols: tuple[str, ...],
          suffixes: tuple[str, ...] = CASADI_SUFFIXES) -> LoadedLibrary:
    """dlopen ``path`` and check that it exports every entry point (else ``OSError``)."""
    cdll = ctypes.CDLL(str(path))
    for sym in symbols:
        for suffix in suffixes:
            if not hasattr(cdll, sym + suffix):
                raise OSError(f"{path} does not export {sym + suffix}")
    return LoadedLibrary(key, path, cdll, symbols)


def load_library(
    fns: Sequence[casadi.Function], *, cache_dir: Path | str | None = None, opt: str = "-O2"
) -> LoadedLibrary:
    """Generate, compile (unless cached) and load the C code of ``fns`` as one library.

    Parameters
    ----------
    fns : sequence of casadi.Function
        Functions to compile, with distinct names and no free variables.
    cache_dir : path, optional
        Disk cache folder (default :func:`default_cache_dir`).
    opt : str
        Optimisation flags for the compiler, e.g. ``"-O2"`` or ``"-O1"`` for huge functions.

    Returns
    -------
    LoadedLibrary
        The loaded library; the same object for the same source in this process.

    Raises
    ------
    CodegenUnavailable
        If code cannot be generated, compiled or loaded here (the caller falls back).
    """
    source = generate_source(fns)
    return load_source(source, tuple(export_name(fn) for fn in fns), cache_dir=cache_dir, opt=opt)


def load_source(source: str, symbols: tuple[str, ...], *, cache_dir: Path | str | None = None,
                opt: str = "-O2", suffixes: tuple[str, ...] = CASADI_SUFFIXES) -> LoadedLibrary:
    """Compile (unless cached) and load C source as a shared library.

    Parameters
    ----------
    source : str
        Complete C source.
    symbols : tuple of str
        Entry points the library must export (each with every one of ``suffixes``).
    cache_dir : path, optional
        Disk cache folder (default :func:`default_cache_dir`).
    opt : str
        Optimisation flags for the compiler.
    suffixes : tuple of str
        Suffixes checked for each symbol (CasADi's by default; ``("",)`` for plain C).

    Returns
    -------
    LoadedLibrary
        The loaded library; the same object for the same source in this process.

    Raises
    ------
    CodegenUnavailable
        If the source cannot be compiled or loaded here (the caller falls back).
    """
    if codegen_disabled():
        raise CodegenUnavailable("BIPEDCLI_NO_CODEGEN is set")
    cc = compiler_command()
    flags = compile_flags(opt)
    key = cache_key(source, cc, flags)
    with _LOCK:
        lib = _LOADED.get(key)
        if lib is not None:
            STATS["memory_hits"] += 1
            return lib
        folder = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
        target = folder / f"{key}.so"
        if target.exists():
            try:
                lib = _load(key, target, symbols, suffixes)
                STATS["disk_hits"] += 1
            except OSError:
                lib = None  # unreadable or damaged file: rebuild it below
        if lib is None:
            private: Path | None = None
            try:
                _compile(source, target, cc, flags)
            except OSError:  # cache folder not writable: compile privately, no persistence
                private = _private_cache_dir()
                target = private / f"{key}.so"
            try:
                if private is not None:
                    _compile(source, target, cc, flags)
                lib = _load(key, target, symbols, suffixes)
            except OSError as exc:
                raise CodegenUnavailable(f"cannot load compiled {target}: {exc}") from exc
            finally:
                if private is not None:  # a loaded library stays mapped after unlinking
                    shutil.rmtree(private, ignore_errors=True)
        _LOADED[key] = lib
        return lib
