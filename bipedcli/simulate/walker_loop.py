"""The compiled closed loop: the 5-link walker's integration segments in C.

:class:`CompiledLoop` runs a :class:`~bipedcli.simulate.walker.ClosedLoop` with the engine
semantics of :class:`~bipedcli.simulate.hybrid.Simulator` (method ``RK45C``) but with the
inner loop in C (``walker_loop.c``, compiled once into the codegen cache): the step-size
control, the guards after every step, Brent's root finding on the dense output, the output
samples, the reference-knot transitions (about 130 per second of walking: the cost of the
Python engine) and the VLO record events. Python sees only touch-downs, falls, push edges and
the end of the run, and builds the same :class:`~bipedcli.simulate.result.SimResult`.

The arithmetic is the Python engine's except the dense output's dot products and the RMS
norms of the first-step selection (NumPy's BLAS may sum in another order), so results agree
to round-off, not bit for bit (``tests/test_walker_loop.py``; ``bench/bench_engine.py``
measures both). Which engine ran is recorded in the run's statistics (``engine``); the run
spec and its id do not depend on it (both integrate the same problem with the same method
and tolerances). ``BIPEDCLI_ENGINE=python`` selects the Python engine.
"""

from __future__ import annotations

import copy
import ctypes
import math
import os
import time
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.codegen.build import CodegenUnavailable, LoadedLibrary, load_source
from bipedcli.simulate.events import EventRecord
from bipedcli.simulate.pushes import total_force
from bipedcli.simulate.result import SimResult, SimStats
from bipedcli.simulate.terrain import FlatTerrain, PiecewiseLinearTerrain, SlopedTerrain
from bipedcli.simulate.walker_fns import step_function

if TYPE_CHECKING:
    from bipedcli.simulate.walker import ClosedLoop

_NG = 14
_LOG_CAP = 4096
_MAX_CONTINUOUS = 100  # as bipedcli.simulate.hybrid
_SOURCE = Path(__file__).with_name("walker_loop.c")
RET_END, RET_HIT, RET_FAILED, RET_ZENO, RET_FLUSH, RET_SIGN, RET_KERNEL = range(7)

_vp, _ll, _d = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double


class _Kern(ctypes.Structure):
    _fields_ = [("f", _vp), ("arg", _vp), ("res", _vp), ("iw", _vp), ("w", _vp), ("mem", _ll)]


def _fields(spec: str, ctype: Any) -> list[tuple[str, Any]]:
    return [(name, ctype) for name in spec.split()]


class _Ctx(ctypes.Structure):
    """Mirror of ``ctx_t`` in walker_loop.c (same order, same types)."""

    _fields_ = (
        _fields("nx n_guards", _ll)
        + _fields("step rhs geom vlo", _Kern)
        + _fields("has_vlo", _ll)
        + _fields("s_t s_x s_f s_h s_ynew s_K s_Q s_err r_t r_x r_xdot g_t g_x g_out v_x v_out P",
                  _vp)
        + _fields("rtol atol max_step first_step min_dwell", _d)
        + _fields("n_segs seg_i n_slots seg_stride", _ll)
        + _fields("seg_lo seg_hi seg_data slot_off slot_len", _vp)
        + _fields("is_time qo", _ll)
        + _fields("l1 l2 remap_a remap_b remap_merge t_imp", _d)
        + _fields("soft terrain_kind n_ter", _ll)
        + _fields("h0 tan_slope", _d)
        + _fields("ter_x ter_y", _vp)
        + _fields("xs ys", _d)
        + _fields("hip_on torso_top_on torso_on knee_on knee_ground step_timeout phase_on", _ll)
        + _fields("hip_min torso_top_min torso_max knee_min min_progress min_step_time "
                  "max_step_time phase_lo", _d)
        + [("direction", _d * _NG), ("priority", _ll * _NG), ("terminal", _ll * _NG),
           ("knot_dir", _ll * _NG), ("arm_after", _d * _NG)]
        + _fields("grid X M", _vp)
        + _fields("ng k mi", _ll)
        + _fields("t t_bound mode_entry h_carry", _d)
        + _fields("x", _vp)
        + _fields("last_cont_t", _d)
        + _fields("n_cont max_continuous log_cap log_n", _ll)
        + _fields("log_gi log_seg log_t log_x", _vp)
        + _fields("n_steps nfev n_guard_evals n_segments n_transitions hit_gi", _ll)
        + _fields("hit_t", _d)
        + _fields("x_hit work", _vp)
    )


