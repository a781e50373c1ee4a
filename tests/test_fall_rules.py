"""Fall-rule sets of the 5-link walker (strict / thesis, per-limit overrides) and the
velocity-reference option of the phase controller, through the real CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from bipedcli.errors import InputError
from bipedcli.simulate.walker import FALL_RULES, FallLimits, fall_limits, limits_from_spec

#: The canonical form of the limits of every run stored before the rule sets existed.
LEGACY = {"hip_min": 0.5, "torso_top_min": 0.8, "torso_max": 1.0, "knee_min": -0.1,
          "min_progress": 0.02, "min_step_time": 0.02, "max_step_time": None,
          "phase_margin": 0.3}


def test_strict_is_the_old_default_and_keeps_its_key() -> None:
    assert FALL_RULES["strict"] == FallLimits()
    assert FallLimits().describe() == LEGACY
    assert FallLimits().rule_set == "strict"


def test_thesis_set_and_overrides() -> None:
    th = fall_limits("thesis")
    assert th.rule_set == "thesis"
    assert (th.knee_min, th.torso_max, th.phase_margin, th.step_timeout) == (None,) * 3 + (False,)
    assert th.hip_min == 0.0 and th.torso_top_min == 0.0 and th.knee_ground
    d = th.describe()
    assert d["step_timeout"] is False and limits_from_spec(d) == th
    lm = fall_limits("strict", ["knee_min=-0.2", "torso_max=off", "max_step_time=off"])
    assert (lm.knee_min, lm.torso_max, lm.step_timeout) == (-0.2, None, False)
    assert lm.rule_set == "custom"
    assert fall_limits("thesis", ["knee_min=-0.1"]).knee_min == -0.1


@pytest.mark.parametrize("rules, items", [
    ("lenient", ()), ("strict", ("knee_min",)), ("strict", ("elbow=1",)),
    ("strict", ("knee_min=abc",)), ("strict", ("min_progress=off",)),
    ("strict", ("knee_ground=maybe",)), ("strict", ("torso_max=-1",)),
])
def test_bad_fall_rules_are_one_line_errors(rules: str, items: tuple[str, ...]) -> None:
    with pytest.raises(InputError):
        fall_limits(rules, items)


@pytest.mark.slow
def test_a_fall_only_the_strict_set_calls(shipped_library, tmp_library, run_cli) -> None:
    """Shipped ch6-ba on rough terrain (delta 7 cm, seed 1): the swing knee passes the strict
    set's -0.1 rad at 0.37 s; the thesis set (no knee-extension rule) walks on."""
    # the outputs these cases were found with (not the default, bipedcli.readings)
    common = ("--terrain", "rough", "--delta", "0.07", "--seed", "1", "--duration", "1.0",
              "--phase-outputs", "torso")
    strict = json.loads(run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba",
                                *common, "--fall-rules", "strict").stdout)
    thesis = json.loads(run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba",
                                *common, "--fall-rules", "thesis").stdout)
    assert strict["outcome"] == "fell"
    assert strict["metrics"]["fall_rule"] == "knee_sw_hyperextended"
    assert strict["metrics"]["fall_rules"] == "strict"
    assert thesis["outcome"] == "walked" and thesis["metrics"]["fall_rule"] is None
    assert thesis["metrics"]["fall_rules"] == "thesis"
    assert thesis["spec"]["limits"]["knee_min"] is None  # part of the key
    assert thesis["id"] != strict["id"]
    # the knee rule alone decides: strict with the knee limit off walks too
    off = json.loads(run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba",
                             *common, "--fall-rules", "strict", "--fall-limit",
                             "knee_min=off").stdout)
    assert off["outcome"] == "walked"


def test_cli_refuses_bad_fall_rules(tmp_library, run_cli) -> None:
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", "--fall-rules", "soft")
    assert res.exit_code == 2 and "--fall-rules 'soft' unknown" in res.output
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", "--fall-limit", "x=1")
    assert res.exit_code == 2 and "--fall-limit 'x=1'" in res.output
    res = run_cli("--library", str(tmp_library), "sweep", "delta-bar", "ch6-ba",
                  "--fall-rules", "soft")
    assert res.exit_code == 2
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


