"""``--controller-springs plant|gait``: whose springs eq. 6.15 compensates when the robot's
biarticular springs were replaced (``--springs``), through the real CLI on the shipped
``ch6-ba`` (short flat runs, real HDF5 entries)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bipedcli.store import open_library

#: Arrays of a run entry that describe the motion and the inputs.
MOTION = ("t", "x", "u", "phase", "segment", "points", "touchdowns")


def _own_springs(lib: Path) -> str:
    from bipedcli.simulate.runs import find_gait

    kb, r = (float(v) for v in find_gait(open_library(lib), "ch6-ba").array("p_model")[:2])
    return f"{r!r},{kb!r}"


def test_with_the_gaits_own_springs_both_readings_are_the_same_run(shipped_library,
                                                                    tmp_library,
                                                                    simulate_ch6_ba):
    own = _own_springs(tmp_library)
    plant, e_plant = simulate_ch6_ba(tmp_library, "--springs", own, duration="3")
    gait, e_gait = simulate_ch6_ba(tmp_library, "--springs", own, "--controller-springs",
                                   "gait", duration="3")
    # the reading is in the key only when not the default: every earlier run keeps its id
    assert "springs" not in plant["spec"]["controller"]
    assert gait["spec"]["controller"]["springs"] == "gait" and gait["id"] != plant["id"]
    explicit, _ = simulate_ch6_ba(tmp_library, "--springs", own, "--controller-springs",
                                  "plant", duration="3")
    assert explicit["id"] == plant["id"]
    for name in MOTION:
        np.testing.assert_array_equal(e_gait.array(name), e_plant.array(name), err_msg=name)


def test_under_gait_the_swapped_springs_change_the_motion_without_saturation(
        shipped_library, tmp_library, simulate_ch6_ba):
    torso = ("--phase-outputs", "torso")  # the outputs this was measured with
    # plant: eq. 6.15 cancels any springs exactly, the motion is the same for every set
    _, e_105 = simulate_ch6_ba(tmp_library, *torso, "--springs", "2.2,105", duration="3")
    _, e_0 = simulate_ch6_ba(tmp_library, *torso, "--springs", "2.2,0", duration="3")
    assert e_105.metrics["saturated_fraction"] == 0.0 == e_0.metrics["saturated_fraction"]
    # (to the integrator's tolerance: the link angles agree to 1e-7 rad over 3 s)
    np.testing.assert_allclose(e_105.array("x")[:, :5], e_0.array("x")[:, :5], atol=1e-6)
    # gait: the controller compensates the gait's springs (r 1.82, kappa_bar 29.8 Nm), the
    # robot has none; the mismatch moves the robot though no actuator saturates (with the
    # default joint outputs 0.1 % of the samples saturate)
    g0, e_g0 = simulate_ch6_ba(tmp_library, *torso, "--springs", "2.2,0", "--controller-springs",
                               "gait", duration="3")
    assert g0["status"] == "ok" and e_g0.metrics["saturated_fraction"] == 0.0
    n = min(e_g0.array("x").shape[0], e_0.array("x").shape[0])
    assert np.max(np.abs(e_g0.array("x")[:n, :5] - e_0.array("x")[:n, :5])) > 1e-2
    assert e_g0.metrics["tracking_rms"] > 1.2 * e_0.metrics["tracking_rms"]
    _, e_g105 = simulate_ch6_ba(tmp_library, *torso, "--springs", "2.2,105", "--controller-springs",
                                "gait", duration="3")
    n = min(e_g105.array("x").shape[0], e_105.array("x").shape[0])
    assert np.max(np.abs(e_g105.array("x")[:n, :5] - e_105.array("x")[:n, :5])) > 1e-2
    # the run records the robot's springs; the controller's are the gait's
    assert g0["spec"]["springs"] == {"r": 2.2, "kappa_bar": 0.0}
    assert e_g0.array("p_model")[0] == 0.0


def test_both_engines_agree_under_gait(shipped_library, tmp_library, simulate_ch6_ba,
                                       monkeypatch):
    args = ("--springs", "2.2,105", "--controller-springs", "gait", "--terrain", "rough",
            "--delta", "0.03", "--seed", "2")
    compiled, e_c = simulate_ch6_ba(tmp_library, *args, duration="1.5")
    monkeypatch.setenv("BIPEDCLI_ENGINE", "python")
    python, e_p = simulate_ch6_ba(tmp_library / "py", *args, duration="1.5")
    assert python["id"] == compiled["id"]  # the engine is not part of the run
    assert e_c.solver["engine"] == "compiled" and e_p.solver["engine"] == "python"
    assert e_p.status == e_c.status and e_p.metrics["steps"] == e_c.metrics["steps"]
    np.testing.assert_allclose(e_p.array("t"), e_c.array("t"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(e_p.array("x"), e_c.array("x"), rtol=0, atol=1e-8)
    np.testing.assert_allclose(e_p.array("u"), e_c.array("u"), rtol=0, atol=1e-5)


def test_poincare_of_a_run_keeps_its_springs_and_reading(shipped_library, tmp_library,
                                                         simulate_ch6_ba):
    from bipedcli.analysis.poincare_run import run_request_of
    from bipedcli.simulate.runs import prepare

    out, entry = simulate_ch6_ba(tmp_library, "--springs", "2.2,105", "--controller-springs",
                                 "gait", duration="1")
    req = run_request_of(entry)
    assert (req.springs, req.controller_springs) == ((2.2, 105.0), "gait")
    spec = prepare(req, open_library(tmp_library)).spec
    assert spec["springs"] == out["spec"]["springs"]
    assert spec["controller"] == out["spec"]["controller"]


def test_sweep_delta_bar_under_gait_has_its_own_key(shipped_library, tiny_delta_bar):
    gait = tiny_delta_bar("--controller-springs", "gait")
    plant = tiny_delta_bar()
    assert gait["id"] != plant["id"] and not plant["cached"]
    assert gait["spec"]["base"]["spec"]["controller"]["springs"] == "gait"
    assert "springs" not in plant["spec"]["base"]["spec"]["controller"]
    assert gait["speed_flat"] != plant["speed_flat"]  # the flat runs differ too


@pytest.mark.parametrize("args, needle", [
    (("simulate", "ch6-ba", "--springs", "2.2,105", "--controller-springs", "robot"),
     "--controller-springs 'robot' unknown; allowed: plant, gait"),
    (("simulate", "ch6-ba", "--controller-springs", "gait"),
     "--controller-springs gait: only with --springs"),
    (("simulate", "ch6-ba", "--controller", "ffpd", "--springs", "2.2,105",
      "--controller-springs", "gait"), "--controller-springs: only with --controller phase"),
    (("sweep", "delta-bar", "ch6-ba", "--r", "2.2", "--kappa-bar", "0", "--controller-springs",
      "both"), "--controller-springs 'both' unknown; allowed: plant, gait"),
    (("sweep", "push", "ch6-ba", "--push-grid", "fx=-100:100:100", "--controller-springs",
      "gait"), "--controller-springs gait: only with --springs"),
])
def test_bad_controller_springs_is_one_line_exit_2(shipped_library, refused, args, needle):
    refused(*args, needle=needle)
