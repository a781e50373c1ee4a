"""Warnings and notices from the numeric core to whoever presents them.

The core never imports the CLI: it calls :func:`warn` or :func:`info`, which write a plain line
on stderr until a front end installs its own sinks with :func:`set_sinks` (the CLI installs
:func:`bipedcli.cli.output.warn` and :func:`~bipedcli.cli.output.info`, which style the line
and honour ``--quiet``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

Sink = Callable[[str], None]


def _stderr_warning(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def _stderr_info(message: str) -> None:
    print(message, file=sys.stderr)


_sinks: dict[str, Sink] = {"warn": _stderr_warning, "info": _stderr_info}


def set_sinks(warn: Sink | None = None, info: Sink | None = None) -> None:
    """Route core messages (``None`` restores the plain stderr line for that kind).

    Parameters
    ----------
    warn, info : callable or None
        Called with the message text (warnings without their ``warning:`` prefix).
    """
    _sinks["warn"] = warn or _stderr_warning
    _sinks["info"] = info or _stderr_info


def warn(message: str) -> None:
    """Report ``message`` (one line, no ``warning:`` prefix) as a warning."""
    _sinks["warn"](message)


def info(message: str) -> None:
    """Report ``message`` (one line) as an informational notice (a front end may mute it)."""
    _sinks["info"](message)
