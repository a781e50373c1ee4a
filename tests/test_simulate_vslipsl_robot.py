"""The Table 3.2 robot walking on VSLIP-SL's responses (thesis sections 3.2.2-3.2.3).

Gait A (shipped) is too fast for the robot within ±200 Nm (measured below); the closed loop is
exercised on a slow SLIP-SL gait at the thesis's 0.31 m/s, optimized once per module
(``optimize slipsl --avg-speed 0.31 --set y_com_max=0.99``, about 3 s).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bipedcli.store import open_library


@pytest.fixture(scope="module")
def slow(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """A 0.31 m/s SLIP-SL gait in a fresh library (the robot can reach its CoM)."""
    from bipedcli.cli.app import app

    root = tmp_path_factory.mktemp("vslipsl_robot")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(root / "home"))
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(root / "cache")))
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        res = CliRunner().invoke(app, ["--library", str(root / "lib"), "--json", "optimize",
                                       "slipsl", "--avg-speed", "0.31", "--set",
                                       "y_com_max=0.99"], catch_exceptions=False)
        assert res.exit_code == 0, res.output
        gid = json.loads(res.stdout)["id"]
    return {"lib": root / "lib", "id": gid, "cache": root / "cache"}


def _loop(lib: Path, gait: str, **settings: object):
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.runs import find_gait
    from bipedcli.simulate.vslipsl_robot import RobotLoop, RobotSettings

    ref = NaturalReference(result_from_entry(find_gait(open_library(lib), gait)))
    # the machinery tests hold the feet bilaterally (the product default is unilateral)
    settings.setdefault("unilateral", False)
    return RobotLoop(ref, RobotSettings(**settings))


def _run(loop, duration: float, pushes: tuple[str, ...] = ()) -> dict[str, object]:
    from bipedcli.simulate.pushes import parse_pushes
    from bipedcli.simulate.vslipsl_robot import robot_metrics

    run = loop.run(duration, parse_pushes(pushes))
    return robot_metrics(loop, run)


# ------------------------------------------------------------------ control law
def test_joint_fl_linearizes_both_phases() -> None:
    """Eqs. 3.21-3.22 give qddot = qddot_ss*; eqs. 3.25-3.28 give qddot_a = qddot_ds* with
    the front foot held (below the torque limit)."""
    from bipedcli.control import joint_fl
    from bipedcli.models import five_link

    model = five_link(preset="table_3_2", actuation="full")
    f = joint_fl.build_joint_fl(model)
    rng = np.random.default_rng(3)
    q = np.array([0.25, -0.35, -0.2, 0.3, 0.05])
    qd = rng.normal(0, 0.3, 5)
    P = joint_fl.pack_p(u_max=1e6)
    P[0:5] = q + rng.normal(0, 0.01, 5)
    P[5:10] = qd + rng.normal(0, 0.05, 5)
    P[10:15] = rng.normal(0, 2.0, 5)
    kp, kd = np.array(joint_fl.TABLE_3_3_KP), np.array(joint_fl.TABLE_3_3_KD)
    want = P[10:15] + kp * (P[0:5] - q) + kd * (P[5:10] - qd)
    x = np.concatenate([q, qd])
    qdd = np.asarray(f["ss"](x, P)[0]).ravel()[5:]
    np.testing.assert_allclose(qdd, want, atol=1e-8)
    # double stance: the swing foot's velocity must be zero (a consistent state)
    J = np.asarray(model.swing_foot_jacobian(q))
    qa = rng.normal(0, 0.3, 3)
    top = np.linalg.solve(J[:, :2], -J[:, 2:] @ np.concatenate([qa[:2], [qa[2]]]))
    qd_ds = np.concatenate([top, qa])
    np.testing.assert_allclose(J @ qd_ds, 0, atol=1e-12)
    x = np.concatenate([q, qd_ds])
    out = f["ds"](x, P)
    qdd = np.asarray(out[0]).ravel()[5:]
    want_a = P[12:15] + kp[2:] * (P[2:5] - q[2:]) + kd[2:] * (P[7:10] - qd_ds[2:])  # eq. 3.27
    np.testing.assert_allclose(qdd[2:], want_a, atol=1e-7)
    jd = np.asarray(model.swing_foot_jdotqdot(q, qd_ds)).ravel()
    np.testing.assert_allclose(J @ qdd + jd, 0, atol=1e-8)  # front foot stays on the ground


# ------------------------------------------------------------------ gait A
def test_gait_a_nominal_torques_exceed_the_limit(shipped_library: Path, tmp_library: Path
                                                 ) -> None:
    """Gait A (0.72 m/s, 0.157 s single stance) needs about 440 Nm at the ankle on its own
    natural trajectory (inverse dynamics of the decoded q*, qdot*, qddot*): > 200 Nm."""
    from bipedcli.simulate.vslipsl_robot import natural_state

    loop = _loop(tmp_library, "slipsl-A")
    ref = loop.ref
    m = loop.model
    peak = np.zeros(5)
    for xm in np.linspace(ref.ss_path.lo, ref.ss_path.hi, 25):
        z = natural_state(ref.ss_path, xm)
        q, qd, qdd = loop.ed.decode(z[:4], z[4:])
        u = np.linalg.solve(m.input_matrix(q), m.mass_matrix(q) @ qdd + m.bias(q, qd))
        peak = np.maximum(peak, np.abs(u))
    assert peak.max() > 300.0, peak


@pytest.mark.xfail(strict=True, reason="gait A is too fast for the Table 3.2 robot within "
                   "±200 Nm: measured a fall at 0.43 s (decoder out of reach after a touch-down "
                   "at 0.12 s with 0.08 m step; 67 % of the samples saturated, raw torques "
                   "up to 4.8e3 Nm)")
def test_walks_on_gait_a(shipped_library: Path, tmp_library: Path) -> None:
    m = _run(_loop(tmp_library, "slipsl-A"), 2.0)
    assert m["outcome"] == "walked"


# ------------------------------------------------------------------ slow gait
def test_walks_on_slow_gait_within_limits(slow: dict[str, object]) -> None:
    """Measured (4 s): walks 3 steps at 0.31 m/s, single stance ZMP within [-0.14, 0.11] m,
    torques saturated on < 1 % of the control instants (right after touch-downs)."""
    m = _run(_loop(slow["lib"], slow["id"]), 4.0)
    assert m["outcome"] == "walked", m["fall_reason"]
    assert m["steps"] >= 3
    assert abs(m["avg_speed"] - 0.31) < 0.03
    assert m["max_abs_u"] <= 200.0 + 1e-9
    assert m["saturated_fraction"] < 0.01
    assert -0.2 < m["zmp_ss_min"] < m["zmp_ss_max"] < 0.2
    assert m["min_stance_normal_force"] > 0
    assert m["max_abs_u_template_ss"] < 1e3  # responses small without a push (N/m)
    assert m["encode_calls"] > 1000 and m["decode_calls"] >= 4000


def test_unilateral_feet_fall_at_a_touch_down(slow: dict[str, object]) -> None:
    """With unilateral feet the front foot is pulled right after the second touch-down
    (measured: 2.185 s): the velocity PD of eq. 3.27 after the impact (Kd4 = 310) asks for
    ~1000 Nm of which the min-norm distribution (W = I, eq. 3.28) pulls on the front foot."""
    m = _run(_loop(slow["lib"], slow["id"], unilateral=True), 4.0)
    assert m["outcome"] == "fell"
    assert "front-foot normal force" in m["fall_reason"]


def test_push_survived_with_responses_compared_without(slow: dict[str, object]) -> None:
    """[-100, 0] N at the hip for 0.1 s early in a single stance (as 10.0 s is in the
    thesis's run, here at 2.55 s): survived with the template responses; without them
    (eq. 3.35) also survived but with more saturation and the rear foot pulled (measured
    saturated 0.5 % vs 2.4 %, raw torque peak 1.2e3 vs 2.1e3 Nm, min stance-foot normal
    force +58 N vs -113 N)."""
    push = ("2.55:2.65:-100:0",)
    on = _run(_loop(slow["lib"], slow["id"]), 5.0, push)
    off = _run(_loop(slow["lib"], slow["id"], template_response=False), 5.0, push)
    assert on["outcome"] == "walked", on["fall_reason"]
    assert on["min_stance_normal_force"] > 0
    assert off["min_stance_normal_force"] < on["min_stance_normal_force"]
    assert off["saturated_fraction"] > on["saturated_fraction"]


# ------------------------------------------------------------------ CLI
def test_cli_stores_a_run_entry(slow: dict[str, object], run_cli) -> None:
    lib = str(slow["lib"])
    args = ("--library", lib, "--json", "simulate", slow["id"][:12], "--controller",
            "vslipsl", "--duration", "1.5", "--push", "1.0:1.05:-20:0")
    res = run_cli(*args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["subkind"] == "vslipsl-robot" and not out["cached"]
    m = out["metrics"]
    for k in ("outcome", "steps", "avg_speed", "cot", "zmp_min", "zmp_max", "encode_mean_s",
              "encode_max_s", "decode_mean_s", "decode_max_s"):
        assert k in m
    e = open_library(lib).get(out["id"])
    assert e.spec["controller"]["template_response"] is True
    assert e.array("u").shape == (e.array("t").size, 5) and e.unit("u") == "Nm"
    again = json.loads(run_cli(*args).stdout)
    assert again["cached"] and again["id"] == out["id"]
    off = json.loads(run_cli(*args, "--no-template-response").stdout)
    assert off["id"] != out["id"] and off["spec"]["controller"]["template_response"] is False
    assert out["spec"]["feet"] == "unilateral"
    held = json.loads(run_cli(*args, "--bilateral-feet").stdout)
    assert held["spec"]["feet"] == "bilateral" and held["id"] != out["id"]


@pytest.mark.parametrize("extra", [
    ("--controller", "phase", "--no-template-response"),
    ("--controller", "vslipsl", "--terrain", "rough", "--delta", "0.02"),
    ("--controller", "vslipsl", "--gains", "1,2"),
    ("--controller", "vslipsl", "--push", "1.0:0.5:-100:0"),
    ("--controller", "vslipsl", "--duration", "-1"),
    ("--controller", "vslipsl", "--weights", "1,1,1"),
    ("--model", "vslipsl", "--no-template-response"),
    ("--controller", "phase", "--bilateral-feet"),
])
def test_cli_rejects_bad_options(shipped_library: Path, tmp_library: Path, run_cli,
                                 extra: tuple[str, ...]) -> None:
    res = run_cli("--library", str(tmp_library), "simulate", "slipsl-A", *extra)
    assert res.exit_code == 2, res.output
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


def test_decode_split_targets(shipped_library: Path, tmp_library: Path) -> None:
    """decode_split: CoM/swing foot positions and velocities of the reference state,
    accelerations of the template at the other state with its inputs (eq. 3.33)."""
    from bipedcli.simulate.vslipsl_robot import natural_state

    loop = _loop(tmp_library, "slipsl-A")
    ed, ref = loop.ed, loop.ref
    z = natural_state(ref.ss_path, 0.5 * (ref.ss_path.lo + ref.ss_path.hi))
    zb = z + np.array([1e-3, -2e-3, 1e-2, 3e-3, 0.02, -0.01, 0.05, 0.02])
    u = np.array([500.0, 10.0, -50.0])
    q, qd, qdd = ed.decode_split(z[:4], z[4:], zb[:4], zb[4:], u)
    q1, qd1, qdd1 = ed.decode(z[:4], z[4:], u)
    np.testing.assert_allclose(q, q1, atol=1e-10)
    np.testing.assert_allclose(qd, qd1, atol=1e-10)
    _, _, J, jd = ed._robot(q, qd)
    acc_t = ed._tmpl(zb[:4], zb[4:], u)[3]
    np.testing.assert_allclose(J @ qdd + jd, acc_t, atol=1e-8)
    assert np.max(np.abs(qdd - qdd1)) > 1e-3  # the other state's accelerations differ
