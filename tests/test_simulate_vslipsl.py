"""VSLIP-SL template controller (section 3.2.1) and template runs with pushes (section 3.3.1)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.control.vslipsl import Gains, NaturalReference, VSLIPSLController
from bipedcli.models import vslipsl
from bipedcli.simulate.pushes import parse_pushes
from bipedcli.simulate.template import TemplateLoop, template_metrics
from bipedcli.store import open_library

PUSH = "2.0:2.1:50:50"  # section 3.3.1: [50, 50] N over 2.0-2.1 s


@pytest.fixture
def gait_a(shipped_library):
    return open_library(shipped_library).get("slipsl-A")


@pytest.fixture
def ref_a(gait_a) -> NaturalReference:
    from bipedcli.optimize.slipsl.trajectory import result_from_entry

    return NaturalReference(result_from_entry(gait_a))


def _run(ref, model, duration, push=(), control=True, gains=None):
    loop = TemplateLoop(ref, model, control=control, gains=gains)
    pushes = parse_pushes(push)
    run = loop.run(duration, pushes)
    return loop, run, template_metrics(loop, run, pushes)


# ---------------------------------------------------------------------- controller
def test_reference_is_the_stored_natural_trajectory(gait_a, ref_a):
    """The controller's references agree with trajectory.natural_trajectory (x_CoM based)."""
    from bipedcli.optimize.slipsl.trajectory import natural_trajectory

    nat = natural_trajectory(gait_a)
    m = vslipsl()
    ss, ds = nat.result.phases
    for t in np.linspace(ss.t0, ss.t0 + ss.T, 7)[1:-1]:
        x = ss.evaluate(t)
        _, state, _ = nat(float(m.com(x[:4], p=ref_a.p)[0]))
        rho = ref_a.ss(x[0])
        np.testing.assert_allclose(rho[:3], state[1:4], atol=1e-9)
        # slope d(y_M, theta, r)/dx_M = velocities / xdot_M on the natural trajectory
        np.testing.assert_allclose(rho[3:6], state[5:8] / state[4], atol=1e-9)
    for t in np.linspace(ds.t0, ds.t0 + ds.T, 7)[1:-1]:
        z = ds.evaluate(t)
        _, state, _ = nat(float(z[0]) + 0.0)
        np.testing.assert_allclose(ref_a.ds(z[0])[:2], state[1:3], atol=1e-9)


def test_inputs_vanish_on_the_natural_trajectory(ref_a):
    ctrl = VSLIPSLController(vslipsl(), ref_a)
    ss = ref_a.ss_path
    for x_m in np.linspace(ss.lo, ss.hi, 9)[1:-1]:
        k, s = ss.locate(x_m)
        x, _, _ = ss.state(k, s)
        u, h, _ = ctrl.u_ss(x + np.r_[0.3, np.zeros(7)], x_st=0.3)  # frame shift is harmless
        assert np.max(np.abs(h)) < 1e-12
        assert np.max(np.abs(u)) < 1e-6, u


def test_feedback_linearization_is_exact_off_the_reference(gait_a):
    """Away from the reference and without regularization, d^2h/dt^2 = -kd dh/dt - kp h
    along the closed-loop flow, checked by finite differences of the outputs.

    The "polynomial" reference derivatives are the exact x-derivatives of the reference
    function, so h(z) is one smooth function and the check is exact up to differencing."""
    from bipedcli.optimize.slipsl.trajectory import result_from_entry

    ref_a = NaturalReference(result_from_entry(gait_a), derivatives="polynomial")
    model = vslipsl()
    ctrl = VSLIPSLController(model, ref_a, Gains(eps_num=0.0))
    fss = ctrl.fns["ss"]
    k, s = ref_a.ss_path.locate(0.5 * (ref_a.ss_path.lo + ref_a.ss_path.hi))
    z0 = ref_a.ss_path.state(k, s)[0] + np.array([0, 2e-3, -1e-2, 5e-3, 0.02, -0.03, 0.1, 0.05])

    def out(z):
        u, h, lfh, _ = fss(z, ref_a.ss(z[0]), ref_a.p)
        return (np.asarray(u).ravel(), np.asarray(h).ravel(), np.asarray(lfh).ravel())

    def flow(z):
        u = out(z)[0]
        return np.concatenate([z[4:], np.asarray(model.forward_dynamics(z[:4], z[4:], 0.0, u=u,
                                                                          p=ref_a.p))])

    _, h0, lfh0 = out(z0)
    zd = flow(z0)
    d = 1e-6
    _, hp, lp = out(z0 + d * zd)
    _, hm, lm = out(z0 - d * zd)
    np.testing.assert_allclose((hp - hm) / (2 * d), lfh0, rtol=1e-5, atol=1e-8)
    g = ctrl.gains
    np.testing.assert_allclose((lp - lm) / (2 * d), -g.kappa_d * lfh0 - g.kappa_p * h0,
                               rtol=1e-4, atol=1e-6)
    assert np.max(np.abs(h0)) > 1e-3  # really off the reference


