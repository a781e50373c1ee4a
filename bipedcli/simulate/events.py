"""Event specifications for the hybrid engine and the record of an event that happened.

An :class:`Event` is a guard function g(t, x, w) whose zero crossing (in ``direction``) is
located by root finding on the integrator's dense output. What happens then depends on its
``kind``:

``"transition"``
    terminal; ``reset(t, x) -> (new_mode, x_plus)`` (or ``(new_mode, x_plus, info)``) is
    applied, the system's listener is told, and integration restarts in ``new_mode``
    (e.g. a touch-down with the impact map).
``"stop"``
    terminal; the run ends with outcome ``"stopped"`` and the event's ``reason``
    (e.g. ``"hip below 0.5 m"``: a fall).
``"record"``
    non-terminal; only time and state are recorded (e.g. a Poincaré section crossing).

The engine itself adds records of kind ``"push_start"``, ``"push_end"`` and ``"breakpoint"``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

EventKind = Literal["transition", "stop", "record"]
EVENT_KINDS: tuple[str, ...] = ("transition", "stop", "record")

#: g(t [s], x, w [N]) -> float; w is the segment-constant push force.
GuardFn = Callable[[float, NDArray[np.float64], NDArray[np.float64]], float]
ResetFn = Callable[[float, NDArray[np.float64]], tuple[Any, ...]]


@dataclass(frozen=True)
class Event:
    """One guard of a mode.

    Parameters
    ----------
    name : str
        Event name used in the event list (``"touchdown"``, ``"hip_low"``, ``"section"``).
    guard : int or callable
        Either an index into the mode's vector guard function ``Mode.guards`` (cheap: one
        call evaluates every guard of the mode) or a scalar function g(t, x, w).
    kind : {"transition", "stop", "record"}
        What the event does (see the module docstring).
    direction : float
        > 0: only crossings from negative to positive; < 0: only positive to negative;
        0: both (the ``solve_ivp`` convention).
    reset : callable, optional
        Transition only: ``reset(t, x_minus) -> (new_mode, x_plus[, info])``.
    reason : str or callable, optional
        Stop only: the reason reported in the outcome, or ``reason(t, x) -> str``; defaults
        to the event name.
    info : callable, optional
        ``info(t, x) -> dict`` of extra JSON-able facts recorded with the event (e.g. the
        touch-down position).
    arm_after : float
        Crossings earlier than this many seconds [s] after entering the mode are ignored
        (e.g. the swing foot scuffing the ground just after lift-off); 0: always armed.
    locate : callable, optional
        A cheap scalar ``g(t, x)`` with the same zero as the guard, used instead of the
        (vector) guard to locate the crossing once it is detected.
    keep_step : bool
        Transition only: restart the integrator with the step size it had reached instead
        of selecting a new initial step (for resets that leave the state continuous, e.g. a
        controller switching to the next piece of a piecewise reference). Such transitions
        are exempt from the Zeno check (``SimOptions.min_dwell``), which guards the physical
        ones.
    """

    name: str
    guard: int | GuardFn
    kind: EventKind
    direction: float = 0.0
    reset: ResetFn | None = None
    reason: str | Callable[[float, NDArray[np.float64]], str] | None = None
    info: Callable[[float, NDArray[np.float64]], dict[str, Any]] | None = None
    arm_after: float = 0.0
    locate: Callable[[float, NDArray[np.float64]], float] | None = None
    keep_step: bool = False

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"event {self.name!r}: kind {self.kind!r} not one of {EVENT_KINDS}")
        if self.kind == "transition" and self.reset is None:
            raise ValueError(f"transition event {self.name!r} needs a reset function")
        if self.kind != "transition" and self.reset is not None:
            raise ValueError(f"event {self.name!r} of kind {self.kind!r} cannot have a reset")
        if not (self.arm_after >= 0 and self.arm_after < float("inf")):
            raise ValueError(f"event {self.name!r}: arm_after must be a finite time >= 0")
        if not (isinstance(self.guard, int) or callable(self.guard)):
            raise ValueError(f"event {self.name!r}: guard must be an index or a callable")

    @property
    def terminal(self) -> bool:
        """Whether the event ends the integration segment."""
        return self.kind != "record"

    def stop_reason(self, t: float, x: NDArray[np.float64]) -> str:
        """The reason string of a stop event.

        Parameters
        ----------
        t : float
            Event time [s].
        x : ndarray
            State at the event.
        """
        if callable(self.reason):
            return str(self.reason(t, x))
        return self.reason if self.reason is not None else self.name


@dataclass
class EventRecord:
    """An event that happened during a run.

    Attributes
    ----------
    name : str
        Event name (or ``"push_start"``, ``"push_end"``, ``"breakpoint"``).
    kind : str
        ``"transition"``, ``"stop"``, ``"record"``, ``"push_start"``, ``"push_end"``,
        ``"breakpoint"``.
    t : float
        Time [s].
    x : ndarray
        State just before the event.
    mode : str
        Mode in which it happened.
    x_plus : ndarray or None
        State just after a transition's reset (None otherwise).
    mode_after : str or None
        Mode after a transition.
    info : dict
        Extra facts (from ``Event.info``, the reset, or the push force).
    """

    name: str
    kind: str
    t: float
    x: NDArray[np.float64]
    mode: str
    x_plus: NDArray[np.float64] | None = None
    mode_after: str | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (arrays as lists)."""
        d: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind,
            "t": float(self.t),
            "mode": self.mode,
            "x": np.asarray(self.x).tolist(),
        }
        if self.x_plus is not None:
            d["x_plus"] = np.asarray(self.x_plus).tolist()
            d["mode_after"] = self.mode_after
        if self.info:
            d["info"] = dict(self.info)
        return d
