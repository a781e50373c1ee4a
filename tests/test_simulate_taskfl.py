"""Task-space feedback linearization tracking SLIP-SL (thesis section 2.3), CLI and engine."""

from __future__ import annotations

import itertools
import json
import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bipedcli.control import task_fl
from bipedcli.models import five_link
from bipedcli.store import open_library


@pytest.fixture(scope="module")
def walk_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The shipped trajectory-A gait tracked for 10 s through the real CLI (run once)."""
    from bipedcli.cli.app import app

    root = tmp_path_factory.mktemp("taskfl")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(root / "home"))
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(root / "cache")))
        mp.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        res = CliRunner().invoke(app, ["--library", str(root / "lib"), "--json", "simulate",
                                       "slipsl-A", "--controller", "task-fl", "--gains",
                                       "table-2.2", "--duration", "10"],
                                 catch_exceptions=False)
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        entry = open_library(root / "lib").get(out["id"])
    return {"out": out, "entry": entry, "lib": root / "lib"}


def _task_accel(fns: dict, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """x_t,ss acceleration J qdd + Jdot qd (Jdot by central differences along qd)."""
    h = 1e-6
    J = np.asarray(fns["task_ss"](q)[1])
    Jp = np.asarray(fns["task_ss"](q + h * qd)[1])
    Jm = np.asarray(fns["task_ss"](q - h * qd)[1])
    return J @ qdd + (Jp - Jm) / (2 * h) @ qd


def _state() -> tuple[np.ndarray, np.ndarray]:
    q = np.array([0.15, -0.2, -0.05, 0.3, 0.02])
    qd = np.array([0.6, 1.1, 2.0, -0.5, 0.1])
    return q, qd


def test_single_stance_law_linearizes_the_task_space():
    """Unsaturated, eq. 2.31 makes the task acceleration equal eq. 2.32's."""
    model = five_link("table_2_3")
    fns = task_fl.build_task_fl(model)
    q, qd = _state()
    ref = np.array([0.05, 0.95, 0.7, -0.1, 0.3, -1.0, -0.1, 0.04, 3.0, 0.5, 2.0, -4.0])
    gains = task_fl.parse_gains(None)
    for ff in (False, True):
        P = task_fl.pack_p(ref, gains, 0.0, ff, 1e9, (1.0,) * 5)
        qdd = np.asarray(fns["ss_rhs"](np.r_[q, qd], P)).reshape(-1)[5:]
        xt = np.asarray(fns["task_ss"](q)[0]).reshape(-1)
        v = np.asarray(fns["task_ss"](q)[1]) @ qd
        g = gains.as_dict()
        kp = np.array([g["KP_G"]] * 2 + [g["KP_sw"]] * 2 + [g["KP_T"]])
        kd = np.array([g["KD_G"]] * 2 + [g["KD_sw"]] * 2 + [g["KD_T"]])
        r_pos = np.r_[ref[0:2], ref[6:8], 0.0]
        r_vel = np.r_[ref[2:4], ref[8:10], 0.0]
        a_ff = np.r_[ref[4:6], ref[10:12], 0.0] if ff else 0.0
        want = a_ff + kp * (r_pos - xt) + kd * (r_vel - v)
        np.testing.assert_allclose(_task_accel(fns, q, qd, qdd), want, atol=1e-4, rtol=1e-6)


def test_double_stance_law_tracks_com_and_trunk_and_keeps_the_foot():
    """Eqs. 2.36-2.41: CoM and trunk accelerations as eq. 2.40 asks, for any diagonal W;
    the front foot stays put (zero acceleration) and W changes only the allocation."""
    model = five_link("table_2_3")
    fns = task_fl.build_task_fl(model)
    q, _ = _state()
    G = np.asarray(fns["gamma"](q))
    J_foot = np.asarray(model.swing_foot_jacobian(q))
    np.testing.assert_allclose(J_foot @ G, 0.0, atol=1e-12)  # eq. 2.34
    qd = G @ np.array([1.5, -0.4, 0.2])  # consistent with the constraint
    ref = np.array([0.05, 0.95, 0.7, 0.1, 0.0, 0.0] + [0.0] * 6)
    gains = task_fl.parse_gains("54,9,82,8,36,4")
    us = []
    for w in ((1.0,) * 5, (10.0, 1.0, 2.0, 1.0, 0.5)):
        P = task_fl.pack_p(ref, gains, 0.0, False, 1e9, w)
        x = np.r_[q, qd]
        qdd = np.asarray(fns["ds_rhs"](x, P)).reshape(-1)[5:]
        u = np.asarray(fns["ds_aux"](x, P)[0]).reshape(-1)
        us.append(u)
        h = 1e-6
        dJ = (np.asarray(model.swing_foot_jacobian(q + h * qd))
              - np.asarray(model.swing_foot_jacobian(q - h * qd))) / (2 * h)
        foot_acc = J_foot @ qdd + dJ @ qd
        np.testing.assert_allclose(foot_acc, 0.0, atol=1e-5)
        acc = _task_accel(fns, q, qd, qdd)[[0, 1, 4]]
        xt = np.asarray(fns["task_ss"](q)[0]).reshape(-1)[[0, 1, 4]]
        v = (np.asarray(fns["task_ss"](q)[1]) @ qd)[[0, 1, 4]]
        want = (np.array([54, 54, 36]) * (np.r_[ref[0:2], 0.0] - xt)
                + np.array([9, 9, 4]) * (np.r_[ref[2:4], 0.0] - v))
        np.testing.assert_allclose(acc, want, atol=1e-4, rtol=1e-6)
    assert np.max(np.abs(us[0] - us[1])) > 1.0  # W is not ignored


