"""Output helpers: data on stdout (table or JSON), messages and progress on stderr."""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from bipedcli.cli.state import STATE

#: stderr console for messages, warnings and progress bars.
err_console = Console(stderr=True, highlight=False, soft_wrap=True, emoji=False)


#: Table width when stdout is not a terminal (pipes, logs, make): wide enough for the
#: comparison tables; ``COLUMNS`` overrides it.
PIPE_WIDTH = 160


def stdout_console() -> Console:
    """A console writing to the *current* ``sys.stdout`` (CliRunner replaces it)."""
    console = Console(file=sys.stdout, highlight=False, soft_wrap=True, emoji=False)
    if not console.is_terminal and "COLUMNS" not in os.environ:
        console.width = PIPE_WIDTH
    return console


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, paths and non-finite floats into JSON-compatible values.

    Non-finite floats become ``None`` so the output is strict JSON.
    """
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    return str(value)


def print_json(data: Any) -> None:
    """Print ``data`` as strict JSON on stdout."""
    sys.stdout.write(json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n")
    sys.stdout.flush()


def info(message: str) -> None:
    """Print an informational message on stderr unless ``--quiet``."""
    if not STATE.quiet:
        err_console.print(message, markup=False)


def warn(message: str) -> None:
    """Print a warning on stderr (even with ``--quiet``)."""
    err_console.print(f"warning: {message}", markup=False, style="yellow")


def table(title: str | None, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> Table:
    """Build a rich table with the given column names and rows (cells are stringified)."""
    tab = Table(title=title, show_lines=False)
    for i, col in enumerate(columns):
        tab.add_column(escape(col), no_wrap=i == 0)  # names and ids stay whole
    for row in rows:
        tab.add_row(*(format_cell(c) for c in row))
    return tab


def format_cell(value: Any) -> str:
    """Human formatting of one table cell (floats to 4 significant digits)."""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.4g}"
    if value is None:
        return "-"
    return escape(str(value))


def emit(data: Any, render: Table | str | None = None) -> None:
    """Emit a command's result: JSON with ``--json``, otherwise the human rendering.

    Parameters
    ----------
    data : Any
        The machine-readable result (printed with ``--json``).
    render : rich.table.Table or str, optional
        The human rendering; when omitted, ``data`` is printed as JSON anyway.
    """
    if STATE.json or render is None:
        print_json(data)
    else:
        stdout_console().print(render)
