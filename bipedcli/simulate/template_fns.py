"""The template closed loop's right-hand sides with the reference lookup in generated code.

:class:`bipedcli.simulate.template.TemplateLoop` (``bipedcli simulate <slipsl-gait> --model
vslipsl|slipsl``, the template Poincaré map) spent most of its time in
:meth:`bipedcli.control.vslipsl.NaturalReference.ss` / ``.ds`` - the Newton search for the
reference's time at ``x`` in Python - and in SciPy's Python Runge-Kutta step around a
compiled right-hand side. Here the same lookup (the unrolled one of the robots on VSLIP-SL,
:func:`bipedcli.control.encdec_fns.path_point` and
:func:`~bipedcli.control.encdec_fns.reference_jet`) sits inside the right-hand side, which
then is a function of the engine state alone:

* ``rhs(t, x, P) -> xdot`` per mode, ``x`` the loop's 10-state (module docstring of
  :mod:`bipedcli.simulate.template`), ``P = [w (2, N), gait]`` (``gait``:
  :class:`bipedcli.control.encdec_fns.GaitSymbols`, the gait's numbers: one compiled library
  serves every gait of the same collocation sizes);
* ``step``: one Dormand–Prince attempt of ``rhs``
  (:func:`~bipedcli.simulate.dopri.dopri_step_function`), the stepper of ``RK45C``
  (:mod:`bipedcli.simulate.rk45c`), which the loop runs where ``RK45`` is asked for (same
  steps and step control, equal to round-off);
* ``aux(x, P) -> (u, h, detA)``: the stiffness inputs, outputs and ``det A`` the run's
  samples record.

The closed-loop dynamics are :func:`closed_loop_expressions`, which the Python path compiles
too (with the reference as an input and the parameters fixed).
"""

from __future__ import annotations

import copy
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from bipedcli.control import encdec_fns as ef
from bipedcli.models.slip_sl import SLIPSLModel
from bipedcli.simulate.dopri import dopri_step_function

#: Compiled functions per (model, controller gains, collocation sizes): built once a process.
_CACHE: dict[tuple, dict[str, dict[str, Any]]] = {}