def test_tracking_walks_trajectory_a_for_10_s(walk_run):
    out, entry = walk_run["out"], walk_run["entry"]
    m = out["metrics"]
    assert entry.kind == "run" and entry.subkind == "task-fl" and entry.status == "ok"
    assert m["outcome"] == "walked" and m["t_end"] == pytest.approx(10.0)
    # about one touch-down per template step (T = 0.348 s)
    assert m["steps"] >= 25 and abs(m["liftoffs"] - m["steps"]) <= 1
    assert 0.5 < m["avg_speed"] < 1.0
    assert entry.spec["controller"]["KP_G"] == 54.0 and entry.spec["controller"]["gains"] \
        == "table-2.2"
    assert entry.spec["controller"]["W_diag"] == [1.0] * 5


def test_phase_switching_follows_the_template(walk_run):
    """Touch-down (robot) then lift-off when the template enters single stance, alternating."""
    entry = walk_run["entry"]
    ev = [e for e in entry.meta["events"] if e["name"] in ("touchdown", "liftoff")]
    names = [e["name"] for e in ev]
    assert names[0] == "touchdown"
    assert all(a != b for a, b in itertools.pairwise(names))
    T = entry.metrics["reference_step_time"]
    for k, e in enumerate([e for e in ev if e["name"] == "liftoff"], start=1):
        assert e["template_phase"] == 0
        assert e["t"] == pytest.approx(k * T, abs=2e-3)  # the template's lift-off instant
    mode = entry.array("mode")
    assert set(np.unique(mode)) == {0.0, 1.0}


def test_front_foot_stays_put_in_double_stance(walk_run):
    """The contact constraint (eqs. 2.12-2.15) holds the front foot over each double stance."""
    entry = walk_run["entry"]
    mode, foot = entry.array("mode"), entry.array("swing_foot")
    ds = mode == 1
    edges = np.flatnonzero(np.diff(ds.astype(int)) != 0) + 1
    n = 0
    for chunk in np.split(np.arange(mode.size), edges):
        if ds[chunk[0]] and chunk.size > 2:
            n += 1
            assert np.abs(foot[chunk] - foot[chunk[0]]).max() < 1e-6
            assert abs(foot[chunk[0], 1]) < 1e-9
    assert n >= 25
    assert walk_run["out"]["metrics"]["min_front_normal_force"] > 0


def test_energy_balance_between_events(walk_run):
    """Within every mode interval the robot's energy changes by the actuators' work (the
    pinned feet do no work); checks dynamics, stored torques and the power used for CoT."""
    import casadi as ca

    entry = walk_run["entry"]
    model = five_link("table_2_3")
    t, X, U = entry.array("t"), entry.array("x"), entry.array("u")
    mode, st = entry.array("mode"), entry.array("stance")
    E = np.asarray(model.total_energy(X[:, :5], X[:, 5:])).reshape(-1)
    qs = ca.SX.sym("q", 5)
    Jphi = np.asarray(ca.Function("J", [qs], [ca.jacobian(
        model.fn.joint_angles(qs, model.p_default), qs)])(np.zeros(5)))
    power = (U * (X[:, 5:] @ Jphi.T)).sum(axis=1)
    cuts = np.flatnonzero((np.diff(mode) != 0) | (np.abs(np.diff(st[:, 0])) > 0)) + 1
    bounds = np.r_[0, cuts, t.size]
    checked = 0
    for a, b in itertools.pairwise(bounds):
        a, b = a + 1, b - 1  # the sample at an event holds the state before it
        if b - a < 5:
            continue
        dE = E[b - 1] - E[a]
        work = np.trapezoid(power[a:b], t[a:b])
        # trapezoid on the 1 kHz samples: the torques saturate (about a quarter of the
        # samples) and switch between samples, so the quadrature is only O(dt): up to
        # 0.20 J per single stance at 1 ms, 0.027 J when the same run is sampled at 0.1 ms
        assert abs(dE - work) < 0.25, (t[a], dE, work)
        checked += 1
    assert checked >= 50


def test_torques_within_the_limit(walk_run):
    entry = walk_run["entry"]
    u = entry.array("u")
    assert np.max(np.abs(u)) <= 200.0 + 1e-9
    assert walk_run["out"]["metrics"]["max_abs_u"] <= 200.0 + 1e-9


def test_cop_inside_the_foot(walk_run):
    """The issue's requirement: the shipped trajectory A walked for 10 s with the CoP of the
    ankle-actuated 0.30 m foot inside it in every sample (default allocations: eq. 2.31 /
    eq. 2.41 wherever they keep the foot, the constrained least-squares torques elsewhere),
    without relaxing a constraint and within 200 Nm."""
    m = walk_run["out"]["metrics"]
    entry = walk_run["entry"]
    assert m["outcome"] == "walked" and m["t_end"] == pytest.approx(10.0)
    assert m["cop_violation"] is False and m["cop_violation_fraction"] == 0.0
    cop = entry.array("cop")
    assert cop.min() >= -0.14 - 1e-6 and cop.max() <= 0.14 + 1e-6  # 1 cm margin
    assert m["ss_allocation_relaxed_fraction"] == 0.0
    ss = entry.array("mode") == 0
    assert np.all(entry.array("allocation_status")[ss] == 0)
    # the limit is what keeps it inside: it binds in a large share of the single stance
    assert m["ss_cop_at_limit_fraction"] > 0.2
    assert entry.array("grf_stance")[ss, 1].min() >= 10.0 - 1e-6
    assert entry.spec["settings"]["ss_allocation"] == "cop"


