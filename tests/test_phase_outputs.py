"""``--phase-outputs torso|joints``: the two readings of eq. 6.17's outputs, through the real
CLI on the shipped ``ch6-ba`` (short runs, real HDF5 entries) and on the model itself."""

from __future__ import annotations

import numpy as np
import pytest

from bipedcli.store import open_library


def test_joint_outputs_are_the_actuated_joint_angles(shipped_library) -> None:
    """``joints``: T = S^T, the four joint angles the motors drive (virtual work); ``torso``
    differs only in its last row, the absolute torso angle instead of the stance hip."""
    from bipedcli.control.phase import task_matrix
    from bipedcli.simulate.runs import find_gait, gait_model

    model, p_model = gait_model(find_gait(open_library(shipped_library), "ch6-ba"))
    q = np.array([0.2, 0.05, -0.3, -0.6, 0.08])
    S = np.asarray(model.input_matrix(q, p=p_model))
    joints = np.asarray(task_matrix(model, "joints"))
    torso = np.asarray(task_matrix(model, "torso"))
    np.testing.assert_array_equal(joints, S.T)
    np.testing.assert_array_equal(joints[:3], torso[:3])
    np.testing.assert_array_equal(torso[3], [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(joints[3], [0, -1, 0, 0, 1])  # theta5 - theta2


def test_the_reading_is_a_different_run_and_both_cancel_the_springs(shipped_library,
                                                                      tmp_library,
                                                                      simulate_ch6_ba):
    torso, e_torso = simulate_ch6_ba(tmp_library, "--phase-outputs", "torso")
    joints, e_joints = simulate_ch6_ba(tmp_library, "--phase-outputs", "joints")
    # in the key only when not the outputs of the runs before the option existed (torso),
    # so every earlier run keeps its id; the default is joints (bipedcli.readings)
    assert "outputs" not in torso["spec"]["controller"]
    assert joints["spec"]["controller"]["outputs"] == "joints" and joints["id"] != torso["id"]
    default, _ = simulate_ch6_ba(tmp_library)
    assert default["id"] == joints["id"]
    # on the gait both track the same reference; off it (after the first impact's small
    # mismatch) the zero dynamics differ, so the motions part
    n = min(e_torso.array("x").shape[0], e_joints.array("x").shape[0])
    assert np.max(np.abs(e_torso.array("x")[:n, :5] - e_joints.array("x")[:n, :5])) > 1e-4
    assert e_joints.status == "ok"
    # eq. 6.15 cancels any springs under either reading: without saturation the motion does
    # not depend on them (the springs act only through the torque limit)
    _, e_105 = simulate_ch6_ba(tmp_library, "--phase-outputs", "joints", "--springs", "2.2,105")
    _, e_0 = simulate_ch6_ba(tmp_library, "--phase-outputs", "joints", "--springs", "2.2,0")
    assert e_105.metrics["saturated_fraction"] == 0.0 == e_0.metrics["saturated_fraction"]
    np.testing.assert_allclose(e_105.array("x")[:, :5], e_0.array("x")[:, :5], atol=1e-6)
    assert not np.allclose(e_105.array("u"), e_0.array("u"), atol=1.0)  # the motors' share


def test_both_engines_agree_with_joint_outputs(shipped_library, simulate_both_engines):
    compiled, python = simulate_both_engines(
        "ch6-ba", "--phase-outputs", "joints", "--terrain", "rough", "--delta", "0.03",
        "--seed", "2", "--duration", "1.5")
    assert compiled.solver["engine"] == "compiled" and python.solver["engine"] == "python"
    assert python.status == compiled.status
    assert python.metrics["steps"] == compiled.metrics["steps"]
    np.testing.assert_allclose(python.array("x"), compiled.array("x"), rtol=0, atol=1e-8)


def test_poincare_of_a_run_keeps_its_outputs(shipped_library, tmp_library, simulate_ch6_ba):
    from bipedcli.analysis.poincare_run import run_request_of
    from bipedcli.simulate.runs import prepare

    out, entry = simulate_ch6_ba(tmp_library, "--phase-outputs", "joints", duration="1")
    req = run_request_of(entry)
    assert req.phase_outputs == "joints"
    assert prepare(req, open_library(tmp_library)).spec["controller"] == out["spec"][
        "controller"]


def test_sweep_delta_bar_with_joint_outputs_has_its_own_key(shipped_library, tiny_delta_bar):
    torso = tiny_delta_bar("--phase-outputs", "torso")
    joints = tiny_delta_bar("--phase-outputs", "joints")
    assert joints["id"] != torso["id"] and not joints["cached"]
    assert tiny_delta_bar()["id"] == joints["id"]  # the default (bipedcli.readings)
    assert joints["spec"]["base"]["spec"]["controller"]["outputs"] == "joints"
    assert "outputs" not in torso["spec"]["base"]["spec"]["controller"]


@pytest.mark.parametrize("args, needle", [
    (("simulate", "ch6-ba", "--phase-outputs", "torque"),
     "--phase-outputs 'torque' unknown; allowed: torso, joints"),
    (("simulate", "ch6-ba", "--controller", "ffpd", "--phase-outputs", "torso"),
     "--phase-outputs: only with --controller phase"),
    (("sweep", "delta-bar", "ch6-ba", "--r", "2.2", "--kappa-bar", "0", "--phase-outputs",
      "all"), "--phase-outputs 'all' unknown; allowed: torso, joints"),
    (("poincare", "ch6-ba", "--phase-outputs", "hips"),
     "--phase-outputs 'hips' unknown; allowed: torso, joints"),
    (("sweep", "push", "ch6-ba", "--push-grid", "fx=-100:100:100", "--controller", "ffpd",
      "--phase-outputs", "torso"), "--phase-outputs: only with --controller phase"),
    (("sweep", "push", "slipsl-A", "--model", "slipsl", "--push-grid", "fx=-100:100:100",
      "--phase-outputs", "torso"), "--phase-outputs do(es) not apply to --model slipsl"),
])
def test_bad_phase_outputs_is_one_line_exit_2(shipped_library, refused, args, needle):
    refused(*args, needle=needle)


def test_both_engines_on_soft_ground_agree_to_the_first_touchdown(shipped_library,
                                                                  simulate_both_engines):
    """On soft ground the engines agree to round-off up to the first touch-down; after it one
    engine's step-size controller rejects a step the other accepts (a knife-edge decision),
    and the lightly damped soft-ground loop amplifies the 1e-9 difference: the same run
    with rtol changed by 1e-6 (relative) moves as far (3.4e-4 in 1.5 s; 5.6e-3 with torso
    outputs), so this is the loop's sensitivity, not an engine difference."""
    compiled, python = simulate_both_engines(
        "ch6-ba", "--phase-outputs", "joints", "--ground", "soft", "--k", "90e3",
        "--duration", "1.5")
    assert compiled.metrics["steps"] == python.metrics["steps"]
    t = compiled.array("t")
    first_td = float(compiled.array("touchdowns")[0, 0])
    before = t <= first_td
    np.testing.assert_allclose(python.array("x")[before], compiled.array("x")[before],
                               rtol=0, atol=1e-9)
    n = min(compiled.array("x").shape[0], python.array("x").shape[0])
    assert np.max(np.abs(python.array("x")[:n] - compiled.array("x")[:n])) < 1e-2
