"""Progress displays on stderr for long work (IPOPT iterations, simulations, grids)."""

from __future__ import annotations

import time
from types import TracebackType
from typing import Any

from bipedcli.cli.output import err_console, info
from bipedcli.cli.state import STATE


class _LiveDisplay:
    """Base of the displays: a wall clock started on entry and a rich live object
    (``self._live``: a status line or a progress bar, created on first need) stopped on exit.
    """

    def __init__(self, label: str) -> None:
        self.label = label
        self._t0 = time.perf_counter()
        self._live: Any = None

    def __enter__(self) -> Any:
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None

    def _bar(self, total: float, *columns: Any) -> None:
        """Start a transient progress bar with ``columns`` between the bar and the clock."""
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self._live = Progress(TextColumn("{task.description}"), BarColumn(), *columns,
                              TimeElapsedColumn(), console=err_console, transient=True)
        self._live.start()
        self._task = self._live.add_task(self.label, total=total, eta="")


class IpoptProgress(_LiveDisplay):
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
        super().__init__(label)
        self.delay = delay
        self.enabled = not STATE.quiet and err_console.is_terminal
        self.solves = 0
        self._last_it = -1

    def __call__(self, iteration: int, objective: float, inf_pr: float, inf_du: float) -> None:
        """IPOPT iteration callback (iteration, objective, primal and dual infeasibility)."""
        if iteration < self._last_it:
            self.solves += 1
        self._last_it = iteration
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._t0
        if self._live is None:
            if elapsed < self.delay:
                return
            self._live = err_console.status("", spinner="dots")
            self._live.start()
        solve = f" solve {self.solves + 1}" if self.solves else ""
        self._live.update(
            f"{self.label}{solve}: iter {iteration:4d}  objective {objective:.6g}  "
            f"inf_pr {inf_pr:.2e}  inf_du {inf_du:.2e}  ({elapsed:.1f} s)"
        )


class SimProgress(_LiveDisplay):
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
        super().__init__(label)
        self.delay = delay
        self.enabled = not STATE.quiet and err_console.is_terminal

    def __call__(self, t: float, duration: float) -> None:
        """Simulated time ``t`` of ``duration`` [s]."""
        if not self.enabled:
            return
        if self._live is None:
            if time.perf_counter() - self._t0 < self.delay:
                return
            from rich.progress import TextColumn

            self._bar(duration, TextColumn("{task.completed:.1f}/{task.total:.1f} s"))
        self._live.update(self._task, completed=min(t, duration))


def format_duration(seconds: float) -> str:
    """A duration for people: ``42 s``, ``3.5 min``, ``2.1 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class GridProgress(_LiveDisplay):
    """Progress of a grid of runs on stderr: a bar on a terminal, a line per ~10 % otherwise.

    Both show ``done/total`` and an ETA from the measured throughput of this call: the
    units finished since the first report over the wall time since then (units read back
    from the library finish at once and make the first estimates optimistic; it settles as
    the computed ones arrive).

    Parameters
    ----------
    label : str
        What is being mapped.
    unit : str
        What ``done`` counts (``points``; a delta-bar sweep counts flat runs and searches).
    """

    def __init__(self, label: str, unit: str = "points") -> None:
        super().__init__(label)
        self.unit = unit
        self.quiet = STATE.quiet
        self.terminal = err_console.is_terminal
        self._last_pct = -1

    def eta(self, done: int, total: int) -> float | None:
        """Seconds left at the throughput measured so far (None before the first unit)."""
        elapsed = time.perf_counter() - self._t0
        if done <= 0 or elapsed <= 0:
            return None
        return (total - done) * elapsed / done

    def __call__(self, done: int, total: int) -> None:
        """``done`` of ``total`` units finished."""
        if self.quiet:
            return
        left = self.eta(done, total)
        eta = "ETA ?" if left is None else f"ETA {format_duration(left)}"
        if self.terminal:
            if self._live is None:
                from rich.progress import MofNCompleteColumn, TextColumn

                self._bar(total, MofNCompleteColumn(), TextColumn("{task.fields[eta]}"))
            self._live.update(self._task, completed=done, total=total, eta=eta)  # may change
            return
        pct = (100 * done) // total
        if pct // 10 > self._last_pct // 10 or done == total:
            self._last_pct = pct
            info(f"{self.label}: {done}/{total} {self.unit} "
                 f"({time.perf_counter() - self._t0:.1f} s"
                 + ("" if done == total else f", {eta}") + ")")