def test_eq_2_31_as_printed_puts_the_single_stance_cop_outside(shipped_library, tmp_library):
    """Measured, the finding behind the default: with eq. 2.31 as printed (five tasks fix the
    five torques) the first single stance of trajectory A already needs the CoP beyond the toe
    (the template's fast swing); the cop allocation keeps the same step inside the foot and the
    CoM within a few mm of the eq. 2.31 run."""
    _, _, _, smp_fl, m_fl = _short_run(tmp_library, 0.3, ss_allocation="fl")
    _, _, _, smp_c, m_c = _short_run(tmp_library, 0.3)
    assert m_fl["cop_ss_max"] > 0.25 and m_fl["cop_ss_violation_fraction"] > 0.3
    assert m_fl["ss_allocation_relaxed_fraction"] is None
    assert m_c["cop_ss_max"] <= 0.14 + 1e-6 and m_c["cop_ss_violation_fraction"] == 0.0
    n = min(smp_fl["t"].size, smp_c["t"].size)
    assert np.max(np.abs(smp_fl["com"][:n] - smp_c["com"][:n])) < 0.02


def test_cop_inside_the_foot_in_double_stance(walk_run):
    """The default allocation keeps the ankle-actuated foot's CoP inside the 0.30 m foot (with
    its 1 cm margin) and both feet loaded in every double-stance sample, for 10 s."""
    m = walk_run["out"]["metrics"]
    entry = walk_run["entry"]
    ds = entry.array("mode") == 1
    cop = entry.array("cop")[ds]
    assert ds.sum() > 2000
    assert cop.min() >= -0.14 - 1e-6 and cop.max() <= 0.14 + 1e-6
    assert m["cop_ds_violation_fraction"] == 0.0
    assert m["ds_allocation_relaxed_fraction"] == 0.0
    assert np.all(entry.array("allocation_status")[ds] == 0)
    assert m["min_front_normal_force"] >= 10.0 - 1e-6
    assert entry.array("grf_stance")[ds, 1].min() >= 10.0 - 1e-6
    # the combined CoP of both feet lies between the rear heel and the front foot
    assert -0.15 <= m["cop_support_ds_min"] <= m["cop_support_ds_max"] <= 0.25
    spec = entry.spec["settings"]
    assert spec["ds_allocation"] == "contact" and spec["ds_ankle"] == "rear"
    assert spec["weighting"] == "generalized"


def test_template_itself_needs_the_cop_outside_in_single_stance(walk_run):
    """Perfect tracking of trajectory A's single stance (motion fixed by the five tasks) already
    needs a CoP outside the 0.30 m foot, while the CoM motion alone would not: the single-stance
    violation is the template's (its fast swing), not the controller's."""
    m = walk_run["out"]["metrics"]
    assert m["template_cop_ss_max"] > 0.5 and m["template_cop_ss_min"] < -0.2
    assert m["template_cop_ss_violation_fraction"] > 0.5
    assert -0.15 < m["template_cop_com_min"] <= m["template_cop_com_max"] < 0.15
    assert m["template_max_swing_acceleration"] > 30.0
    assert m["template_max_abs_u_ss"] > 200.0


def test_cop_reported_consistently(walk_run):
    m = walk_run["out"]["metrics"]
    cop = walk_run["entry"].array("cop")
    assert m["cop_min"] == pytest.approx(float(cop.min()))
    assert m["cop_max"] == pytest.approx(float(cop.max()))
    outside = (cop < m["foot_heel"]) | (cop > m["foot_toe"])
    assert m["cop_violation"] == bool(outside.any())
    assert m["cop_violation_fraction"] == pytest.approx(float(outside.mean()))
    mode = walk_run["entry"].array("mode")
    for ph, key in ((0, "cop_ss_violation_fraction"), (1, "cop_ds_violation_fraction")):
        assert m[key] == pytest.approx(float(outside[mode == ph].mean()))


def test_poincare_section_at_vlo_converges(walk_run):
    """Fig. 2.12: the VLO section point settles; one crossing per step."""
    m = walk_run["out"]["metrics"]
    vlo = walk_run["entry"].array("vlo")
    assert vlo.shape[1] == 4 and vlo.shape[0] == m["vlo_sections"]
    assert abs(vlo.shape[0] - m["steps"]) <= 1
    assert m["vlo_change_last"] < 0.01 * m["vlo_change_first"]
    d = np.abs(np.diff(vlo[:, 1:], axis=0)).max(axis=1)
    assert d[-5:].max() < d[:5].max()


def test_second_call_is_cached(walk_run, run_cli, shipped_library, monkeypatch):
    monkeypatch.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE",
                                                        str(Path(walk_run["lib"]).parent
                                                            / "cache")))
    res = run_cli("--library", str(walk_run["lib"]), "--json", "simulate", "slipsl-A",
                  "--controller", "task-fl", "--duration", "10")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["cached"] is True and out["id"] == walk_run["out"]["id"]


@pytest.mark.parametrize("extra, needle", [
    (("--gains", "1,2,3"), "--gains"),
    (("--gains", "table-4.3"), "--gains"),
    (("--weights", "1,1,1"), "--weights"),
    (("--weights", "1,1,1,1,0"), "--weights"),
    (("--terrain", "rough", "--delta", "0.01"), "--terrain"),
    (("--push", "1:1.1:10:0"), "--push"),
    (("--duration", "-1"), "--duration"),
    (("--torque-limit", "0"), "--torque-limit"),
    (("--ss-allocation", "qp"), "ss_allocation"),
    (("--task-weights", "1,1,x,1,1"), "--task-weights"),
    (("--task-weights", "1,1,1"), "task weights"),
    (("--ss-allocation", "fl", "--task-weights", "1,1,1,1,1"), "--task-weights"),
])
def test_bad_options_exit_2_and_write_nothing(run_cli, shipped_library, tmp_library, extra,
                                              needle):
    res = run_cli("--library", str(tmp_library), "simulate", "slipsl-A", "--controller",
                  "task-fl", *extra)
    assert res.exit_code == 2, res.output
    assert needle in res.output
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


