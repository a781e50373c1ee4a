"""SLIP-SL gaits as trajectories: dense samples and the natural trajectories of x_CoM.

Section 3.2.1 uses the SLIP-SL's *natural trajectories* (the passive motion, no inputs) as
functions of the horizontal CoM position, which increases monotonically along a gait:
``z_ss*(x_CoM) = [q*, qdot*]`` in single stance and ``z_ds*(x_CoM) = [x, y, xdot, ydot]_CoM``
in double stance. They are derived exactly from the stored collocation polynomials: for a
given ``x_CoM`` the time ``t`` with ``x_CoM(t) = x_CoM`` is found by bracketing on the
element grid and Brent's method on the polynomial itself (to 1e-13 s), and the state is the
polynomial at ``t``. Beyond one step the gait is continued periodically: positions are shifted
by the step length ``L`` per step (``x_CoM`` one step later is ``x_CoM + L``).

Frame of a stored gait (see :mod:`bipedcli.optimize.slipsl.builder`): single stance foot at
``x = 0``, swing foot landing at ``x = L``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from bipedcli.errors import InputError
from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.optimize import PhaseResult, Result
from bipedcli.optimize.slipsl.builder import P_NAMES
from bipedcli.store import Entry


def result_from_entry(entry: Entry) -> Result:
    """Rebuild the optimizer's result (both phases) from a ``slipsl`` gait entry."""
    from bipedcli.optimize.gaits.trajectory import result_from_entry as _rebuild

    return _rebuild(entry)


def model_params(result: Result) -> np.ndarray:
    """The eight model parameters of a solution (``bipedcli.models.slipsl().p_names``)."""
    return np.asarray(result.p, dtype=float)[: len(P_NAMES) - 1]


def step_length(result: Result) -> float:
    """Step length ``L`` of a solution, m."""
    return float(np.asarray(result.p)[len(P_NAMES) - 1])


def com_x_ss(model: SLIPSLModel, phase: PhaseResult, p: np.ndarray, t: np.ndarray
             ) -> np.ndarray:
    """Horizontal CoM position (m) in single stance at times ``t`` (s)."""
    x = np.atleast_2d(phase.evaluate(np.atleast_1d(t)))
    return np.atleast_2d(model.com(x[:, :4], p=p))[:, 0]


@dataclass
class NaturalTrajectory:
    """Natural trajectories of a SLIP-SL gait as functions of ``x_CoM`` (section 3.2.1).

    Parameters
    ----------
    model : SLIPSLModel
        The template.
    result : Result
        The gait (two phases, parameters :data:`~bipedcli.optimize.slipsl.builder.P_NAMES`).

    Attributes
    ----------
    x_start : float
        ``x_CoM`` at lift-off (start of single stance), m.
    x_touchdown : float
        ``x_CoM`` at touch-down, m (end of single stance; double stance starts there by the
        touch-down continuity constraint).
    L : float
        Step length, m (``x_CoM`` advances by ``L`` per step).
    """

    model: SLIPSLModel
    result: Result

    def __post_init__(self) -> None:
        self.p = model_params(self.result)
        self.L = step_length(self.result)
        ss, ds = self.result.phases
        self._ss, self._ds = ss, ds
        self.x_start = float(com_x_ss(self.model, ss, self.p, ss.t0)[0])
        self.x_touchdown = float(com_x_ss(self.model, ss, self.p, ss.t0 + ss.T)[0])
        self.x_ds_start = float(ds.evaluate(ds.t0)[0])
        self.x_end = float(ds.evaluate(ds.t0 + ds.T)[0])

    def _time(self, phase: int, xc: float) -> float:
        ph = self._ss if phase == 0 else self._ds
        if phase == 0:
            def f(t: float) -> float:
                return float(com_x_ss(self.model, ph, self.p, t)[0]) - xc
        else:
            def f(t: float) -> float:
                return float(ph.evaluate(t)[0]) - xc
        grid = ph.t_grid
        vals = [f(t) for t in grid]
        for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
            if fa == 0.0:
                return float(a)
            if fa * fb < 0 or fb == 0.0:
                return float(brentq(f, a, b, xtol=1e-13, rtol=1e-14))
        raise InputError(f"x_CoM = {xc:.6g} m is not reached in the {ph.name} phase")

    def __call__(self, x_com: float) -> tuple[str, np.ndarray, float]:
        """The natural state at a horizontal CoM position.

        Parameters
        ----------
        x_com : float
            Horizontal CoM position, m (any value: the gait is continued periodically).

        Returns
        -------
        phase : str
            ``"ss"`` or ``"ds"``.
        state : numpy.ndarray
            ``[x_M, y_M, theta, r, xdot_M, ydot_M, thetadot, rdot]`` (m, rad, m/s, rad/s) in
            single stance, ``[x_CoM, y_CoM, xdot_CoM, ydot_CoM]`` (m, m/s) in double stance,
            positions shifted by whole steps to the requested ``x_com``.
        t : float
            Time since the start of that step (s).
        """
        k = np.floor((float(x_com) - self.x_start) / self.L)
        xc = float(x_com) - k * self.L
        shift = k * self.L
        if xc <= self.x_touchdown:
            t = self._time(0, xc)
            s = np.array(self._ss.evaluate(t), dtype=float)
            s[0] += shift
            return "ss", s, t
        t = self._time(1, xc)
        s = np.array(self._ds.evaluate(t), dtype=float)
        s[0] += shift
        return "ds", s, t

    def table(self, samples: int = 201) -> dict[str, np.ndarray]:
        """Sampled natural trajectories of one step on a uniform ``x_CoM`` grid.

        Returns
        -------
        dict of str to numpy.ndarray
            ``ss_x_com`` (m) with ``ss_state`` (samples, 8), ``ds_x_com`` with ``ds_state``
            (samples, 4); units as in :meth:`__call__`.
        """
        out: dict[str, np.ndarray] = {}
        for name, lo, hi, n in (("ss", self.x_start, self.x_touchdown, 8),
                                ("ds", self.x_ds_start, self.x_end, 4)):
            xs = np.linspace(lo, hi, samples)
            xs[-1] = hi - 1e-12 * max(1.0, abs(hi))
            xs[0] = lo + 1e-12 * max(1.0, abs(lo)) if name == "ds" else lo
            rows = np.empty((samples, n))
            for i, xc in enumerate(xs):
                phase = 0 if name == "ss" else 1
                t = self._time(phase, float(xc))
                ph = self._ss if phase == 0 else self._ds
                rows[i] = ph.evaluate(t)
            out[f"{name}_x_com"] = xs
            out[f"{name}_state"] = rows
        return out


