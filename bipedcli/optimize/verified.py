"""Solve-time verification: a gait is stored as ``ok`` only if it passes ``verify --physics``.

IPOPT's ``Solve_Succeeded`` says the NLP's constraints hold at the collocation points; it does
not say the collocation polynomial follows the physics between them. ``library verify
--physics`` re-integrates a stored gait with SciPy (:mod:`bipedcli.optimize.gaits.reintegrate`,
:mod:`bipedcli.optimize.slipsl.reintegrate`). :func:`verify_solved` runs the very same check on
a freshly solved entry before it is stored: a successful solve whose re-integration fails the
check is stored with status :data:`INACCURATE` (the command exits 1), and the errors and the
problems found are recorded in ``solver["verification"]`` either way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from bipedcli.store import Entry

#: Status of a gait whose solve succeeded but whose re-integration fails ``verify --physics``
#: (docs/library-format.md).
INACCURATE = "inaccurate"

#: ``errors(entry) -> {name: value}`` (the re-integration errors of a gait).
ErrorsFn = Callable[[Entry], Mapping[str, float]]
#: ``problems(errors) -> [message, ...]`` (empty when the errors pass).
ProblemsFn = Callable[[Mapping[str, float]], list[str]]


def verify_solved(entry: Entry, errors: ErrorsFn, problems: ProblemsFn) -> Entry:
    """Re-integrate a freshly solved ``ok`` entry; mark it :data:`INACCURATE` if it fails.

    Parameters
    ----------
    entry : Entry
        The entry about to be stored (modified in place: ``status``, ``solver``).
    errors : callable
        The re-integration errors of the entry (rad, rad/s or m, m/s by model).
    problems : callable
        The ``verify --physics`` verdict on those errors.

    Returns
    -------
    Entry
        The same entry. Entries whose status is not ``ok`` are returned unchanged.
    """
    if entry.status != "ok":
        return entry
    try:
        errs = {k: float(v) for k, v in errors(entry).items()}
        found = problems(errs)
    except Exception as exc:  # a re-integration that cannot run is a failed check
        errs, found = {}, [f"re-integration raised {type(exc).__name__}: {exc}"]
    entry.solver["verification"] = {
        "check": "reintegration (verify --physics)",
        "errors": {k: (v if math.isfinite(v) else None) for k, v in errs.items()},
        "problems": found,
        "passed": not found,
    }
    if found:
        entry.status = INACCURATE
    return entry


def why_not_ok(entry: Entry) -> str:
    """One phrase saying why an entry is not ``ok``: IPOPT's status, or the failed check."""
    ver = entry.solver.get("verification") or {}
    if entry.status == INACCURATE and ver.get("problems"):
        return f"IPOPT: {entry.solver.get('status')}, but {'; '.join(ver['problems'])}"
    return f"IPOPT: {entry.solver.get('status')}"


__all__ = ["INACCURATE", "verify_solved", "why_not_ok"]