@cache
def _library() -> LoadedLibrary:
    lib = load_source(_SOURCE.read_text(), ("walker_segment",), suffixes=("",))
    lib.cdll.walker_segment.restype = ctypes.c_int
    lib.cdll.walker_segment.argtypes = [ctypes.POINTER(_Ctx)]
    return lib


def requested_engine() -> str:
    """The engine asked for by ``BIPEDCLI_ENGINE`` (default ``compiled``)."""
    return os.environ.get("BIPEDCLI_ENGINE", "compiled").strip().lower() or "compiled"


def unsupported(cl: ClosedLoop) -> str | None:
    """Why ``cl`` cannot run on the compiled loop (None: it can)."""
    o = cl.options
    if o.method != "RK45C":
        return f"method {o.method} (the compiled loop is RK45C)"
    if cl.knots != "restart":
        return "knots 'free'"
    if o.max_events is not None or o.max_transitions is not None:
        return "max_events / max_transitions"
    if not isinstance(cl.terrain, FlatTerrain | PiecewiseLinearTerrain | SlopedTerrain):
        return f"terrain {cl.terrain.describe().get('kind')}"
    if 2 * (cl.model.n_q + cl._qo) > 32:
        return "state larger than 32"
    return None


def segment_table(cl: ClosedLoop) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                           NDArray[np.int64]]:
    """Each reference segment's P values (``s``, ``r``, ``u_ff``, one row per segment) and
    the offsets and lengths of those three P slots (what ``ClosedLoop._set_segment``
    writes)."""
    lay, table = cl.lay, cl.ctrl.table
    slots = [lay["s"], lay["r"], lay["u_ff"]]
    key = ("walker_loop.segment_table", *((sl.start, sl.stop) for sl in slots))
    if key not in table.derived:  # once per table (a sweep's runs share the gait's table)
        rows = [np.concatenate([np.asarray(seg.s, dtype=float).reshape(-1),
                                np.asarray(seg.r, dtype=float).reshape(-1),
                                np.asarray(seg.u_ff, dtype=float).reshape(-1)])
                for seg in table.segments]
        data = np.ascontiguousarray(np.vstack(rows))
        off = np.array([sl.start for sl in slots], dtype=np.int64)
        length = np.array([sl.stop - sl.start for sl in slots], dtype=np.int64)
        if data.shape[1] != int(length.sum()):
            raise CodegenUnavailable("segment data does not fill its P slots")
        for a in (data, off, length):
            a.flags.writeable = False  # shared: read by C only
        table.derived[key] = (data, off, length)
    return table.derived[key]


def _ptr(a: NDArray[Any] | None) -> int | None:
    return None if a is None else a.ctypes.data


def _kern(run: Any) -> _Kern:
    k = run.__self__  # the CKernel of a bound CompiledFunction
    if getattr(k, "backend", "") != "c":
        raise CodegenUnavailable("compiled functions are not available (casadi fallback)")
    return _Kern(ctypes.cast(k._fun, _vp).value, ctypes.addressof(k._arg),
                 ctypes.addressof(k._res), k._iw.ctypes.data, k._w.ctypes.data,
                 int(k._cargs[4].value))


