"""Push disturbances: a constant force at the hip over a time window.

A push is active on the half-open window ``t0 <= t < t1``. The hybrid engine splits the
integration at every window edge and hands each segment the (constant) sum of the pushes
active inside it, so the right-hand side is smooth within every integration segment.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.errors import InputError


@dataclass(frozen=True)
class Push:
    """A force (fx, fy) applied at the hip from t0 to t1.

    Parameters
    ----------
    t0 : float
        Start time [s], >= 0.
    t1 : float
        End time [s], > t0.
    fx, fy : float
        Horizontal (positive in the walking direction) and vertical (positive up) force [N].
    """

    t0: float
    t1: float
    fx: float
    fy: float

    def __post_init__(self) -> None:
        from bipedcli.limits import PUSH_LIMITS

        for name in ("t0", "t1", "fx", "fy"):
            v = getattr(self, name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise InputError(f"push {name}={v!r} is not a number") from None
            PUSH_LIMITS[name].check(f"--push {name}", fv)  # finite and in range
            object.__setattr__(self, name, fv)
        if self.t0 < 0:
            raise InputError(f"push start t0={self.t0!r} s must be >= 0")
        if not self.t1 > self.t0:
            raise InputError(f"push end t1={self.t1!r} s must be greater than t0={self.t0!r} s")

    @classmethod
    def parse(cls, text: str) -> Push:
        """Parse the CLI form ``"t0:t1:fx:fy"``.

        Parameters
        ----------
        text : str
            Start [s], end [s], horizontal and vertical force [N], e.g. ``"10.0:10.1:-100:0"``.

        Returns
        -------
        Push
            The validated push.
        """
        parts = str(text).strip().split(":")
        if len(parts) != 4:
            raise InputError(f"push {text!r} must be t0:t1:fx:fy (seconds, seconds, N, N)")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise InputError(f"push {text!r} must be t0:t1:fx:fy with four numbers") from None
        return cls(*values)

    def active(self, t: float) -> bool:
        """Whether the push acts at a time (window ``[t0, t1)``).

        Parameters
        ----------
        t : float
            Time [s].
        """
        return self.t0 <= t < self.t1

    def force_at(self, t: float) -> NDArray[np.float64]:
        """Force at a time: the push force inside its window, else zero.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        ndarray, shape (2,)
            (fx, fy) [N].
        """
        if self.active(t):
            return np.array([self.fx, self.fy])
        return np.zeros(2)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able spec."""
        return {"t0": self.t0, "t1": self.t1, "fx": self.fx, "fy": self.fy}

    def __str__(self) -> str:
        return f"{self.t0:g}:{self.t1:g}:{self.fx:g}:{self.fy:g}"


def parse_pushes(texts: Iterable[str]) -> tuple[Push, ...]:
    """Parse several pushes.

    Parameters
    ----------
    texts : iterable of str
        ``t0:t1:fx:fy`` strings (see :meth:`Push.parse`).

    Returns
    -------
    tuple of Push
        Sorted by start time.
    """
    return tuple(sorted((Push.parse(t) for t in texts), key=lambda p: (p.t0, p.t1)))


def total_force(pushes: Sequence[Push], t: float) -> NDArray[np.float64]:
    """Sum of the forces of all pushes active at a time.

    Parameters
    ----------
    pushes : sequence of Push
        The pushes.
    t : float
        Time [s].

    Returns
    -------
    ndarray, shape (2,)
        (fx, fy) [N].
    """
    f = np.zeros(2)
    for p in pushes:
        if p.active(t):
            f[0] += p.fx
            f[1] += p.fy
    return f


def breakpoints(pushes: Sequence[Push]) -> list[float]:
    """Window edges of the pushes, where the force is discontinuous.

    Parameters
    ----------
    pushes : sequence of Push
        The pushes.

    Returns
    -------
    list of float
        Sorted unique times [s].
    """
    return sorted({p.t0 for p in pushes} | {p.t1 for p in pushes})