def test_task_fl_needs_a_slipsl_gait(run_cli, shipped_library, tmp_library):
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", "--controller",
                  "task-fl")
    assert res.exit_code == 2, res.output
    assert "SLIP-SL" in res.output
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


def test_initial_state_matches_the_template(shipped_library, tmp_library, walk_run):
    from bipedcli.simulate.tracking import SlipslReference, TrackingLoop

    gait = open_library(tmp_library).get("slipsl-A")
    ref = SlipslReference(gait)
    model = five_link("table_2_3")
    x0 = TrackingLoop(model, ref).initial_state()
    q, qd = x0[:5], x0[5:]
    c, f = ref.com(0.0), ref.swing_foot(0.0, 0)
    np.testing.assert_allclose(model.com(q), c[:2], atol=1e-10)
    np.testing.assert_allclose(model.com_velocity(q, qd), c[2:4], atol=1e-9)
    np.testing.assert_allclose(model.swing_foot(q), f[:2], atol=1e-10)  # (-L, 0) at rest
    np.testing.assert_allclose(f[:2], [-ref.L, 0.0], atol=1e-9)
    np.testing.assert_allclose(model.swing_foot_velocity(q, qd), 0.0, atol=1e-6)
    assert q[4] == pytest.approx(0.0, abs=1e-12) and qd[4] == pytest.approx(0.0, abs=1e-12)
    phi = np.asarray(model.joint_angles(q)).reshape(-1)
    assert phi[1] > 0 and phi[3] > 0  # both knees flexed forward
    np.testing.assert_allclose(walk_run["entry"].array("x0"), x0, atol=1e-12)


def test_reference_is_continuous_over_steps(shipped_library, tmp_library):
    from bipedcli.simulate.tracking import SlipslReference

    ref = SlipslReference(open_library(tmp_library).get("slipsl-A"))
    for t in (ref.T1, ref.T, 3 * ref.T):
        a, b = ref.com(t - 1e-7), ref.com(t + 1e-7)
        np.testing.assert_allclose(a[:4], b[:4], atol=1e-4)
    assert ref.phase(0.5 * ref.T1) == 0 and ref.phase(ref.T1 + 1e-3) == 1
    assert ref.com(ref.T)[0] == pytest.approx(ref.com(0.0)[0] + ref.L, abs=1e-9)
    np.testing.assert_allclose(ref.swing_foot(ref.T1, 0)[:2], [ref.L, 0.0], atol=1e-9)


# ---------------------------------------------------------------- double-stance allocation
def _short_run(tmp_library: Path, duration: float = 1.2, **kw: object):
    from bipedcli.simulate.tracking import (
        SlipslReference,
        TrackingLoop,
        TrackingSettings,
        tracking_metrics,
    )

    ref = SlipslReference(open_library(tmp_library).get("slipsl-A"))
    model = five_link("table_2_3")
    loop = TrackingLoop(model, ref, TrackingSettings(**kw))
    tr = loop.run(duration)
    smp = loop.samples(tr)
    return model, loop, tr, smp, tracking_metrics(model, ref, loop.s, tr, smp)


def _random_state(seed: int) -> tuple:
    """The Table 2.3 robot, its task-fl functions, a seeded generator and ``_state()`` with
    the angles perturbed by 0.05 rad (normal)."""
    model = five_link("table_2_3")
    fns = task_fl.build_task_fl(model)
    rng = np.random.default_rng(seed)
    q, qd = _state()
    return model, fns, rng, q + 0.05 * rng.standard_normal(5), qd


