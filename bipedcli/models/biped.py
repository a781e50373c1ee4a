"""The planar 5-link biped family (thesis chapters 2, 4, 5, 6, 7).

Build a model with :func:`five_link`; it returns a :class:`FiveLinkModel` whose methods take and
return numpy arrays, and whose ``fn`` namespace holds the CasADi SX ``Function`` behind every
method for symbolic use (collocation) or code generation.

Coordinates follow the one convention of :mod:`bipedcli.models.conventions`
(``docs/conventions.md``): absolute link angles from the upward vertical, positive towards the
walking direction +x; links 1..5 = stance shank, stance thigh, swing thigh, swing shank, torso;
the stance foot pinned at the origin (unless ``floating_base=True``).

Symbolic interface (for the optimizer)
--------------------------------------
Every ``m.fn.<name>`` is a ``casadi.Function`` built from SX; its LAST input is the tunable
parameter vector ``p`` (names ``m.p_names``, default ``m.p_default``)::

    kappa_bar [Nm], r [-], phi_h0 [rad], phi_k0 [rad], r_h [m]

so ``kappa_bar`` and ``r`` can be decision variables. With ``biarticular=None`` (and no
variable stiffness) the springs are structurally absent and ``p`` is accepted but unused.
Rigid-body parameters (lengths, masses, inertias) are fixed at construction.

========================  =====================================  ============================
``m.fn`` name             inputs                                 outputs
========================  =====================================  ============================
mass_matrix               q, p                                   M (n_q x n_q)
bias                      q, qdot, p                             C qdot + G (n_q)
gravity                   q, p                                   G (n_q)
spring_torque             q, u, p                                tau (n_q)
input_matrix              q, p                                   S (n_q x n_u)
forward_dynamics          q, qdot, u, p                          qddot (n_q)
ode                       x = [q; qdot], u, p                    xdot = [qdot; qddot]
points                    q, p                                   2 x K, columns = point_names
com / com_velocity        q (, qdot), p                          2
com_acceleration          q, qdot, qddot, p                      2
kinetic_energy            q, qdot, p                             scalar [J]
potential_energy          q, p                                   scalar [J] (gravity+springs)
total_energy              q, qdot, p                             scalar [J]
joint_angles              q, p                                   5: ankle, knee_st, hip_sw,
                                                                 knee_sw, hip_st flexions
swing_foot(_velocity)     q (, qdot), p                          2
swing_foot_jacobian       q, p                                   J_c (2 x n_q)
swing_foot_jdotqdot       q, qdot, p                             Jdot_c qdot (2)
alpha                     q, p                                   virtual stance-leg angle
impact                    q, qdot_minus, p                       qdot_plus (no relabel)
relabel                   q, qdot, p                             q, qdot (legs swapped)
reset                     q, qdot_minus, p                       q_plus, qdot_plus
angular_momentum          q, qdot, point, p                      about ``point`` [kg m^2/s]
double_stance (pinned)    q, qdot, u, p                          qddot, lam (2) [N]
zmp (full, pinned)        q, qdot, u, p                          x_zmp [m]
ground_force (floating)   q, qdot, k, d, y_ground, p             lambda_y [N]
soft_ground_dynamics      q, qdot, u, k, d, y_ground, p          qddot, lam (2) [N]
========================  =====================================  ============================
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from bipedcli.errors import InputError
from bipedcli.models import biarticular as ba
from bipedcli.models import floating_base as fb
from bipedcli.models.chain import Body, build_lagrangian, spd_solve
from bipedcli.models.presets import resolve_params

ACTUATIONS = ("full", "under")
WOBBLING = (None, "locked", "active")
_BA_KEYS = ("kappa_bar", "kappa", "r", "phi_h0", "phi_k0", "r_h")

POINT_NAMES = ("stance_foot", "stance_knee", "hip", "swing_knee", "swing_foot", "torso_top")
JOINT_NAMES = ("ankle", "knee_st", "hip_sw", "knee_sw", "hip_st")  # thesis u1..u5


def _e(a: ca.SX) -> ca.SX:
    """Unit vector of an absolute angle from the vertical, positive towards +x."""
    return ca.vertcat(ca.sin(a), ca.cos(a))


def _check_biarticular(spec: Any, needed: bool) -> tuple[tuple[str, float], ...] | None:
    """Validate the ``biarticular`` argument and return it as sorted (name, value) pairs."""
    if spec is None:
        return tuple(sorted(ba.DEFAULTS.items())) if needed else None
    if not isinstance(spec, Mapping):
        raise InputError(
            f"biarticular={spec!r} must be None or a dict with keys {', '.join(_BA_KEYS)}"
        )
    unknown = sorted(set(spec) - set(_BA_KEYS))
    if unknown:
        raise InputError(
            f"unknown biarticular key {unknown[0]!r}; allowed: {', '.join(_BA_KEYS)}"
        )
    vals: dict[str, float] = dict(ba.DEFAULTS)
    for k, v in spec.items():
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise InputError(f"biarticular {k}={v!r} is not a number") from None
        if not math.isfinite(fv):
            raise InputError(f"biarticular {k}={v!r} must be finite")
        vals[k] = fv
    if vals["r"] <= 0.0:
        raise InputError(f"lever ratio r={vals['r']} must be in (0, inf)")
    if vals["r_h"] <= 0.0:
        raise InputError(f"hip lever arm r_h={vals['r_h']} must be > 0 m")
    if "kappa" in spec:
        if "kappa_bar" in spec:
            raise InputError("give biarticular 'kappa' [N/m] or 'kappa_bar' [Nm], not both")
        if vals["kappa"] < 0.0:
            raise InputError(f"spring stiffness kappa={vals['kappa']} must be >= 0 N/m")
        r_k = vals["r_h"] / vals["r"]
        vals["kappa_bar"] = vals["kappa"] * r_k**2  # eq. 4.10
    vals.pop("kappa", None)
    if vals["kappa_bar"] < 0.0:
        raise InputError(f"spring stiffness kappa_bar={vals['kappa_bar']} must be >= 0 Nm")
    return tuple(sorted(vals.items()))


def five_link(
    preset: str = "table_2_3",
    actuation: str = "full",
    biarticular: Mapping[str, float] | None = None,
    variable_stiffness: bool = False,
    wobbling_mass: str | None = None,
    floating_base: bool = False,
    **param_overrides: float,
) -> FiveLinkModel:
    """Build (or fetch from the cache) a planar 5-link biped model.

    Parameters
    ----------
    preset : str
        Rigid-body parameters: ``"table_2_3"`` (= Tables 4.2, 6.1, 7.1), ``"table_3_2"``,
        ``"ch5"`` (see :mod:`bipedcli.models.presets`).
    actuation : {"full", "under"}
        ``full``: ankle, knee and hip torques, 5 inputs (eq. 2.7); ``under``: point foot, knees
        and hips, 4 inputs (eq. 6.1).
    biarticular : dict or None
        Passive RF/HA springs (eqs. 4.7-4.13): keys ``kappa_bar`` [Nm] (or ``kappa`` [N/m],
        converted with ``r_k = r_h / r``), ``r`` [-], ``phi_h0``, ``phi_k0`` [rad], ``r_h``
        [m]; missing keys take :data:`bipedcli.models.biarticular.DEFAULTS`. They become
        ``m.p_default``. ``None``: no springs.
    variable_stiffness : bool
        Add the stiffness inputs ``u_ba_st``, ``u_ba_sw`` [N/m] (eq. 7.6) after the force
        inputs; implies springs (defaults if ``biarticular`` is None).
    wobbling_mass : {None, "locked", "active"}
        ``active``: point mass ``m_wm`` sliding along the torso, coordinate ``x_wm`` [m] from
        the hip, force input ``u_wm`` [N] (eqs. 5.1-5.7); ``locked``: the mass fixed at
        ``x_wm0`` on the torso (eq. 5.15).
    floating_base : bool
        Prepend the stance-foot position ``x_st, y_st`` [m] to q (eq. 6.7).
    **param_overrides : float
        Per-parameter overrides of the preset: ``l1..l5`` [m], ``m1..m5`` [kg], ``I1..I5``
        [kg m^2], ``g`` [m/s^2], ``m_wm`` [kg], ``x_wm0`` [m].

    Returns
    -------
    FiveLinkModel
        Immutable; identical arguments return the same cached object.

    Raises
    ------
    InputError
        Unknown preset, variant or parameter name; negative mass; ``r <= 0``; etc.
    """
    if actuation not in ACTUATIONS:
        raise InputError(f"unknown actuation {actuation!r}; allowed: full, under")
    if isinstance(wobbling_mass, str) and wobbling_mass.lower() in ("none", "no"):
        wobbling_mass = None
    if wobbling_mass not in WOBBLING:
        raise InputError(
            f"unknown wobbling_mass variant {wobbling_mass!r}; allowed: None, locked, active"
        )
    if not isinstance(variable_stiffness, bool):
        raise InputError(f"variable_stiffness={variable_stiffness!r} must be True or False")
    if not isinstance(floating_base, bool):
        raise InputError(f"floating_base={floating_base!r} must be True or False")
    params = resolve_params(preset, param_overrides)
    ba_items = _check_biarticular(biarticular, needed=variable_stiffness)
    key = (
        preset,
        actuation,
        ba_items,
        variable_stiffness,
        wobbling_mass,
        floating_base,
        tuple(sorted(params.items())),
    )
    return _build(key)


@functools.lru_cache(maxsize=64)
def _build(key: tuple) -> FiveLinkModel:
    return FiveLinkModel(*key)


class FiveLinkModel:
    """A built 5-link biped variant: numpy methods over CasADi SX functions.

    Do not instantiate directly; use :func:`five_link`.

    Attributes
    ----------
    n_q, n_u : int
        Number of generalized coordinates and inputs.
    q_names, u_names, p_names : tuple of str
        Coordinate, input and tunable-parameter names (units in the module docstring).
    p_default : numpy.ndarray
        Default tunable parameter vector.
    params : dict
        All physical parameters: rigid-body ones plus the defaults of ``p`` [SI].
    actuation : str
        ``"full"`` or ``"under"``.
    variant : dict
        The construction arguments (preset, actuation, biarticular, variable_stiffness,
        wobbling_mass, floating_base).
    mass : float
        Total mass [kg].
    fn : types.SimpleNamespace
        The ``casadi.Function`` objects (see module docstring).
    point_names : tuple of str
        Column names of ``fn.points``.
    """

    def __init__(
        self,
        preset: str,
        actuation: str,
        ba_items: tuple[tuple[str, float], ...] | None,
        variable_stiffness: bool,
        wobbling_mass: str | None,
        floating_base: bool,
        param_items: tuple[tuple[str, float], ...],
    ) -> None:
        rp = dict(param_items)
        self.actuation = actuation
        self.floating_base = floating_base
        self.wobbling_mass = wobbling_mass
        self.has_springs = ba_items is not None
        self.variable_stiffness = variable_stiffness
        p_def = dict(ba.DEFAULTS)
        if ba_items is not None:
            p_def.update(dict(ba_items))
        self.p_names = ba.P_NAMES
        self.p_default = np.array([p_def[k] for k in self.p_names], dtype=float)
        self.params = {**rp, **p_def}
        self.variant = {
            "preset": preset,
            "actuation": actuation,
            "biarticular": dict(ba_items) if ba_items is not None else None,
            "variable_stiffness": variable_stiffness,
            "wobbling_mass": wobbling_mass,
            "floating_base": floating_base,
        }
        self._build_symbolic(rp)
        self._mapped: dict[tuple[str, int], ca.Function] = {}

    # ------------------------------------------------------------------ construction
    def _build_symbolic(self, rp: dict[str, float]) -> None:
        nb = 2 if self.floating_base else 0
        active = self.wobbling_mass == "active"
        n_q = nb + 5 + (1 if active else 0)
        q_names = (("x_st", "y_st") if nb else ()) + tuple(f"theta{i}" for i in range(1, 6))
        if active:
            q_names += ("x_wm",)
        u_names = [f"u_{j}" for j in JOINT_NAMES]
        if self.actuation == "under":
            u_names = u_names[1:]
        if active:
            u_names.append("u_wm")
        n_force = len(u_names)
        if self.variable_stiffness:
            u_names += ["u_ba_st", "u_ba_sw"]
        self.n_q, self.n_u = n_q, len(u_names)
        self.q_names, self.u_names = q_names, tuple(u_names)

        q = ca.SX.sym("q", n_q)
        qdot = ca.SX.sym("qdot", n_q)
        qddot = ca.SX.sym("qddot", n_q)
        u = ca.SX.sym("u", self.n_u)
        p = ca.SX.sym("p", len(self.p_names))
        pk = {k: p[i] for i, k in enumerate(self.p_names)}
        th = [q[nb + i] for i in range(5)]
        L = [rp[f"l{i}"] for i in range(1, 6)]

        # geometry (figure-in-words in docs/conventions.md)
        foot_st = ca.vertcat(q[0], q[1]) if nb else ca.SX.zeros(2, 1)
        knee_st = foot_st + L[0] * _e(th[0])
        hip = knee_st + L[1] * _e(th[1])
        knee_sw = hip - L[2] * _e(th[2])
        foot_sw = knee_sw - L[3] * _e(th[3])
        top = hip + L[4] * _e(th[4])
        ends = [(foot_st, knee_st), (knee_st, hip), (hip, knee_sw), (knee_sw, foot_sw), (hip, top)]
        bodies = [
            Body(f"link{i + 1}", rp[f"m{i + 1}"], rp[f"I{i + 1}"], 0.5 * (a + b), th[i])
            for i, (a, b) in enumerate(ends)
        ]
        pts = [foot_st, knee_st, hip, knee_sw, foot_sw, top]
        point_names = list(POINT_NAMES)
        if self.wobbling_mass is not None:
            x_wm = q[n_q - 1] if active else rp["x_wm0"]
            p_wm = hip + x_wm * _e(th[4])  # eq. 5.2: slider along the torso from the hip
            bodies.append(Body("wobbling_mass", rp["m_wm"], 0.0, p_wm, None))
            pts.append(p_wm)
            point_names.append("wobbling_mass")
        self.point_names = tuple(point_names)
        lag = build_lagrangian(q, qdot, bodies, rp["g"])
        self.mass = lag.mass
        M, h = lag.M, lag.Cqdot + lag.G

        # joint (actuator) angles, conventions.py
        joints = ca.vertcat(th[0], th[0] - th[1], th[4] - th[2], th[3] - th[2], th[4] - th[1])
        act = [0, 1, 2, 3, 4] if self.actuation == "full" else [1, 2, 3, 4]
        cols = [ca.jacobian(joints[j], q).T for j in act]  # virtual work: S = d(phi)/dq^T
        if active:
            cols.append(ca.SX(ca.DM.eye(n_q)[:, n_q - 1]))  # u_wm acts on x_wm only
        cols += [ca.SX.zeros(n_q, 1)] * (self.n_u - n_force)  # stiffness inputs: via tau
        S = ca.horzcat(*cols)

        # biarticular springs (biarticular.py); stance leg = links 1,2, swing = 4,3
        V_spring = ca.SX(0)
        tau = ca.SX.zeros(n_q, 1)
        if self.has_springs:
            legs = ((joints[4], joints[1]), (joints[2], joints[3]))  # (phi_h, phi_k) st, sw
            r_k = pk["r_h"] / pk["r"]
            V_u = ca.SX(0)
            for n, (phi_h, phi_k) in enumerate(legs):
                dl = ba.deflection_bar(phi_h, phi_k, pk["r"], pk["phi_h0"], pk["phi_k0"])
                V_spring += ba.spring_energy(dl, pk["kappa_bar"])
                k_eff = pk["kappa_bar"]
                if self.variable_stiffness:
                    k_eff = k_eff + u[n_force + n] * r_k**2  # eq. 7.6, (kappa + u) r_k^2
                V_u += ba.spring_energy(dl, k_eff)
            tau = -ca.gradient(V_u, q)  # eq. 4.9: tau = -dU/dq

        Minv_rhs = spd_solve(M, ca.mtimes(S, u) + tau - h)
        J = ca.jacobian(foot_sw, q)
        vel_sw = ca.mtimes(J, qdot)
        Jdq = ca.jtimes(vel_sw, q, qdot)  # Jdot qdot
        Jcom = ca.jacobian(lag.com, q)
        vcom = ca.mtimes(Jcom, qdot)
        acom = ca.mtimes(Jcom, qddot) + ca.jtimes(vcom, q, qdot)

        # impact, eq. 2.11 / 4.5 (extended map for the floating base: stance foot free)
        qd_minus = ca.SX.sym("qdot_minus", n_q)
        MiJt = spd_solve(M, J.T)
        lam_imp = -ca.solve(ca.mtimes(J, MiJt), ca.mtimes(J, qd_minus))  # eq. 2.10
        qd_plus = qd_minus + ca.mtimes(MiJt, lam_imp)

        # relabel, eq. 3.8: swap the legs (a permutation in our convention)
        perm = list(range(n_q))
        perm[nb : nb + 4] = [nb + 3, nb + 2, nb + 1, nb + 0]
        P = ca.DM.zeros(n_q, n_q)
        for i, j in enumerate(perm):
            P[i, j] = 1.0
        q_rl = ca.mtimes(P, q)
        qd_rl = ca.mtimes(P, qdot)
        if nb:  # the old swing foot becomes the stance foot
            q_rl[0:2] = foot_sw
            qd_rl[0:2] = vel_sw
        f_rl = ca.Function("relabel", [q, qdot, p], [q_rl, qd_rl], ["q", "qdot", "p"],
                           ["q_plus", "qdot_plus"])
        q_plus, qd_plus_rl = f_rl(q, qd_plus, p)

        alpha = ca.atan2(hip[0] - foot_st[0], hip[1] - foot_st[1])  # stance foot -> hip line
        point = ca.SX.sym("point", 2)
        H = ca.SX(0)  # angular momentum about `point`, counter-clockwise positive
        for b in bodies:
            v = ca.jtimes(b.com, q, qdot)
            rr = b.com - point
            H += b.mass * (rr[0] * v[1] - rr[1] * v[0])
            if b.angle is not None:
                H -= b.inertia * ca.jtimes(b.angle, q, qdot)  # our angles are clockwise

        Q, QD, QDD, U, Pp = (["q", q], ["qdot", qdot], ["qddot", qddot], ["u", u], ["p", p])

        def F(name: str, ins: list, outs: list) -> ca.Function:
            return ca.Function(name, [i[1] for i in ins], [o[1] for o in outs],
                               [i[0] for i in ins], [o[0] for o in outs])

        fn = SimpleNamespace()
        fn.mass_matrix = F("mass_matrix", [Q, Pp], [["M", M]])
        fn.bias = F("bias", [Q, QD, Pp], [["h", h]])
        fn.gravity = F("gravity", [Q, Pp], [["G", lag.G]])
        fn.spring_torque = F("spring_torque", [Q, U, Pp], [["tau", tau]])
        fn.input_matrix = F("input_matrix", [Q, Pp], [["S", S]])
        fn.forward_dynamics = F("forward_dynamics", [Q, QD, U, Pp], [["qddot", Minv_rhs]])
        x = ca.SX.sym("x", 2 * n_q)  # state x = [q; qdot] (eq. 4.2) for ODE solvers
        fn.ode = F("ode", [["x", x], U, Pp],
                   [["xdot", ca.vertcat(x[n_q:], fn.forward_dynamics(x[:n_q], x[n_q:], u, p))]])
        fn.points = F("points", [Q, Pp], [["points", ca.horzcat(*pts)]])
        fn.com = F("com", [Q, Pp], [["com", lag.com]])
        fn.com_velocity = F("com_velocity", [Q, QD, Pp], [["vcom", vcom]])
        fn.com_acceleration = F("com_acceleration", [Q, QD, QDD, Pp], [["acom", acom]])
        fn.kinetic_energy = F("kinetic_energy", [Q, QD, Pp], [["T", lag.T]])
        fn.potential_energy = F("potential_energy", [Q, Pp], [["V", lag.V + V_spring]])
        fn.spring_energy = F("spring_energy", [Q, Pp], [["V_spring", V_spring]])
        fn.total_energy = F("total_energy", [Q, QD, Pp], [["E", lag.T + lag.V + V_spring]])
        fn.joint_angles = F("joint_angles", [Q, Pp], [["phi", joints]])
        fn.swing_foot = F("swing_foot", [Q, Pp], [["p_sw", foot_sw]])
        fn.swing_foot_velocity = F("swing_foot_velocity", [Q, QD, Pp], [["v_sw", vel_sw]])
        fn.swing_foot_jacobian = F("swing_foot_jacobian", [Q, Pp], [["J_c", J]])
        fn.swing_foot_jdotqdot = F("swing_foot_jdotqdot", [Q, QD, Pp], [["Jdot_qdot", Jdq]])
        fn.alpha = F("alpha", [Q, Pp], [["alpha", alpha]])
        fn.impact = F("impact", [Q, ["qdot_minus", qd_minus], Pp], [["qdot_plus", qd_plus]])
        fn.relabel = f_rl
        fn.reset = F("reset", [Q, ["qdot_minus", qd_minus], Pp],
                     [["q_plus", q_plus], ["qdot_plus", qd_plus_rl]])
        fn.angular_momentum = F("angular_momentum", [Q, QD, ["point", point], Pp], [["H", H]])

        if not nb:
            # double stance, eqs. 2.13-2.15 / 7.15-7.17
            A = ca.mtimes(J, MiJt)
            lam = -ca.solve(A, ca.mtimes(J, Minv_rhs) + Jdq)
            qdd_ds = Minv_rhs + ca.mtimes(MiJt, lam)
            fn.double_stance = F("double_stance", [Q, QD, U, Pp], [["qddot", qdd_ds],
                                                                   ["lam", lam]])
            if self.actuation == "full":
                # CoP of the flat foot: the foot's moment balance about the ankle gives
                # x_zmp R_y = torque of the foot on the shank (counter-clockwise) = -u_ankle.
                R_y = lag.mass * (ca.mtimes(Jcom[1, :], Minv_rhs) + ca.jtimes(vcom[1], q, qdot)
                                  + rp["g"])
                fn.zmp = F("zmp", [Q, QD, U, Pp], [["x_zmp", foot_st[0] - u[0] / R_y]])
        else:
            k_g, d_g, y_g = ca.SX.sym("k"), ca.SX.sym("d"), ca.SX.sym("y_ground")
            lam_y = fb.ground_force_y(q[1], qdot[1], k_g, d_g, y_g)
            G_ins = [Q, QD, ["k", k_g], ["d", d_g], ["y_ground", y_g], Pp]
            fn.ground_force = F("ground_force", G_ins, [["lambda_y", lam_y]])
            # eq. 6.8 with J = [I_2, 0]: lambda_y from eq. 6.10, lambda_x keeps xddot_st = 0
            f0 = ca.mtimes(S, u) + tau - h
            f0[1] += lam_y
            a0 = spd_solve(M, f0)
            ex = spd_solve(M, ca.SX(ca.DM.eye(n_q)[:, 0]))
            lam_x = -a0[0] / ex[0]
            fn.soft_ground_dynamics = F(
                "soft_ground_dynamics", [Q, QD, U, *G_ins[2:5], Pp],
                [["qddot", a0 + lam_x * ex], ["lam", ca.vertcat(lam_x, lam_y)]],
            )
        self.fn = fn

    # ------------------------------------------------------------------ numeric helpers
    def _p(self, p: Any) -> np.ndarray:
        if p is None:
            return self.p_default
        pv = np.asarray(p, dtype=float).reshape(-1)
        if pv.shape != self.p_default.shape:
            raise InputError(f"p has {pv.size} entries; expected {len(self.p_names)}: "
                             f"{', '.join(self.p_names)}")
        return pv

    def _map(self, name: str, n: int) -> ca.Function:
        key = (name, n)
        if key not in self._mapped:
            self._mapped[key] = getattr(self.fn, name).map(n)
        return self._mapped[key]

    def _eval(self, name: str, *args: Any, p: Any = None) -> Any:
        """Evaluate ``fn.<name>`` on numpy input; a 2-D first argument is a batch (N, n)."""
        pv = self._p(p)
        arrs = [np.asarray(a, dtype=float) for a in args]
        if arrs and arrs[0].ndim == 2:
            n = arrs[0].shape[0]
            ins = [a.T if a.ndim == 2 else a.reshape(-1, 1) for a in arrs]
            outs = self._map(name, n)(*ins, pv)
            outs = outs if isinstance(outs, tuple) else (outs,)
            res = []
            for o in outs:
                a = np.asarray(o)
                r, c = a.shape[0], a.shape[1] // n
                a = a.reshape(r, n, c).transpose(1, 0, 2)
                res.append(a[:, 0, 0] if r == c == 1 else (a[:, :, 0] if c == 1 else a))
            return res[0] if len(res) == 1 else tuple(res)
        outs = getattr(self.fn, name)(*arrs, pv)
        outs = outs if isinstance(outs, tuple) else (outs,)
        res = []
        for o in outs:
            a = np.asarray(o)
            res.append(float(a[0, 0]) if a.size == 1 and a.shape == (1, 1)
                       else (a[:, 0] if a.shape[1] == 1 else a))
        return res[0] if len(res) == 1 else tuple(res)

    def _u(self, u: Any, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if u is None:
            return np.zeros(self.n_u) if q.ndim == 1 else np.zeros((q.shape[0], self.n_u))
        return np.asarray(u, dtype=float)

    def _require(self, name: str, what: str) -> None:
        if not hasattr(self.fn, name):
            raise InputError(f"{name} is not defined for this variant ({what})")

    # ------------------------------------------------------------------ public numeric API
    def mass_matrix(self, q: Any, p: Any = None) -> np.ndarray:
        """Mass matrix M(q), shape (n_q, n_q) (or (N, n_q, n_q)) [kg m^2 / kg]."""
        return self._eval("mass_matrix", q, p=p)

    def bias(self, q: Any, qdot: Any, p: Any = None) -> np.ndarray:
        """``C(q, qdot) qdot + G(q)`` [Nm / N]; springs and inputs excluded."""
        return self._eval("bias", q, qdot, p=p)

    def gravity(self, q: Any, p: Any = None) -> np.ndarray:
        """Gravity term G(q) = dV_gravity/dq [Nm / N]."""
        return self._eval("gravity", q, p=p)

    def spring_torque(self, q: Any, u: Any = None, p: Any = None) -> np.ndarray:
        """Biarticular spring generalized forces tau(q) [Nm] (zeros without springs).

        ``u`` matters only with variable stiffness (its ``u_ba_*`` entries, N/m); default 0.
        """
        return self._eval("spring_torque", q, self._u(u, q), p=p)

    def input_matrix(self, q: Any, p: Any = None) -> np.ndarray:
        """Input distribution matrix S (n_q, n_u); stiffness inputs have zero columns."""
        return self._eval("input_matrix", q, p=p)

    def forward_dynamics(self, q: Any, qdot: Any, u: Any = None, p: Any = None) -> np.ndarray:
        """Single-stance (or free floating-base) accelerations qddot [rad/s^2, m/s^2].

        ``M qddot + C qdot + G = S u + tau(q, u)`` (eqs. 2.7, 4.12, 5.1, 6.1, 7.1).
        """
        return self._eval("forward_dynamics", q, qdot, self._u(u, q), p=p)

    def ode(self, x: Any, u: Any = None, p: Any = None) -> np.ndarray:
        """Single-stance state derivative ``[qdot; qddot]`` of ``x = [q; qdot]``."""
        return self._eval("ode", x, self._u(u, np.asarray(x)[..., : self.n_q]), p=p)

    def points(self, q: Any, p: Any = None) -> dict[str, np.ndarray]:
        """Named 2-D points [m]: ``point_names`` -> (2,) (or (N, 2) for a batch)."""
        pts = self._eval("points", q, p=p)
        if pts.ndim == 3:
            return {k: pts[:, :, i] for i, k in enumerate(self.point_names)}
        return {k: pts[:, i] for i, k in enumerate(self.point_names)}

    def com(self, q: Any, p: Any = None) -> np.ndarray:
        """Whole-body centre of mass position [m]."""
        return self._eval("com", q, p=p)

    def com_velocity(self, q: Any, qdot: Any, p: Any = None) -> np.ndarray:
        """Centre of mass velocity [m/s]."""
        return self._eval("com_velocity", q, qdot, p=p)

    def kinetic_energy(self, q: Any, qdot: Any, p: Any = None) -> float:
        """Kinetic energy 1/2 qdot^T M qdot [J]."""
        return self._eval("kinetic_energy", q, qdot, p=p)

    def potential_energy(self, q: Any, p: Any = None) -> float:
        """Gravitational (zero at y = 0) plus biarticular spring potential energy [J]."""
        return self._eval("potential_energy", q, p=p)

    def total_energy(self, q: Any, qdot: Any, p: Any = None) -> float:
        """Kinetic plus potential energy [J]."""
        return self._eval("total_energy", q, qdot, p=p)

    def joint_angles(self, q: Any, p: Any = None) -> np.ndarray:
        """Ankle angle and knee/hip flexions ``(ankle, knee_st, hip_sw, knee_sw, hip_st)``."""
        return self._eval("joint_angles", q, p=p)

    def swing_foot(self, q: Any, p: Any = None) -> np.ndarray:
        """Swing-foot position [m]."""
        return self._eval("swing_foot", q, p=p)

    def swing_foot_velocity(self, q: Any, qdot: Any, p: Any = None) -> np.ndarray:
        """Swing-foot velocity [m/s]."""
        return self._eval("swing_foot_velocity", q, qdot, p=p)

    def swing_foot_jacobian(self, q: Any, p: Any = None) -> np.ndarray:
        """Swing-foot Jacobian J_c (2, n_q)."""
        return self._eval("swing_foot_jacobian", q, p=p)

    def swing_foot_jdotqdot(self, q: Any, qdot: Any, p: Any = None) -> np.ndarray:
        """``Jdot_c qdot`` [m/s^2] (swing-foot acceleration = J_c qddot + this)."""
        return self._eval("swing_foot_jdotqdot", q, qdot, p=p)

    def alpha(self, q: Any, p: Any = None) -> float:
        """Virtual stance-leg angle [rad]: line stance foot -> hip, from vertical, + forward."""
        return self._eval("alpha", q, p=p)

    def impact(self, q: Any, qdot_minus: Any, p: Any = None) -> np.ndarray:
        """Inelastic swing-foot impact (eq. 2.11), no relabelling: qdot_plus."""
        return self._eval("impact", q, qdot_minus, p=p)

    def relabel(self, q: Any, qdot: Any, p: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Swap stance and swing legs (eq. 3.8): (q, qdot) in the new labelling."""
        return self._eval("relabel", q, qdot, p=p)

    def reset(self, q: Any, qdot_minus: Any, p: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Impact then relabel: ``(q_plus, qdot_plus)`` (eqs. 2.11, 3.8; f_H of eq. 4.6)."""
        return self._eval("reset", q, qdot_minus, p=p)

    def angular_momentum(self, q: Any, qdot: Any, point: Any = (0.0, 0.0),
                         p: Any = None) -> float:
        """Angular momentum about ``point`` [kg m^2/s], counter-clockwise positive."""
        return self._eval("angular_momentum", q, qdot, np.asarray(point, float), p=p)

    def double_stance(self, q: Any, qdot: Any, u: Any = None,
                      p: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Double-stance ``(qddot, lam)``; lam [N] = ground force on the swing foot (2.15)."""
        self._require("double_stance", "pinned model only")
        return self._eval("double_stance", q, qdot, self._u(u, q), p=p)

    def lift_off_force(self, q: Any, qdot: Any, u: Any = None, p: Any = None) -> float:
        """Vertical double-stance force on the swing foot [N]; lift-off when it reaches 0."""
        lam = self.double_stance(q, qdot, u, p=p)[1]
        return lam[..., 1] if np.ndim(lam) == 2 else float(lam[1])

    def zmp(self, q: Any, qdot: Any, u: Any, p: Any = None) -> float:
        """Centre of pressure x [m] of the fully actuated, pinned model (from u_ankle, R_y)."""
        self._require("zmp", "needs actuation='full' and the pinned model")
        return self._eval("zmp", q, qdot, self._u(u, q), p=p)

    def ground_force(self, q: Any, qdot: Any, k: float, d: float, y_ground: float = 0.0,
                     p: Any = None) -> float:
        """Soft-ground vertical force on the stance foot [N] (eq. 6.10; floating base)."""
        self._require("ground_force", "needs floating_base=True")
        return self._eval("ground_force", q, qdot, k, d, y_ground, p=p)

    def soft_ground_dynamics(self, q: Any, qdot: Any, u: Any, k: float, d: float,
                             y_ground: float = 0.0,
                             p: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Floating-base ``(qddot, lam)`` on soft ground (eqs. 6.8-6.10), no foot slip."""
        self._require("soft_ground_dynamics", "needs floating_base=True")
        return self._eval("soft_ground_dynamics", q, qdot, self._u(u, q), k, d, y_ground, p=p)

    def describe(self, p: Any = None) -> str:
        """The construction arguments as text; with ``p``, the springs of that parameter
        vector (e.g. a gait's optimized ``p_model``) instead of :attr:`p_default`."""
        v = dict(self.variant)
        if p is not None and self.has_springs:
            v["biarticular"] = {k: float(x) for k, x in zip(self.p_names, self._p(p),
                                                             strict=True)}
        v = {k: val for k, val in v.items() if val not in (None, False)}
        return f"FiveLinkModel({', '.join(f'{k}={val!r}' for k, val in v.items())})"

    def __repr__(self) -> str:
        return self.describe()
