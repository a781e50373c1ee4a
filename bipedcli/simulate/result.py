"""The result of a hybrid simulation run: samples, events, outcome and counters."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from bipedcli.simulate.events import EventRecord

#: ``completed``: reached the requested duration or number of transitions;
#: ``stopped``: a stop event, a listener's stop or a mode that never ended (a fall);
#: ``failed``: the simulation could not go on (Zeno, integrator failure).
Outcome = Literal["completed", "stopped", "failed"]


@dataclass
class SimStats:
    """Work counters of a run.

    Attributes
    ----------
    nfev, njev, nlu : int
        Right-hand-side calls, Jacobian evaluations, LU decompositions (summed over segments).
    n_steps : int
        Accepted integrator steps.
    n_guard_evals : int
        Calls of the modes' guard functions (including root finding).
    n_segments : int
        Integrator restarts (one per transition or breakpoint, plus the first).
    n_transitions : int
        Transitions applied.
    wall_time : float
        Wall-clock time of the run [s].
    """

    nfev: int = 0
    njev: int = 0
    nlu: int = 0
    n_steps: int = 0
    n_guard_evals: int = 0
    n_segments: int = 0
    n_transitions: int = 0
    wall_time: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return dict(self.__dict__)


@dataclass
class SimResult:
    """Everything a run produced.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Output sample times [s] (the fixed output grid up to the end of the run).
    x : ndarray, shape (n, nx)
        State at each sample (at a sample exactly on an event time: the state before it).
    mode : ndarray of int, shape (n,)
        Index into ``mode_names`` of the mode at each sample.
    mode_names : tuple of str
        Names of the system's modes.
    events : list of EventRecord
        Events in time order.
    outcome : {"completed", "stopped", "failed"}
        How the run ended.
    reason : str
        Why it ended (``"duration 10 s reached"``, a stop reason, ``"zeno: ..."``).
    t_end : float
        Time at which it ended [s].
    x_end : ndarray
        State at the end (after the reset when it ended on a transition).
    mode_end : str
        Mode at the end.
    stats : SimStats
        Counters and wall time.
    options : dict
        The integrator settings used (canonical form).
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    mode: NDArray[np.int64]
    mode_names: tuple[str, ...]
    events: list[EventRecord]
    outcome: Outcome
    reason: str
    t_end: float
    x_end: NDArray[np.float64]
    mode_end: str
    stats: SimStats = field(default_factory=SimStats)
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the run completed."""
        return self.outcome == "completed"

    @property
    def transitions(self) -> list[EventRecord]:
        """The transition events (e.g. the touch-downs)."""
        return [e for e in self.events if e.kind == "transition"]

    def events_named(self, name: str) -> list[EventRecord]:
        """All events of a name.

        Parameters
        ----------
        name : str
            Event name.
        """
        return [e for e in self.events if e.name == name]

    def event_times(self, name: str) -> NDArray[np.float64]:
        """Times [s] of the events of a name.

        Parameters
        ----------
        name : str
            Event name.
        """
        return np.array([e.t for e in self.events if e.name == name])

    def mode_at_samples(self) -> list[str]:
        """Mode names at the output samples."""
        return [self.mode_names[i] for i in self.mode]

    def summary(self) -> dict[str, Any]:
        """JSON-able summary: outcome, reason, end time, counters, event counts."""
        counts: dict[str, int] = {}
        for e in self.events:
            counts[e.name] = counts.get(e.name, 0) + 1
        return {
            "outcome": self.outcome,
            "reason": self.reason,
            "t_end": float(self.t_end),
            "mode_end": self.mode_end,
            "n_samples": int(self.t.size),
            "event_counts": counts,
            "stats": self.stats.to_dict(),
            "options": dict(self.options),
        }
