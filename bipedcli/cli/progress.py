"""Progress displays on stderr for long work (IPOPT iterations, simulations)."""

from __future__ import annotations

import time
from types import TracebackType
from typing import Any

from rich.status import Status

from bipedcli.cli.output import err_console
from bipedcli.cli.state import STATE


class IpoptProgress:
    """A one-line IPOPT progress display that appears once a solve has run for ``delay`` s.

    Use as a context manager; pass the instance as the solver's progress callback::

        with IpoptProgress("walk ch6") as progress:
            solver.solve(..., progress=progress)

    Parameters
    ----------
    label : str
        What is being solved.
    delay : float
        Seconds before the display appears (short solves stay silent), s.
    """

    def __init__(self, label: str, delay: float = 1.0) -> None:
        self.label = label
        self.delay = delay
        self._t0 = time.perf_counter()
        self._status: Status | None = None
        self.enabled = not STATE.quiet and err_console.is_terminal
        self.solves = 0
        self._last_it = -1

    def __enter__(self) -> IpoptProgress:
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._status is not None:
            self._status.stop()
            self._status = None

    def __call__(self, iteration: int, objective: float, inf_pr: float, inf_du: float) -> None:
        """IPOPT iteration callback (iteration, objective, primal and dual infeasibility)."""
        if iteration < self._last_it:
            self.solves += 1
        self._last_it = iteration
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._t0
        if self._status is None:
            if elapsed < self.delay:
                return
            self._status = err_console.status("", spinner="dots")
            self._status.start()
        solve = f" solve {self.solves + 1}" if self.solves else ""
        self._status.update(
            f"{self.label}{solve}: iter {iteration:4d}  objective {objective:.6g}  "
            f"inf_pr {inf_pr:.2e}  inf_du {inf_du:.2e}  ({elapsed:.1f} s)"
        )


class SimProgress:
    """A progress bar of simulated time on stderr, shown once a run has taken ``delay`` s.

    Pass the instance as the ``progress(t, duration)`` callback of a simulation.

    Parameters
    ----------
    label : str
        What is being simulated.
    delay : float
        Seconds of wall time before the bar appears, s.
    """

    def __init__(self, label: str, delay: float = 1.0) -> None:
        self.label = label
        self.delay = delay
        self.enabled = not STATE.quiet and err_console.is_terminal
        self._t0 = time.perf_counter()
        self._progress: Any = None
        self._task: Any = None

    def __enter__(self) -> SimProgress:
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def __call__(self, t: float, duration: float) -> None:
        """Simulated time ``t`` of ``duration`` [s]."""
        if not self.enabled:
            return
        if self._progress is None:
            if time.perf_counter() - self._t0 < self.delay:
                return
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                      TextColumn("{task.completed:.1f}/{task.total:.1f} s"),
                                      TimeElapsedColumn(), console=err_console, transient=True)
            self._progress.start()
            self._task = self._progress.add_task(self.label, total=duration)
        self._progress.update(self._task, completed=min(t, duration))
