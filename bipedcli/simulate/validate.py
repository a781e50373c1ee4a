"""Checks of run options shared by every simulation type (one-line errors, exit 2)."""

from __future__ import annotations

import math
from typing import Any

from bipedcli.errors import InputError


def check_run_length(duration: Any, steps: int | None = None) -> None:
    """``--duration`` [s] must be a positive finite number, ``--steps`` at least 1."""
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise InputError(f"--duration {duration!r} s must be a positive number")
    if steps is not None and steps < 1:
        raise InputError(f"--steps {steps!r} must be an integer >= 1")


def check_torque_limit(torque_limit: float) -> None:
    """``--torque-limit`` [Nm] must be a positive finite number."""
    if not (math.isfinite(torque_limit) and torque_limit > 0):
        raise InputError(f"--torque-limit {torque_limit!r} Nm must be > 0")