class CompiledLoop:
    """The compiled inner loop bound to one :class:`ClosedLoop` (build once, run many).

    Parameters
    ----------
    cl : ClosedLoop
        The closed loop (its compiled functions, P vector, limits and terrain).

    Raises
    ------
    CodegenUnavailable
        No C compiler, or the compiled functions fell back to casadi.
    """

    def __init__(self, cl: ClosedLoop) -> None:
        self.cl = cl
        self.lib = _library()
        nx = 2 * (cl.model.n_q + cl._qo)
        self.nx = nx
        z = np.zeros
        # kernel buffers (each kernel on its own private copy of the compiled function)
        self.b: dict[str, NDArray[np.float64]] = {
            "s_t": z(1), "s_x": z(nx), "s_f": z(nx), "s_h": z(1), "s_tol": z(2),
            "s_ynew": z(nx), "s_K": z(7 * nx), "s_Q": z(4 * nx), "s_err": z(1),
            "r_t": z(1), "r_x": z(nx), "r_xdot": z(nx), "g_t": z(1), "g_x": z(nx),
            "g_out": z(16), "v_x": z(nx), "v_out": z(1)}
        b, P = self.b, cl.P
        self._runs = [
            copy.copy(step_function(cl.rhs_c)).bound(
                [b["s_ynew"], b["s_K"], b["s_Q"], b["s_err"]], b["s_t"], b["s_x"], b["s_f"],
                b["s_h"], P, b["s_tol"]),
            copy.copy(cl.rhs_c).bound([b["r_xdot"]], b["r_t"], b["r_x"], P),
            copy.copy(cl.geom_c).bound([b["g_out"]], b["g_t"], b["g_x"], P),
        ]
        if cl._vlo_c is not None:
            self._runs.append(copy.copy(cl._vlo_c).bound([b["v_out"]], b["v_x"], cl.p_model))
        kerns = [_kern(r) for r in self._runs]
        c = _Ctx()
        self.c = c
        c.nx, c.n_guards = nx, 14 if cl._vlo_c is not None else 13
        c.step, c.rhs, c.geom = kerns[:3]
        c.has_vlo = int(len(kerns) > 3)
        if c.has_vlo:
            c.vlo = kerns[3]
        for name, arr in b.items():
            if name != "s_tol":
                setattr(c, name, _ptr(arr))
        c.P = _ptr(P)
        o = cl.options
        b["s_tol"][:] = (o.rtol, o.atol)
        c.rtol, c.atol, c.max_step = o.rtol, o.atol, o.max_step
        c.first_step = o.first_step if o.first_step is not None else 0.0
        c.min_dwell = o.min_dwell
        self._segments(cl)
        self._limits(cl)
        self._terrain(cl)
        self.log_gi = np.zeros(_LOG_CAP, dtype=np.int64)
        self.log_seg = np.zeros(_LOG_CAP, dtype=np.int64)
        self.log_t = np.zeros(_LOG_CAP)
        self.log_x = np.zeros((_LOG_CAP, nx))
        self.x = np.zeros(nx)
        self.x_hit = np.zeros(nx)
        self.work = np.zeros(4 * nx)
        c.log_cap, c.max_continuous = _LOG_CAP, _MAX_CONTINUOUS
        for name in ("log_gi", "log_seg", "log_t", "log_x", "x", "x_hit", "work"):
            setattr(c, name, _ptr(getattr(self, name)))

    # ------------------------------------------------------------------ static setup
    def _segments(self, cl: ClosedLoop) -> None:
        segs = cl.ctrl.table.segments
        self.seg_data, self.slot_off, self.slot_len = segment_table(cl)
        self.seg_lo = np.array([float(seg.lo) for seg in segs])
        self.seg_hi = np.array([float(seg.hi) for seg in segs])
        self._labels = [seg.label for seg in segs]
        c = self.c
        c.n_segs, c.n_slots, c.seg_stride = len(segs), 3, self.seg_data.shape[1]
        for name in ("seg_lo", "seg_hi", "seg_data", "slot_off", "slot_len"):
            setattr(c, name, _ptr(getattr(self, name)))
        c.is_time = int(cl._is_time)
        c.qo, c.l1, c.l2 = cl._qo, cl._l1, cl._l2

    def _limits(self, cl: ClosedLoop) -> None:
        c, lm = self.c, cl.limits
        for on, val, value in (("hip_on", "hip_min", lm.hip_min),
                               ("torso_top_on", "torso_top_min", lm.torso_top_min),
                               ("torso_on", "torso_max", lm.torso_max),
                               ("knee_on", "knee_min", lm.knee_min)):
            setattr(c, on, int(value is not None))
            setattr(c, val, float(value) if value is not None else 0.0)
        c.knee_on = int(lm.knee_rule)
        c.knee_ground, c.step_timeout = int(bool(lm.knee_ground)), int(bool(lm.step_timeout))
        c.min_progress, c.min_step_time = float(lm.min_progress), float(lm.min_step_time)
        c.max_step_time = float(cl.max_step_time)
        c.phase_on = int(cl.ctrl.name == "phase" and lm.phase_margin is not None)
        c.phase_lo = (cl.ctrl.table.range[0] - lm.phase_margin) if c.phase_on else 0.0
        system = cl._system()
        self.events = list(system.modes[0].events)
        for i, ev in enumerate(self.events):
            c.direction[i] = float(ev.direction)
            c.priority[i] = 0 if ev.kind == "stop" else (1 if ev.kind == "transition" else 2)
            c.terminal[i] = int(ev.terminal)
            c.knot_dir[i] = {"knot": 1, "knot_back": -1}.get(ev.name, 0)
            c.arm_after[i] = float(ev.arm_after)
        names = [e.name for e in self.events[:3]]
        if names != ["touchdown", "knot", "knot_back"] or isinstance(self.events[0].guard, bool):
            raise CodegenUnavailable(f"unexpected event layout {names}")

    def _terrain(self, cl: ClosedLoop) -> None:
        c, ter = self.c, cl.terrain
        c.soft, c.h0 = int(cl.soft), cl._h0
        self.ter_x = self.ter_y = np.zeros(1)
        if cl._flat:
            c.terrain_kind = 0
        elif isinstance(ter, SlopedTerrain):
            c.terrain_kind, c.tan_slope = 2, float(ter._tan)
        else:
            c.terrain_kind = 1
            self.ter_x, self.ter_y = ter._x, ter._y
        c.n_ter = self.ter_x.size
        c.ter_x, c.ter_y = _ptr(self.ter_x), _ptr(self.ter_y)

    # ------------------------------------------------------------------ run
    def _sync(self) -> None:
        """Copy the supervisor's per-step state (phase remap, step start, stance, segment)."""
        c, cl = self.c, self.cl
        a, b_, merge = cl.remap
        c.remap_a, c.remap_b, c.remap_merge = float(a), float(b_), float(merge)
        c.t_imp = float(cl.t_imp)
        c.xs, c.ys = (float(v) for v in cl.stance)
        c.seg_i = cl.seg_i

    def run(self, mode: str, x0: NDArray[np.float64], duration: float,
            pushes: tuple[Any, ...]) -> SimResult:
        """Simulate as ``Simulator.run(mode, x0, duration, pushes=pushes)`` would.

        Parameters
        ----------
        mode : str
            The walker's single mode name.
        x0 : ndarray
            Initial state.
        duration : float
            Length of the run [s].
        pushes : tuple of Push
            Push windows.

        Returns
        -------
        SimResult
            Samples, events, outcome and counters, as the Python engine returns them.
        """
        from bipedcli.simulate.hybrid import (
            Simulator,
            continuous_zeno_reason,
            transition,
            zeno_reason,
        )

        wall0 = time.perf_counter()
        cl, c, o = self.cl, self.c, self.cl.options
        listener = cl._listener
        t, x = 0.0, np.array(x0, dtype=float)
        t_final = t + float(duration)
        bps = sorted({p.t0 for p in pushes} | {p.t1 for p in pushes})
        bps = [v for v in bps if t < v < t_final]
        bi = 0
        grid = Simulator(cl._system(), o)._grid(t, float(duration))
        X = np.empty((grid.size, self.nx))
        M = np.zeros(grid.size, dtype=np.int64)
        X[0] = x
        c.grid, c.X, c.M, c.ng, c.k, c.mi = _ptr(grid), _ptr(X), _ptr(M), grid.size, 1, 0
        for name in ("n_steps", "nfev", "n_guard_evals", "n_segments", "n_transitions", "n_cont"):
            setattr(c, name, 0)
        c.last_cont_t = -math.inf
        events: list[EventRecord] = []
        outcome: str | None = None
        reason = ""
        mode_entry = t
        last_tr_t, last_tr_name = -math.inf, ""
        h_carry = 0.0
        w = np.zeros(2)

        def notify(rec: EventRecord) -> str | None:
            events.append(rec)
            return listener(rec)

        for p in pushes:
            if p.t0 == t:
                notify(EventRecord("push_start", "push_start", t, x.copy(), mode,
                                   info={"fx": p.fx, "fy": p.fy, "t1": p.t1}))
        while outcome is None:
            seg_end, seg_kind = t_final, "end"
            if bi < len(bps) and bps[bi] < seg_end:
                seg_end, seg_kind = bps[bi], "breakpoint"
            w[:] = total_force(pushes, t)
            cl.P[5], cl.P[6] = w[0], w[1]
            hit: tuple[float, int] | None = None
            if seg_end > t:
                self._sync()
                self.x[:] = x
                c.t, c.t_bound, c.mode_entry, c.h_carry = t, seg_end, mode_entry, h_carry
                while True:
                    seg0 = c.seg_i
                    c.log_n = 0
                    ret = self.lib.cdll.walker_segment(ctypes.byref(c))
                    self._drain(events, mode, seg0)
                    if ret != RET_FLUSH:
                        break
                cl._set_segment(c.seg_i)
                t, x, mode_entry, h_carry = c.t, self.x.copy(), c.mode_entry, 0.0
                if ret == RET_HIT:
                    hit = (c.hit_t, int(c.hit_gi))
                    t, x = c.hit_t, self.x_hit.copy()
                elif ret == RET_FAILED:
                    outcome = "failed"
                    reason = (f"integrator failed at t={t:.6g} s: Required step size is less "
                              "than spacing between numbers.")
                    break
                elif ret == RET_ZENO:
                    outcome = "failed"
                    reason = continuous_zeno_reason(c.n_cont, events[-1].name, t, o.min_dwell)
                    break
                elif ret == RET_SIGN:
                    raise ValueError("f(a) and f(b) must have different signs")
                elif ret != RET_END:
                    raise RuntimeError(f"compiled walker loop failed (status {ret})")
            if hit is not None:
                t_e, gi = hit
                ev = self.events[gi]
                info = ev.info(t_e, x) if ev.info is not None else {}
                if ev.kind == "stop":
                    outcome, reason = "stopped", ev.stop_reason(t_e, x)
                    notify(EventRecord(ev.name, "stop", t_e, x.copy(), mode, info=info))
                    break
                rec = transition(ev, t_e, x, mode, info, (mode,))
                x_plus = rec.x_plus.copy()
                if t_e - last_tr_t < o.min_dwell or t_e <= last_tr_t:
                    events.append(rec)
                    outcome = "failed"
                    reason = zeno_reason(last_tr_name, last_tr_t, ev.name, t_e, o.min_dwell)
                    break
                c.n_transitions += 1
                last_tr_t, last_tr_name = t_e, ev.name
                x, mode_entry = x_plus, t_e
                stop = notify(rec)
                if stop:
                    outcome, reason = "stopped", str(stop)
                    break
                continue
            if seg_kind == "end":
                outcome, reason = "completed", f"duration {float(duration):g} s reached"
            else:
                while bi < len(bps) and bps[bi] <= t:
                    bi += 1
                stop = Simulator._breakpoint_events(pushes, (), t, x, mode, notify)
                if stop:
                    outcome, reason = "stopped", str(stop)
        k = int(c.k)
        stats = SimStats()
        stats.n_steps, stats.nfev, stats.n_guard_evals = int(c.n_steps), int(c.nfev), int(
            c.n_guard_evals)
        stats.n_segments, stats.n_transitions = int(c.n_segments), int(c.n_transitions)
        stats.wall_time = time.perf_counter() - wall0
        return SimResult(t=grid[:k].copy(), x=X[:k].copy(), mode=M[:k].copy(),
                         mode_names=(mode,), events=events, outcome=outcome, reason=reason,
                         t_end=float(t), x_end=x, mode_end=mode, stats=stats,
                         options=o.describe())

    def _drain(self, events: list[EventRecord], mode: str, seg0: int) -> None:
        """Turn the C event log (knots, VLO crossings) into the Python engine's records.

        They are appended without the listener: the closed loop's listener acts on
        touch-downs only (``ClosedLoop._listener``), so calling it ~1300 times per 10 s walk
        would only cost time.
        """
        n = int(self.c.log_n)
        if n == 0:
            return
        labels = self._labels
        cur = seg0
        xs = list(self.log_x[:n].copy())  # one copy, then a view per record
        x_after = list(self.log_x[:n].copy())  # the resets' own states (knots keep x)
        evs = self.events
        append = events.append
        for gi, tj, new, xj, xp in zip(self.log_gi[:n].tolist(), self.log_t[:n].tolist(),
                                       self.log_seg[:n].tolist(), xs, x_after, strict=True):
            ev = evs[gi]
            if ev.kind == "record":
                append(EventRecord(ev.name, "record", tj, xj, mode, info={}))
                continue
            info: dict[str, Any] = {"segment": new}
            if labels[new] != labels[cur]:
                info["switch"] = f"{labels[cur]}->{labels[new]}"
            cur = new
            append(EventRecord(ev.name, "transition", tj, xj, mode, x_plus=xp,
                               mode_after=mode, info=info))


