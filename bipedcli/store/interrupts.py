"""Ctrl-C (SIGINT) held back while native code runs or an entry is written.

A ``KeyboardInterrupt`` raised by Python's default handler while C code calls back into
Python (IPOPT's iteration callback, h5py's object cleanup in a ``WeakValueDictionary``) is
either turned into a solver status (``User_Requested_Stop``, ``NonIpopt_Exception_Thrown``:
a ``failed`` gait stored) or printed as "Exception ignored" and lost (the command finishes
and exits 0). Inside :func:`held_interrupt` SIGINT only sets a flag; the block polls it where
it can stop cleanly, and the interrupt is raised as ``KeyboardInterrupt`` when the block ends,
i.e. at a point where nothing partial is stored. The CLI maps it to exit code 130.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any


@dataclass
class Held:
    """State of a :func:`held_interrupt` block."""

    #: A SIGINT arrived while the block ran.
    pending: bool = False
    #: SIGINT could be held (main thread with Python's handler installed).
    active: bool = False


#: Whether a SIGINT arrived since :func:`record_interrupts` (even one whose
#: ``KeyboardInterrupt`` was swallowed, e.g. "Exception ignored in ... _get_module_lock").
_RECORDED = Held()


def _recording_handler(signum: int, frame: Any) -> None:
    _RECORDED.pending = True
    signal.default_int_handler(signum, frame)  # raises KeyboardInterrupt


def record_interrupts() -> None:
    """Make SIGINT raise ``KeyboardInterrupt`` as usual and also remember that it came.

    A ``KeyboardInterrupt`` raised inside a weakref callback or ``__del__`` is printed as
    "Exception ignored" and lost, and the command would go on and store its result;
    :func:`interrupt_recorded` lets the writer and the CLI see it anyway. Main thread only,
    and only when SIGINT has Python's default handler.
    """
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        _RECORDED.pending = False
        signal.signal(signal.SIGINT, _recording_handler)
        sys.unraisablehook = _quiet_swallowed_interrupt(sys.unraisablehook)


def _quiet_swallowed_interrupt(hook: Any) -> Any:
    """``sys.unraisablehook`` that drops the swallowed ``KeyboardInterrupt`` it was told of.

    The interrupt is recorded and acted on (exit 130), so Python's "Exception ignored in ...
    KeyboardInterrupt" traceback would only be noise; every other unraisable goes to ``hook``.
    """
    if getattr(hook, "quiet_interrupts", False):
        return hook

    def quiet(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _RECORDED.pending:
            return
        hook(unraisable)

    quiet.quiet_interrupts = True  # type: ignore[attr-defined]
    return quiet


def interrupt_recorded() -> bool:
    """Whether a SIGINT arrived since :func:`record_interrupts` (swallowed or not)."""
    return _RECORDED.pending


@contextlib.contextmanager
def held_interrupt() -> Iterator[Held]:
    """Hold SIGINT in the block; raise ``KeyboardInterrupt`` at its end if one arrived.

    Only in the main thread and only when SIGINT has Python's default handler (a test or an
    embedding program with its own handler keeps it). Nested blocks share the outer one's
    flag. The block may check ``held.pending`` to stop early (and must then leave nothing
    partial behind); an exception raised in the block propagates instead of the interrupt.
    """
    held = Held()
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous not in (signal.default_int_handler, _recording_handler):
        outer = getattr(previous, "held", None)
        yield outer if isinstance(outer, Held) else held
        return

    def _note(signum: int, frame: Any) -> None:
        held.pending = True
        _RECORDED.pending = True

    _note.held = held  # type: ignore[attr-defined]
    signal.signal(signal.SIGINT, _note)
    held.active = True
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, previous)
    if held.pending:
        raise KeyboardInterrupt
