"""The shipped reference gaits: present, named, physically verified, small."""

from __future__ import annotations

import json

import pytest

from bipedcli.report.reference import (
    SLIPSL_EXTRA,
    SLIPSL_REFERENCES,
    reference_gaits,
    select,
    slipsl_request,
)
from bipedcli.store import open_library


def test_every_reference_gait_is_shipped_ok_and_named(shipped_library, tmp_path):
    lib = open_library(tmp_path / "user")
    for ref in reference_gaits():
        entry = lib.get(ref.name)
        assert entry.layer == "shipped" and entry.status == "ok", ref.name
        assert select(ref, lib).id == entry.id, f"{ref.name}: tag is not on the best solve"
        if ref.stepdown:
            sd = lib.get(f"{ref.name}-stepdown")
            assert sd.spec["from"] == entry.id
            assert -0.11 - 1e-6 <= sd.metrics["landing_height"] <= -0.10 + 1e-6


@pytest.mark.parametrize("name", [*SLIPSL_REFERENCES, *SLIPSL_EXTRA])
def test_slipsl_trajectories_are_shipped(shipped_library, tmp_path, name):
    from bipedcli.optimize.slipsl.runner import resolve

    lib = open_library(tmp_path / "user")
    entry = lib.get(f"slipsl-{name}")
    assert entry.subkind == "slipsl" and entry.status == "ok" and entry.layer == "shipped"
    found = lib.find("gait", "slipsl", resolve(slipsl_request(name))[0])
    assert found is not None and found.id == entry.id  # the name is on what `make gaits` solves


def test_shipped_library_passes_verify_physics_and_stays_small(shipped_library, run_cli,
                                                               tmp_path):
    res = run_cli("--json", "--library", str(tmp_path / "user"), "library", "verify",
                  "--physics")
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout)
    listed = run_cli("--json", "--library", str(tmp_path / "user"), "library", "ls",
                     "--kind", "gait")
    n = len(json.loads(listed.stdout))  # the shipped tune entries have no physics to check
    assert report["physics_checked"] == n >= len(reference_gaits())
    size = sum(p.stat().st_size for p in (shipped_library / "entries").iterdir())
    assert size < 5e6


@pytest.mark.parametrize("suffix", ["", "-knee5-rel"])
@pytest.mark.parametrize("criterion", ["min-sr", "max-speed", "min-torque"])
def test_shipped_ba_gaits_beat_nominal_on_their_chapter_4_criterion(shipped_library, tmp_path,
                                                                     criterion, suffix):
    """BA contains nominal (kappa_bar = 0): its optimum can only be better (thesis Table 4.1),
    under the default readings of eqs. 4.15 and 4.17 and under the previous ones."""
    lib = open_library(tmp_path / "user")
    nominal, ba = (lib.get(f"ch4-{criterion}-{m}{suffix}") for m in ("nominal", "ba"))
    key = {"min-sr": "sr", "max-speed": "step_time", "min-torque": "torque_limit"}[criterion]
    assert ba.metrics[key] < nominal.metrics[key]


@pytest.mark.parametrize("args", [("--biarticular", "--criterion", "min-torque"),
                                  ("--criterion", "max-speed")])
def test_plain_chapter_4_commands_return_the_shipped_references(shipped_library, run_cli,
                                                                tmp_path, args):
    """From an empty user library the plain command (the thesis's readings; min torque on
    N = 24) is found in the shipped library: the entry named by its reference."""
    res = run_cli("--library", str(tmp_path / "user"), "--json", "optimize", "walk",
                  "--chapter", "4", *args)
    assert res.exit_code == 0 and "found in the library" in res.stderr
    out = json.loads(res.stdout[: res.stdout.rindex("}") + 1])
    crit, model = args[-1], "ba" if "--biarticular" in args else "nominal"
    entry = open_library(tmp_path / "user").get(f"ch4-{crit}-{model}")
    assert out["id"] == entry.id and entry.layer == "shipped"
    st = entry.spec["settings"]
    assert st["knee_st"][0] == 0.0 and st["rate_bound"] == "absolute"
    assert st["nodes"] == (24 if crit == "min-torque" else 12)


def test_chapter_4_ba_figures_under_the_thesis_readings(shipped_library, tmp_path):
    """Issue 16: min-torque BA within 10 % of the thesis's 4.6 Nm; the BA max-speed gait
    within eq. 4.17 as written (absolute link rates; imposed at the collocation points, the
    dense maximum reaches 10.001 rad/s) and the previous readings' one not (11.5 rad/s)."""
    lib = open_library(tmp_path / "user")
    assert lib.get("ch4-min-torque-ba").metrics["torque_limit"] == pytest.approx(4.6, rel=0.1)
    rate = lib.get("ch4-max-speed-ba").metrics["max_abs_link_rate"]
    assert rate == pytest.approx(10.0, abs=0.01)
    assert lib.get("ch4-max-speed-ba-knee5-rel").metrics["max_abs_link_rate"] > 11


def test_stepdown_from_a_non_chapter_6_gait_is_refused(shipped_library, run_cli, tmp_path):
    lib = tmp_path / "user"
    res = run_cli("--library", str(lib), "optimize", "stepdown", "--from", "ch4-min-sr-ba")
    assert res.exit_code == 2 and "continues a chapter 6 walking gait" in res.stderr
    assert not (lib / "entries").exists() or not any((lib / "entries").iterdir())
