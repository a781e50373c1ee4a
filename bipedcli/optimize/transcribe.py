"""Transcribe a :class:`~bipedcli.optimize.problem.Problem` into one NLP (built once).

Decision vector layout (interleaved so that the KKT matrix is nearly banded for MUMPS)::

    [p | phase 0: T?, (X_k0, X_k1..X_kd, U_k, Z_k1..Z_kd) for k < N, X_N0, I_1..I_m | ...]

where ``I_i`` are the phase's named integrals when the problem has an objective callback:
each is then a variable tied to its quadrature sum by an equality, so an objective such as
energy / distance couples a few variables only (a dense Hessian otherwise). Without a
callback the objective is the plain sum of the integrals and nothing is lifted.

Constraint layout: per element the ``d * nx`` collocation equations and, at each of the ``d``
collocation points, the path constraints, then the ``nx`` continuity equations; per phase the
integral equations; then the links; then the boundary constraints.

Collocation equations on element k with step ``h = T / N`` (``C``, ``D``, ``B`` from
:mod:`bipedcli.optimize.collocation`):

* explicit:  ``sum_r C[r, j] X_kr - h f(X_kj, U_k, ...) = 0``  for j = 1..d
* implicit:  ``F(X_kj, xdot_kj, U_k, ...) = 0`` with ``xdot_kj = sum_r C[r, j] X_kr / h``
* continuity: ``X_{k+1,0} = sum_r D[r] X_kr``
* integrals: ``I = sum_k h sum_j B[j] L(X_kj, ...)``
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError
from bipedcli.optimize.collocation import CollocationScheme, make_scheme
from bipedcli.optimize.problem import Endpoints, Phase, Problem

MODES = ("sx", "blocks", "map", "mx")


@dataclass
class PhaseIndex:
    """Where a phase's variables live in the decision vector.

    Attributes
    ----------
    x_start : numpy.ndarray, shape (N + 1, nx)
        Indices of the element-start states ``X_k0`` (row N is the phase end state).
    x_col : numpy.ndarray, shape (N, d, nx)
        Indices of the collocation-point states ``X_kj``, j = 1..d.
    u : numpy.ndarray, shape (N, nu)
        Indices of the element inputs.
    z : numpy.ndarray, shape (N, d, nz)
        Indices of the algebraic variables.
    T : int or None
        Index of the free duration, None if fixed.
    T_fixed : float
        The fixed duration, s (unused when free).
    integrals : dict of str to int
        Index of each named integral's variable (see :func:`transcribe`).
    """

    x_start: np.ndarray
    x_col: np.ndarray
    u: np.ndarray
    z: np.ndarray
    T: int | None
    T_fixed: float
    integrals: dict[str, int] = field(default_factory=dict)


@dataclass
class NLP:
    """The transcribed NLP and its bookkeeping.

    Attributes
    ----------
    nlp : dict
        ``{"x", "f", "g", "p"}`` CasADi expressions for ``nlpsol``.
    lbx, ubx, lbg, ubg : numpy.ndarray
        Bounds of decision variables and constraints.
    ip : numpy.ndarray
        Indices of the global parameters in the decision vector.
    phases : list of PhaseIndex
        Per-phase index maps.
    g_groups : dict of str to numpy.ndarray
        Constraint indices by group (``"phase0/dynamics"``, ``"link0"``, ...).
    scheme : CollocationScheme
        The collocation data used.
    integrals : casadi.Function
        ``(w, c) -> all phases' quadrature sums`` stacked in :attr:`integral_names` order
        (used to initialise the integral variables consistently with a guess).
    integral_names : list of str
        ``"phase{k}/{name}"`` labels.
    derivatives : dict of str to casadi.Function
        ``"blocks"`` mode: hand-assembled ``jac_g`` and ``hess_lag`` for ``nlpsol``.
    constant_bounds : list of (numpy.ndarray, int)
        Decision-vector indices bounded by ``|w_i| <= c_k`` (the phases' ``u_limits``) and
        the constant's index ``k``; applied by :meth:`bounds`.
    """

    nlp: dict[str, Any]
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    ip: np.ndarray
    phases: list[PhaseIndex]
    g_groups: dict[str, np.ndarray]
    scheme: CollocationScheme
    integrals: ca.Function
    integral_names: list[str] = field(default_factory=list)
    derivatives: dict[str, ca.Function] = field(default_factory=dict)
    constant_bounds: list[tuple[np.ndarray, int]] = field(default_factory=list)

    def bounds(self, constants: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds ``(lbx, ubx)`` for these constant values.

        Parameters
        ----------
        constants : numpy.ndarray
            NLP parameter vector (the problem's constant order).

        Returns
        -------
        tuple of numpy.ndarray
            :attr:`lbx`, :attr:`ubx` intersected with the constant bounds ``|w_i| <= c_k``.
        """
        if not self.constant_bounds:
            return self.lbx, self.ubx
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        for idx, k in self.constant_bounds:
            lim = float(constants[k])
            lbx[idx] = np.maximum(lbx[idx], -lim)
            ubx[idx] = np.minimum(ubx[idx], lim)
        return lbx, ubx

    @property
    def n_w(self) -> int:
        """Number of decision variables."""
        return int(self.lbx.size)

    @property
    def n_g(self) -> int:
        """Number of constraints."""
        return int(self.lbg.size)


def _prepare(fn: ca.Function, mode: str) -> ca.Function:
    """SX mode inlines functions: expand MX functions once so they accept SX arguments."""
    if mode == "sx" and fn.is_a("MXFunction"):
        return fn.expand()
    return fn


def _call(fn: ca.Function, args: tuple[str, ...], values: dict[str, Any], what: str) -> Any:
    """Call ``fn`` with the inputs named in ``args``; check its arity and sizes."""
    if fn.n_in() != len(args):
        raise InputError(
            f"{what}: function {fn.name()!r} takes {fn.n_in()} inputs but args lists "
            f"{len(args)} ({', '.join(args)})"
        )
    ins = []
    for i, a in enumerate(args):
        v = values[a]
        if fn.numel_in(i) != int(v.numel()):
            raise InputError(
                f"{what}: input {i} ({a}) of {fn.name()!r} has size {fn.numel_in(i)}, "
                f"the problem gives {int(v.numel())}"
            )
        ins.append(ca.reshape(v, fn.size_in(i)))
    out = fn(*ins)
    if isinstance(out, (list, tuple)):
        out = out[0]
    return ca.vec(out)


def _cat(arrays: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(arrays) if arrays else np.zeros(0)


def _layout(problem: Problem, d: int, lift: bool) -> tuple[int, np.ndarray, np.ndarray, np.ndarray,
                                               list[PhaseIndex]]:
    """Assign decision-vector indices and bounds (see the module docstring for the order)."""
    lb: list[np.ndarray] = []
    ub: list[np.ndarray] = []
    count = 0

    def take(n: int, lo: Any, hi: Any) -> np.ndarray:
        nonlocal count
        lb.append(np.broadcast_to(np.asarray(lo, dtype=float), (n,)))
        ub.append(np.broadcast_to(np.asarray(hi, dtype=float), (n,)))
        idx = np.arange(count, count + n)
        count += n
        return idx

    ip = take(problem.n_params, problem.p_lb, problem.p_ub)
    phases = []
    for ph in problem.phases:
        N = ph.n_intervals
        iT = None
        if ph.duration.is_free:
            lo, hi = ph.duration.bounds()
            iT = int(take(1, lo, hi)[0])
        xs = np.zeros((N + 1, ph.nx), dtype=int)
        xc = np.zeros((N, d, ph.nx), dtype=int)
        iu = np.zeros((N, ph.nu), dtype=int)
        iz = np.zeros((N, d, ph.nz), dtype=int)
        xs[0] = take(ph.nx, ph.x0_lb, ph.x0_ub)
        for e in range(N):
            for j in range(d):
                xc[e, j] = take(ph.nx, ph.x_lb, ph.x_ub)
            iu[e] = take(ph.nu, ph.u_lb, ph.u_ub)
            for j in range(d):
                iz[e, j] = take(ph.nz, ph.z_lb, ph.z_ub)
            last = e == N - 1
            xs[e + 1] = take(ph.nx, ph.xT_lb if last else ph.x_lb, ph.xT_ub if last else ph.x_ub)
        ints = {nm: int(take(1, -np.inf, np.inf)[0]) for nm in ph.integrals} if lift else {}
        phases.append(PhaseIndex(xs, xc, iu, iz, iT, ph.duration.bounds()[0], ints))
    return count, ip, _cat(lb), _cat(ub), phases


def _constant_bounds(problem: Problem, phase_idx: list[PhaseIndex]
                     ) -> list[tuple[np.ndarray, int]]:
    """Indices of the inputs bounded by constants (``Phase.u_limits``), per constant."""
    names = problem.constant_names
    out = []
    for ph, idx in zip(problem.phases, phase_idx, strict=True):
        for i, cname in sorted(ph.u_limits.items()):
            out.append((np.asarray(idx.u[:, i], dtype=int), names.index(cname)))
    return out


def _element(ph: Phase, col: CollocationScheme, fns: dict[str, Any], Xall: list[Any],
             Xnext: Any, U: Any, Z: list[Any], p: Any, c: Any, T: Any, e: Any, tag: str
             ) -> tuple[list[tuple[str, Any, Any, Any]], dict[str, Any]]:
    """Constraints ``(group, expr, lb, ub)`` and integral contributions of one element."""
    d = col.degree
    N = ph.n_intervals
    h = T / N
    cons: list[tuple[str, Any, Any, Any]] = []
    acc: dict[str, Any] = {nm: 0 for nm in ph.integrals}
    for j in range(1, d + 1):
        xp = sum(col.C[r, j] * Xall[r] for r in range(d + 1))  # = h * xdot(tau_j)
        vals = {"x": Xall[j], "xdot": xp / h, "u": U, "z": Z[j - 1], "p": p, "c": c,
                "t": (e + col.tau[j]) * h, "T": T}
        if ph.dynamics.implicit:
            res = _call(fns["dynamics"], ph.dynamics.args, vals, f"{tag} dynamics")
        else:
            res = xp - h * _call(fns["dynamics"], ph.dynamics.args, vals, f"{tag} dynamics")
        if int(res.numel()) != ph.nx:
            raise InputError(
                f"{tag} dynamics returns {int(res.numel())} values, expected nx = {ph.nx}"
            )
        cons.append((f"{tag}/dynamics", res, 0.0, 0.0))
        for q, pc in enumerate(ph.path):
            gv = _call(fns[f"path{q}"], pc.args, vals, f"{tag} path constraint {pc.name}")
            cons.append((f"{tag}/path/{pc.name}", gv, pc.lb, pc.ub))
        for nm, it in ph.integrals.items():
            lv = _call(fns[f"int/{nm}"], it.args, vals, f"{tag} integrand {nm}")
            if int(lv.numel()) != 1:
                raise InputError(f"{tag} integrand {nm} must be scalar")
            acc[nm] = acc[nm] + col.B[j] * h * lv
    xend = sum(col.D[r] * Xall[r] for r in range(d + 1))
    cons.append((f"{tag}/continuity", Xnext - xend, 0.0, 0.0))
    return cons, acc


class _Constraints:
    """Accumulates constraint expressions with bounds and group indices."""

    def __init__(self) -> None:
        self.g: list[Any] = []
        self.lbg: list[np.ndarray] = []
        self.ubg: list[np.ndarray] = []
        self.n = 0
        self.groups: dict[str, list[np.ndarray]] = {}

    def add(self, group: str, expr: Any, lb: Any, ub: Any, repeat: int = 1) -> None:
        """Append ``expr`` (already ``repeat`` blocks long) with per-block bounds."""
        n = int(expr.numel())
        if n == 0:
            return
        block = n // repeat
        lo = np.broadcast_to(np.asarray(lb, dtype=float), (block,))
        hi = np.broadcast_to(np.asarray(ub, dtype=float), (block,))
        self.g.append(ca.vec(expr))
        self.lbg.append(np.tile(lo, repeat))
        self.ubg.append(np.tile(hi, repeat))
        self.groups.setdefault(group, []).append(np.arange(self.n, self.n + n))
        self.n += n

    def reserve(self, group: str, n: int, lb: Any, ub: Any) -> None:
        """Book ``n`` rows (bounds, group) whose expression the caller appends to ``g``."""
        if n == 0:
            return
        self.lbg.append(np.broadcast_to(np.asarray(lb, dtype=float), (n,)).copy())
        self.ubg.append(np.broadcast_to(np.asarray(ub, dtype=float), (n,)).copy())
        self.groups.setdefault(group, []).append(np.arange(self.n, self.n + n))
        self.n += n

    def add_indexed(self, expr: Any, layout: list[tuple[str, int, Any, Any]], repeat: int
                    ) -> None:
        """Append a mapped block: ``repeat`` columns each laid out as ``layout``."""
        n_block = sum(m for _, m, _, _ in layout)
        lo_blk, hi_blk = [], []
        start = self.n
        offset = 0
        for group, m, lb, ub in layout:
            lo_blk.append(np.broadcast_to(np.asarray(lb, dtype=float), (m,)))
            hi_blk.append(np.broadcast_to(np.asarray(ub, dtype=float), (m,)))
            rows = start + offset + np.arange(m)[None, :] + n_block * np.arange(repeat)[:, None]
            self.groups.setdefault(group, []).append(rows.reshape(-1))
            offset += m
        self.g.append(ca.vec(expr))
        self.lbg.append(np.tile(np.concatenate(lo_blk), repeat))
        self.ubg.append(np.tile(np.concatenate(hi_blk), repeat))
        self.n += n_block * repeat


def transcribe(problem: Problem, scheme: str = "legendre", degree: int = 3,
               mode: str = "blocks", parallel: int = 1) -> NLP:
    """Build the NLP of a problem once.

    Parameters
    ----------
    problem : Problem
        The problem description.
    scheme : str
        ``"legendre"`` or ``"radau"``.
    degree : int
        Collocation degree d (points per element).
    mode : str
        ``"blocks"`` (default): one SX graph for ``f`` and ``g``; the constraint Jacobian and
        the Hessian of the Lagrangian are assembled from per-element derivative blocks that
        are differentiated once (AD on one element instead of the whole NLP), evaluated by
        ``Function.map`` over the elements and summed into place by a constant sparse matrix
        in a small MX graph (nothing inlined N times): the same derivatives as ``"sx"``
        (tested), several times faster to build.
        ``"sx"``: everything inlined in one SX graph and CasADi's AD on the whole NLP.
        ``"map"``: one SX function per element, mapped over the N elements in an MX graph:
        fast to build, but the MX derivatives make each IPOPT iteration 2-3x slower.
        ``"mx"``: every point function a call node (use ``expand=True``).
    parallel : int
        ``"map"`` mode only: evaluate the elements on this many threads (1 = serial).

    Returns
    -------
    NLP
        Expressions, bounds and index maps.

    Raises
    ------
    InputError
        Bad scheme/degree/mode or inconsistent function sizes.
    """
    mode = str(mode).lower()
    if mode not in MODES:
        raise InputError(f"unknown transcription mode {mode!r}: allowed {', '.join(MODES)}")
    if int(parallel) < 1:
        raise InputError(f"parallel = {parallel!r} threads: must be >= 1")
    col = make_scheme(scheme, degree)
    d = col.degree
    sym = ca.SX if mode in ("sx", "blocks") else ca.MX
    # lift integrals into variables when a callback objective may combine them non-linearly
    lift = problem.objective is not None
    n_w, ip, lbx, ubx, phase_idx = _layout(problem, d, lift)
    W = sym.sym("w", n_w)
    c = sym.sym("c", len(problem.constants))

    def at(idx: np.ndarray) -> Any:
        return W[[int(i) for i in np.asarray(idx).reshape(-1)]]

    p = at(ip)
    G = _Constraints()
    x0s, xTs, Ts, ints = [], [], [], []
    sums: list[Any] = []
    block_info: list[dict[str, Any]] = []
    for k, (ph, idx) in enumerate(zip(problem.phases, phase_idx, strict=True)):
        tag = f"phase{k}"
        N = ph.n_intervals
        T = at([idx.T]) if idx.T is not None else ca.DM(idx.T_fixed)
        fn_mode = "sx" if mode in ("map", "blocks") else mode
        fns = {"dynamics": _prepare(ph.dynamics.fn, fn_mode)}
        fns.update({f"path{q}": _prepare(pc.fn, fn_mode) for q, pc in enumerate(ph.path)})
        fns.update({f"int/{nm}": _prepare(it.fn, fn_mode) for nm, it in ph.integrals.items()})
        acc: dict[str, Any] = {nm: 0 for nm in ph.integrals}
        if mode == "map":
            acc = _map_phase(ph, col, fns, idx, W, p, c, T, tag, G, parallel)
        elif mode == "blocks":
            acc, pending = _blocks_phase(ph, col, fns, idx, ip, W, c, tag, G)
            block_info.append(pending)
        else:
            for e in range(N):
                Xall = [at(idx.x_start[e])] + [at(idx.x_col[e, j]) for j in range(d)]
                Z = [at(idx.z[e, j]) for j in range(d)]
                cons, contrib = _element(ph, col, fns, Xall, at(idx.x_start[e + 1]),
                                         at(idx.u[e]), Z, p, c, T, e, tag)
                for group, expr, lb, ub in cons:
                    G.add(group, expr, lb, ub)
                for nm, v in contrib.items():
                    acc[nm] = acc[nm] + v
        for nm, v in acc.items():
            sums.append(v)
            if not lift:
                continue
            # the integral is a variable tied to its quadrature sum: keeps the Hessian of an
            # objective like energy / distance sparse (no dense coupling of all points)
            iv = at([idx.integrals[nm]])
            if mode == "blocks":
                block_info[-1]["int_var"][G.n] = idx.integrals[nm]
            G.add(f"{tag}/integral/{nm}", iv - v, 0.0, 0.0)
            acc[nm] = iv
        x0s.append(at(idx.x_start[0]))
        xTs.append(at(idx.x_start[N]))
        Ts.append(T)
        ints.append(acc)

    ep = Endpoints(x0=x0s, xT=xTs, T=Ts, integrals=ints, p=p, c=c)
    ep._cnames = problem.constant_names
    ep._pnames = tuple(problem.param_names)

    for li, link in enumerate(problem.links):
        xs = xTs[link.src]
        if link.reset is not None:
            vals = {"x": xs, "p": p, "c": c}
            reset = _prepare(link.reset, "sx" if mode in ("map", "blocks") else mode)
            xr = _call(reset, link.args, vals, f"link {li} reset")
        else:
            xr = xs
        xd = x0s[link.dst]
        if int(xr.numel()) != int(xd.numel()):
            raise InputError(
                f"link {link.src}->{link.dst}: reset gives {int(xr.numel())} states, "
                f"phase {link.dst} has {int(xd.numel())}"
            )
        sel = list(range(int(xd.numel()))) if link.indices is None else list(link.indices)
        G.add(f"link{li}", xd[sel] - xr[sel], 0.0, 0.0)

    for bc in problem.boundary:
        G.add(f"boundary/{bc.name}", ca.vec(bc.expr(ep)), bc.lb, bc.ub)

    if problem.objective is not None:
        f = problem.objective(ep)
    else:
        f = 0
        for acc in ints:
            for v in acc.values():
                f = f + v
    f = sym(f) if not isinstance(f, sym) else f
    if int(f.numel()) != 1:
        raise InputError(f"the objective must be scalar, it has {int(f.numel())} entries")

    g = ca.vertcat(*G.g) if G.g else sym(0, 1)
    names = [f"phase{k}/{nm}" for k, acc in enumerate(ints) for nm in acc]
    int_fun = ca.Function("integrals", [W, c], [ca.vertcat(*sums) if sums else sym(0, 1)])
    derivs = {}
    if mode == "blocks":
        derivs = _assemble_derivatives(W, c, 0 if not lift else f, g, G, block_info, lift)
    cat = _cat
    return NLP(
        nlp={"x": W, "f": f, "g": g, "p": c},
        lbx=lbx, ubx=ubx, lbg=cat(G.lbg), ubg=cat(G.ubg),
        ip=ip,
        constant_bounds=_constant_bounds(problem, phase_idx),
        phases=phase_idx,
        g_groups={k: np.concatenate(v) for k, v in G.groups.items()},
        scheme=col,
        integrals=int_fun,
        integral_names=names,
        derivatives=derivs,
    )


def _map_phase(ph: Phase, col: CollocationScheme, fns: dict[str, Any], idx: PhaseIndex,
               W: Any, p: Any, c: Any, T: Any, tag: str, G: _Constraints, parallel: int
               ) -> dict[str, Any]:
    """Build one SX element function and map it over the phase's N elements."""
    d, N, nx, nu, nz = col.degree, ph.n_intervals, ph.nx, ph.nu, ph.nz
    sX = ca.SX.sym("X", nx, d + 1)
    sXn = ca.SX.sym("Xn", nx)
    sU = ca.SX.sym("U", nu)
    sZ = ca.SX.sym("Z", nz, d)
    sp = ca.SX.sym("p", int(p.numel()))
    sc = ca.SX.sym("c", int(c.numel()))
    sT = ca.SX.sym("T")
    se = ca.SX.sym("e")
    cons, contrib = _element(ph, col, fns, [sX[:, r] for r in range(d + 1)], sXn, sU,
                             [sZ[:, j] for j in range(d)], sp, sc, sT, se, tag)
    layout = [(grp, int(expr.numel()), lb, ub) for grp, expr, lb, ub in cons]
    g_el = ca.vertcat(*[ca.vec(expr) for _, expr, _, _ in cons])
    names = list(contrib)
    i_el = ca.vertcat(*[ca.SX(contrib[nm]) for nm in names]) if names else ca.SX(0, 1)
    elem = ca.Function(f"{tag}_element", [sX, sXn, sU, sZ, sp, sc, sT, se], [g_el, i_el])
    mapped = elem.map(N, "thread", parallel) if parallel > 1 else elem.map(N)
    # element-wise arguments as (rows x N) matrices gathered from the decision vector
    xa = np.concatenate([idx.x_start[:N, None, :], idx.x_col], axis=1)  # (N, d+1, nx)
    X_arg = _gather(W, xa.transpose(2, 0, 1).reshape(nx, N * (d + 1)))
    Xn_arg = _gather(W, idx.x_start[1:].T)
    U_arg = _gather(W, idx.u.T)
    Z_arg = _gather(W, idx.z.transpose(2, 0, 1).reshape(nz, N * d))
    e_arg = ca.DM(np.arange(N, dtype=float)).T
    g_all, i_all = mapped(X_arg, Xn_arg, U_arg, Z_arg, p, c, T, e_arg)
    G.add_indexed(g_all, layout, N)
    return {nm: ca.sum2(i_all[q, :]) for q, nm in enumerate(names)}


def _gather(W: Any, idx: np.ndarray) -> Any:
    """Matrix ``M[i, j] = W[idx[i, j]]`` (an MX gather; empty matrices allowed)."""
    idx = np.asarray(idx, dtype=int)
    rows, cols = idx.shape
    if idx.size == 0:
        return ca.MX(rows, cols)
    flat = W[[int(i) for i in idx.reshape(-1, order="F")]]
    return ca.reshape(flat, rows, cols)


def _blocks_phase(ph: Phase, col: CollocationScheme, fns: dict[str, Any], idx: PhaseIndex,
                  ip: np.ndarray, W: Any, c: Any, tag: str, G: _Constraints
                  ) -> tuple[dict[str, Any], dict[str, Any]]:
    """``"blocks"`` mode: one SX element function, its Jacobian and Hessian blocks.

    The element's decision vector is ``a = [X_e0..X_ed, X_{e+1,0}, U_e, Z_e, p, T?]``; the
    element function is inlined N times for ``g``; its derivative blocks are mapped over the
    elements by :func:`_assemble_derivatives`.
    """
    d, N, nx, nu, nz = col.degree, ph.n_intervals, ph.nx, ph.nu, ph.nz
    n_p = ip.size
    n_t = 1 if idx.T is not None else 0
    n_a = nx * (d + 2) + nu + nz * d + n_p + n_t
    a = ca.SX.sym("a", n_a)
    e_sym = ca.SX.sym("e")
    o = 0
    Xall = []
    for _ in range(d + 1):
        Xall.append(a[o:o + nx])
        o += nx
    Xn = a[o:o + nx]
    o += nx
    U = a[o:o + nu]
    o += nu
    Z = []
    for _ in range(d):
        Z.append(a[o:o + nz])
        o += nz
    p = a[o:o + n_p]
    o += n_p
    T = a[o] if n_t else ca.SX(idx.T_fixed)
    sc = ca.SX.sym("c", int(c.numel()))
    cons, contrib = _element(ph, col, fns, Xall, Xn, U, Z, p, sc, T, e_sym, tag)
    names = list(contrib)
    g_el = ca.vertcat(*[ca.vec(expr) for _, expr, _, _ in cons])
    i_el = ca.vertcat(*[ca.SX(contrib[nm]) for nm in names]) if names else ca.SX(0, 1)
    n_ge, n_i = int(g_el.numel()), int(i_el.numel())
    out = ca.vertcat(g_el, i_el)
    elem = ca.Function(f"{tag}_element", [a, sc, e_sym], [g_el, i_el])
    Jel = ca.jacobian(out, a)
    lam = ca.SX.sym("lam", n_ge)
    mu = ca.SX.sym("mu", n_i)
    Hel = ca.triu(ca.hessian(ca.dot(lam, g_el) - ca.dot(mu, i_el), a)[0])
    jfun = ca.Function(f"{tag}_jac", [a, sc, e_sym], [_nonzeros(Jel)])
    hfun = ca.Function(f"{tag}_hess", [a, sc, e_sym, lam, mu], [_nonzeros(Hel)])
    a_idx = np.zeros((N, n_a), dtype=int)
    for e in range(N):
        parts = [idx.x_start[e], *[idx.x_col[e, j] for j in range(d)], idx.x_start[e + 1],
                 idx.u[e], *[idx.z[e, j] for j in range(d)], ip]
        if n_t:
            parts.append(np.array([idx.T]))
        a_idx[e] = np.concatenate([np.asarray(q, dtype=int).reshape(-1) for q in parts])
    acc: dict[str, Any] = {nm: 0 for nm in names}
    rows0 = np.zeros(N, dtype=int)
    for e in range(N):
        g_e, i_e = elem(W[a_idx[e].tolist()], c, e)
        rows0[e] = G.n
        for grp, expr, lb, ub in cons:
            G.reserve(grp, int(expr.numel()), lb, ub)
        G.g.append(g_e)
        for q, nm in enumerate(names):
            acc[nm] = acc[nm] + i_e[q]
    info = {"tag": tag, "names": names, "a_idx": a_idx, "rows0": rows0, "n_ge": n_ge,
            "jfun": jfun, "hfun": hfun, "Jsp": Jel.sparsity(), "Hsp": Hel.sparsity(),
            "int_var": {}}
    return acc, info


def _nonzeros(M: Any) -> Any:
    """Column vector of the structural nonzeros of a sparse SX matrix (column-major)."""
    return M.nz[:] if M.nnz() else ca.SX(0, 1)


def _sum_triplets(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray, vals: Any
                  ) -> Any:
    """Sparse matrix from triplets (MX values), duplicates summed.

    The nonzeros are ``S @ vals`` with ``S`` a constant 0/1 sparse matrix mapping each triplet
    to its (row, col) entry: one sparse product per evaluation.
    """
    keys = cols.astype(np.int64) * nrow + rows.astype(np.int64)
    uniq, inv = np.unique(keys, return_inverse=True)
    sp = ca.Sparsity.triplet(nrow, ncol, (uniq % nrow).tolist(), (uniq // nrow).tolist())
    S = ca.DM(ca.Sparsity.triplet(uniq.size, keys.size, inv.tolist(), list(range(keys.size))),
              1.0)
    return ca.MX(sp, ca.mtimes(S, vals))


def _gather(v: Any, idx: np.ndarray) -> Any:
    """``v[idx]`` as a matrix of ``idx``'s shape (MX; ``idx`` an integer array, 2-D)."""
    rows, cols = idx.shape
    return ca.reshape(v[idx.reshape(-1, order="F").tolist()], rows, cols)


def _assemble_derivatives(W: Any, c: Any, f_rest: Any, g: Any, G: _Constraints,
                          blocks: list[dict[str, Any]], lift: bool) -> dict[str, ca.Function]:
    """Jacobian of ``g`` and ``triu`` Hessian of the Lagrangian from element blocks.

    Each phase's element blocks (``jfun``, ``hfun`` of :func:`_blocks_phase`) are evaluated
    by ``Function.map`` over its N elements inside an MX function; the triplets (rows and
    columns known here, values from the maps) are summed into the sparse Jacobian and
    Hessian. The remaining rows (links, boundary, integral definitions) are differentiated
    by AD on their small SX graphs. ``f_rest`` is the objective without element
    contributions: the lifted objective, or 0 when the objective is the plain sum of the
    integrals (then their Hessian comes from the element blocks with weight ``lam_f``).
    """
    n_w, n_g = int(W.numel()), int(g.numel())
    w_mx = ca.MX.sym("w", n_w)
    c_mx = ca.MX.sym("c", int(c.numel()))
    lam_g_mx = ca.MX.sym("lam_g", n_g)
    lam_f_mx = ca.MX.sym("lam_f")
    elem_rows = np.zeros(n_g, dtype=bool)
    j_rows, j_cols, j_vals = [], [], []
    h_rows, h_cols, h_vals = [], [], []
    for info in blocks:
        Jsp, Hsp = info["Jsp"], info["Hsp"]
        jr = np.array(Jsp.row(), dtype=int)
        jc = np.array(Jsp.get_col(), dtype=int)
        hr = np.array(Hsp.row(), dtype=int)
        hc = np.array(Hsp.get_col(), dtype=int)
        n_ge, a_idx, rows0 = info["n_ge"], info["a_idx"], info["rows0"]
        N = a_idx.shape[0]
        int_rows = np.array([G.groups[f"{info['tag']}/integral/{nm}"][0][0]
                             for nm in info["names"]] if lift else [], dtype=int)
        for r0 in rows0:
            elem_rows[r0:r0 + n_ge] = True
        A = _gather(w_mx, a_idx.T)  # n_a x N: element e's variables in column e
        E = ca.DM(np.arange(N, dtype=float)).T
        JM = info["jfun"].map(N)(A, c_mx, E)  # nnz x N
        is_g = jr < n_ge
        if lift:  # integral rows are I - sum(contrib)
            irow = int_rows[np.clip(jr - n_ge, 0, None)] if int_rows.size else jr
            j_rows += [np.where(is_g, r0 + jr, irow) for r0 in rows0]
            j_cols += [a_idx[e][jc] for e in range(N)]
            j_vals.append(ca.vec(JM * ca.repmat(ca.DM(np.where(is_g, 1.0, -1.0)), 1, N)))
        else:  # contributions go to the objective, not to constraint rows
            keep = np.flatnonzero(is_g)
            j_rows += [r0 + jr[keep] for r0 in rows0]
            j_cols += [a_idx[e][jc[keep]] for e in range(N)]
            j_vals.append(ca.vec(JM[keep.tolist(), :]))
        lam = _gather(lam_g_mx, rows0[None, :] + np.arange(n_ge)[:, None])  # n_ge x N
        if lift:
            mu = (ca.repmat(lam_g_mx[int_rows.tolist()], 1, N) if int_rows.size
                  else ca.MX(0, N))
        else:  # objective = sum of integrals: weight lam_f, enters with a minus below
            mu = ca.repmat(-lam_f_mx * ca.MX.ones(len(info["names"])), 1, N)
        HM = info["hfun"].map(N)(A, c_mx, E, lam, mu)
        for e in range(N):
            gi, gj = a_idx[e][hr], a_idx[e][hc]
            h_rows.append(np.minimum(gi, gj))
            h_cols.append(np.maximum(gi, gj))
        h_vals.append(ca.vec(HM))
    # remaining rows (links, boundary, integral definitions): AD on their small graphs.
    # An integral row is I - sum(contrib): the contributions are in the element triplets,
    # so only its variable I is differentiated here.
    rest = np.flatnonzero(~elem_rows)
    int_var = {}
    for info in blocks:
        int_var.update(info["int_var"])
    g_rest = ca.vertcat(*[W[int_var[r]] if r in int_var else g[int(r)] for r in rest]) \
        if rest.size else ca.SX(0, 1)
    lam_g = ca.SX.sym("lam_g", n_g)
    lam_f = ca.SX.sym("lam_f")
    J_rest = ca.jacobian(g_rest, W)
    lag_rest = lam_f * f_rest + (ca.dot(lam_g[rest.tolist()], g_rest) if rest.size else 0)
    H_rest = ca.triu(ca.hessian(lag_rest, W)[0])
    j_rows.append(rest[np.array(J_rest.sparsity().row(), dtype=int)])
    j_cols.append(np.array(J_rest.sparsity().get_col(), dtype=int))
    j_vals.append(ca.Function("rest_jac", [W, c], [_nonzeros(J_rest)])(w_mx, c_mx))
    h_rows.append(np.array(H_rest.sparsity().row(), dtype=int))
    h_cols.append(np.array(H_rest.sparsity().get_col(), dtype=int))
    h_vals.append(ca.Function("rest_hess", [W, c, lam_f, lam_g], [_nonzeros(H_rest)])(
        w_mx, c_mx, lam_f_mx, lam_g_mx))
    J = _sum_triplets(n_g, n_w, np.concatenate(j_rows), np.concatenate(j_cols),
                      ca.vertcat(*j_vals))
    H = _sum_triplets(n_w, n_w, np.concatenate(h_rows), np.concatenate(h_cols),
                      ca.vertcat(*h_vals))
    g_mx = ca.Function("constraints", [W, c], [g])(w_mx, c_mx)
    return {
        "jac_g": ca.Function("jac_g", [w_mx, c_mx], [g_mx, J], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [w_mx, c_mx, lam_f_mx, lam_g_mx], [H],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