def _random_family(seed: int) -> dict[str, np.ndarray]:
    """ds_family outputs at a random constraint-consistent double-stance state."""
    model, fns, rng, q, _ = _random_state(seed)
    qd = np.asarray(fns["gamma"](q)) @ rng.standard_normal(3)
    ref = np.r_[0.05, 0.95, 0.7, 0.1, 0.0, 0.0, [0.0] * 6] + 0.05 * rng.standard_normal(12)
    out = {}
    for wt in task_fl.WEIGHTINGS:
        P = task_fl.pack_p(ref, task_fl.parse_gains(None), 0.0, False, 1e9,
                           (1.0, 2.0, 0.5, 1.0, 3.0), weighting=wt)
        u_p, u_m, B, F, W = (np.asarray(v, dtype=float) for v in fns["ds_family"](np.r_[q, qd],
                                                                                  P))
        out[wt] = {"u_p": u_p.reshape(-1), "u_m": u_m.reshape(-1), "B": B.reshape(5, 2),
                   "F": F.reshape(-1), "W": W.reshape(5, 5), "x": np.r_[q, qd], "P": P}
    out["fns"] = fns
    out["S"] = np.asarray(model.input_matrix(q))
    out["G"] = np.asarray(fns["gamma"](q))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ds_family_contains_eq_2_41_and_keeps_the_motion(seed):
    """u_m - B lam has Gamma^T S u = u_a for every lam; eq. 2.41 is its W-least member, for
    both weightings; the double-stance forward dynamics under u(lam) return that lam."""
    fam = _random_family(seed)
    A = fam["G"].T @ fam["S"]
    for wt in task_fl.WEIGHTINGS:
        f = fam[wt]
        np.testing.assert_allclose(A @ f["B"], 0.0, atol=1e-9)
        np.testing.assert_allclose(A @ f["u_p"], A @ f["u_m"], rtol=1e-9, atol=1e-8)
        lam_p = np.linalg.lstsq(f["B"], f["u_m"] - f["u_p"], rcond=None)[0]
        np.testing.assert_allclose(f["u_m"] - f["B"] @ lam_p, f["u_p"], atol=1e-7)
        # eq. 2.41 is the unconstrained minimum of u^T W_u u on the family
        np.testing.assert_allclose(f["B"].T @ f["W"] @ f["u_p"], 0.0, atol=1e-6)
        lam = np.array([30.0, 250.0])
        u = f["u_m"] - f["B"] @ lam
        _, _, _, _, _, lam_sim, _, _ = (np.asarray(v).reshape(-1)
                                        for v in fam["fns"]["ds_aux_u"](f["x"], f["P"], u))
        np.testing.assert_allclose(lam_sim, lam, rtol=1e-7, atol=1e-6)
    # joint weighting: W acts on u itself
    np.testing.assert_allclose(fam["joint"]["W"], np.diag([1.0, 2.0, 0.5, 1.0, 3.0]))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_contact_allocation_is_the_constrained_optimum(seed):
    """Against a general-purpose solver: feasible, and no feasible point is cheaper."""
    from scipy.optimize import minimize

    f = _random_family(seed)["generalized"]
    heel, toe, u_max, f_min = -0.14, 0.14, 150.0, 10.0
    u, lam, status = task_fl.contact_allocation(f["u_m"], f["B"], f["F"], f["W"], heel, toe,
                                                u_max, f_min)
    assert status in (0, 1, 2)
    R_y = f["F"][1] - lam[1]
    assert lam[1] >= f_min - 1e-6 and R_y >= f_min - 1e-6
    np.testing.assert_allclose(u, f["u_m"] - f["B"] @ lam)
    cons = [{"type": "ineq", "fun": lambda z: z[1] - f_min},
            {"type": "ineq", "fun": lambda z: f["F"][1] - z[1] - f_min}]
    if status <= 1:
        assert heel - 1e-9 <= -u[0] / R_y <= toe + 1e-9
        cons += [{"type": "ineq", "fun": lambda z: -(f["u_m"] - f["B"] @ z)[0]
                  - heel * (f["F"][1] - z[1])},
                 {"type": "ineq", "fun": lambda z: toe * (f["F"][1] - z[1])
                  + (f["u_m"] - f["B"] @ z)[0]}]
    if status == 0:
        assert np.max(np.abs(u)) <= u_max + 1e-6
        cons += [{"type": "ineq", "fun": lambda z: u_max - np.abs(f["u_m"] - f["B"] @ z)}]

    def cost(z: np.ndarray) -> float:
        v = f["u_m"] - f["B"] @ z
        return float(v @ f["W"] @ v)

    best = min((minimize(cost, z0, constraints=cons, method="SLSQP",
                         options={"ftol": 1e-12, "maxiter": 500})
                for z0 in (lam, np.array([0.0, 0.5 * f["F"][1]]))),
               key=lambda r: r.fun if r.success else np.inf)
    assert cost(lam) <= best.fun * (1 + 1e-6) + 1e-6


def test_contact_allocation_is_eq_2_41_when_that_is_feasible():
    f = _random_family(0)["generalized"]
    u, _, status = task_fl.contact_allocation(f["u_m"], f["B"], f["F"], f["W"], -100.0, 100.0,
                                              1e9, -1e9)
    assert status == 0
    np.testing.assert_allclose(u, f["u_p"], rtol=1e-9, atol=1e-7)


def test_contact_allocation_relaxes_in_order():
    """Impossible (empty) CoP limits: dropped after the torque limits; normal forces kept."""
    f = _random_family(1)["generalized"]
    _, lam, status = task_fl.contact_allocation(f["u_m"], f["B"], f["F"], f["W"], 0.05, -0.05,
                                                1e9, 10.0)
    assert status == 2
    assert lam[1] >= 10.0 - 1e-6 and f["F"][1] - lam[1] >= 10.0 - 1e-6


def test_contact_allocation_friction_cone():
    """With a friction coefficient both feet's ground forces stay in the cone (levels 0-2)."""
    f = _random_family(0)["generalized"]
    for mu in (1.0, 0.3):
        _, lam, status = task_fl.contact_allocation(f["u_m"], f["B"], f["F"], f["W"], -0.14,
                                                    0.14, 1e9, 10.0, friction=mu)
        assert status <= 2
        R = f["F"] - lam
        assert abs(lam[0]) <= mu * lam[1] + 1e-6 and abs(R[0]) <= mu * R[1] + 1e-6
    _, lam_free, _ = task_fl.contact_allocation(f["u_m"], f["B"], f["F"], f["W"], -0.14, 0.14,
                                                1e9, 10.0)
    assert abs(lam_free[0]) > 0.3 * lam_free[1]  # the cone did change the answer


@pytest.mark.parametrize("seed", range(6))
def test_qp_small_is_the_constrained_optimum(seed):
    """The least-distance/NNLS QP on random small problems (feasible by construction: a
    random point satisfies every constraint): feasible, and optimal by the KKT certificate
    (multipliers >= 0 on the active constraints with H z + g + G_a^T mu = 0; sufficient for
    a convex QP)."""
    from scipy.optimize import nnls

    rng = np.random.default_rng(seed)
    n, m = 5, 13
    R = rng.standard_normal((n, n))
    H = R @ R.T + 0.1 * np.eye(n)
    g = 10 * rng.standard_normal(n)
    G = rng.standard_normal((m, n))
    z_feas = rng.standard_normal(n)
    h = G @ z_feas + rng.uniform(0.0, 1.0, m)
    z = task_fl.qp_small(H, g, G, h)
    assert z is not None and np.all(G @ z <= h + 1e-8)
    active = np.abs(G @ z - h) < 1e-7
    assert active.any()  # the unconstrained minimum is infeasible for these data
    _mu, resid = nnls(G[active].T, -(H @ z + g))
    assert resid < 1e-6 * (1.0 + np.linalg.norm(g))
    # inconsistent constraints are reported, not hidden
    assert task_fl.qp_small(H, g, np.vstack([G[:1], -G[:1]]), np.array([-1.0, -1.0])) is None
    # an already feasible unconstrained minimum comes back unchanged
    z0 = -np.linalg.solve(H, g)
    np.testing.assert_allclose(task_fl.qp_small(H, g, G, G @ z0 + 1.0), z0)


