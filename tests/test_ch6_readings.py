"""Chapter 6 readings of what the thesis leaves open: step time, spring set points."""

from __future__ import annotations

import pytest

from bipedcli.errors import InputError
from bipedcli.optimize.gaits.runner import WalkRequest, build_model, resolve
from bipedcli.optimize.gaits.settings import (
    CH6_STEP_TIME_READING,
    CH6_STEP_TIME_READINGS,
    settings_for,
)
from bipedcli.report.reference import reference_gaits


def test_step_time_reading_is_the_thesis_speed_and_free_is_selectable() -> None:
    assert CH6_STEP_TIME_READING == "thesis-speed"
    T = CH6_STEP_TIME_READINGS["thesis-speed"]
    assert abs(T - 0.25 / 0.61) < 0.005  # section 6.2 step, section 6.4.1 speed
    assert settings_for(6).step_time == T
    free, _ = resolve(WalkRequest(chapter=6, overrides={"step_time": "none"}))
    assert free["settings"]["step_time"] is None
    assert settings_for(4).step_time is None and settings_for(5).step_time is None
    names = {r.name: r for r in reference_gaits()}
    for base in ("ch6-default", "ch6-ba", "ch6-robust"):
        assert resolve(names[base].request)[0]["settings"]["step_time"] == T
        assert resolve(names[base + "-free-t"].request)[0]["settings"]["step_time"] is None


def test_spring_rest_angles_are_a_setting_in_the_model_spec_only_when_set() -> None:
    plain, _ = resolve(WalkRequest(chapter=6, biarticular=True))
    assert "rest" not in plain["model"] and "spring_rest" not in plain["settings"]
    spec, st = resolve(WalkRequest(chapter=6, biarticular=True,
                                   overrides={"spring_rest": "0.1:-0.2"}))
    assert st.spring_rest == (0.1, -0.2)
    assert spec["model"]["rest"] == {"phi_h0": 0.1, "phi_k0": -0.2}
    p = dict(zip(build_model(spec["model"]).p_names, build_model(spec["model"]).p_default,
                 strict=True))
    assert (p["phi_h0"], p["phi_k0"]) == (0.1, -0.2)
    with pytest.raises(InputError):
        resolve(WalkRequest(chapter=6, biarticular=True, overrides={"spring_rest": "0.1"}))