class _Samples(ctypes.Structure):
    """Mirror of ``samples_t`` in walker_loop.c."""

    _fields_ = (
        _fields("aux", _Kern)
        + _fields("a_t a_x P o_u o_s o_e o_pts o_ur o_c", _vp)
        + _fields("n nx n_u n_e", _ll)
        + _fields("t X step seg st_t st_remap st_yg", _vp)
        + _fields("lay_t lay_m g_at n_slots seg_stride", _ll)
        + _fields("seg_data slot_off slot_len U S E PTS UR C", _vp)
    )


def batch_samples(cl: ClosedLoop, t: NDArray[np.float64], X: NDArray[np.float64],
                  step: NDArray[np.int64], seg: NDArray[np.int64], steps: list[Any],
                  P: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...] | None:
    """``ClosedLoop.samples``' per-sample aux evaluations in one C call (None: not available).

    Parameters
    ----------
    cl : ClosedLoop
        The closed loop whose ``aux`` function is evaluated.
    t : ndarray, shape (N,)
        Sample times [s].
    X : ndarray, shape (N, nx)
        Sampled states.
    step, seg : ndarray of int, shape (N,)
        Each sample's step (index into ``steps``) and reference segment.
    steps : list of StepLog
        The run's steps (start time [s], phase remap, ground height [m]).
    P : ndarray
        Parameter vector to start from (a private copy is written per sample).

    Returns
    -------
    tuple of ndarray or None
        ``(U, U_raw, S, E, C, points)`` as the Python loop fills them, bit for bit (the same
        compiled function on the same inputs).
    """
    n_seg = len(cl.ctrl.table.segments)
    if t.size == 0 or seg.min() < 0 or seg.max() >= n_seg or step.max() >= len(steps):
        return None  # let the Python loop raise its own error on bad indices
    try:
        lib = _library()
        run = copy.copy(cl.aux_c)
        n, nx = t.size, X.shape[1]
        n_u, n_e = cl.model.n_u, cl.aux_c.nnz_out(2)
        Pc = np.array(P, dtype=float)
        a_t, a_x = np.zeros(1), np.zeros(nx)
        outs = [np.zeros(n_u), np.zeros(1), np.zeros(n_e), np.zeros(12), np.zeros(n_u),
                np.zeros(3)]
        kern = _kern(run.bound(outs, a_t, a_x, Pc))
    except CodegenUnavailable:
        return None
    U, UR, E = np.zeros((n, n_u)), np.zeros((n, n_u)), np.zeros((n, n_e))
    S, C, PTS = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 12))
    lay = cl.lay
    seg_data, slot_off, slot_len = segment_table(cl)
    st_t = np.array([st.t for st in steps], dtype=float)
    st_remap = np.ascontiguousarray(np.array([st.remap for st in steps], dtype=float))
    st_yg = np.array([st.y_ground for st in steps], dtype=float)
    t_c, X_c = np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(X, dtype=float)
    step_c = np.ascontiguousarray(step, dtype=np.int64)
    seg_c = np.ascontiguousarray(seg, dtype=np.int64)
    s = _Samples()
    s.aux = kern
    for name, arr in (("a_t", a_t), ("a_x", a_x), ("P", Pc), ("o_u", outs[0]),
                      ("o_s", outs[1]), ("o_e", outs[2]), ("o_pts", outs[3]),
                      ("o_ur", outs[4]), ("o_c", outs[5]), ("t", t_c), ("X", X_c),
                      ("step", step_c), ("seg", seg_c), ("st_t", st_t),
                      ("st_remap", st_remap), ("st_yg", st_yg), ("seg_data", seg_data),
                      ("slot_off", slot_off), ("slot_len", slot_len), ("U", U), ("S", S),
                      ("E", E), ("PTS", PTS), ("UR", UR), ("C", C)):
        setattr(s, name, _ptr(arr))
    s.n, s.nx, s.n_u, s.n_e = n, nx, n_u, n_e
    s.lay_t, s.lay_m = lay["t_imp"].start, lay["remap"].start
    s.g_at = lay["ground"].start + 2 if cl.soft else -1
    s.n_slots, s.seg_stride = 3, seg_data.shape[1]
    fn = lib.cdll.walker_samples
    fn.restype, fn.argtypes = ctypes.c_int, [ctypes.POINTER(_Samples)]
    if fn(ctypes.byref(s)) != 0:
        raise RuntimeError("compiled aux function returned an error status")
    return U, UR, S, E, C, PTS.reshape(n, 6, 2)
