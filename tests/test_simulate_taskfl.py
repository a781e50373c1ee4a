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
        assert abs(dE - work) < 0.05, (t[a], dE, work)
        checked += 1
    assert checked >= 50


def test_torques_within_the_limit(walk_run):
    entry = walk_run["entry"]
    u = entry.array("u")
    assert np.max(np.abs(u)) <= 200.0 + 1e-9
    assert walk_run["out"]["metrics"]["max_abs_u"] <= 200.0 + 1e-9


@pytest.mark.xfail(strict=True, reason=(
    "Measured (shipped trajectory A, Table 2.2, W = I, eq. 2.32 without feed-forward): the "
    "CoP of the ankle-actuated foot leaves a 0.30 m foot centred on the ankle: -2.59 to "
    "+0.38 m in single stance (worst just before the robot's late touch-down, when the "
    "template is already in double stance: stance normal force down to 77 N, ankle "
    "saturated), -0.52 to -0.04 m on the rear foot in double stance; out of the foot in "
    "52 % of the samples. Our trajectory A (0.157 s single stance, swing foot landing at "
    "4.5 m/s, CoT 0.46) is not the thesis's (CoT 0.752): see docs/simulate-taskfl.md."))
def test_cop_inside_the_foot(walk_run):
    m = walk_run["out"]["metrics"]
    assert m["cop_violation"] is False
    assert m["cop_min"] >= -0.15 and m["cop_max"] <= 0.15


def test_cop_reported_consistently(walk_run):
    m = walk_run["out"]["metrics"]
    cop = walk_run["entry"].array("cop")
    assert m["cop_min"] == pytest.approx(float(cop.min()))
    assert m["cop_max"] == pytest.approx(float(cop.max()))
    outside = (cop < m["foot_heel"]) | (cop > m["foot_toe"])
    assert m["cop_violation"] == bool(outside.any())
    assert m["cop_violation_fraction"] == pytest.approx(float(outside.mean()))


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