def test_regularization_keeps_inputs_finite_at_the_free_length_singularity(ref_a):
    model = vslipsl()
    k, s = ref_a.ss_path.locate(ref_a.ss_path.lo + 0.03)
    z = ref_a.ss_path.state(k, s)[0].copy()
    z[1] += 0.01  # off the reference: the controller wants to act
    r0 = ref_a.p[list(model.p_names).index("r0")]
    reg = VSLIPSLController(model, ref_a)
    raw = VSLIPSLController(model, ref_a, Gains(eps_num=0.0))
    for dr in (0.0, 1e-9):  # swing foot spring at (or next to) its free length
        z[3] = r0 + dr
        u, _, det_a = reg.u_ss(z)
        assert abs(det_a) < 1e-14  # S_bar loses a column: A_ss (nearly) singular
        assert np.all(np.isfinite(u)) and np.max(np.abs(u)) < 1e5, u
        u_raw, _, _ = raw.u_ss(z)
        assert not (np.all(np.isfinite(u_raw)) and np.max(np.abs(u_raw)) < 1e5), u_raw


# ---------------------------------------------------------------------- simulation
def test_vslipsl_with_zero_inputs_is_slipsl(ref_a):
    _, r_s, m_s = _run(ref_a, "slipsl", 1.5, (PUSH.replace("2.0:2.1", "0.5:0.6"),))
    _, r_v, m_v = _run(ref_a, "vslipsl", 1.5, (PUSH.replace("2.0:2.1", "0.5:0.6"),),
                       control=False)
    assert r_s.sim.t.size == r_v.sim.t.size
    np.testing.assert_allclose(r_v.sim.x, r_s.sim.x, atol=1e-9)
    assert m_v["steps"] == m_s["steps"] >= 3
    assert np.nanmax(np.abs(r_v.samples["u"])) == 0.0


def test_vslipsl_follows_the_natural_trajectory_without_push(ref_a, gait_a):
    loop, run, m = _run(ref_a, "vslipsl", 2.0)
    assert m["outcome"] == "walked" and m["steps"] >= 5
    assert m["tracking_max"] < 1e-4, m["tracking_max"]
    u = run.samples["u"]
    k_nom = loop.k_nom[:3]
    assert np.nanmax(np.abs(u[:, :3]) / k_nom) < 1e-2  # inputs near zero in single stance
    assert abs(m["avg_speed"] - gait_a.metrics["avg_speed"]) < 0.01 * gait_a.metrics["avg_speed"]
    assert abs(m["mean_step_length"] - ref_a.L) < 1e-3


def test_push_slipsl_falls_vslipsl_recovers(ref_a):
    """Section 3.3.1: [50, 50] N over 2.0-2.1 s."""
    _, _, m_s = _run(ref_a, "slipsl", 6.0, (PUSH,))
    assert m_s["outcome"] == "fell", m_s
    assert m_s["tracking_max_before_push"] < 1e-4
    loop, run, m_v = _run(ref_a, "vslipsl", 5.0, (PUSH,))
    assert m_v["outcome"] == "walked", m_v
    assert m_v["tracking_max"] > 1e-3  # the push did move it off the trajectory
    assert m_v["tracking_max_last_s"] < 1e-4  # ... and it came back
    k = run.samples["stiffness"]
    assert np.nanmax(k[:, 0]) > 1.1 * loop.k_nom[0] or np.nanmin(k[:, 0]) < 0.9 * loop.k_nom[0]


# ---------------------------------------------------------------------- CLI
def _files(path: Path) -> list[str]:
    d = path / "entries"
    return sorted(p.name for p in d.iterdir()) if d.is_dir() else []


def test_cli_template_run_is_stored_and_cached(run_cli, tmp_library, shipped_library):
    args = ("--library", str(tmp_library), "--json", "simulate", "slipsl-A", "--model",
            "slipsl", "--push", PUSH, "--duration", "3")
    res = run_cli(*args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["subkind"] == "slipsl" and out["cached"] is False
    for key in ("outcome", "steps", "avg_speed", "cot", "tracking_rms", "k_st_ss_min"):
        assert key in out["metrics"]
    entry = open_library(tmp_library).get(out["id"])
    assert entry.kind == "run" and entry.spec["model"] == "slipsl"
    n = entry.array("t").size
    assert entry.array("stiffness").shape == (n, 5) and entry.unit("t") == "s"
    again = json.loads(run_cli(*args).stdout)
    assert again["id"] == out["id"] and again["cached"] is True
    res = run_cli("--library", str(tmp_library), "library", "verify")
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize(
    "extra,needle",
    [
        (("--model", "spring"), "--model 'spring'"),
        (("--model", "vslipsl", "--terrain", "rough"), "--terrain"),
        (("--model", "vslipsl", "--duration", "-1"), "--duration"),
        (("--model", "vslipsl", "--push", "1:0.5:10:0"), "push"),
        (("--model", "vslipsl", "--method", "Euler"), "Euler"),
    ],
)
def test_cli_bad_options_exit_2_and_write_nothing(run_cli, tmp_library, shipped_library,
                                                  extra, needle):
    res = run_cli("--library", str(tmp_library), "simulate", "slipsl-A", *extra)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert _files(tmp_library) == []


def test_cli_template_model_needs_a_slipsl_gait(run_cli, tmp_library, shipped_library):
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", "--model", "vslipsl")
    assert res.exit_code == 2 and "SLIP-SL gaits" in res.stderr
    assert _files(tmp_library) == []


@pytest.mark.parametrize("option", [["--weights", "1,1,1,1,1"], ["--feedforward"],
                                    ["--torque-limit", "150"], ["--k", "60e3"]])
def test_template_runs_refuse_options_they_do_not_have(shipped_library, run_cli, tmp_path,
                                                       option):
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "simulate", "slipsl-A", "--model", "vslipsl",
                  "--duration", "1", *option)
    assert res.exit_code == 2 and option[0] in res.stderr
    assert not (lib / "entries").exists() or not any((lib / "entries").iterdir())
