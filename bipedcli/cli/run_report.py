"""How every run type's ``simulate`` ends: the cache note, the rendering, the exit code."""

from __future__ import annotations

from typing import Any

from bipedcli.cli.output import info
from bipedcli.errors import JobFailedError
from bipedcli.store import Entry


def finish_run(entry: Entry, cached: bool, render: Any, fail_on_fall: bool, who: str) -> None:
    """Report a run (cache note, rendering) and turn a failed run or a fall into exit 1.

    Parameters
    ----------
    entry : Entry
        The run entry.
    cached : bool
        Whether it came from the library.
    render : callable
        ``render(entry, cached)`` prints it (table or ``--json``).
    fail_on_fall : bool
        ``--fail-on-fall``: a fall exits 1.
    who : str
        What fell, for the message (``robot``, ``vslipsl``...).
    """
    if cached:
        info(f"run {entry.id[:12]} found in the library (not simulated again; --force re-runs)")
    render(entry, cached)
    if entry.status == "failed":
        raise JobFailedError(f"run {entry.id[:12]} failed: {entry.solver.get('reason')}")
    if fail_on_fall and entry.status != "ok":
        raise JobFailedError(f"{who} fell at t={entry.metrics.get('fall_time'):.3f} s: "
                             f"{entry.metrics.get('fall_reason')} (run {entry.id[:12]})")
