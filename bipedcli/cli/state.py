"""Global CLI options shared by every subcommand."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import typer


@dataclass
class CliState:
    """Options given before the subcommand (``bipedcli --json library ls``).

    Attributes
    ----------
    library : Path or None
        User library folder from ``--library`` or ``BIPEDCLI_LIBRARY``; ``None`` means the
        default user library (see :func:`bipedcli.store.default_user_library`).
    json : bool
        Print machine-readable JSON on stdout instead of tables.
    quiet : bool
        Suppress progress and informational messages on stderr.
    debug : bool
        Show tracebacks for errors.
    """

    library: Path | None = None
    json: bool = False
    quiet: bool = False
    debug: bool = False


#: The state of the running command; set by the app callback, read by subcommands.
STATE = CliState()


def get_state(ctx: typer.Context | None = None) -> CliState:
    """Return the global options of the running command.

    Parameters
    ----------
    ctx : typer.Context, optional
        Unused; accepted so commands can pass their context uniformly.
    """
    return STATE


def env_library() -> Path | None:
    """Library path from ``BIPEDCLI_LIBRARY`` (``None`` when unset or empty)."""
    value = os.environ.get("BIPEDCLI_LIBRARY", "").strip()
    return Path(value) if value else None
