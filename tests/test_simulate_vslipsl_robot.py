"""The Table 3.2 robot walking on VSLIP-SL's responses (thesis sections 3.2.2-3.2.3).

Gait A (shipped) is too fast for the robot within ±200 Nm (measured below: it needs about
440 Nm, and walks with a 500 Nm limit); the closed loop is
exercised on a slow SLIP-SL gait at the thesis's 0.31 m/s, optimized once per module
(``optimize slipsl --avg-speed 0.31 --set y_com_max=0.99``, about 3 s). The feet are
unilateral (the product default) unless a test says otherwise.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.store import open_library


@pytest.fixture(scope="module")
def slow(slipsl_gait_in_fresh_library) -> dict[str, object]:
    """A 0.31 m/s SLIP-SL gait in a fresh library (the robot can reach its CoM)."""
    return slipsl_gait_in_fresh_library("vslipsl_robot", "--avg-speed", "0.31", "--set",
                                        "y_com_max=0.99")


def _loop(lib: Path, gait: str, **settings: object):
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.simulate.vslipsl_robot import RobotLoop, RobotSettings

    ref = NaturalReference(result_from_entry(find_gait(open_library(lib), gait)))
    return RobotLoop(ref, RobotSettings(**settings))


#: The thesis as written where it is open: references jump at phase switches, the decoder's
#: minimum-norm qddot* (torso included), the template's lift-off rule, the natural swing foot
#: continued past the template's touch-down.
AS_WRITTEN = {"switch_blend": 0.0, "torso_acc": "min-norm", "liftoff": "template",
              "landing_speed": 0.0}


def _run(loop, duration: float, pushes: tuple[str, ...] = (), events: bool = False
         ) -> dict[str, object]:
    from bipedcli.simulate.pushes import parse_pushes
    from bipedcli.simulate.vslipsl_robot import robot_metrics

    run = loop.run(duration, parse_pushes(pushes))
    m = robot_metrics(loop, run)
    if events:
        m["events"] = run.events
    return m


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


def test_gait_a_falls_within_200nm_where_the_foot_force_check_finds_it(
        shipped_library: Path, tmp_library: Path) -> None:
    """Within ±200 Nm gait A falls after its first touch-down (0.12 s, a 0.08 m step; raw
    torques up to 4.8e3 Nm): the front foot is pulled in the integration step ending at
    0.198 s, between two control instants, and the run ends there (loop revision 2; the
    first loop went on from that truncated period and fell at the 0.202 s record)."""
    loop = _loop(tmp_library, "slipsl-A")
    m = _run(loop, 2.0, events=True)
    assert m["outcome"] == "fell"
    reason = str(m["fall_reason"])
    assert reason.startswith("front-foot normal force below zero in double stance at ")
    t_found = float(reason.rsplit(" at ", 1)[1].split()[0])
    assert m["t_end"] == pytest.approx(t_found, abs=1e-4)
    fall = [e for e in m["events"] if e["name"] == "fall"]
    assert len(fall) == 1 and fall[0]["t"] == pytest.approx(t_found, abs=1e-4)


def test_walks_on_gait_a_above_its_torque_needs(shipped_library: Path, tmp_library: Path
                                                ) -> None:
    """With the limit above the ~440 Nm gait A needs (500 Nm) the robot walks it at the
    template's speed without saturating; its ankle torque then puts the ZMP up to 0.8 m ahead
    of the ankle (no foot carries that; the thesis's run stays in [-0.10, 0.19] m)."""
    m = _run(_loop(tmp_library, "slipsl-A", torque_limit=500.0), 3.0)
    assert m["outcome"] == "walked", m["fall_reason"]
    assert m["steps"] >= 8
    assert abs(m["avg_speed"] - 0.72) < 0.02
    assert 400.0 < m["max_abs_u_raw"] < 500.0 and m["saturated_fraction"] == 0.0
    assert m["zmp_ss_max"] > 0.5


# ------------------------------------------------------------------ slow gait
def test_walks_with_unilateral_feet(slow: dict[str, object]) -> None:
    """Measured (4 s): 3 steps at 0.310 m/s, no torque above 200 Nm even before clipping
    (peak 153 Nm), single stance ZMP in [-0.022, 0.026] m, normal forces at least 62 N
    (rear/stance foot) and 150 N (front foot in double stance) after every integration
    step, joint tracking RMS 2e-4 rad."""
    loop = _loop(slow["lib"], slow["id"])
    assert loop.s.unilateral
    m = _run(loop, 4.0)
    assert m["outcome"] == "walked", m["fall_reason"]
    assert m["steps"] >= 3
    assert abs(m["avg_speed"] - 0.31) < 0.02
    assert m["max_abs_u_raw"] < 200.0
    assert m["saturated_fraction"] == 0.0
    assert -0.05 < m["zmp_ss_min"] < m["zmp_ss_max"] < 0.05
    assert not m["foot_pulled"]
    assert m["min_stance_normal_force"] > 30 and m["min_front_normal_force"] > 75
    assert m["tracking_rms"] < 1e-3
    assert m["max_abs_u_template_ss"] < 1e3  # responses small without a push (N/m)
    assert m["encode_calls"] > 1000 and m["decode_calls"] >= 4000


def test_as_written_falls_at_the_first_touch_down(slow: dict[str, object]) -> None:
    """Root cause of the touch-down falls. As written (AS_WRITTEN) the robot lands 4.6 mm
    before the template would, where the double stance reference is 0.015 m/s faster than
    its CoM: the joint-velocity error after the switch (up to 0.065 rad/s) times the
    double-stance PD asks for 620 Nm and pulls the front foot within 0.6 ms of the impact
    (measured: fall at 0.9413 s, min front-foot normal force -192 N). Held feet walk on but
    are pulled by up to -404 N at every touch-down."""
    m = _run(_loop(slow["lib"], slow["id"], **AS_WRITTEN), 1.5)
    assert m["outcome"] == "fell"
    assert "front-foot normal force" in m["fall_reason"]
    assert m["t_end"] < 0.95  # the first touch-down (0.9413 s), not the second (2.18 s)
    held = _run(_loop(slow["lib"], slow["id"], unilateral=False, **AS_WRITTEN), 2.3)
    assert held["outcome"] == "walked" and held["steps"] == 2
    assert held["min_front_normal_force"] < -300 and held["max_abs_u_raw"] > 500
    # each choice alone: continuity of the references suffices on this gait
    blend = _run(_loop(slow["lib"], slow["id"], **{**AS_WRITTEN, "switch_blend": 0.1}), 2.3)
    assert blend["outcome"] == "walked" and blend["max_abs_u_raw"] < 200


def test_consistent_torso_acceleration(slow: dict[str, object]) -> None:
    """torso_acc="consistent": thetaddot5* = 0 and the four kinematic rows of eq. 3.33 are
    unchanged; the decoder's minimum-norm qddot* has a torso component of ~4 rad/s^2."""
    from bipedcli.simulate.vslipsl_robot import SS

    out = {}
    for mode in ("consistent", "min-norm"):
        loop = _loop(slow["lib"], slow["id"], torso_acc=mode)
        x = loop.initial_state()
        out[mode] = loop.references(SS, x)
        J = np.asarray(loop._jac.fast(out[mode][:5])).reshape(4, 5)
        out[mode + "_rows"] = J @ out[mode][10:]
    np.testing.assert_allclose(out["consistent"][:10], out["min-norm"][:10], atol=1e-9)
    assert abs(out["consistent"][14]) < 1e-9 and abs(out["min-norm"][14]) > 1.0
    np.testing.assert_allclose(out["consistent_rows"], out["min-norm_rows"], atol=1e-8)


def test_switch_blend_is_continuous(slow: dict[str, object]) -> None:
    """At a switch the blended references equal the robot's state; after switch_blend they
    are the raw references; in between the blend's qdot* and qddot* are the derivatives of
    its q* and qdot* (raw references held constant)."""
    loop = _loop(slow["lib"], slow["id"])
    T = loop.s.switch_blend
    rng = np.random.default_rng(1)
    loop._ref_k = rng.normal(0, 0.3, 15)
    loop._ref_k[5:] = 0.0  # hold q* constant: the blend alone moves it
    loop._t_k = 1.0
    x = rng.normal(0, 0.3, 10)
    loop._blend = (1.0, x[:5] - loop._ref_k[:5], x[5:] - loop._ref_k[5:10])
    w = np.zeros(2)
    P0 = loop._set_P(1.0, w).copy()
    np.testing.assert_allclose(P0[:10], x, atol=1e-12)
    np.testing.assert_allclose(loop._set_P(1.0 + T, w)[:15], loop._ref_k, atol=1e-12)
    tm, dt = 1.0 + 0.37 * T, 1e-6
    Pm, Pp = loop._set_P(tm - dt, w).copy(), loop._set_P(tm + dt, w).copy()
    Pc = loop._set_P(tm, w).copy()
    np.testing.assert_allclose((Pp[:5] - Pm[:5]) / (2 * dt), Pc[5:10], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose((Pp[5:10] - Pm[5:10]) / (2 * dt), Pc[10:15], rtol=1e-5,
                               atol=1e-5)


def test_unloaded_rear_foot_lifts_off(slow: dict[str, object]) -> None:
    """Without the template responses (eq. 3.35) the rear foot unloads 4 ms before the CoM
    reaches L0_ds: with liftoff="template" that is a fall (1.251 s), with the default
    ("first") it is the lift-off."""
    m = _run(_loop(slow["lib"], slow["id"], template_response=False, liftoff="template"), 1.5)
    assert m["outcome"] == "fell" and "stance-foot normal force" in m["fall_reason"]
    m = _run(_loop(slow["lib"], slow["id"], template_response=False), 1.5, events=True)
    assert m["outcome"] == "walked", m["fall_reason"]
    causes = [e["cause"] for e in m["events"] if e["name"] == "liftoff"]
    assert causes == ["rear foot unloaded"]


def test_late_swing_foot_is_lowered(slow: dict[str, object]) -> None:
    """The natural swing foot meets the ground tangentially (vertical speed +3 mm/s at the
    template's touch-down), so after a +50 N push the robot's foot hovers 0.1-1 mm above
    the ground past the template's touch-down and never lands: with landing_speed=0 a fall
    (measured 3.79 s, stance foot unloaded); by default the foot target descends at
    0.05 m/s once the template has passed its touch-down and the robot walks on."""
    push = ("2.55:2.65:50:0",)
    m = _run(_loop(slow["lib"], slow["id"], landing_speed=0.0), 5.0, push)
    assert m["outcome"] == "fell" and m["steps"] == 2
    m = _run(_loop(slow["lib"], slow["id"]), 5.0, push)
    assert m["outcome"] == "walked", m["fall_reason"]
    assert m["steps"] == 4 and not m["foot_pulled"]


def test_push_survived_with_responses_compared_without(slow: dict[str, object]) -> None:
    """[-100, 0] N at the hip for 0.1 s early in a single stance (as 10.0 s is in the
    thesis's run, here at 2.55 s): survived with and without the template responses; without
    them (eq. 3.35) the torques saturate more and the feet come closer to lifting (measured:
    saturated 0.4 % vs 2.1 % of the control instants, raw torque peak 275 vs 416 Nm, min
    stance-foot normal force 62 vs 15 N)."""
    push = ("2.55:2.65:-100:0",)
    on = _run(_loop(slow["lib"], slow["id"]), 5.0, push)
    off = _run(_loop(slow["lib"], slow["id"], template_response=False), 5.0, push)
    assert on["outcome"] == "walked", on["fall_reason"]
    assert off["outcome"] == "walked", off["fall_reason"]
    assert not on["foot_pulled"] and not off["foot_pulled"]
    assert off["min_stance_normal_force"] < on["min_stance_normal_force"]
    assert off["saturated_fraction"] > on["saturated_fraction"]
    assert off["max_abs_u_raw"] > on["max_abs_u_raw"]


def test_settings_are_validated() -> None:
    from bipedcli.errors import InputError
    from bipedcli.simulate.vslipsl_robot import RobotSettings

    for bad in ({"torso_acc": "zero"}, {"liftoff": "early"}, {"switch_blend": -0.1},
                {"landing_speed": float("nan")}):
        with pytest.raises(InputError):
            RobotSettings(**bad)
    d = RobotSettings().describe()
    assert d["switch_blend"] == 0.1 and d["torso_acc"] == "consistent"
    assert d["liftoff"] == "first" and d["unilateral"] is True
    assert d["landing_speed"] == 0.05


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