def natural_trajectory(entry_or_result: Entry | Result, model: SLIPSLModel | None = None
                       ) -> NaturalTrajectory:
    """Natural trajectories (functions of ``x_CoM``) of a stored or solved SLIP-SL gait.

    Parameters
    ----------
    entry_or_result : Entry or Result
        A ``gait/slipsl`` entry or a solver result.
    model : SLIPSLModel, optional
        The template (default: :func:`bipedcli.models.slipsl` with its Table 2.1 constants).

    Returns
    -------
    NaturalTrajectory
        Callable ``nat(x_com) -> (phase, state, t)``.

    Examples
    --------
    >>> nat = natural_trajectory(lib.get("3fa2"))          # doctest: +SKIP
    >>> phase, state, t = nat(0.1)                          # doctest: +SKIP
    """
    from bipedcli.models import slipsl

    result = (result_from_entry(entry_or_result) if isinstance(entry_or_result, Entry)
              else entry_or_result)
    return NaturalTrajectory(model or slipsl(), result)


def dense(model: SLIPSLModel, result: Result, samples: int = 201
          ) -> dict[str, np.ndarray]:
    """Uniform samples of one step: time, phase, CoM state and swing foot.

    Parameters
    ----------
    model : SLIPSLModel
        The template.
    result : Result
        The gait.
    samples : int
        Samples per phase (both ends included).

    Returns
    -------
    dict of str to numpy.ndarray
        ``t`` (s), ``phase`` (0 single, 1 double stance), ``com`` (K, 4: x, y, xdot, ydot
        in m and m/s), ``swing_foot`` (K, 2, m; in double stance the trailing foot, which
        is the next step's swing foot, at ``(0, 0)``).
    """
    p = model_params(result)
    ss, ds = result.phases
    t1 = np.linspace(ss.t0, ss.t0 + ss.T, samples)
    x1 = np.atleast_2d(ss.evaluate(t1))
    com1 = np.hstack([np.atleast_2d(model.com(x1[:, :4], p=p)),
                      np.atleast_2d(model.com_velocity(x1[:, :4], x1[:, 4:], p=p))])
    foot1 = np.atleast_2d(model.swing_foot(x1[:, :4], p=p))
    t2 = np.linspace(ds.t0, ds.t0 + ds.T, samples)[1:]
    com2 = np.atleast_2d(ds.evaluate(t2))
    return {
        "t": np.concatenate([t1, t2]),
        "phase": np.concatenate([np.zeros(t1.size), np.ones(t2.size)]),
        "com": np.vstack([com1, com2]),
        "swing_foot": np.vstack([foot1, np.zeros((t2.size, 2))]),
    }
