"""The common controller interface and the reference tables both controllers track.

A controller is split in two halves so that the closed loop can be compiled into one C call:

* a **symbolic law** (:meth:`Controller.law`): the input ``u`` and the tracking error as CasADi
  SX expressions of the state, the time and a flat parameter vector ``P`` (the active
  reference segment, gains, step data), built once per model and compiled together with the
  dynamics by :mod:`bipedcli.simulate.walker`;
* a **numeric supervisor** (:meth:`Controller.begin_step`, :meth:`Controller.segment_data`):
  plain Python run at touch-down and whenever the phase variable crosses a reference knot,
  which decides which segment of which reference is active and writes it into ``P``.

References are piecewise in a phase variable ``s`` (time since the last impact for
``ffpd``, the virtual stance-leg angle for ``phase``). Between knots a segment is a
polynomial through ``K`` points (``K = 2``: linear interpolation, as in the thesis); the
simulator restarts the integrator at every knot (an engine transition with the identity
reset) so that the right-hand side is smooth inside every integration segment and the
kinks of the piecewise-linear references do not force tiny steps. Before the first and
after the last knot the reference holds its end value (section 4.3: "final value of the
reference was used").
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.models.biped import FiveLinkModel

#: Large finite stand-in for +-infinity in knot guards [same unit as s].
BIG = 1e9


@dataclass
class Segment:
    """One piece of a reference: a polynomial in ``s`` through ``K`` points.

    Attributes
    ----------
    lo, hi : float
        Phase interval [lo, hi) on which the segment is active (``-BIG``/``BIG`` for holds).
    s : ndarray, shape (K,)
        Interpolation abscissae (distinct).
    r : ndarray, shape (K, n_ref)
        Reference values at ``s``: ``[q; qdot]`` of the gait [rad, rad/s].
    u_ff : ndarray, shape (n_u,)
        Feed-forward input on the segment [Nm] (zeros when the controller has none).
    label : str
        Which reference this is (``"walk"``, ``"stepdown"``).
    """

    lo: float
    hi: float
    s: NDArray[np.float64]
    r: NDArray[np.float64]
    u_ff: NDArray[np.float64]
    label: str


@dataclass
class ReferenceTable:
    """Consecutive segments covering the whole real line of the phase variable.

    Attributes
    ----------
    segments : list of Segment
        In increasing ``s``; the first and last are constant holds.
    range : tuple of float
        ``(s_first, s_last)`` of the walking reference [unit of s].
    derived : dict
        Arrays computed from the segments once per table by their users (the compiled
        loop's segment rows), by a key of what else they depend on. A table is never
        changed after it is built (tables are shared between runs of one gait).
    """

    segments: list[Segment]
    range: tuple[float, float]
    edges: NDArray[np.float64] = field(init=False)
    derived: dict[Any, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.edges = np.array([seg.lo for seg in self.segments[1:]])
        self.derived = {}

    @property
    def K(self) -> int:
        """Points per segment."""
        return int(self.segments[0].s.size)

    def index(self, s: float) -> int:
        """Index of the segment active at phase ``s``."""
        return int(np.searchsorted(self.edges, s, side="right"))


def hold_segment(lo: float, hi: float, value: NDArray[np.float64], u_ff: NDArray[np.float64],
                 K: int, label: str) -> Segment:
    """A constant segment (distinct abscissae, equal values)."""
    base = 0.0 if not math.isfinite(lo) or abs(lo) >= BIG else lo
    s = base + np.arange(K, dtype=float)
    return Segment(lo, hi, s, np.tile(value, (K, 1)), np.asarray(u_ff, dtype=float), label)


def lagrange_eval(s: ca.SX, pts: list[ca.SX], vals: list[ca.SX]) -> ca.SX:
    """Polynomial through ``(pts[j], vals[j])`` evaluated at ``s`` (symbolic Lagrange form)."""
    out = ca.SX.zeros(vals[0].shape)
    for j, (sj, vj) in enumerate(zip(pts, vals, strict=True)):
        w = ca.SX(1)
        for m, sm in enumerate(pts):
            if m != j:
                w = w * (s - sm) / (sj - sm)
        out = out + w * vj
    return out


@dataclass
class StepPlan:
    """What a controller decides at the start of a step.

    Attributes
    ----------
    remap : tuple of float
        ``(a, b, s_merge)`` of eq. 6.14 (``(0, 0, -BIG)``: no remapping).
    failure : str or None
        A reason to end the run (e.g. alpha at lift-off above the gait's range).
    info : dict
        Facts recorded with the touch-down event.
    """

    remap: tuple[float, float, float] = (0.0, 0.0, -BIG)
    failure: str | None = None
    info: dict[str, Any] = field(default_factory=dict)


class Controller(ABC):
    """Common interface of the gait-tracking controllers.

    Attributes
    ----------
    name : str
        Controller name (``ffpd``, ``phase``), also the run entry's subkind.
    table : ReferenceTable
        The references in the phase variable.
    n_gain : int
        Length of the gain block of ``P``.
    p_control : ndarray or None
        Model parameters (``model.p_names``) [SI] of the controller's own model, which its
        :meth:`law` and :meth:`phase_expr` use; None: the robot's (the closed loop's
        ``p_model``).
    """

    name: str = ""
    table: ReferenceTable
    n_gain: int = 0
    p_control: NDArray[np.float64] | None = None

    @abstractmethod
    def gain_vector(self) -> NDArray[np.float64]:
        """Numeric gain block written into ``P`` (layout of :meth:`law`)."""

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able controller spec (name, gains, interpolation, references)."""

    @abstractmethod
    def phase_expr(self, model: FiveLinkModel, t: ca.SX, q: ca.SX, p: ca.SX,
                   t_imp: ca.SX, remap: ca.SX) -> ca.SX:
        """Symbolic phase variable ``s`` (time since impact [s] or remapped alpha [rad])."""

    @abstractmethod
    def law(self, model: FiveLinkModel, q: ca.SX, qdot: ca.SX, p: ca.SX, ref: ca.SX,
            u_ff: ca.SX, gains: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Symbolic ``(u, e)``: input before saturation [Nm] and tracking error [rad].

        Parameters
        ----------
        model : FiveLinkModel
            The robot (pinned single-stance model).
        q, qdot : casadi.SX
            State [rad, rad/s].
        p : casadi.SX
            Model parameter vector (``model.p_names``).
        ref : casadi.SX
            Reference ``[q*; qdot*]`` at the current phase.
        u_ff : casadi.SX
            Feed-forward input of the active segment [Nm].
        gains : casadi.SX
            The gain block (layout defined by the controller).
        """

    @abstractmethod
    def begin_step(self, s0: float) -> StepPlan:
        """Decide the step's phase remapping from the phase value at lift-off ``s0``."""

    def phase_numeric(self, t: float, t_imp: float, alpha: float,
                      remap: tuple[float, float, float]) -> float:
        """Numeric phase variable (same definition as :meth:`phase_expr`)."""
        raise NotImplementedError
