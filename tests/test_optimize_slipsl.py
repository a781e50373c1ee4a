"""SLIP-SL gaits (thesis section 2.2) through the real CLI and real HDF5 libraries.

One coarse trajectory-A gait (N = 6 elements per phase) and one three-member family are solved
once per module. The physics of the stored solution is checked independently of the NLP: with
the model's own numeric functions (``bipedcli.models.slipsl``) at the stored collocation
points, with the model's lift-off and touch-down maps for periodicity and phase continuity,
and by re-integrating the passive model with SciPy.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from bipedcli.models import slipsl
from bipedcli.store import open_library

NODES = ("--nodes", "6")


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    from bipedcli.cli.app import app

    home = tmp_path_factory.mktemp("slipsl_home")
    runner = CliRunner()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(home / "cache")))
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)

        def _run(*args):
            return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)

        yield _run


@pytest.fixture(scope="module")
def gait_a(cli, tmp_path_factory):
    """A library with the coarse trajectory-A gait."""
    root = tmp_path_factory.mktemp("slipsl") / "lib"
    res = cli("--library", root, "--json", "optimize", "slipsl", "--trajectory", "A", *NODES)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    out = json.loads(res.stdout)
    assert out["status"] == "ok" and out["cached"] is False
    entry = open_library(root).get(out["id"])
    return SimpleNamespace(root=root, out=out, entry=entry)


def snapshot(root: Path) -> dict[str, str]:
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".index.json"}


def _phases(entry):
    from bipedcli.optimize.slipsl.trajectory import result_from_entry

    res = result_from_entry(entry)
    p = np.asarray(res.p, dtype=float)
    return res, p[:8], float(p[8])


def _collocation_points(ph):
    """Stored node times of a phase without the element starts (the interior points)."""
    d = ph.tau.size - 1
    n = ph.n_intervals
    t = ph.t[: n * (d + 1)].reshape(n, d + 1)[:, 1:].reshape(-1)
    return t


def test_constraints_hold_at_the_solution_checked_with_the_model(gait_a):
    """Eqs. 2.17-2.23 at the collocation points, from the model's own functions."""
    m = slipsl()
    st = gait_a.entry.spec["settings"]
    res, p, L = _phases(gait_a.entry)
    ss, ds = res.phases
    tol = 1e-6
    # eq. 2.17: parameter bounds
    bounds = [st["k0"], st["k0"], st["k_swLeg"], st["k_swFoot"], st["L0_ss"], st["L0_ds"],
              st["r0"], st["theta0"]]
    for v, (lo, hi), name in zip(p, bounds, m.p_names, strict=True):
        assert lo - 1e-6 <= v <= hi + 1e-6, f"{name} = {v} outside eq. 2.17 [{lo}, {hi}]"
    assert st["y_com"] == [0.0, 1.2] and st["obstacle"] == [0.0, 0.2, 0.04]
    # single stance at the collocation points
    x = np.atleast_2d(ss.evaluate(_collocation_points(ss)))
    q, qd = x[:, :4], x[:, 4:]
    L_st = np.asarray(m.stance_leg_length(q, 0.0, p=p)).reshape(-1)
    assert np.all(L_st <= p[4] + tol), "eq. 2.18: stance spring in tension"
    com = np.atleast_2d(m.com(q, p=p))
    assert np.all(com[:, 1] >= -tol) and np.all(com[:, 1] <= 1.2 + tol), "eq. 2.19"
    foot = np.atleast_2d(m.swing_foot(q, p=p))
    assert np.all(foot[:, 1] >= -tol), "eq. 2.20: swing foot below the ground"
    ell = (foot[:, 0] / 0.2) ** 2 + (foot[:, 1] / 0.04) ** 2
    assert np.all(ell >= 1 - tol), "eq. 2.21: swing foot inside the obstacle"
    fv = np.atleast_2d(m.swing_foot_velocity(q, qd, p=p))
    assert np.all(fv[:, 0] >= -tol), "eq. 2.22: swing foot moving backwards"
    # eq. 2.23 with the model's forward dynamics (not the collocation polynomial's qddot)
    qdd = np.atleast_2d(m.forward_dynamics(q, qd, 0.0, p=p))
    acc = np.atleast_2d(m.com_acceleration(q, qd, qdd, p=p))
    assert np.all(acc[:, 1] <= 1e-3), f"eq. 2.23: yddot_CoM up to {acc[:, 1].max()}"
    # double stance: both legs compressed, CoM height
    z = np.atleast_2d(ds.evaluate(_collocation_points(ds)))
    legs = np.atleast_2d(m.ds_leg_lengths(z[:, :2], [L, 0.0], p=p))
    assert np.all(legs <= p[5] + tol), "eq. 2.18: a double stance leg in tension"
    assert np.all(z[:, 1] >= -tol) and np.all(z[:, 1] <= 1.2 + tol), "eq. 2.19"
    # target: step length of trajectory A
    assert abs(float(m.swing_foot(ss.x[-1, :4], p=p)[0]) - 0.25) < 1e-7


