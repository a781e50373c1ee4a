"""Fall-rule sets of the 5-link walker (strict / thesis, per-limit overrides) and the
velocity-reference option of the phase controller, through the real CLI."""

from __future__ import annotations

import json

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
    common = ("--terrain", "rough", "--delta", "0.07", "--seed", "1", "--duration", "1.0")
    strict = json.loads(run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba",
                                *common).stdout)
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
                             *common, "--fall-limit", "knee_min=off").stdout)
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
