"""Real (small) solves of the 5-link gait problems, checked independently of the optimizer.

Each gait is solved once per module through the real CLI into a real HDF5 library and then
checked from the stored entry and the model alone: the collocation polynomials are rebuilt
from the stored node values (numpy, not the engine's matrices) and compared with the model's
explicit ODE, the reset map is applied to the stored final state, every constraint of the
thesis is re-evaluated with model functions (geometry from ``points``, GRF and ZMP from the
forward dynamics), the stored metrics are recomputed, and the stored inputs are re-integrated.

Grids: chapter 6 at its thesis grid N = 24, because ``verify --physics`` checks the
element-wise re-integration error against ``reintegrate.TOLERANCE`` and that error is the
collocation's discretisation error (measured on the chapter 6 BA gait: about 5e-2 / 5e-4 /
6e-6 for N = 6 / 12 / 24); chapters 4 and 5 coarse (N = 6) with d = 4, which keeps their
re-integration error below the tolerance (at d = 3 it is 1.05e-3 and 1.65e-3: solves are
re-integrated before they are stored, and would be stored ``inaccurate``).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from bipedcli.models import five_link
from bipedcli.models.conventions import chapter_bounds
from bipedcli.optimize.gaits.reintegrate import TOLERANCE, reintegration_errors
from bipedcli.optimize.gaits.settings import (
    CH4_KNEE_ST_READING,
    CH4_KNEE_ST_READINGS,
    CH4_RATE_BOUND,
    LEGACY_DEFAULTS,
)
from bipedcli.store import open_library

DEG = math.pi / 180.0
#: Joint angle of each actuator, as rows over (theta1..theta5) (docs/conventions.md):
#: ankle theta1, knee_st theta1-theta2, hip_sw theta5-theta3, knee_sw theta4-theta3,
#: hip_st theta5-theta2.
JOINT_ROWS = {
    "u_ankle": [1, 0, 0, 0, 0],
    "u_knee_st": [1, -1, 0, 0, 0],
    "u_hip_sw": [0, 0, -1, 0, 1],
    "u_knee_sw": [0, 0, -1, 1, 0],
    "u_hip_st": [0, -1, 0, 0, 1],
}
A_JOINTS = np.array([JOINT_ROWS[n] for n in
                     ("u_ankle", "u_knee_st", "u_hip_sw", "u_knee_sw", "u_hip_st")], float)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """Module-wide isolation (the autouse HOME fixture is per test)."""
    home = tmp_path_factory.mktemp("gaits_home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(home))
        mp.setenv("XDG_DATA_HOME", str(home / ".local" / "share"))
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(home / "cache")))
        yield home


@pytest.fixture(scope="module")
def cli(env):
    from bipedcli.cli.app import app

    runner = CliRunner()

    def _run(*args: str):
        return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)

    return _run


def _solve(cli, root: Path, *args: str, inaccurate_ok: bool = False) -> SimpleNamespace:
    res = cli("--library", root, "--json", "optimize", *args)
    out = json.loads(res.stdout[: res.stdout.rindex("}") + 1])
    if not (inaccurate_ok and out["status"] == "inaccurate" and res.exit_code == 1):
        assert res.exit_code == 0, (res.stdout, res.stderr)
    entry = open_library(root).get(out["id"])
    return SimpleNamespace(root=root, out=out, entry=entry)


@pytest.fixture(scope="module")
def walk6(cli, tmp_path_factory):
    """Chapter 6 BA walking gait on the thesis grid (N = 24, d = 3), one start."""
    return _solve(cli, tmp_path_factory.mktemp("ch6") / "lib", "walk", "--chapter", "6",
                  "--biarticular", "--starts", "default")


@pytest.fixture(scope="module")
def stepdown6(cli, walk6):
    return _solve(cli, walk6.root, "stepdown", "--from", walk6.out["id"][:10])


@pytest.fixture(scope="module")
def walk4(cli, tmp_path_factory):
    """Chapter 4 BA min-sr gait, coarse grid (N = 6, d = 4: at d = 3 its re-integration
    error is 1.05e-3, just above the tolerance), solved from the three starts of its family
    under the default (thesis's) readings: default, contained, continuation (about 25 s)."""
    return _solve(cli, tmp_path_factory.mktemp("ch4") / "lib", "walk", "--chapter", "4",
                  "--biarticular", "--criterion", "min-sr", "--nodes", "6", "--degree", "4")


@pytest.fixture(scope="module")
def walk5(cli, tmp_path_factory):
    """Chapter 5 model 6 (active wobbling mass, BA springs), max speed, coarse (N = 6, d = 4)."""
    return _solve(cli, tmp_path_factory.mktemp("ch5") / "lib", "walk", "--chapter", "5",
                  "--wobbling-mass", "active", "--biarticular", "--nodes", "6",
                  "--degree", "4", "--starts", "default")


@pytest.fixture(scope="module")
def torque4(cli, tmp_path_factory):
    """Chapter 4 BA min-torque (bisection of the torque bound), coarse (N = 6, d = 4).

    The gait at the smallest feasible bound re-integrates worst of all (1.2e-2 here, 1.9e-3
    on the thesis grid N = 12, d = 3): it may be stored ``inaccurate``; the bisection is what
    is tested here."""
    return _solve(cli, tmp_path_factory.mktemp("ch4t") / "lib", "walk", "--chapter", "4",
                  "--biarticular", "--criterion", "min-torque", "--nodes", "6",
                  "--degree", "4", "--starts", "default", inaccurate_ok=True)


# --------------------------------------------------------------------------- helpers


class Gait:
    """A stored gait rebuilt from its arrays and a freshly built model."""

    def __init__(self, entry):
        self.entry = entry
        ms = entry.spec["model"]
        self.p = np.asarray(entry.array("p_model"), float)
        ba = {"kappa_bar": float(self.p[0]), "r": float(self.p[1])} if ms["biarticular"] else None
        self.model = five_link(preset=ms["preset"], actuation=ms["actuation"], biarticular=ba,
                               wobbling_mass=ms["wobbling_mass"])
        self.st = entry.spec["settings"]
        self.tau = np.asarray(entry.array("tau"), float)
        self.xc = np.asarray(entry.array("phases/0/x_coeff"), float)
        self.u = np.asarray(entry.array("phases/0/u"), float)
        self.x = np.asarray(entry.array("phases/0/x"), float)
        self.T = float(entry.array("phases/0/T"))
        self.N, d1, self.nx = self.xc.shape
        self.d = d1 - 1
        self.h = self.T / self.N
        self.nq = self.model.n_q
        self.joint = [i for i, n in enumerate(self.model.u_names) if n in JOINT_ROWS]
        # monomial coefficients of each element's interpolant (independent of the engine)
        V = np.vander(self.tau, self.d + 1)
        self.coef = np.stack([np.linalg.solve(V, self.xc[k]) for k in range(self.N)])

    def poly(self, k: int, s: np.ndarray, deriv: int = 0) -> np.ndarray:
        """State (or its time derivative) on element k at normalised times s."""
        out = np.empty((np.size(s), self.nx))
        for i in range(self.nx):
            c = np.polyder(self.coef[k][:, i], deriv) if deriv else self.coef[k][:, i]
            out[:, i] = np.polyval(c, np.atleast_1d(s)) / self.h ** deriv
        return out

    def colloc(self):
        """(x, u) at every collocation point."""
        for k in range(self.N):
            for r in range(1, self.d + 1):
                yield self.xc[k, r], self.u[k]

    def dense(self, per_element: int = 40):
        """Gauss-Legendre samples (t, x, u, weight) of the whole phase."""
        s, w = np.polynomial.legendre.leggauss(per_element)
        s, w = (s + 1) / 2, w / 2 * self.h
        for k in range(self.N):
            for sk, wk, xk in zip(s, w, self.poly(k, s), strict=True):
                yield (k + sk) * self.h, xk, self.u[k], wk

    def angles(self, q):
        """Knee flexions and torso angle from the link geometry (``points``)."""
        pts = self.model.points(q[: 5] if self.nq == 5 else q, p=self.p)

        def ang(a, b):
            v = pts[b] - pts[a]
            return math.atan2(v[0], v[1])

        shank_st, thigh_st = ang("stance_foot", "stance_knee"), ang("stance_knee", "hip")
        thigh_sw, shank_sw = ang("swing_knee", "hip"), ang("swing_foot", "swing_knee")
        return shank_st - thigh_st, shank_sw - thigh_sw, ang("hip", "torso_top")

    def qddot(self, x, u):
        return np.asarray(self.model.forward_dynamics(x[: self.nq], x[self.nq:], u, p=self.p))

    def grf_y(self, x, u, eps=1e-6):
        """Vertical stance-foot force m (g + a_com,y), a_com by central differences."""
        q, qd = x[: self.nq], x[self.nq:]
        qdd = self.qddot(x, u)
        vp = self.model.com_velocity(q + eps * qd, qd + eps * qdd, p=self.p)
        vm = self.model.com_velocity(q - eps * qd, qd - eps * qdd, p=self.p)
        a = (np.asarray(vp) - np.asarray(vm)) / (2 * eps)
        return self.model.mass * (self.model.params["g"] + a[1])

    def joint_rates(self, x):
        return A_JOINTS @ x[self.nq: self.nq + 5]


def _defects(g: Gait) -> tuple[float, float]:
    """Largest relative ODE defect at the collocation points and continuity gap."""
    worst = 0.0
    gap = 0.0
    for k in range(g.N):
        xd = g.poly(k, g.tau[1:], deriv=1)
        for r in range(g.d):
            f = np.asarray(g.model.ode(g.xc[k, r + 1], g.u[k], p=g.p))
            worst = max(worst, float(np.max(np.abs(xd[r] - f) / (1.0 + np.abs(f)))))
        end = g.poly(k, np.array([1.0]))[0]
        nxt = g.xc[k + 1, 0] if k + 1 < g.N else g.x[-1]
        gap = max(gap, float(np.max(np.abs(end - nxt))))
    return worst, gap


def _check_common(g: Gait, knee_st, knee_sw, tol=1e-6) -> None:
    """Constraints shared by walking and stepping-down, at every collocation point."""
    st = g.st
    bounds = chapter_bounds(st["chapter"])
    assert st["torso"] == pytest.approx(list(bounds["torso"]))
    assert st["joint_speed"] == bounds["joint_speed"]
    d_ob, w_ob, h_ob = st["obstacle"]
    assert (d_ob, w_ob, h_ob) == pytest.approx(tuple(bounds["obstacle"].values())[:3])
    ulim = g.entry.meta["constants"]["torque_limit"]
    if st["criterion"] == "min-torque":  # the bisected bound, below the starting one
        assert ulim == g.entry.metrics["torque_limit"] and ulim < st["torque_limit"]
    else:
        assert ulim == st["torque_limit"]
    worst = {}

    def note(name, v):
        worst[name] = max(worst.get(name, -np.inf), float(v))

    for x, u in g.colloc():
        q = x[: g.nq]
        k_st, k_sw, torso = g.angles(q)
        note("knee_st", max(knee_st[0] - k_st, k_st - knee_st[1]))
        note("knee_sw", max(knee_sw[0] - k_sw, k_sw - knee_sw[1]))
        note("torso", max(st["torso"][0] - torso, torso - st["torso"][1]))
        rates = (x[g.nq:g.nq + 5] if st.get("rate_bound") == "absolute"  # eq. 4.17 readings
                 else g.joint_rates(x))
        note("joint speed", np.max(np.abs(rates)) - st["joint_speed"])
        note("torque", np.max(np.abs(u[g.joint])) - ulim)
        sw = g.model.swing_foot(q, p=g.p)
        note("obstacle", 1.0 - (((sw[0] - d_ob) / w_ob) ** 2 + (sw[1] / h_ob) ** 2))
        note("grf_y", -g.grf_y(x, u) / (g.model.mass * 9.81))
        if st["com_xdot_min"] is not None:
            note("com forward", st["com_xdot_min"]
                 - g.model.com_velocity(q, x[g.nq:], p=g.p)[0])
        if st["alpha_dot_min"] is not None:
            eps = 1e-6
            ad = (g.model.alpha(q + eps * x[g.nq:], p=g.p)
                  - g.model.alpha(q - eps * x[g.nq:], p=g.p)) / (2 * eps)
            note("alpha rate", st["alpha_dot_min"] - ad)
        if "x_wm" in g.model.q_names:
            i = g.model.q_names.index("x_wm")
            note("wobbling mass", max(-q[i], q[i] - g.model.params["l5"]))
    bad = {k: v for k, v in worst.items() if v > tol}
    assert not bad, f"constraint violations at collocation points: {bad}"


# --------------------------------------------------------------------------- walking ch6


def test_ch6_walk_solved_on_thesis_settings(walk6):
    e = walk6.entry
    assert walk6.out["cached"] is False and walk6.out["status"] == "ok"
    assert e.status == "ok" and e.solver["success"] and e.solver["iterations"] > 0
    st = e.spec["settings"]
    b = chapter_bounds(6)
    assert (st["nodes"], st["degree"], st["scheme"]) == (24, 3, "legendre")
    assert st["torque_bounds"] == "variable"  # the torque limit as input bounds (no rows)
    assert re.fullmatch(r"3\.\d+\.\d+", e.versions["ipopt"])  # asked from libipopt itself
    assert st["knee_st"] == pytest.approx(list(b["knee_flexion_st"]))
    assert st["knee_sw"] == pytest.approx(list(b["knee_flexion_sw"]))
    g = Gait(e)
    # the stored nodes are the shifted Gauss-Legendre points, uniform elements
    gl = (np.polynomial.legendre.leggauss(3)[0] + 1) / 2
    assert g.tau == pytest.approx(np.r_[0.0, np.sort(gl)], abs=1e-12)
    assert e.array("phases/0/t_grid") == pytest.approx(np.linspace(0, g.T, g.N + 1), abs=1e-12)
    # BA parameters optimized inside their bounds (eq. 4.22) and used by the stored model
    kb, r = e.metrics["kappa_bar"], e.metrics["r"]
    assert 0.0 <= kb <= 2000.0 and 0.01 <= r <= 5.0
    assert g.p[:2] == pytest.approx([kb, r], rel=1e-12)
    assert np.asarray(e.array("p")) == pytest.approx([kb, r], rel=1e-12)
    assert g.model.p_default == pytest.approx(g.p)
    # the stored model description names the springs the gait uses, not the initial guess
    assert f"'kappa_bar': {kb!r}, 'r': {r!r}" in e.meta["model"]


def test_ch6_walk_dynamics_defects_at_collocation_points(walk6):
    worst, gap = _defects(Gait(walk6.entry))
    assert worst < 1e-6, worst
    assert gap < 1e-7, gap


def test_ch6_walk_periodic_through_reset_map(walk6):
    g = Gait(walk6.entry)
    qp, qdp = g.model.reset(g.x[-1][: g.nq], g.x[-1][g.nq:], p=g.p)
    assert np.max(np.abs(np.r_[qp, qdp] - g.x[0])) < 1e-7
    # and it is a real step: the legs swap, the state is not a fixed point of the flow
    assert np.max(np.abs(g.x[-1] - g.x[0])) > 1e-2


def test_ch6_walk_satisfies_all_constraints(walk6):
    g = Gait(walk6.entry)
    st = g.st
    _check_common(g, st["knee_st"], st["knee_sw"])
    # knee bounds at both ends as well (boundary constraints)
    for x in (g.x[0], g.x[-1]):
        k_st, k_sw, _ = g.angles(x[: g.nq])
        assert st["knee_st"][0] - 1e-7 <= k_st <= st["knee_st"][1] + 1e-7
        assert st["knee_sw"][0] - 1e-7 <= k_sw <= st["knee_sw"][1] + 1e-7
    # swing foot above ground and moving forward at the collocation points
    for x, _ in g.colloc():
        assert g.model.swing_foot(x[: g.nq], p=g.p)[1] > -1e-8
        assert g.model.swing_foot_velocity(x[: g.nq], x[g.nq:], p=g.p)[0] > -1e-6
    # touch-down: on the ground at the step length, moving down and back (section 6.2.1)
    qT, qdT = g.x[-1][: g.nq], g.x[-1][g.nq:]
    assert g.model.swing_foot(qT, p=g.p) == pytest.approx([0.25, 0.0], abs=1e-8)
    v = g.model.swing_foot_velocity(qT, qdT, p=g.p)
    assert v[1] <= st["end_ydot_max"] + 1e-7 and v[0] <= st["end_xdot_max"] + 1e-7
    assert st["t_bounds"][0] <= g.T <= st["t_bounds"][1]


def test_ch6_walk_metrics_match_the_stored_trajectory(walk6):
    g = Gait(walk6.entry)
    m = walk6.entry.metrics
    L = float(g.model.swing_foot(g.x[-1][: g.nq], p=g.p)[0])
    assert m["step_time"] == pytest.approx(g.T, rel=1e-12)
    assert m["step_length"] == pytest.approx(L, abs=1e-9)
    assert m["avg_speed"] == pytest.approx(L / g.T, rel=1e-9)
    uj = g.u[:, g.joint]
    effort = float(np.sum(g.h * np.sum(uj ** 2, axis=1)))  # exact for element-constant u
    assert walk6.entry.solver["objective"] == pytest.approx(effort, rel=1e-8)
    assert m["effort"] == pytest.approx(effort, rel=5e-3)
    assert m["max_abs_u"] == pytest.approx(float(np.max(np.abs(uj))), rel=1e-12)
    abs_w = pos_w = 0.0
    names = [g.model.u_names[i] for i in g.joint]
    rows = np.array([JOINT_ROWS[n] for n in names], float)
    for _, x, u, w in g.dense():
        power = u[g.joint] * (rows @ x[g.nq: g.nq + 5])
        abs_w += w * np.abs(power).sum()
        pos_w += w * np.clip(power, 0, None).sum()
    weight = g.model.mass * g.model.params["g"]
    assert m["sr"] == pytest.approx(abs_w / (weight * L), rel=1e-2)
    assert m["cot"] == pytest.approx(pos_w / (weight * L), rel=1e-2)
    # --json output reports the stored metrics
    assert walk6.out["metrics"]["avg_speed"] == pytest.approx(m["avg_speed"])


def test_ch6_walk_reintegration_agrees(walk6):
    err = reintegration_errors(walk6.entry)
    assert err["element_error"] < TOLERANCE, err


def test_ch6_warm_start_from_stored_gait(cli, walk6):
    """--warm-start: a new entry (the source is part of the spec), converging quickly."""
    warm = _solve(cli, walk6.root, "walk", "--chapter", "6", "--biarticular",
                  "--warm-start", walk6.out["id"][:8])
    assert warm.out["id"] != walk6.out["id"] and warm.out["cached"] is False
    assert warm.entry.spec["warm_start"] == walk6.out["id"]
    assert warm.entry.status == "ok"
    assert warm.entry.solver["iterations"] < walk6.entry.solver["iterations"]
    assert warm.entry.solver["objective"] == pytest.approx(walk6.entry.solver["objective"],
                                                           rel=1e-6)
    with pytest.raises(AssertionError):  # sanity: the helper really detects a bad trajectory
        bad = Gait(warm.entry)
        bad.xc = bad.xc.copy()
        bad.xc[3, 2, 7] += 0.1
        bad.coef = np.stack([np.linalg.solve(np.vander(bad.tau, bad.d + 1), bad.xc[k])
                             for k in range(bad.N)])
        worst, _ = _defects(bad)
        assert worst < 1e-6


# --------------------------------------------------------------------------- stepdown ch6


def test_stepdown_lands_between_minus_11_and_minus_10_cm(walk6, stepdown6):
    s, w = Gait(stepdown6.entry), Gait(walk6.entry)
    assert stepdown6.entry.status == "ok" and stepdown6.entry.subkind == "stepdown"
    assert stepdown6.entry.spec["from"] == walk6.out["id"]
    qT = s.x[-1][: s.nq]
    sw = s.model.swing_foot(qT, p=s.p)
    assert -0.11 - 1e-8 <= sw[1] <= -0.10 + 1e-8, sw
    if "landing_height" in stepdown6.entry.metrics:
        assert stepdown6.entry.metrics["landing_height"] == pytest.approx(sw[1], abs=1e-9)
    assert sw[0] == pytest.approx(0.25, abs=1e-8)  # keeps the step length
    # starts where the walking gait ends (pre-impact), with the walking gait's springs
    assert s.x[0] == pytest.approx(w.x[-1], abs=1e-10)
    assert s.p == pytest.approx(w.p, rel=1e-12)
    v = s.model.swing_foot_velocity(qT, s.x[-1][s.nq:], p=s.p)
    assert v[1] <= -0.2 + 1e-7 and v[0] <= 1e-7
    # the swing foot never goes below the landing band
    for x, _ in s.colloc():
        assert s.model.swing_foot(x[: s.nq], p=s.p)[1] >= -0.11 - 1e-8


def test_stepdown_dynamics_constraints_and_reintegration(stepdown6):
    s = Gait(stepdown6.entry)
    worst, gap = _defects(s)
    assert worst < 1e-6 and gap < 1e-7, (worst, gap)
    st = s.st
    # documented relaxations (runner.STEPDOWN_KNEE_*): stance knee <= 60 deg, swing >= 5 deg
    assert st["knee_st"][1] == pytest.approx(60 * DEG)
    assert st["knee_sw"][0] == pytest.approx(5 * DEG)
    _check_common(s, st["knee_st"], st["knee_sw"])
    assert reintegration_errors(stepdown6.entry)["element_error"] < TOLERANCE


# --------------------------------------------------------------------------- chapter 4


def test_ch4_min_sr_defects_periodicity_zmp_and_constraints(walk4):
    g = Gait(walk4.entry)
    assert walk4.entry.status == "ok" and g.N == 6
    assert g.model.actuation == "full"
    worst, gap = _defects(g)
    assert worst < 1e-6 and gap < 1e-7, (worst, gap)
    qp, qdp = g.model.reset(g.x[-1][: g.nq], g.x[-1][g.nq:], p=g.p)
    assert np.max(np.abs(np.r_[qp, qdp] - g.x[0])) < 1e-7
    b = chapter_bounds(4)
    st = g.st
    assert st["zmp"] == pytest.approx(list(b["zmp"]))
    # chapter 4's default readings (settings.CH4_KNEE_ST_READING, CH4_RATE_BOUND); a legacy
    # value is left out of the spec, so old ids stay
    lo, hi = CH4_KNEE_ST_READINGS[CH4_KNEE_ST_READING]
    assert st["knee_st"] == pytest.approx([lo * DEG, hi * DEG])
    assert st.get("rate_bound", LEGACY_DEFAULTS["rate_bound"]) == CH4_RATE_BOUND
    _check_common(g, st["knee_st"], b["knee_flexion_sw"])
    zmps = [float(g.model.zmp(x[: g.nq], x[g.nq:], u, p=g.p)) for x, u in g.colloc()]
    assert min(zmps) >= b["zmp"][0] - 1e-6 and max(zmps) <= b["zmp"][1] + 1e-6, zmps
    # ZMP from the ankle torque and the vertical GRF (independent of model.zmp)
    x, u = next(iter(g.colloc()))
    assert zmps[0] == pytest.approx(-u[0] / g.grf_y(x, u), abs=1e-6)
    assert g.model.swing_foot(g.x[-1][: g.nq], p=g.p) == pytest.approx([0.25, 0.0], abs=1e-8)


def test_ch4_min_sr_metrics_match_the_stored_trajectory(walk4):
    g = Gait(walk4.entry)
    m = walk4.entry.metrics
    L = float(g.model.swing_foot(g.x[-1][: g.nq], p=g.p)[0])
    assert m["avg_speed"] == pytest.approx(L / g.T, rel=1e-9)
    assert m["step_time"] == pytest.approx(g.T, rel=1e-12)
    abs_w = 0.0
    zmp = []
    for _, x, u, w in g.dense():
        abs_w += w * np.abs(u * (A_JOINTS @ x[g.nq:])).sum()
        zmp.append(float(g.model.zmp(x[: g.nq], x[g.nq:], u, p=g.p)))
    sr = abs_w / (g.model.mass * g.model.params["g"] * L)
    assert m["sr"] == pytest.approx(sr, rel=1e-2)
    assert m["zmp_min"] == pytest.approx(min(zmp), abs=5e-3)
    assert m["zmp_max"] == pytest.approx(max(zmp), abs=5e-3)
    # the optimizer's SR (slack quadrature at the collocation points) approximates the same
    # integral: on this coarse grid within a few per cent
    assert walk4.entry.solver["objective"] == pytest.approx(sr, rel=0.1)


def test_ch4_reintegration_ran_at_solve_time_and_matches_verify(walk4):
    """The solve-time check is verify --physics's: same errors, recorded in the entry."""
    err = reintegration_errors(walk4.entry)
    ver = walk4.entry.solver["verification"]
    assert ver["passed"] and ver["problems"] == []
    assert err["element_error"] < TOLERANCE
    assert ver["errors"]["element_error"] == pytest.approx(err["element_error"], rel=1e-6)


def test_ch4_ba_is_solved_from_the_nominal_optimum_too_and_keeps_the_best(walk4):
    """BA contains the nominal problem (kappa_bar = 0), and the default readings neighbour the
    previous ones: every start is recorded and the kept one is the best."""
    sol = walk4.entry.solver
    starts = {s["start"]: s for s in sol["starts"]}
    assert set(starts) == {"default", "contained", "continuation"}
    previous = open_library(walk4.root).get(starts["continuation"]["from"])
    assert previous.spec["model"]["biarticular"] and previous.spec["optimize_ba"]
    assert previous.spec["settings"]["knee_st"][0] == pytest.approx(5 * DEG)
    assert "rate_bound" not in previous.spec["settings"]  # relative, the legacy value
    ok = [s for s in starts.values() if s.get("status") == "ok"]
    assert sol["start"] == min(ok, key=lambda s: s["quality"])["start"]
    assert sol["objective"] == pytest.approx(min(s["quality"] for s in ok))
    nominal = open_library(walk4.root).get(starts["contained"]["from"])
    # (on this coarse grid the nominal optimum re-integrates badly: stored inaccurate, still
    # an optimum of its NLP and so a start)
    assert nominal.spec["model"]["biarticular"] is False and nominal.solver["success"]
    assert (nominal.spec["settings"]["nodes"], nominal.spec["settings"]["degree"]) == (6, 4)
    # (IPOPT is not bound to improve on the embedded nominal optimum: on the thesis grid it
    # leaves it for a worse BA optimum, docs/chapter4.md; so no "BA <= nominal" here)


# --------------------------------------------------------------------------- verify --physics


def _copy_library(src_root: Path, dst_root: Path, eid: str) -> Path:
    (dst_root / "entries").mkdir(parents=True)
    shutil.copy(src_root / "bipedcli-library.json", dst_root / "bipedcli-library.json")
    dst = dst_root / "entries" / f"{eid}.h5"
    shutil.copy(src_root / "entries" / f"{eid}.h5", dst)
    return dst


def _tamper_inputs(path: Path, delta: float) -> None:
    """Change one stored input and re-seal the file's checksums (a consistent forgery)."""
    import hashlib

    from bipedcli.store.h5io import array_sha256

    with h5py.File(path, "r+") as fh:
        dset = fh["arrays/phases/0/u"]
        u = dset[()]
        u[len(u) // 2, 1] += delta
        dset[...] = u
        digest = array_sha256(u)
        dset.attrs["sha256"] = digest
        doc = json.loads(fh.attrs["metadata"])
        doc["arrays"]["phases/0/u"]["sha256"] = digest
        text = json.dumps(doc, sort_keys=True, allow_nan=False)
        fh.attrs["metadata_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        fh.attrs["metadata"] = text


def test_verify_physics_passes_good_entry_and_fails_tampered_copy(cli, walk6, tmp_path):
    eid = walk6.out["id"]
    good = tmp_path / "good"
    _copy_library(walk6.root, good, eid)
    res = cli("--library", good, "library", "verify", "--physics")
    assert res.exit_code == 0, (res.stdout, res.stderr)
    # the whole chapter 6 library (walking, stepping-down, warm-started gaits) passes too
    res = cli("--library", walk6.root, "library", "verify", "--physics")
    assert res.exit_code == 0, (res.stdout, res.stderr)

    bad = tmp_path / "bad"
    path = _copy_library(walk6.root, bad, eid)
    _tamper_inputs(path, 5.0)  # +5 Nm on the swing-hip torque of one element
    tampered = open_library(bad).get(eid)  # still a valid, readable entry ...
    assert reintegration_errors(tampered)["element_error"] > 10 * TOLERANCE
    plain = cli("--library", bad, "library", "verify")
    assert plain.exit_code == 0, plain.stderr  # ... checksums and schema are consistent
    res = cli("--library", bad, "library", "verify", "--physics")
    assert res.exit_code == 1, (res.stdout, res.stderr)
    assert f"{eid}.h5" in res.stderr and "re-integration error" in res.stderr
    assert "Traceback" not in res.stderr + res.stdout


# --------------------------------------------------------------------------- chapter 5


def test_ch5_model6_defects_periodicity_and_constraints(walk5):
    g = Gait(walk5.entry)
    assert walk5.entry.status == "ok"
    assert g.model.q_names[-1] == "x_wm" and "u_wm" in g.model.u_names
    worst, gap = _defects(g)
    assert worst < 1e-6 and gap < 1e-7, (worst, gap)
    qp, qdp = g.model.reset(g.x[-1][: g.nq], g.x[-1][g.nq:], p=g.p)
    assert np.max(np.abs(np.r_[qp, qdp] - g.x[0])) < 1e-7
    st = g.st
    b = chapter_bounds(5)
    assert st["torque_limit"] == b["torque_limit"] and st["alpha_dot_min"] == b["alpha_dot_min"]
    _check_common(g, st["knee_st"], st["knee_sw"])  # includes alpha rate, x_wm in the torso
    assert np.max(np.abs(g.u[:, g.joint])) <= 50.0 + 1e-6  # eq. 5.26
    qT = g.x[-1][: g.nq]
    assert g.model.swing_foot(qT, p=g.p) == pytest.approx([0.25, 0.0], abs=1e-8)
    # max speed = min T at fixed step length (eq. 5.17): the objective is the step time
    assert walk5.entry.solver["objective"] == pytest.approx(g.T, rel=1e-9)
    assert walk5.entry.metrics["avg_speed"] == pytest.approx(0.25 / g.T, rel=1e-8)


# --------------------------------------------------------------------------- chapter 4 torque


def test_ch4_min_torque_reports_the_bisected_bound(torque4):
    g = Gait(torque4.entry)
    m = torque4.entry.metrics
    assert torque4.entry.status in ("ok", "inaccurate") and torque4.entry.solver["success"]
    assert abs(g.T - 0.8) < 1e-12  # fixed step time (section 4.2.3)
    bound = m["torque_limit"]
    assert 0.0 < bound < 50.0
    # the gait respects the reported bound and uses it: an active constraint somewhere
    umax = float(np.max(np.abs(g.u)))
    assert umax <= bound + 1e-6 and umax > bound - 0.1
    assert m["max_abs_u"] == pytest.approx(umax, rel=1e-12)
    worst, gap = _defects(g)
    assert worst < 1e-6 and gap < 1e-7
    _check_common(g, g.st["knee_st"], g.st["knee_sw"])
    # every bisection trial is recorded: the first at the starting bound, the bound halving
    # towards the reported one, ending within the 0.1 Nm resolution of an infeasible bound
    sol = torque4.entry.solver
    trials = sol["trials"]
    assert trials[0]["torque_limit"] == 50.0 and trials[0]["success"]
    assert len(trials) >= 9  # log2(50 / 0.1) halvings
    ok = [t["torque_limit"] for t in trials if t["success"]]
    bad = [t["torque_limit"] for t in trials if not t["success"]]
    assert min(ok) == bound and (not bad or bound - max(bad) <= 0.1 + 1e-12)
    assert sol["iterations_total"] == sum(t["iterations"] for t in trials) > sol["iterations"]


def test_torque_bounds_are_the_same_problem_and_legacy_specs_stay_valid():
    """``torque_bounds``: rows or variable bounds give the same optimum; the chapter 4/5
    default keeps the spec (and so the id) of gaits stored before the setting existed."""
    from bipedcli.optimize.gaits.runner import WalkRequest, resolve, solve_walk

    spec4, _ = resolve(WalkRequest(chapter=4, criterion="min-sr"))
    assert "torque_bounds" not in spec4["settings"]
    spec5, _ = resolve(WalkRequest(chapter=5))
    assert "torque_bounds" not in spec5["settings"]
    objective = {}
    for mode in ("constraint", "variable"):
        spec, _ = resolve(WalkRequest(chapter=6, biarticular=True, nodes=8,
                                       overrides={"torque_bounds": mode}))
        assert ("torque_bounds" in spec["settings"]) == (mode == "variable")
        res, _, _ = solve_walk(spec)
        assert res.success, res.status
        groups = set(res.violations)
        assert ("phase0/path/torque limit" in groups) == (mode == "constraint")
        assert res.max_violation < 1e-7
        objective[mode] = res.objective
    assert objective["variable"] == pytest.approx(objective["constraint"], rel=1e-6)