def test_gait_is_periodic_and_phases_continuous_by_the_model_maps(gait_a):
    """Eqs. 2.24-2.28 and the stage transition, through the model's touch-down/lift-off maps."""
    m = slipsl()
    res, p, L = _phases(gait_a.entry)
    ss, ds = res.phases
    # touch-down: double stance starts at the CoM state where single stance ends (eq. 2.24
    # foot on the ground, legs relabelled: the landed foot is at the step length)
    assert abs(float(m.touchdown_guard(ss.x[-1, :4], p=p))) < 1e-8
    z, zdot, feet = m.touchdown(ss.x[-1, :4], ss.x[-1, 4:], 0.0, p=p)
    np.testing.assert_allclose(np.concatenate([z, zdot]), ds.x[0], atol=1e-7)
    np.testing.assert_allclose(feet, [L, 0.0], atol=1e-7)
    # eq. 2.28: trailing leg at free length at the end of double stance
    legs = np.asarray(m.ds_leg_lengths(ds.x[-1, :2], [L, 0.0], p=p)).reshape(-1)
    assert abs(legs[1] - p[5]) < 1e-7
    # eqs. 2.24-2.27: the next step starts where the lift-off map (one step on) puts it
    zT = ds.x[-1]
    q0, qd0, x_st = m.liftoff(zT[:2] - [L, 0.0], zT[2:], [0.0, -L], p=p)
    assert float(x_st) == 0.0
    np.testing.assert_allclose(np.concatenate([q0, qd0]), ss.x[0], atol=1e-6)
    # swing foot at rest on the ground at the start (eq. 2.24), step length cyclic (2.25)
    foot0 = np.asarray(m.swing_foot(ss.x[0, :4], p=p)).reshape(-1)
    np.testing.assert_allclose(foot0, [-L, 0.0], atol=1e-7)
    np.testing.assert_allclose(m.swing_foot_velocity(ss.x[0, :4], ss.x[0, 4:], p=p), 0.0,
                               atol=1e-7)


def test_reintegration_reproduces_the_stored_solution(cli, gait_a):
    """The passive model integrated by SciPy follows the stored gait; verify --physics passes."""
    from bipedcli.optimize.slipsl.reintegrate import reintegration_errors

    err = reintegration_errors(gait_a.entry)
    assert err["element_error"] < 1e-3, err
    assert err["open_loop_error"] < 1e-2, err
    assert abs(err["touchdown_time_error"]) < 1e-3 and abs(err["liftoff_time_error"]) < 1e-3
    res = cli("--library", gait_a.root, "--json", "library", "verify", "--physics")
    assert res.exit_code == 0, (res.stdout, res.stderr)


def test_reintegration_check_catches_a_corrupted_gait(gait_a):
    """The check can fail: a gait whose parameters are altered no longer re-integrates."""
    from dataclasses import replace

    from bipedcli.optimize.slipsl.reintegrate import check_reintegration

    e = gait_a.entry
    p = e.array("p").copy()
    p[0] *= 1.03  # k0_ss 3 % stiffer
    arrays = dict(e.arrays)
    arrays["p"] = (p, e.unit("p"))
    assert check_reintegration(e) == []
    assert check_reintegration(replace(e, arrays=arrays))