@pytest.mark.slow
def test_consistent_velocity_reference_is_the_stored_one_on_the_gait(shipped_library,
                                                                     tmp_library,
                                                                     run_cli) -> None:
    """On flat ground the closed loop follows the gait, where (d theta*/d alpha) alpha_dot
    equals the stored rates up to interpolation: both readings walk at nearly the same
    speed; the option is part of the key and refused for other controllers."""
    common = ("--library", str(tmp_library), "--json", "simulate", "ch6-ba", "--duration", "2")
    a = json.loads(run_cli(*common).stdout)
    b = json.loads(run_cli(*common, "--velocity-ref", "consistent").stdout)
    assert a["outcome"] == b["outcome"] == "walked"
    assert b["spec"]["controller"]["velocity"] == "consistent"
    assert "velocity" not in a["spec"]["controller"]
    assert abs(a["metrics"]["avg_speed"] - b["metrics"]["avg_speed"]) < 0.02
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", "--velocity-ref",
                  "fast")
    assert res.exit_code == 2


def test_knee_stop_set_and_its_key() -> None:
    ks = fall_limits("knee-stop")
    assert ks.rule_set == "knee-stop" and not ks.knee_rule and FallLimits().knee_rule
    # the stop at full extension ("so that they don't bend backwards", sections 4.2-6.2)
    assert (ks.knee_stop, ks.knee_stop_damping, ks.knee_min) == (1e4, 100.0, 0.0)
    d = ks.describe()
    assert d["knee_stop"] == 1e4 and limits_from_spec(d) == ks
    assert "knee_stop" not in FallLimits().describe()  # strict keys unchanged
    assert fall_limits("strict", ["knee_stop=5000"]).knee_stop == 5000.0
    assert fall_limits("knee-stop", ["knee_stop=off"]) == replace(ks, knee_stop=None)
    with pytest.raises(InputError, match="knee_stop needs knee_min"):
        fall_limits("thesis", ["knee_stop=1e4"])
    with pytest.raises(InputError, match="finite number >= 0"):
        fall_limits("strict", ["knee_stop_damping=-1"])


@pytest.mark.slow
def test_a_knee_fall_becomes_a_knee_stop(shipped_library, tmp_library, run_cli) -> None:
    """ch6-ba on rough terrain (delta 8 cm, seed 0): strict calls the swing knee's pass of
    -0.1 rad at 0.36 s a fall; with the mechanical stop there (the knee-stop set with its stop
    moved to the strict rule's angle) the knee is held near -0.1 rad and the robot walks on,
    on both engines alike."""
    import numpy as np

    from bipedcli.simulate.runs import RunRequest, prepare
    from bipedcli.simulate.walker import ClosedLoop
    from bipedcli.store import open_library

    common = ("--terrain", "rough", "--delta", "0.08", "--seed", "0", "--duration", "1.5",
              "--phase-outputs", "torso")
    strict = json.loads(run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba",
                                *common, "--fall-rules", "strict").stdout)
    at_strict_angle = ("--fall-rules", "knee-stop", "--fall-limit", "knee_min=-0.1")
    stop = json.loads(run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba",
                              *common, *at_strict_angle).stdout)
    assert strict["metrics"]["fall_rule"] == "knee_sw_hyperextended"
    assert stop["outcome"] == "walked" and stop["metrics"]["fall_rules"] == "custom"
    assert stop["spec"]["limits"]["knee_stop"] == 1e4 and stop["id"] != strict["id"]
    prep = prepare(RunRequest(gait="ch6-ba", controller="phase", duration=1.5,
                              terrain="rough", delta=0.08, seed=0, phase_outputs="torso",
                              limits=fall_limits("knee-stop", ["knee_min=-0.1"])),
                   open_library())
    runs = {}
    for engine in ("python", "compiled"):
        cl = ClosedLoop(prep.model, prep.p_model, prep.controller, prep.terrain,
                        limits=prep.request.limits, engine=engine)
        runs[engine] = (cl.run(1.5), cl)
    wr, cl = runs["compiled"]
    theta = wr.sim.x[:, :5]
    knee_sw = theta[:, 3] - theta[:, 2]
    assert knee_sw.min() < -0.1  # the stop was reached ...
    assert knee_sw.min() > -0.2  # ... and held the knee (1e4 Nm/rad)
    # the stop's stiff, non-smooth torque amplifies round-off: the engines (which differ in
    # summation order only) part by 1e-6 at 0.45 s, exactly as a 1e-15 change of one initial
    # angle does on the Python engine; the outcome is the same
    assert runs["python"][0].fall is None and wr.fall is None
    np.testing.assert_allclose(wr.sim.x[:250], runs["python"][0].sim.x[:250], atol=1e-9)
