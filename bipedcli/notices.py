"""Warnings from the numeric core to whoever presents them.

The core never imports the CLI: it calls :func:`warn`, which writes a plain ``warning: ...``
line on stderr until a front end installs its own sink with :func:`set_warning_sink` (the CLI
installs :func:`bipedcli.cli.output.warn`, which styles the line and honours its console).
"""

from __future__ import annotations

import sys
from collections.abc import Callable


def _stderr_sink(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


_sink: Callable[[str], None] = _stderr_sink


def set_warning_sink(sink: Callable[[str], None] | None) -> None:
    """Route core warnings to ``sink`` (``None`` restores the plain stderr line).

    Parameters
    ----------
    sink : callable or None
        Called with the message text (without the ``warning:`` prefix).
    """
    global _sink
    _sink = sink or _stderr_sink


def warn(message: str) -> None:
    """Report ``message`` as a warning through the installed sink.

    Parameters
    ----------
    message : str
        One line, without the ``warning:`` prefix.
    """
    _sink(message)