def _ss_family(seed: int) -> dict[str, np.ndarray]:
    """ss_family outputs at a random single-stance state (the Table 2.3 robot)."""
    model, fns, rng, q, qd = _random_state(seed)
    ref = np.r_[0.05, 0.95, 0.7, -0.1, 0.0, 0.0, -0.1, 0.04, 3.0, 0.5, 0.0, 0.0]
    ref = ref + 0.1 * rng.standard_normal(12)
    P = task_fl.pack_p(ref, task_fl.parse_gains(None), 0.0, False, 1e9, (1.0,) * 5)
    x = np.r_[q, qd]
    u_fl, A, c, xdd = (np.asarray(v, dtype=float) for v in fns["ss_family"](x, P))
    return {"fns": fns, "x": x, "P": P, "u_fl": u_fl.reshape(-1), "A": A.reshape(5, 5),
            "c": c.reshape(-1), "xdd": xdd.reshape(-1), "model": model}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ss_family_is_the_closed_loop(seed):
    """a_t = A u + c is the task acceleration the robot gets for torques u (checked by
    differentiating the task along the closed loop of ss_rhs_u), and eq. 2.31 makes it
    eq. 2.32's xddot_d; ss_rhs_u with eq. 2.31's torques is ss_rhs."""
    f = _ss_family(seed)
    fns, x, P = f["fns"], f["x"], f["P"]
    np.testing.assert_allclose(f["A"] @ f["u_fl"] + f["c"], f["xdd"], atol=1e-8, rtol=1e-8)
    np.testing.assert_allclose(np.asarray(fns["ss_rhs_u"](x, P, f["u_fl"])),
                               np.asarray(fns["ss_rhs"](x, P)), atol=1e-9)
    u = np.array([40.0, -30.0, 20.0, 10.0, -50.0])
    qdd = np.asarray(fns["ss_rhs_u"](x, P, u)).reshape(-1)[5:]
    np.testing.assert_allclose(_task_accel(fns, x[:5], x[5:], qdd), f["A"] @ u + f["c"],
                               atol=1e-4, rtol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cop_allocation_is_the_constrained_optimum(seed):
    """Feasible (CoP in the foot, stance foot loaded, |u| <= u_max, all measured on the
    closed loop of ss_aux_u) and no feasible torque vector is closer to eq. 2.32 (SLSQP)."""
    from scipy.optimize import minimize

    f = _ss_family(seed)
    A, c, xdd, model = f["A"], f["c"], f["xdd"], f["model"]
    w = np.array([1.0, 2.0, 1.0, 0.5, 3.0])
    heel, toe, u_max, fmin = -0.04, 0.04, 150.0, 10.0  # a short foot: the limits bind
    mass, grav = model.mass, model.params["g"]
    u, status = task_fl.cop_allocation(f["u_fl"], A, c, xdd, w, heel, toe, u_max, mass, grav,
                                       fmin)
    assert status == 0
    _, _, _, cop, R, *_ = (np.asarray(v, dtype=float).reshape(-1)
                           for v in f["fns"]["ss_aux_u"](f["x"], f["P"], u))
    assert heel - 1e-7 <= cop[0] <= toe + 1e-7 and R[1] >= fmin - 1e-6
    assert np.max(np.abs(u)) <= u_max + 1e-6

    def cost(v: np.ndarray) -> float:
        e = A @ v + c - xdd
        return float(e @ (w * e))

    def R_y(v: np.ndarray) -> float:
        return mass * (A[1] @ v + c[1] + grav)

    cons = [{"type": "ineq", "fun": lambda v: R_y(v) - fmin},
            {"type": "ineq", "fun": lambda v: -v[0] - heel * R_y(v)},
            {"type": "ineq", "fun": lambda v: toe * R_y(v) + v[0]}]
    res = minimize(cost, np.clip(u, -u_max, u_max), constraints=cons, method="SLSQP",
                   bounds=[(-u_max, u_max)] * 5, options={"ftol": 1e-14, "maxiter": 1000})
    assert cost(u) <= res.fun * (1 + 1e-6) + 1e-6
    assert cost(u) > cost(f["u_fl"]) + 1e-6  # eq. 2.31 violated a limit here


def test_cop_allocation_is_eq_2_31_when_that_is_feasible_and_relaxes_in_order():
    f = _ss_family(0)
    m, grav = f["model"].mass, f["model"].params["g"]
    args = (f["u_fl"], f["A"], f["c"], f["xdd"], np.ones(5))
    u, status = task_fl.cop_allocation(*args, -10.0, 10.0, 1e9, m, grav)
    assert status == 0
    np.testing.assert_allclose(u, f["u_fl"], rtol=1e-9, atol=1e-7)
    # twice the weight on the foot needs more than 1 Nm: the torque limits are dropped first
    u, status = task_fl.cop_allocation(*args, -0.04, 0.04, 1.0, m, grav, 2 * m * grav)
    assert status == 1 and np.max(np.abs(u)) > 1.0
    R_y = m * (f["A"][1] @ u + f["c"][1] + grav)
    assert R_y >= 2 * m * grav - 1e-6 and -0.04 - 1e-9 <= -u[0] / R_y <= 0.04 + 1e-9
    # an empty CoP interval with the foot loaded: nothing is feasible, eq. 2.31
    u, status = task_fl.cop_allocation(*args, 0.05, -0.05, 1e9, m, grav, 10.0)
    assert status == 2
    np.testing.assert_allclose(u, f["u_fl"])


def test_cop_matches_the_angular_momentum_balance(shipped_library, tmp_library):
    """The stored CoP (x_cop = -u_ankle / R_y) agrees with the robot's angular momentum about
    the ankle-actuated foot, dH/dt = x_cop R_y + x_other lam_y - m g x_G, in both phases and
    for both choices of the ankle-actuated foot in double stance."""
    for kw in ({}, {"ds_ankle": "front", "ds_allocation": "pinv", "ss_allocation": "fl"}):
        model, _, _, smp, _ = _short_run(tmp_library, 1.2, **kw)
        t, X, mode, st = smp["t"], smp["x"], smp["mode"], smp["stance"][:, 0]
        H = np.asarray(model.angular_momentum(X[:, :5], X[:, 5:])).reshape(-1)
        x_g = smp["com"][:, 0] - st
        x_o = smp["foot"][:, 0] - st
        err = {0: [], 1: []}
        for i in range(2, t.size - 2):
            if not (mode[i - 2] == mode[i + 2] and st[i - 2] == st[i + 2]):
                continue
            dH = (H[i + 1] - H[i - 1]) / (t[i + 1] - t[i - 1])
            chk = ((dH + model.mass * model.params["g"] * x_g[i] - x_o[i] * smp["lam"][i, 1])
                   / smp["R_st"][i, 1])
            err[int(mode[i])].append(abs(chk - smp["cop"][i]))
        for ph in (0, 1):
            assert len(err[ph]) > 100
            assert np.median(err[ph]) < 1e-4 and np.percentile(err[ph], 95) < 1e-3


def test_a_foot_pulling_at_mode_start_stops_the_run(shipped_library, tmp_library):
    """A foot whose normal force is already negative when a mode starts (no zero crossing for
    the engine) stops the run, with the reason saying so."""
    from bipedcli.simulate.tracking import DS, Segment, SlipslReference, TrackingLoop

    ref = SlipslReference(open_library(tmp_library).get("slipsl-A"))
    loop = TrackingLoop(five_link("table_2_3"), ref)
    x0 = loop.initial_state()
    loop.seg = Segment(0.2, DS, 0, 0.0, t_lift=ref.T)
    loop._guard_values = lambda name, t, x: np.array([0.0, 0.9, 0.0, 300.0, -40.0])
    loop._check_loaded("ds", 0.2, x0)
    assert "front-foot normal force -40.0 N < 0 at the start of double stance" in loop._stop
    loop._stop = None
    loop._guard_values = lambda name, t, x: np.array([0.0, 0.9, 0.0, -5.0, 1.0])
    loop._check_loaded("ss", 0.2, x0)
    assert "stance-foot normal force -5.0 N < 0 at the start of single_stance" in loop._stop


# ------------------------------------------------------------ the slower trajectory-A optimum
@pytest.fixture(scope="module")
def slow_a(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The other, lower-CoT local optimum of trajectory A's problem (CoT 0.338, 0.365 m/s,
    single stance 0.383 s), found from the default guess with the (inactive) bound
    t_ss >= 0.25 s, tracked for 10 s with the defaults and with eq. 2.31 as printed in single
    stance (with the contact and the eq. 2.41 double-stance allocations; about 15 s in all)."""
    from bipedcli.optimize.slipsl.runner import optimize_slipsl, trajectory_request
    from bipedcli.simulate.tracking import (
        SlipslReference,
        TrackingLoop,
        TrackingSettings,
        template_demand_metrics,
        tracking_metrics,
    )

    lib = open_library(tmp_path_factory.mktemp("slow_a") / "lib")
    gait, _ = optimize_slipsl(trajectory_request("A", overrides={"t_ss": "0.25:1.5"}), lib)
    ref = SlipslReference(gait)
    model = five_link("table_2_3")
    out: dict[str, object] = {"gait": gait, "ref": ref, "model": model}
    for name, kw in (("default", {}), ("contact", {"ss_allocation": "fl"}),
                     ("pinv", {"ds_allocation": "pinv", "ss_allocation": "fl"})):
        loop = TrackingLoop(model, ref, TrackingSettings(**kw))
        tr = loop.run(10.0)
        smp = loop.samples(tr)
        m = tracking_metrics(model, ref, loop.s, tr, smp)
        if name == "contact":
            m.update(template_demand_metrics(loop.s, loop.template_demand()))
        out[name] = (tr, smp, m)
    return out


def test_slow_optimum_is_another_local_optimum_of_trajectory_a(slow_a):
    """Same problem (step length 0.25 m), lower CoT than the shipped trajectory A (0.460), with
    the extra t_ss bound inactive."""
    m = slow_a["gait"].metrics
    assert slow_a["gait"].status == "ok"
    assert m["step_length"] == pytest.approx(0.25, abs=1e-6)
    assert m["cot"] == pytest.approx(0.338, abs=2e-3) and m["cot"] < 0.45
    assert m["avg_speed"] == pytest.approx(0.365, abs=2e-3)
    assert 0.26 < m["t_ss"] == pytest.approx(0.383, abs=2e-3)
    assert m["t_ds"] == pytest.approx(0.303, abs=2e-3)
    # its template is close to feasible for the foot: perfect tracking needs -0.06 .. +0.50 m
    dm = slow_a["contact"][2]
    assert dm["template_cop_ss_violation_fraction"] < 0.02
    assert dm["template_cop_ss_min"] > -0.15 and dm["template_cop_ss_max"] < 0.55


def test_slow_optimum_walks_10_s_with_the_double_stance_cop_inside(slow_a):
    """With the swing reference held at the foothold after the template's touch-down, the robot
    walks the slow trajectory A for 10 s (it fell at the first double stance when the reference
    kept moving forward): CoP inside the foot in every double-stance sample, both feet loaded,
    no relaxation; average speed the template's."""
    tr, _smp, m = slow_a["contact"]
    assert m["outcome"] == "walked" and m["t_end"] == pytest.approx(10.0)
    assert m["steps"] >= 14 and m["phase_order_ok"]
    assert m["mean_step_length"] == pytest.approx(0.25, abs=0.02)
    assert m["avg_speed"] == pytest.approx(slow_a["gait"].metrics["avg_speed"], abs=0.01)
    assert m["cop_ds_violation_fraction"] == 0.0
    assert m["cop_ds_min"] >= -0.14 - 1e-6 and m["cop_ds_max"] <= 0.14 + 1e-6
    assert m["ds_allocation_relaxed_fraction"] == 0.0
    assert m["min_front_normal_force"] >= 10.0 - 1e-6
    assert m["saturated_fraction"] < 0.01
    # every touch-down lands near the template's foothold (world x = (k + 1) L)
    tds = [e for e in tr.events if e["name"] == "touchdown"]
    L = slow_a["ref"].L
    assert max(abs(e["x"] - (k + 1) * L) for k, e in enumerate(tds)) < 0.13


def test_slow_optimum_walks_10_s_with_the_cop_inside_by_default(slow_a):
    """The default allocations keep the CoP in the foot in every sample of the 10 s."""
    _tr, _smp, m = slow_a["default"]
    assert m["outcome"] == "walked" and m["t_end"] == pytest.approx(10.0)
    assert m["cop_violation_fraction"] == 0.0
    assert m["cop_min"] >= -0.14 - 1e-6 and m["cop_max"] <= 0.14 + 1e-6
    assert m["ss_allocation_relaxed_fraction"] == 0.0 == m["ds_allocation_relaxed_fraction"]
    assert m["avg_speed"] == pytest.approx(slow_a["gait"].metrics["avg_speed"], abs=0.01)


def test_slow_optimum_single_stance_cop_leaves_the_foot_with_eq_2_31(slow_a):
    """Measured, not hidden: with eq. 2.31 as printed the single-stance CoP leaves the heel
    (-0.24 m), right after lift-off and while the robot's foot lands after the template's
    (Table 2.2's swing gains: about 90 ms late, about 0.11 m beyond the foothold); the first
    step, from the matched initial state, stays inside."""
    _tr, smp, m = slow_a["contact"]
    assert -0.3 < m["cop_ss_min"] < -0.15 and m["cop_ss_max"] < 0.15
    assert 0.0 < m["cop_ss_violation_fraction"] < 0.2
    first = (smp["step"] == 0) & (smp["mode"] == 0)
    assert np.all(np.abs(smp["cop"][first]) <= 0.15)
    assert 0.05 < m["mean_touchdown_lag"] < 0.15


def test_thesis_allocation_puts_the_double_stance_cop_outside(slow_a):
    """Eq. 2.41 as printed (W = I on S u), the motion of the default allocation: on the slow
    trajectory A the rear foot's CoP is up to 0.49 m behind its ankle in double stance; the
    contact allocation keeps it inside."""
    _, _smp, m = slow_a["pinv"]
    assert m["outcome"] == "walked"
    assert m["cop_ds_violation_fraction"] > 0.5 and m["cop_ds_min"] < -0.3
    assert m["ds_allocation_relaxed_fraction"] is None
    m2 = slow_a["contact"][2]
    assert m2["cop_ds_violation_fraction"] == 0.0
    # the same commanded motion (only a few more samples saturate with eq. 2.41)
    np.testing.assert_allclose(m["com_rms"], m2["com_rms"], rtol=1e-2)


@pytest.mark.parametrize("kw", [{"ds_allocation": "qp"}, {"ds_ankle": "left"},
                                {"weighting": "ankle"}, {"cop_margin": 0.2},
                                {"ss_allocation": "qp"}, {"task_weights": (1.0, 1.0)},
                                {"task_weights": (1.0, 1.0, 0.0, 1.0, 1.0)}])
def test_bad_settings_raise(kw):
    from bipedcli.errors import InputError
    from bipedcli.simulate.tracking import TrackingSettings

    with pytest.raises(InputError):
        TrackingSettings(**kw)


@pytest.mark.slow
def test_slow_optimum_meets_the_tracking_goal_with_the_tuned_gains(run_cli, shipped_library,
                                                                    tmp_library):
    """Issue 16's goal on trajectory A's slow optimum (docs/simulate-taskfl.md, "Tracking:
    what the limits allow"): with the PSO gains of ``slipsl-a-taskfl-pso`` the robot walks
    10 s with CoM <= 10 mm, swing foot <= 30 mm, trunk <= 20 mrad RMS, the CoP in the foot
    in every sample and |u| <= 200 Nm (measured 6.3 mm, 18.7 mm, 3.8 mrad, 180 Nm)."""
    res = run_cli("--library", str(tmp_library), "--json", "simulate", "slipsl-A-slow",
                  "--controller", "task-fl", "--gains", "tune:slipsl-a-taskfl-pso",
                  "--duration", "10")
    assert res.exit_code == 0, res.output
    m = json.loads(res.stdout)["metrics"]
    assert m["outcome"] == "walked" and m["t_end"] == pytest.approx(10.0)
    assert m["com_rms"] <= 0.010 and m["swing_rms"] <= 0.030 and m["trunk_rms"] <= 0.020
    assert not m["cop_violation"] and m["cop_violation_fraction"] == 0.0
    assert m["max_abs_u"] <= 200.0 and m["saturated_fraction"] == 0.0
    assert m["ss_allocation_relaxed_fraction"] == 0.0 == m["ds_allocation_relaxed_fraction"]
