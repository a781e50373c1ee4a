"""Starts of a problem family in the spec, `--starts` validation, and the Figure 2.7 readings
(no solves: the multi-start solve itself is tested on a real chapter 4 problem in
``test_optimize_gaits.py``)."""

from __future__ import annotations

import pytest

from bipedcli.errors import InputError
from bipedcli.optimize.gaits.runner import WalkRequest, contained_request, resolve
from bipedcli.optimize.gaits.settings import CH4_PREVIOUS_READINGS


def test_a_problem_with_optimized_springs_records_its_starts_others_keep_their_ids():
    # chapter 4's defaults are the thesis's readings: also started from the previous
    # readings' optimum (continuation)
    ba, _ = resolve(WalkRequest(chapter=4, biarticular=True))
    assert ba["starts"] == ["default", "contained", "continuation"]
    nominal, _ = resolve(WalkRequest(chapter=4))
    assert nominal["starts"] == ["default", "continuation"]
    previous = dict(CH4_PREVIOUS_READINGS)
    ba, _ = resolve(WalkRequest(chapter=4, biarticular=True, overrides=previous))
    assert ba["starts"] == ["default", "contained"]
    nominal, _ = resolve(WalkRequest(chapter=4, overrides=previous))
    assert "starts" not in nominal  # a single default start: the spec (and id) of before
    one, _ = resolve(WalkRequest(chapter=4, biarticular=True, starts=("default",)))
    assert "starts" not in one
    assert "starts" not in resolve(WalkRequest(chapter=6))[0]
    fixed, _ = resolve(WalkRequest(chapter=6, biarticular=True, kappa_bar=105.0, r=2.2))
    assert "starts" not in fixed  # fixed springs: nothing is contained
    warm, _ = resolve(WalkRequest(chapter=6, biarticular=True, warm_start="abc"))
    assert "starts" not in warm and warm["warm_start"] == "abc"


def test_the_contained_problem_is_the_same_one_without_springs():
    req = WalkRequest(chapter=5, biarticular=True, wobbling_mass="active",
                      overrides={"nodes": "8"}, starts=("default", "contained"))
    twin = contained_request(req)
    spec, _ = resolve(twin)
    assert not spec["model"]["biarticular"] and spec["model"]["wobbling_mass"] == "active"
    assert spec["settings"] == resolve(req)[0]["settings"]


@pytest.mark.parametrize("starts, needle", [
    (("bogus",), "unknown start 'bogus'"),
    (("",), "unknown start"),
])
def test_bad_starts_are_rejected(starts, needle):
    with pytest.raises(InputError, match=needle):
        resolve(WalkRequest(chapter=4, biarticular=True, starts=starts))


def test_contained_needs_a_containing_problem_and_starts_exclude_warm_start():
    with pytest.raises(InputError, match="contains another"):
        resolve(WalkRequest(chapter=4, starts=("contained",)))
    with pytest.raises(InputError, match="not both"):
        resolve(WalkRequest(chapter=4, biarticular=True, starts=("default",), warm_start="x"))


def test_bad_starts_on_the_cli_exit_2_with_one_line(run_cli, tmp_library):
    res = run_cli("--library", str(tmp_library), "optimize", "walk", "--chapter", "4",
                  "--biarticular", "--starts", "default,sideways")
    assert res.exit_code == 2
    assert "sideways" in res.stderr and "Traceback" not in res.stderr
    assert not tmp_library.exists()


def test_thesis_numbers_are_found_whatever_the_starts():
    from bipedcli.report.reference import thesis_for_spec

    for starts in (None, ("default",), ("default", "contained")):
        for overrides, name in (({}, "ch4-min-sr-ba"),
                                (dict(CH4_PREVIOUS_READINGS), "ch4-min-sr-ba-knee5-rel")):
            spec, _ = resolve(WalkRequest(chapter=4, biarticular=True, criterion="min-sr",
                                          starts=starts, overrides=overrides))
            assert thesis_for_spec(spec)["reference"] == name


def test_figure_2_7_steps_cap_trajectories_b_to_d():
    from bipedcli.optimize.slipsl.runner import FIG_2_7_STEP_CAPS, resolve, trajectory_request

    for name, cap in FIG_2_7_STEP_CAPS.items():
        spec, _ = resolve(trajectory_request(name))
        assert spec["settings"]["step_length"][1] == pytest.approx(cap)
    spec_a, _ = resolve(trajectory_request("A"))
    assert spec_a["settings"]["step_length"][1] == 1.0
    literal, _ = resolve(trajectory_request("C", overrides={"step_length_max": "1.0"}))
    assert literal["settings"]["step_length"][1] == 1.0  # the speed-only reading