def test_metrics_and_natural_trajectories(gait_a):
    m = slipsl()
    met = gait_a.out["metrics"]
    assert met["step_length"] == pytest.approx(0.25, abs=1e-8)
    assert met["avg_speed"] == pytest.approx(0.25 / (met["t_ss"] + met["t_ds"]), rel=1e-9)
    assert met["cot"] > 0 and met["x_com_monotonic"] is True
    for name in m.p_names:
        assert name in met
    # the stored entry has the natural trajectories table and the dense series
    for name in ("natural/ss_x_com", "natural/ss_state", "natural/ds_state", "t", "com"):
        assert name in gait_a.entry.arrays
    from bipedcli.optimize.slipsl.trajectory import natural_trajectory

    nat = natural_trajectory(gait_a.entry)
    p = gait_a.entry.array("p")[:8]
    xs = np.linspace(nat.x_start, nat.x_start + nat.L, 23)[1:-1]
    for xc in xs:
        phase, s, _ = nat(xc)
        got = float(m.com(s[:4], p=p)[0]) if phase == "ss" else s[0]
        assert got == pytest.approx(xc, abs=1e-10)
    # one step later: same state, positions shifted by the step length
    ph1, s1, t1 = nat(xs[3])
    ph2, s2, t2 = nat(xs[3] + nat.L)
    assert ph1 == ph2 and t1 == pytest.approx(t2)
    assert s2[0] == pytest.approx(s1[0] + nat.L) and s2[1:] == pytest.approx(s1[1:])


def test_second_request_is_a_cache_hit(cli, gait_a):
    before = snapshot(gait_a.root)
    res = cli("--library", gait_a.root, "--json", "optimize", "slipsl", "--step-length",
              "0.25", *NODES)
    assert res.exit_code == 0
    out = json.loads(res.stdout)
    assert out["cached"] is True and out["id"] == gait_a.out["id"]
    assert snapshot(gait_a.root) == before


def test_family_by_continuation(cli, tmp_path):
    root = tmp_path / "lib"
    res = cli("--library", root, "--json", "optimize", "slipsl", "--family",
              "step=0.25:0.29:0.02", *NODES)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    members = json.loads(res.stdout)["members"]
    assert [mm["value"] for mm in members] == [0.25, 0.27, 0.29]
    lib = open_library(root)
    prev = None
    for mm in members:
        assert mm["status"] == "ok"
        assert mm["metrics"]["step_length"] == pytest.approx(mm["value"], abs=1e-8)
        e = lib.get(mm["id"])
        assert "family:step_length=0.25:0.29" in e.tags
        assert e.spec["warm_start"] == prev  # each member starts from its neighbour
        prev = e.id
    # the warm-started members need far fewer iterations than the first
    its = [mm["solver"]["iterations"] for mm in members]
    assert max(its[1:]) < its[0]


@pytest.mark.parametrize("args", [
    ("--family", "speed=1.5:0.7:0.1"),
    ("--family", "speed=0.7:1.5:0"),
    ("--family", "speed=0.7:1.5:-0.1"),
    ("--family", "speed="),
    ("--family", "speed=0.7:x:0.1"),
    ("--family", "speed=0.7:1.5"),
    ("--family", "pace=0.7:1.5:0.1"),
    ("--family", "speed=0.05:0.3:0.1"),
    ("--family", "step=0.2,5"),
    ("--trajectory", "E"),
    ("--avg-speed", "9"),
    ("--step-length", "0"),
    ("--trajectory", "A", "--avg-speed", "1.0"),
    ("--trajectory", "A", "--set", "y_com=1:0"),
])
def test_bad_input_exits_2_with_one_line_and_changes_nothing(cli, tmp_path, args):
    root = tmp_path / "lib"
    res = cli("--library", root, "optimize", "slipsl", *args)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
    assert snapshot(root) == {}


def test_failed_solve_is_stored_and_exits_1(cli, tmp_path):
    root = tmp_path / "lib"
    args = ("--library", root, "--json", "optimize", "slipsl", "--trajectory", "A", *NODES,
            "--set", "max_iter=3")
    res = cli(*args)
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert out["status"] == "maxiter" and out["cached"] is False
    assert open_library(root).get(out["id"]).status == "maxiter"
    again = cli(*args)
    assert again.exit_code == 1 and json.loads(again.stdout)["cached"] is True


def test_warm_start_from_a_stored_gait(cli, gait_a):
    res = cli("--library", gait_a.root, "--json", "optimize", "slipsl", "--step-length", "0.26",
              *NODES, "--warm-start", gait_a.out["id"][:8])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    out = json.loads(res.stdout)
    assert out["status"] == "ok" and out["metrics"]["step_length"] == pytest.approx(0.26)
    assert out["solver"]["iterations"] < gait_a.out["solver"]["iterations"]
    e = open_library(gait_a.root).get(out["id"])
    assert e.spec["warm_start"] == gait_a.out["id"]
