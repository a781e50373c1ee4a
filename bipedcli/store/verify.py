"""``verify``: schema, checksums and readability of every entry, plus registered checks.

Other modules add checks with :func:`register_check`; physics checks (re-integration of a
stored gait, issue 4) run only with ``verify(physics=True)`` / ``library verify --physics``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from bipedcli.errors import LibraryError
from bipedcli.store.entry import Entry
from bipedcli.store.h5io import check_file, read_entry_file

if TYPE_CHECKING:
    from bipedcli.store.library import Library

#: A check: ``func(entry) -> iterable of problem strings`` (empty when the entry is fine).
Check = Callable[[Entry], Iterable[str]]


@dataclass(frozen=True)
class RegisteredCheck:
    """A check registered for one kind (``"*"`` for all kinds)."""

    kind: str
    name: str
    func: Check
    physics: bool


_CHECKS: list[RegisteredCheck] = []


def register_check(kind: str, func: Check, *, name: str | None = None,
                   physics: bool = True) -> None:
    """Register an extra check for entries of ``kind``.

    Parameters
    ----------
    kind : str
        ``gait``, ``run``, ``sweep``, ``poincare`` or ``"*"`` for every kind.
    func : callable
        ``func(entry) -> iterable of str``; each string is one problem. Exceptions raised by
        ``func`` are reported as problems too.
    name : str, optional
        Label in reports (default: the function name). Registering the same name for the
        same kind again replaces the earlier check.
    physics : bool
        Physics checks run only when verification is asked for with ``physics=True``.
    """
    label = name or getattr(func, "__name__", "check")
    _CHECKS[:] = [c for c in _CHECKS if not (c.kind == kind and c.name == label)]
    _CHECKS.append(RegisteredCheck(kind, label, func, physics))


def registered_checks(kind: str | None = None, physics: bool | None = None
                      ) -> list[RegisteredCheck]:
    """Registered checks, optionally those for ``kind`` and of the given physics flag."""
    return [c for c in _CHECKS
            if (kind is None or c.kind in (kind, "*"))
            and (physics is None or c.physics == physics)]


def unregister_check(kind: str, name: str) -> None:
    """Remove a registered check (used by tests)."""
    _CHECKS[:] = [c for c in _CHECKS if not (c.kind == kind and c.name == name)]


@dataclass
class Problem:
    """One problem found by verify."""

    path: Path
    message: str
    layer: str


@dataclass
class VerifyReport:
    """Result of :func:`verify_library`.

    Attributes
    ----------
    checked : int
        Entry files examined.
    problems : list of Problem
    physics_checked : int
        Entries that ran at least one physics check.
    physics_available : bool
        Whether any physics check is registered.
    temp_files : list of Path
        Temporary files present (crashed or running writers; not problems, ``gc`` cleans).
    """

    checked: int = 0
    problems: list[Problem] = field(default_factory=list)
    physics_checked: int = 0
    physics_available: bool = False
    temp_files: list[Path] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No problems found."""
        return not self.problems

    @property
    def bad_files(self) -> list[Path]:
        """Distinct files with problems."""
        return sorted({p.path for p in self.problems})


def verify_library(lib: Library, physics: bool = False) -> VerifyReport:
    """Verify every entry of every layer of ``lib``.

    Each file is checked for readability, its metadata against the schema it declares
    (after migrations), dataset presence, units, shapes and sha256 checksums, the mirrored
    root attributes, and that its id is the hash of its spec and its file name; then the
    registered non-physics checks and, with ``physics``, the physics checks run.
    """
    report = VerifyReport(physics_available=bool(registered_checks(physics=True)))
    for layer in lib.layers:
        report.temp_files += layer.temp_files()
        for eid in layer.ids():
            path = layer.entry_path(eid)
            report.checked += 1
            problems = check_file(path)
            report.problems += [Problem(path, m, layer.name) for m in problems]
            if problems:
                continue
            checks = registered_checks(None, None)
            entry = None
            ran_physics = False
            for chk in checks:
                if chk.physics and not physics:
                    continue
                if entry is None:
                    try:
                        entry = read_entry_file(path, layer=layer.name)
                    except LibraryError as exc:
                        report.problems.append(Problem(path, str(exc), layer.name))
                        break
                if chk.kind not in (entry.kind, "*"):
                    continue
                ran_physics = ran_physics or chk.physics
                try:
                    msgs = list(chk.func(entry))
                except Exception as exc:  # a failing check is a problem, not a crash
                    msgs = [f"raised {type(exc).__name__}: {exc}"]
                report.problems += [Problem(path, f"{chk.name}: {m}", layer.name)
                                    for m in msgs]
            report.physics_checked += int(ran_physics)
    return report