def closed_loop_expressions(model: SLIPSLModel, fns: dict[str, ca.Function] | None, p: Any,
                            mode: str, z: ca.SX, rho: ca.SX, w: ca.SX, feet: ca.SX | None = None
                            ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """The template's closed-loop dynamics in one mode (stance / trailing foot at x = 0).

    Parameters
    ----------
    model : SLIPSLModel
        The template.
    fns : dict or None
        The controller's functions (:func:`bipedcli.control.vslipsl.build_functions`); None:
        constant stiffness.
    p : casadi.DM or casadi.SX
        Template parameters.
    mode : {"ss", "ds"}
        Single (``z`` 8, ``rho`` 9) or double stance (``z`` 4, ``rho`` 6, ``feet`` 2).
    z, rho, w, feet
        State, reference jet (:class:`bipedcli.control.vslipsl.NaturalReference`), push
        force (N) and feet (m).

    Returns
    -------
    tuple of casadi.SX
        ``(zdot, u, h, detA)``.
    """
    fn = model.fn
    if mode == "ss":
        q, qd = z[:4], z[4:]
        M = fn.mass_matrix(q, p)
        Q_push = ca.vertcat(w, 0, 0)  # push on the main mass: J_M^T w
        if fns is not None:
            u, h, _, det_a = fns["ss"](z, rho, p)
            qdd = fn.forward_dynamics(q, qd, u, 0.0, p)
        else:
            u, det_a = ca.SX.zeros(3), ca.SX(0)
            uz = [ca.DM.zeros(3)] if model.variable_stiffness else []
            qdd = fn.forward_dynamics(q, qd, *uz, 0.0, p)
            ref = rho[0:3]
            foot = fn.swing_foot(q, p)
            foot_ref = fn.swing_foot(ca.vertcat(q[0], ref), p)
            h = ca.vertcat(q[1] - ref[0], foot[0] - foot_ref[0], foot[1] - foot_ref[1])
        qdd = qdd + ca.solve(M, Q_push)
        return ca.vertcat(qd, qdd), u, h, det_a
    if fns is not None:
        ud, hd, _, det_d = fns["ds"](z, rho, feet, p)
        zdd = fn.ds_forward_dynamics(z[:2], z[2:], ud, feet, p)
    else:
        ud, det_d = ca.SX.zeros(2), ca.SX(0)
        uz = [ca.DM.zeros(2)] if model.variable_stiffness else []
        zdd = fn.ds_forward_dynamics(z[:2], z[2:], *uz, feet, p)
        hd = ca.vertcat(z[1] - rho[0], z[2] - rho[1])
    zdd = zdd + w / model.mass
    return ca.vertcat(z[2:], zdd), ud, hd, det_d


def _mode_functions(loop: Any, gs: ef.GaitSymbols, mode: str) -> list[ca.Function]:
    """``rhs``, ``aux`` and ``step`` of ``mode`` (module docstring)."""
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    w = ca.SX.sym("w", 2)
    P = ca.vertcat(w, gs.sym)
    fns = loop.controller.fns if loop.controller is not None else None
    if mode == "ss":
        z = ca.vertcat(x[0] - x[8], x[1:8])
        rho = ef.reference_jet(gs, "ss", z[0], ef.path_point(gs.ss, z[0])[1])
        zdot, u, h, det_a = closed_loop_expressions(loop.model, fns, gs.p, "ss", z, rho, w)
        xdot = ca.vertcat(zdot, 0.0, 0.0)
    else:
        z = ca.vertcat(x[0] - x[9], x[1:4])
        feet = ca.vertcat(x[8] - x[9], 0.0)
        rho = ef.reference_jet(gs, "ds", z[0], ef.path_point(gs.ds, z[0])[1])
        zdot, u, h, det_a = closed_loop_expressions(loop.model, fns, gs.p, "ds", z, rho, w,
                                                    feet)
        xdot = ca.vertcat(zdot, ca.DM.zeros(6))
    rhs = ca.Function(f"tmpl_{mode}_rhs", [t, x, P], [xdot], ["t", "x", "P"], ["xdot"])
    aux = ca.Function(f"tmpl_{mode}_aux", [x, P], [u, h, det_a], ["x", "P"],
                      ["u", "h", "detA"])
    return [rhs, aux, dopri_step_function(rhs, f"tmpl_{mode}_dp5")]


def _key(loop: Any) -> tuple:
    ref = loop.ref
    gains = loop.controller.gains.describe() if loop.controller is not None else None
    return (loop.model_name, repr(gains), len(ref.p), ref.ss_path.c.shape,
            ref.ds_path.c.shape)


def compiled_functions(loop: Any) -> dict[str, dict[str, Any]] | None:
    """The loop's compiled ``rhs``, ``aux`` and ``step`` per mode (``{"ss": {...}, "ds":
    {...}}``), built once per configuration; None without a C compiler (CasADi's interpreter
    would be slower than the Python path) or for a reference with ``derivatives !=
    "dynamics"`` (the unrolled lookup is that one's)."""
    from bipedcli.codegen import compile_functions

    if loop.ref.derivatives != "dynamics":
        return None
    key = _key(loop)
    if key not in _CACHE:
        gs = ef.GaitSymbols(loop.ref)
        fns = [*_mode_functions(loop, gs, "ss"), *_mode_functions(loop, gs, "ds")]
        c = compile_functions(fns, opt="-O3")
        _CACHE[key] = {"ss": dict(zip(("rhs", "aux", "step"), c[:3], strict=True)),
                       "ds": dict(zip(("rhs", "aux", "step"), c[3:], strict=True))}
    out = _CACHE[key]
    if any(f.backend != "c" for m in out.values() for f in m.values()):
        return None
    return out


def parameters(loop: Any) -> NDArray[np.float64]:
    """A fresh ``P`` of ``loop`` (push force zero, then the gait's numbers)."""
    gs_values = ef.GaitSymbols(loop.ref).values(loop.ref, {})
    return np.concatenate([np.zeros(2), gs_values])


class ModeCalls:
    """One mode's compiled calls bound to a loop's parameter vector.

    Parameters
    ----------
    fns : dict
        The mode's ``rhs``, ``aux`` and ``step`` (:func:`compiled_functions`).
    P : numpy.ndarray
        The loop's parameter vector (:func:`parameters`); its push force entries are set
        from the engine's ``w`` before every call.
    """

    def __init__(self, fns: dict[str, Any], P: NDArray[np.float64]) -> None:
        # private copies (the compiled functions are shared by the loops of a process, their
        # buffers are not): the right-hand side bound to these buffers, one ctypes call
        self._aux, self._step = copy.copy(fns["aux"]), fns["step"]
        self.P = P
        self._t, self._x, self._xdot = np.zeros(1), np.zeros(10), np.zeros(10)
        self._rhs = copy.copy(fns["rhs"]).bound([self._xdot], self._t, self._x, P)
        self._keep: list[Any] = []  # buffers the bound steppers point into

    def rhs(self, t: float, x: NDArray[np.float64], w: NDArray[np.float64]
            ) -> NDArray[np.float64]:
        """``Mode.rhs``: the state derivative (a fresh array)."""
        self.P[:2] = w
        self._t[0] = t
        self._x[:] = x
        self._rhs()
        return self._xdot.copy()

    def aux(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """``(u, h, detA)`` at ``x`` without a push (internal buffers)."""
        self.P[:2] = 0.0
        return self._aux.fast(x, self.P)

    def stepper(self, rtol: float, atol: float, w: NDArray[np.float64]) -> Any:
        """``Mode.stepper`` factory: one compiled Dormand–Prince attempt per call."""
        nx = 10
        ins = [np.zeros(1), np.zeros(nx), np.zeros(nx), np.zeros(1), self.P,
               np.array([rtol, atol])]
        outs = [np.zeros(nx), np.zeros(7 * nx), np.zeros(4 * nx), np.zeros(1)]
        run = copy.copy(self._step).bound(outs, *ins)
        self._keep.append((ins, outs))
        tb, xb, fb, hb, P = ins[:5]
        y_new, K, Qd, err = outs
        K2, Q2 = K.reshape(7, nx), Qd.reshape(4, nx)

        def step(t: float, x: NDArray[np.float64], f: NDArray[np.float64], h: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                            float]:
            P[:2] = w
            tb[0], hb[0] = t, h
            xb[:] = x
            fb[:] = f
            run()
            return y_new, K2, Q2, float(err[0])

        return step


__all__ = ["ModeCalls", "closed_loop_expressions", "compiled_functions", "parameters"]
