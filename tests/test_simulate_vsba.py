"""Chapter 7: the Table 7.1 point-foot robot with variable-stiffness biarticular springs on
VSLIP-SL (``bipedcli simulate <slipsl gait> --controller vs-ba``).

The closed loop runs on a slow SLIP-SL gait (0.33 m/s, step length <= 0.3 m, so that the
Table 7.1 robot can reach the template's CoM and swing foot), optimized once per module
(``optimize slipsl --avg-speed 0.33 --set step_length_max=0.3``, a few seconds). Of the ten
gaits measured (docs/vsba.md) it is the one the robot walks longest on.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.errors import InputError
from bipedcli.store import open_library


@pytest.fixture(scope="module")
def slow(slipsl_gait_in_fresh_library) -> dict[str, object]:
    """A 0.33 m/s SLIP-SL gait with step length <= 0.3 m in a fresh library."""
    return slipsl_gait_in_fresh_library("vsba", "--avg-speed", "0.33", "--set",
                                        "step_length_max=0.3")


#: The settings the measurements of the tests below were made with (the package defaults
#: until issue 17): fl double stance with contact limits, physical (unilateral) stance foot,
#: 0.1 s reference blend, strict decoder, no upper stiffness bound. The package defaults are
#: now the thesis's controller (eq. 7.21 PD, pinned stance foot, no blend; ``_thesis_loop``).
LEGACY: dict[str, object] = {"ds_control": "fl", "contact": True, "unilateral": True,
                             "switch_blend": 0.1, "decoder_tolerance": 0.0,
                             "stiffness_max": float("inf")}
#: The thesis's laws (eq. 7.21's PD in double stance, no contact limits) with the LEGACY
#: feet, blend and decoder.
AS_WRITTEN: dict[str, object] = {"ds_control": "pd", "contact": False}


def _loop(lib: Path, gait: str, **settings: object):
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.simulate.vsba_robot import VSBALoop, VSBASettings

    ref = NaturalReference(result_from_entry(find_gait(open_library(lib), gait)))
    return VSBALoop(ref, VSBASettings(**{**LEGACY, **settings}))


def _thesis_loop(lib: Path, gait: str, **settings: object):
    """A loop with the package defaults (the thesis's controller) unless overridden."""
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.simulate.vsba_robot import VSBALoop, VSBASettings

    ref = NaturalReference(result_from_entry(find_gait(open_library(lib), gait)))
    return VSBALoop(ref, VSBASettings(**settings))


def _state(model, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = np.array([0.15, -0.2, -0.3, 0.1, 0.05]) + rng.normal(0, 0.05, 5)
    return q, rng.normal(0, 0.5, 5)


# ------------------------------------------------------------------ model and control law
def test_spring_torques_are_joint_torques() -> None:
    """Eq. 7.6: the biarticular springs act between links, so their generalized forces lie
    in the range of S and give the unactuated ankle nothing (the thesis's zero first row);
    and tau = -dU/dq with the stiffness kappa + u_ba."""
    from bipedcli.control import vs_ba

    m = vs_ba.robot()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, _ = _state(m, rng)
        u = np.concatenate([np.zeros(4), rng.uniform(-5e4, 2e5, 2)])
        tau = np.asarray(m.spring_torque(q, u)).ravel()
        S = np.asarray(m.input_matrix(q))[:, :4]
        a, *_ = np.linalg.lstsq(S, tau, rcond=None)
        np.testing.assert_allclose(S @ a, tau, atol=1e-9)
        # energy of eq. 4.7 with kappa + u: tau = -dU/dq by finite differences
        r_k = m.params["r_h"] / m.params["r"]

        def U(qq: np.ndarray, u: np.ndarray = u, r_k: float = r_k) -> float:
            ph = np.asarray(m.joint_angles(qq)).ravel()
            dl_st = m.params["r"] * ph[4] - ph[1]
            dl_sw = m.params["r"] * ph[2] - ph[3]
            return 0.5 * r_k**2 * ((75e3 + u[4]) * dl_st**2 + (75e3 + u[5]) * dl_sw**2)

        g = np.array([(U(q + 1e-6 * e) - U(q - 1e-6 * e)) / 2e-6 for e in np.eye(5)])
        np.testing.assert_allclose(tau, -g, atol=1e-5 * max(1.0, np.abs(g).max()))
        assert abs(tau[0] - (-g[0])) < 1e-6 and np.abs(tau).max() > 1.0


def test_single_stance_law_linearizes_whatever_the_springs() -> None:
    """Eq. 7.18: T qddot = v exactly, for any stiffness input (the spring torques are
    compensated): the accelerations do not depend on u_ba, the torques do."""
    from bipedcli.control import vs_ba

    m = vs_ba.robot()
    f = vs_ba.build_vsba(m)
    rng = np.random.default_rng(2)
    q, qd = _state(m, rng)
    P = vs_ba.pack_p(u_max=1e9)
    P[0:5] = q + rng.normal(0, 0.02, 5)
    P[5:10] = qd + rng.normal(0, 0.1, 5)
    x = np.concatenate([q, qd])
    T = np.asarray(m.input_matrix(q))[:, :4].T  # actuated joint angles: T = S^T
    v = vs_ba.KP * T @ (P[0:5] - q) + vs_ba.KD * T @ (P[5:10] - qd)
    outs = []
    for u_ba in ([0.0, 0.0], [2e5, -3e4]):
        P[13:15] = u_ba
        o = [np.asarray(a).ravel() for a in f["ss"](x, P)]
        np.testing.assert_allclose(T @ o[0][5:], v, atol=1e-8)
        outs.append(o)
    np.testing.assert_allclose(outs[0][0], outs[1][0], atol=1e-8)  # same accelerations
    assert np.max(np.abs(outs[0][1] - outs[1][1])) > 1.0  # different torques, Nm


def test_double_stance_law_is_pd_and_holds_the_rear_foot() -> None:
    """Eq. 7.21 u = v; eqs. 7.15-7.17 keep the rear foot's acceleration zero and agree with
    the model's own double-stance function (push zero)."""
    from bipedcli.control import vs_ba

    m = vs_ba.robot()
    f = vs_ba.build_vsba(m)
    rng = np.random.default_rng(3)
    q, qd = _state(m, rng)
    J = np.asarray(m.swing_foot_jacobian(q))
    N = np.linalg.svd(J)[2][2:].T  # velocities that keep the rear foot at rest
    qd = N @ rng.normal(0, 0.5, 3)
    P = vs_ba.pack_p(u_max=1e9)
    P[0:5] = q + rng.normal(0, 0.02, 5)
    P[5:10] = qd + rng.normal(0, 0.1, 5)
    P[13:15] = [5e4, -2e4]
    x = np.concatenate([q, qd])
    xdot, u, *_rest = [np.asarray(a).ravel() for a in f["ds"](x, P)]
    lam = np.asarray(f["ds"](x, P)[5]).ravel()
    T = np.asarray(m.input_matrix(q))[:, :4].T
    np.testing.assert_allclose(u, vs_ba.KP * T @ (P[0:5] - q) + vs_ba.KD * T @ (P[5:10] - qd),
                               atol=1e-9)
    jd = np.asarray(m.swing_foot_jdotqdot(q, qd)).ravel()
    np.testing.assert_allclose(J @ xdot[5:] + jd, 0.0, atol=1e-8)
    qdd_m, lam_m = m.double_stance(q, qd, np.concatenate([u, P[13:15]]))
    np.testing.assert_allclose(xdot[5:], np.asarray(qdd_m).ravel(), atol=1e-7)
    np.testing.assert_allclose(lam, np.asarray(lam_m).ravel(), atol=1e-6)


def test_energy_ratios_and_stiffness_law() -> None:
    """Eqs. 7.27-7.36: p = 1 without template response; the stance ratio is 1 + u1/k0 (the
    deflection cancels); the guard sends p to 1 as the springs relax; the two readings of
    eq. 7.36; a stiffness never below zero."""
    from bipedcli.control import vs_ba
    from bipedcli.errors import InputError
    from bipedcli.models import vslipsl

    tm = vslipsl()
    p_t = np.asarray(tm.p_default, dtype=float)
    names = list(tm.p_names)
    k0, L0 = p_t[names.index("k0_ss")], p_t[names.index("L0_ss")]
    qbar = np.array([0.05, L0 - 0.04, p_t[names.index("theta0")] + 0.1,
                     p_t[names.index("r0")] + 0.02])
    p_st, p_sw, _ = vs_ba.energy_ratios_ss(tm, p_t, qbar, np.zeros(3))
    assert p_st == pytest.approx(1.0) and p_sw == pytest.approx(1.0)
    p_st, p_sw, pe = vs_ba.energy_ratios_ss(tm, p_t, qbar, np.array([0.2 * k0, 0.0, 0.0]),
                                            eps=0.0)
    assert pe["pe_st_var"] == pytest.approx(1.2 * pe["pe_st_nom"]) and pe["pe_st_nom"] > 1.0
    assert p_st == pytest.approx(1.2) and p_sw == pytest.approx(1.0)
    # springs at their free lengths: no energy, the guard gives p = 1
    relaxed = np.array([0.0, L0, p_t[names.index("theta0")], p_t[names.index("r0")]])
    p_st, p_sw, _ = vs_ba.energy_ratios_ss(tm, p_t, relaxed, np.array([1e4, 1e3, 1e3]))
    assert (p_st, p_sw) == (pytest.approx(1.0), pytest.approx(1.0))
    kd = p_t[names.index("k0_ds")]
    com = np.array([0.15, 0.95])
    p_st, p_sw, _ = vs_ba.energy_ratios_ds(tm, p_t, com, np.array([0.3, 0.0]),
                                           np.array([0.5 * kd, -0.25 * kd]), eps=0.0)
    assert p_st == pytest.approx(1.5) and p_sw == pytest.approx(0.75)
    np.testing.assert_allclose(vs_ba.stiffness_inputs(1.0, 1.0), [0.0, 0.0])
    np.testing.assert_allclose(vs_ba.stiffness_inputs(1.0, 1.0, "literal"),
                               [0.5 * 75e3, 0.5 * 75e3])
    np.testing.assert_allclose(vs_ba.stiffness_inputs(3.0, -5.0), [75e3, -75e3])
    with pytest.raises(InputError, match="stiffness law"):
        vs_ba.stiffness_inputs(1.0, 1.0, "bogus")


def test_defaults_are_the_thesis_controller() -> None:
    """Chapter 7's stated laws are the defaults (eqs. 7.18, 7.21, 7.36, 7.37; section 7.1.2's
    pinned stance foot; references not blended); the readings of what it leaves open are
    named settings."""
    from bipedcli.simulate.vsba_robot import VSBASettings

    s = VSBASettings()
    assert (s.ds_control, s.contact, s.unilateral, s.switch_blend) == ("pd", False, False, 0.0)
    assert (s.kp, s.kd, s.c, s.kappa, s.r) == (1000.0, 75.0, 0.5, 75e3, 2.0)
    assert s.stiffness_max == 150e3 and s.decoder_tolerance == 0.01
    assert s.torque_limit == 200.0 and s.liftoff == "template"
    for bad in ({"stiffness_max": -1.0}, {"decoder_tolerance": float("nan")}):
        with pytest.raises(InputError):
            VSBASettings(**bad)


def test_stiffness_stays_in_the_physical_range() -> None:
    """kappa + u_ba in [0, k_max] whatever the energy ratio (eq. 7.36 itself is unbounded)."""
    from bipedcli.control import vs_ba

    for law in vs_ba.STIFFNESS_LAWS:
        for p in (-1e6, -3.0, 0.0, 1.0, 1.7, 40.0, 1e6):
            u = vs_ba.stiffness_inputs(p, p, law)
            assert np.all(75e3 + u >= 0.0) and np.all(75e3 + u <= 150e3 + 1e-9)
    np.testing.assert_allclose(vs_ba.stiffness_inputs(40.0, -40.0), [75e3, -75e3])
    np.testing.assert_allclose(vs_ba.stiffness_inputs(1.5, 0.8), [0.25 * 75e3, -0.1 * 75e3])
    np.testing.assert_allclose(vs_ba.stiffness_inputs(40.0, 1.0, k_max=float("inf")),
                               [19.5 * 75e3, 0.0])
    np.testing.assert_allclose(vs_ba.stiffness_inputs(40.0, 1.0, k_max=100e3), [25e3, 0.0])
    with pytest.raises(InputError):
        vs_ba.stiffness_inputs(1.0, 1.0, k_max=-1.0)


def test_decoder_failure_handling() -> None:
    """``decoder_accept``: an unreachable target fails the strict decoder; with a tolerance
    above its least-squares residual it is used (and counted), below it it still fails."""
    from bipedcli.control import vs_ba
    from bipedcli.control.encdec import EncoderDecoder
    from bipedcli.errors import JobFailedError

    m = vs_ba.robot()
    z, zd, feet = np.array([0.1, 0.93]), np.zeros(2), np.array([0.0, -0.3])
    far = np.array([-1.9, 0.0])  # rear foot beyond the legs' reach (0.96 m each)
    with pytest.raises(JobFailedError, match="decoder did not converge"):
        EncoderDecoder(m).decode_ds(z, zd, feet, far)
    loose = EncoderDecoder(m, decoder_accept=10.0)
    q, _, _ = loose.decode_ds(z, zd, feet, far)
    r = loose.decoder_residual_max
    assert loose.decoder_inexact == 1 and 1e-3 < r < 10.0 and np.all(np.isfinite(q))
    with pytest.raises(JobFailedError):
        EncoderDecoder(m, decoder_accept=0.5 * r).decode_ds(z, zd, feet, far)
    ok = EncoderDecoder(m, decoder_accept=10.0)
    ok.decode_ds(z, zd, feet, np.array([-0.3, 0.0]))  # reachable: exact, not counted
    assert ok.decoder_inexact == 0 and ok.decoder_residual_max < 1e-9


# ------------------------------------------------------------------ closed loop
def test_pinned_stance_foot_force_is_reported(slow: dict[str, object]) -> None:
    """With the defaults (the thesis's controller, stance foot pinned) the pull of the landed
    foot right after the first impact (0.519 s; the references jump to eq. 7.21's PD) is not
    a fall but is reported: ``stance_pull_time``, ``min_stance_normal_force`` < 0, while the
    same run on unilateral feet falls there."""
    from bipedcli.simulate.vsba_robot import vsba_metrics

    loop = _thesis_loop(slow["lib"], slow["id"])
    run = loop.run(0.6)
    m = vsba_metrics(loop, run)
    assert m["outcome"] == "walked" and m["steps"] == 1
    assert m["stance_pull_time"] == pytest.approx(0.519, abs=2e-3)
    assert m["min_stance_normal_force"] < 0.0 and 0 <= m["stance_pull_fraction"] < 0.05
    assert 0.0 <= m["stiffness_min"] <= m["stiffness_max"] <= 150e3
    loop = _thesis_loop(slow["lib"], slow["id"], unilateral=True)
    m = vsba_metrics(loop, loop.run(0.6))
    assert m["outcome"] == "fell" and "stance-foot normal force below zero at 0.519" in (
        m["fall_reason"])


def test_first_single_stance_does_not_depend_on_stiffness(slow: dict[str, object]) -> None:
    """Consequence of eq. 7.18: before the first touch-down (0.52 s on this gait) the motion
    is identical with and without the stiffness controller; only the torques differ."""
    from bipedcli.simulate.pushes import parse_pushes

    on = _loop(slow["lib"], slow["id"], **AS_WRITTEN).run(0.5, parse_pushes(()))
    off = _loop(slow["lib"], slow["id"], stiffness_control=False, **AS_WRITTEN).run(
        0.5, parse_pushes(()))
    assert on.walked and off.walked
    assert not any(e["name"] == "touchdown" for e in on.events)
    np.testing.assert_allclose(on.samples["x"], off.samples["x"], atol=1e-7)
    assert np.abs(on.samples["u_ba"]).max() > 1e3 and np.abs(off.samples["u_ba"]).max() == 0
    assert np.abs(on.samples["u"] - off.samples["u"]).max() > 1.0


def test_walks_three_steps_with_physical_contacts(slow: dict[str, object]) -> None:
    """Measured (3 s, default settings: fl double stance, contact limits): 3 steps at
    0.35 m/s, torques below 141 Nm, the rear foot held on the ground in double stance with at
    least the 10 N floor until it leaves, the stance foot pressed by at least 10 N after every
    integration step, impact then relabelling at every touch-down."""
    from bipedcli.simulate.vsba_robot import vsba_metrics

    loop = _loop(slow["lib"], slow["id"])
    run = loop.run(3.0)
    m = vsba_metrics(loop, run)
    assert m["outcome"] == "walked", m["fall_reason"]
    assert m["steps"] >= 3 and m["double_stances"] >= 3
    assert abs(m["avg_speed"] - 0.33) < 0.03
    assert m["max_abs_u"] <= 200.0 and m["saturated_fraction"] == 0.0
    assert m["min_stance_normal_force"] >= 10.0 - 1e-6 and loop.min_normal_force >= 10.0 - 1e-6
    smp = run.samples
    ds = smp["mode"] == 1
    assert np.all(np.abs(smp["swing_foot"][ds, 1]) < 1e-6)  # rear foot on the ground
    assert np.all(smp["lam"][ds, 1] >= 10.0 - 1e-6)  # and pressed by the contact floor
    names = [e["name"] for e in run.events]
    assert names[:3] == ["touchdown", "control_liftoff", "liftoff"]
    for e in run.events:
        if e["name"] == "touchdown":  # relabelled: the landed foot is the new stance foot
            i = int(np.searchsorted(smp["t"], e["t"]))
            assert smp["stance"][i] == pytest.approx(e["x"])
            assert smp["swing_foot"][i, 0] < smp["stance"][i]
    assert m["u_ba_sw_max"] > m["u_ba_sw_min"]  # the stiffness inputs move


def test_foot_forces_checked_between_control_instants(slow: dict[str, object]) -> None:
    """As written (references jump at the switches, ``switch_blend = 0``) the landed foot is
    pulled right after the first impact (-0.25 N at 0.5191 s): a fall, found by the check
    after every integration step and event. At the 1 ms control instants the force is
    positive again (31.8 N at 0.520 s): with held feet the run goes on and the pull is only
    in ``min_stance_normal_force``."""
    from bipedcli.simulate.vsba_robot import vsba_metrics

    loop = _loop(slow["lib"], slow["id"], switch_blend=0.0, **AS_WRITTEN)
    run = loop.run(0.6)
    m = vsba_metrics(loop, run)
    td = [e for e in run.events if e["name"] == "touchdown"]
    assert m["outcome"] == "fell" and len(td) == 1
    assert "stance-foot normal force below zero at 0.519" in m["fall_reason"]
    assert m["fall_time"] == pytest.approx(td[0]["t"])
    held = _loop(slow["lib"], slow["id"], switch_blend=0.0, unilateral=False, **AS_WRITTEN)
    run = held.run(0.6)
    m = vsba_metrics(held, run)
    assert m["outcome"] == "walked"
    assert run.samples["R_st"][:, 1].min() > 0 > m["min_stance_normal_force"] > -1.0


def test_switch_blend_makes_references_continuous(slow: dict[str, object]) -> None:
    """At the first touch-down the double stance references are 0.30 rad/s off the robot's
    joint velocities (a 22 Nm PD kick); with the default 0.1 s blend the error just after
    the switch is zero and the landed foot carries 178 N at the next control instant
    (31.8 N with jumping references)."""
    loop = _loop(slow["lib"], slow["id"], **AS_WRITTEN)
    run = loop.run(0.6)
    td = next(e for e in run.events if e["name"] == "touchdown")
    assert 0.1 < td["ref_jump"][1] < 1.0 and td["ref_jump"][0] < 0.01
    smp = run.samples
    i = int(np.searchsorted(smp["t"], td["t"]))
    assert smp["mode"][i] == 1 and np.abs(smp["y"][i]).max() < 1e-4
    assert smp["R_st"][i, 1] > 150.0


def test_stiffness_control_extends_walking(slow: dict[str, object]) -> None:
    """Section 7.3's comparison without a push, measured: with the stiffness controller the
    robot walks 8 steps and falls at 7.15 s, without it at 6.26 s (both: the stance foot's
    normal force below zero). A small difference, not walking."""
    from bipedcli.simulate.vsba_robot import vsba_metrics

    loop = _loop(slow["lib"], slow["id"], **AS_WRITTEN)
    m_on = vsba_metrics(loop, loop.run(8.0))
    loop = _loop(slow["lib"], slow["id"], stiffness_control=False, **AS_WRITTEN)
    m_off = vsba_metrics(loop, loop.run(8.0))
    assert m_on["outcome"] == m_off["outcome"] == "fell"
    assert "stance-foot normal force" in m_on["fall_reason"]
    assert "stance-foot normal force" in m_off["fall_reason"]
    assert 5.5 < m_off["fall_time"] < m_on["fall_time"] < 8.0
    assert m_on["steps"] >= 7


@pytest.mark.xfail(strict=True, reason=(
    "thesis section 7.3 (walks; survives a [-100, 0] N push at the hip over 10.0-10.1 s) not "
    "reproduced with its laws as written (ds_control pd, no contact limits): with the foot "
    "forces checked after every integration step the robot falls "
    "at 7.147 s, before the push (8 steps; the rear foot unloads 6 ms after the 8th "
    "touch-down and the robot falls back in the following single stance); as written "
    "(switch_blend = 0) it falls at the first touch-down (0.519 s, landed foot pulled); "
    "neither does a double stance law that holds the weight (ds_control pd-gravity, fl; not "
    "in the thesis): they fall at the first touch-down (0.526 s, 0.519 s), pd-gravity faded "
    "in at 3.10 s; with pinned feet pd-gravity walks the push but pulls the foot by ~200 N. "
    "With contact-respecting torques (--contact-limits, not in the thesis) eq. 7.21 falls at "
    "9.89 s and pd-gravity at 11.48 s, after the push; fl (the former default) walks it "
    "(tested separately). All on this module's 0.33 m/s gait; the shipped slipsl-vsba (the "
    "20 s gait search's) reproduces the claim (report claims --chapter 7)"))
def test_thesis_push_claim(slow: dict[str, object]) -> None:
    from bipedcli.simulate.pushes import parse_pushes

    run = _loop(slow["lib"], slow["id"], **AS_WRITTEN).run(
        11.5, parse_pushes(("10.0:10.1:-100:0",)))
    assert run.walked, run.fall


@pytest.mark.xfail(strict=True, reason=(
    "thesis section 7.3 (the stiffness controller lets the robot survive a [-100, 0] N push) "
    "not reproduced, the opposite is measured: pushes at 2.0-2.1 s and 3.0-3.1 s (single "
    "stance) make the robot fall with the stiffness controller (at 2.873 s and 3.673 s) and "
    "not without it (5.5 s walked, 4 and 5 steps), as written on this module's 0.33 m/s gait"))
def test_early_push_survived_with_stiffness_control(slow: dict[str, object]) -> None:
    from bipedcli.simulate.pushes import parse_pushes

    run = _loop(slow["lib"], slow["id"], **AS_WRITTEN).run(3.5, parse_pushes(("2.0:2.1:-100:0",)))
    assert run.walked, run.fall


# ------------------------------------------------------------------ CLI
def test_cli_stores_a_vsba_run(slow: dict[str, object], run_cli) -> None:
    lib = str(slow["lib"])
    args = ("--library", lib, "--json", "simulate", slow["id"][:12], "--controller", "vs-ba",
            "--duration", "1.2", "--push", "0.2:0.25:-20:0")
    res = run_cli(*args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["subkind"] == "vs-ba" and not out["cached"]
    m = out["metrics"]
    for k in ("outcome", "steps", "avg_speed", "cot", "fall_reason", "u_ba_st_min",
              "u_ba_st_max", "u_ba_sw_min", "u_ba_sw_max", "p_st_max", "encode_mean_s"):
        assert k in m
    e = open_library(lib).get(out["id"])
    assert e.spec["controller"]["stiffness_control"] is True
    assert e.spec["robot"] == {"preset": "table_2_3", "actuation": "under",
                               "biarticular": {"kappa": 75e3, "r": 2.0},
                               "variable_stiffness": True}
    n = e.array("t").size
    assert e.array("u").shape == (n, 4) and e.unit("u") == "Nm"
    assert e.array("u_ba").shape == (n, 2) and e.unit("u_ba") == "N/m,N/m"
    again = json.loads(run_cli(*args).stdout)
    assert again["cached"] and again["id"] == out["id"]
    off = json.loads(run_cli(*args, "--no-stiffness-control").stdout)
    assert off["id"] != out["id"] and off["spec"]["controller"]["stiffness_control"] is False
    assert off["metrics"]["u_ba_st_max"] == 0.0
    lit = json.loads(run_cli(*args, "--stiffness-law", "literal").stdout)
    assert lit["spec"]["controller"]["stiffness_law"] == "literal"
    # default: the thesis's controller (eq. 7.21 PD, no contact limits, pinned stance foot,
    # no blend), stiffness within [0, 2 kappa], the stance foot's force reported
    st = out["spec"]["settings"]
    assert "contact_limits" not in out["spec"]["controller"] and "contact" not in st
    assert st["ds_control"] == "pd" and st["unilateral"] is False and st["switch_blend"] == 0
    assert st["stiffness_max"] == 150e3 and st["decoder_tolerance"] == 0.01
    assert out["spec"]["feet"] == "pinned"
    assert 0.0 <= m["stiffness_min"] <= m["stiffness_max"] <= 150e3
    assert "stance_pull_time" in m and "min_stance_normal_force" in m
    explicit = json.loads(run_cli(*args, "--ds-control", "pd", "--no-contact-limits",
                                  "--bilateral-feet", "--stiffness-max", "150000").stdout)
    assert explicit["cached"] and explicit["id"] == out["id"]
    # the earlier default, a labelled variant: fl with contact limits on physical feet
    fl = json.loads(run_cli(*args, "--ds-control", "fl", "--contact-limits",
                            "--unilateral-feet", "--switch-blend", "0.1").stdout)
    assert fl["id"] != out["id"] and fl["spec"]["controller"]["contact_limits"] is True
    assert fl["spec"]["feet"] == "unilateral" and fl["spec"]["settings"]["contact"] is True
    if fl["metrics"]["outcome"] == "walked":
        assert fl["metrics"]["min_stance_normal_force"] >= 10.0 - 1e-3
    table = run_cli("--library", lib, "simulate", slow["id"][:12], "--controller", "vs-ba",
                    "--duration", "1.2", "--push", "0.2:0.25:-20:0")
    assert table.exit_code == 0
    assert "u_ba_sw_max" in table.stdout and "stiffness control True" in table.stdout


@pytest.mark.parametrize("extra", [
    ("--controller", "vs-ba", "--stiffness-law", "bogus"),
    ("--controller", "vs-ba", "--liftoff", "bogus"),
    ("--controller", "vs-ba", "--terrain", "rough", "--delta", "0.02"),
    ("--controller", "vs-ba", "--gains", "1,2"),
    ("--controller", "vs-ba", "--no-template-response"),
    ("--controller", "vs-ba", "--duration", "0"),
    ("--controller", "vs-ba", "--gravity-fade"),  # no effect with the default pd
    ("--controller", "vs-ba", "--stiffness-max", "-1"),
    ("--controller", "vs-ba", "--decoder-tolerance", "-0.01"),
    ("--controller", "phase", "--stiffness-max", "1e5"),
    ("--controller", "task-fl", "--decoder-tolerance", "0.01"),
    ("--controller", "vs-ba", "--gravity-fade", "--ds-control", "pd", "--no-contact-limits"),
    ("--controller", "phase", "--no-stiffness-control"),
    ("--controller", "task-fl", "--contact-limits"),
    ("--controller", "vslipsl", "--stiffness-law", "literal"),
    ("--model", "vslipsl", "--no-stiffness-control"),
])
def test_cli_rejects_bad_options(shipped_library: Path, tmp_library: Path, run_cli,
                                 extra: tuple[str, ...]) -> None:
    res = run_cli("--library", str(tmp_library), "simulate", "slipsl-A", *extra)
    assert res.exit_code == 2, res.output
    assert len(res.output.strip().splitlines()) == 1
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


def test_cli_refuses_a_walking_gait(shipped_library: Path, tmp_library: Path, run_cli) -> None:
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", "--controller", "vs-ba")
    assert res.exit_code == 2
    assert "SLIP-SL gait" in res.output


def test_cli_refuses_an_unreachable_gait(shipped_library: Path, tmp_library: Path,
                                         run_cli) -> None:
    """slipsl-D (1.5 m/s, 0.93 m steps): its start state is out of the robot's reach."""
    res = run_cli("--library", str(tmp_library), "simulate", "slipsl-D", "--controller", "vs-ba",
                  "--duration", "1")
    assert res.exit_code == 2, res.output
    assert "out of the Table 7.1 robot's reach" in res.output
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


# ------------------------------------------------------------------ double stance variants
def test_double_stance_gravity_compensation_holds_statically() -> None:
    """``ds_control = "pd-gravity"`` (not in the thesis): at rest, on the references and with
    spring-free joints (``u_ba = -kappa``) the torques hold the closed chain: no acceleration,
    the ground carries the weight and both ground forces lie on the lines foot -> CoM (a
    random configuration: a foot may have to pull)."""
    from bipedcli.control import vs_ba

    m = vs_ba.robot()
    f = vs_ba.build_vsba(m, "pd-gravity")
    rng = np.random.default_rng(4)
    q, _ = _state(m, rng)
    P = vs_ba.pack_p(u_max=1e9)
    P[0:5] = q
    P[13:15] = -vs_ba.KAPPA
    x = np.concatenate([q, np.zeros(5)])
    o = [np.asarray(a).ravel() for a in f["ds"](x, P)]
    xdot, R, lam = o[0], o[4], o[5]
    np.testing.assert_allclose(xdot[5:], 0.0, atol=1e-8)
    np.testing.assert_allclose(R + lam, [0.0, m.mass * m.params["g"]], rtol=1e-9, atol=1e-7)
    com = np.asarray(m.com(q)).ravel()
    foot = np.asarray(m.swing_foot(q)).ravel()
    for force, at in ((R, np.zeros(2)), (lam, foot)):
        d = com - at
        assert abs(force[0] * d[1] - force[1] * d[0]) < 1e-6 * (1 + np.abs(force).max())
    P[10:12] = 0.0  # g_scale only weighs the compensation: zero gains, half of it
    P[17] = 0.5
    u_half = np.asarray(f["ds"](x, P)[1]).ravel()
    np.testing.assert_allclose(u_half, 0.5 * o[1], atol=1e-9)


def test_double_stance_feedback_linearization() -> None:
    """``ds_control = "fl"`` (not in the thesis): eq. 7.18 with the constrained dynamics; the
    springs are compensated (motion independent of ``u_ba``), the rear foot stays at rest and
    its force points at the CoM; ``T qddot`` is the least-squares fit of ``v`` (4 outputs,
    3 degrees of freedom): a ``v`` that the closed chain can follow is followed exactly."""
    from bipedcli.control import vs_ba

    m = vs_ba.robot()
    f = vs_ba.build_vsba(m, "fl")
    rng = np.random.default_rng(5)
    q, _ = _state(m, rng)
    J = np.asarray(m.swing_foot_jacobian(q))
    N = np.linalg.svd(J)[2][2:].T
    qd = N @ rng.normal(0, 0.5, 3)
    T = np.asarray(m.input_matrix(q))[:, :4].T
    jd = np.asarray(m.swing_foot_jdotqdot(q, qd)).ravel()
    # a feasible joint acceleration: J qdd + Jdot qd = 0
    qdd0 = -np.linalg.pinv(J) @ jd + N @ rng.normal(0, 1.0, 3)
    v = T @ qdd0
    P = vs_ba.pack_p(kp=0.0, kd=1.0, u_max=1e9)  # v = T (qd_ref - qd): choose qd_ref
    P[0:5] = q
    P[5:10] = qd + np.linalg.lstsq(T, v, rcond=None)[0]
    x = np.concatenate([q, qd])
    outs = []
    for u_ba in ([0.0, 0.0], [2e5, -3e4]):
        P[13:15] = u_ba
        o = [np.asarray(a).ravel() for a in f["ds"](x, P)]
        np.testing.assert_allclose(T @ o[0][5:], v, atol=1e-7)
        np.testing.assert_allclose(J @ o[0][5:] + jd, 0.0, atol=1e-8)
        d = np.asarray(m.com(q)).ravel() - np.asarray(m.swing_foot(q)).ravel()
        assert abs(o[5][0] * d[1] - o[5][1] * d[0]) < 1e-6
        outs.append(o)
    np.testing.assert_allclose(outs[0][0], outs[1][0], atol=1e-8)


def test_double_stance_variants_fall_at_the_first_touchdown(slow: dict[str, object]) -> None:
    """Measured (docs/vsba.md): with physical (unilateral) feet both variants lose the landed
    foot at the first touch-down (0.519 s): the swing foot lands early, with the CoM near the
    rear foot, and a law that holds the body moves the load onto the rear foot; as written
    (``pd``, the default) the robot gets through it (and falls at 7.15 s). Fading the
    ``pd-gravity`` compensation in with the reference blend gets through it too, but slows
    the robot down (fall at 3.10 s, 3 steps)."""
    from bipedcli.simulate.vsba_robot import vsba_metrics

    for ds, t_max in (("pd-gravity", 0.53), ("fl", 0.53)):
        loop = _loop(slow["lib"], slow["id"], ds_control=ds, contact=False)
        m = vsba_metrics(loop, loop.run(1.0))
        assert m["outcome"] == "fell" and m["steps"] == 1, ds
        assert "stance-foot normal force" in m["fall_reason"] and m["fall_time"] < t_max, ds
    loop = _loop(slow["lib"], slow["id"], ds_control="pd-gravity", gravity_fade=True,
                 contact=False)
    m = vsba_metrics(loop, loop.run(5.0))
    assert m["outcome"] == "fell" and 2.5 < m["fall_time"] < 3.6 and m["steps"] == 3


def test_gravity_compensation_with_pinned_feet(slow: dict[str, object]) -> None:
    """Diagnostic, the thesis's pinned stance foot (``unilateral=False``): with
    ``pd-gravity`` the robot walks the 10.0-10.1 s push (section 7.3's claim), but the stance
    foot is pulled by about 200 N, so it would not walk on real ground."""
    from bipedcli.simulate.pushes import parse_pushes
    from bipedcli.simulate.vsba_robot import vsba_metrics

    loop = _loop(slow["lib"], slow["id"], ds_control="pd-gravity", unilateral=False,
                 contact=False)
    m = vsba_metrics(loop, loop.run(11.0, parse_pushes(("10.0:10.1:-100:0",))))
    assert m["outcome"] == "walked" and m["steps"] >= 10
    assert m["min_stance_normal_force"] < -100.0


# ------------------------------------------------------------------ contact limits
@pytest.mark.parametrize("ds_control", ["pd", "fl"])
def test_contact_torques_are_the_law_or_keep_the_feet_loaded(ds_control: str) -> None:
    """``contact=True`` (not in the thesis): in each phase the law's torques when they keep the
    feet loaded and within the limit; otherwise the QP's torques, which give every foot on the
    ground at least ``f_min`` in the closed loop (measured on the plant function with the
    torques as input) and are optimal (KKT: multipliers >= 0 on the active constraints)."""
    from scipy.optimize import nnls

    from bipedcli.control import vs_ba

    m = vs_ba.robot()
    f = vs_ba.build_vsba(m, ds_control, contact=True)
    rng = np.random.default_rng(11)
    q, _ = _state(m, rng)
    J = np.asarray(m.swing_foot_jacobian(q))
    qd = np.linalg.svd(J)[2][2:].T @ rng.normal(0, 0.3, 3)  # consistent with the contact
    x = np.concatenate([q, qd])
    P = vs_ba.pack_p(u_max=1e9)
    P[0:5] = q + rng.normal(0, 0.05, 5)
    P[5:10] = qd + rng.normal(0, 0.3, 5)
    P[13:15] = [3e4, -2e4]
    for phase, n_feet in (("ss", 1), ("ds", 2)):
        H, g, Fy_u, Fy_0, u_law = (np.asarray(a, dtype=float) for a in f[f"{phase}_qp"](x, P))
        Fy_u = Fy_u.reshape(n_feet, 4)
        u, level = vs_ba.contact_torques(H, g, Fy_u, Fy_0, u_law, 1e9, -1e9)
        assert level == 0
        np.testing.assert_allclose(u, u_law.ravel(), rtol=1e-8, atol=1e-6)
        fy_law = Fy_u @ u_law.ravel() + Fy_0.ravel()
        f_min = float(fy_law.min()) + 50.0  # the law's torques now violate the limit
        u, level = vs_ba.contact_torques(H, g, Fy_u, Fy_0, u_law, 1e9, f_min)
        assert level == 0
        P[18:22] = u
        out = [np.asarray(a).ravel() for a in f[phase](x, P)]
        fy = [out[4][1]] + ([out[5][1]] if phase == "ds" else [])
        assert min(fy) >= f_min - 1e-6, phase
        active = np.abs(Fy_u @ u + Fy_0.ravel() - f_min) < 1e-6
        assert active.any()
        _, resid = nnls(Fy_u[active].T, H.reshape(4, 4) @ u + g.ravel())
        assert resid < 1e-6 * (1 + np.abs(g).max()), phase


@pytest.fixture(scope="module")
def contact_push_runs(slow: dict[str, object]) -> dict[str, object]:
    """The default controller (``fl`` double stance, contact limits) with the [-100, 0] N
    push at 10.0-10.1 s, 11.5 s, with and without the stiffness controller (about 30 s of
    CPU)."""
    from bipedcli.simulate.pushes import parse_pushes
    from bipedcli.simulate.vsba_robot import vsba_metrics

    out: dict[str, object] = {}
    for name, sc in (("on", True), ("off", False)):
        loop = _loop(slow["lib"], slow["id"], stiffness_control=sc)  # the defaults
        run = loop.run(11.5, parse_pushes(("10.0:10.1:-100:0",)))
        out[name] = (run, vsba_metrics(loop, run))
    return out


def test_default_walks_and_survives_the_push(contact_push_runs) -> None:
    """Section 7.3's first claim, measured with the defaults: with the double-stance feedback
    linearization and contact-respecting torques in both phases the robot walks on physical
    feet through the [-100, 0] N push at 10 s, every foot on the ground loaded by at least the
    10 N floor, within 200 Nm."""
    run, m = contact_push_runs["on"]
    assert run.walked, run.fall
    assert m["steps"] >= 11 and 0.28 < m["avg_speed"] < 0.37
    assert m["min_stance_normal_force"] >= 10.0 - 1e-3
    assert m["max_abs_u"] <= 200.0
    ds = run.samples["mode"] == 1
    assert ds.sum() > 1000 and run.samples["lam"][ds, 1].min() >= 10.0 - 1e-3
    assert any(e["name"] == "push_start" for e in run.events)


def test_gravity_fade_has_no_effect_on_the_default(slow: dict[str, object]) -> None:
    """Why ``--gravity-fade`` is refused with the defaults: with contact limits the fl double
    stance solves its least squares, which the fade weight does not enter (same states)."""
    runs = [_loop(slow["lib"], slow["id"], gravity_fade=f).run(1.2) for f in (False, True)]
    assert any(e["name"] == "touchdown" for e in runs[0].events)
    np.testing.assert_array_equal(runs[0].samples["x"], runs[1].samples["x"])


def test_stiffness_inputs_do_not_move_a_compensated_robot(contact_push_runs) -> None:
    """With the spring torques compensated in both phases (eq. 7.18 and the fl double stance)
    the stiffness controller changes the motor torques but not the motion: the same states
    with and without it, push included (only the contact limits or saturation could couple
    them, and they give the same motion here); the energy differs."""
    (on, m_on), (off, m_off) = contact_push_runs["on"], contact_push_runs["off"]
    assert off.walked
    assert np.abs(on.samples["u_ba"]).max() > 1e4 and np.abs(off.samples["u_ba"]).max() == 0
    n = min(on.samples["x"].shape[0], off.samples["x"].shape[0])
    # equal up to round-off amplified by the push: the two runs differ by 5.9e-6 rad (contact
    # QP in Python) or 1.7e-5 rad (in generated code, bipedcli.control.qp_enum), largest at
    # 11.0 s, 0.9 s after the push
    np.testing.assert_allclose(on.samples["x"][:n], off.samples["x"][:n], atol=5e-5)
    assert m_on["avg_speed"] == pytest.approx(m_off["avg_speed"], rel=1e-6)
    assert m_on["cot"] != pytest.approx(m_off["cot"], rel=1e-3)


@pytest.mark.xfail(strict=True, reason=(
    "thesis section 7.3 (without the stiffness controller the pushed robot falls) not "
    "reproduced with the former default controller (fl double stance, contact limits): it walks "
    "the push without the stiffness controller too, with identical states, because the "
    "spring torques are compensated in both phases; with eq. 7.21's PD (springs acting) "
    "both variants fall before the push (docs/vsba.md)"))
def test_thesis_claim_falls_without_stiffness_control(contact_push_runs) -> None:
    run, _ = contact_push_runs["off"]
    assert not run.walked
