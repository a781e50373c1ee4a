"""``bipedcli simulate`` through the real CLI: run entries, caching, bad options."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.store import open_library


@pytest.fixture
def lib_path(sim_gaits, monkeypatch) -> Path:
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    monkeypatch.setenv("BIPEDCLI_CACHE", str(sim_gaits["cache"]))
    return Path(sim_gaits["library"])


def _files(path: Path) -> list[str]:
    return sorted(p.name for p in (path / "entries").iterdir())


def test_simulate_json_stores_a_cached_run_entry(run_cli, lib_path, sim_gaits):
    gid = sim_gaits["ch6"][:10]
    args = ("--library", str(lib_path), "--json", "simulate", gid, "--controller", "phase",
            "--terrain", "rough", "--delta", "0.01", "--seed", "3", "--duration", "3",
            "--push", "1.0:1.1:-20:0")
    res = run_cli(*args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["cached"] is False and out["outcome"] in ("walked", "fell")
    for key in ("steps", "distance", "avg_speed", "sr", "cot", "max_abs_u", "tracking_rms"):
        assert key in out["metrics"]
    entry = open_library(lib_path).get(out["id"])
    assert entry.kind == "run" and entry.subkind == "phase"
    assert entry.spec["gait"] == sim_gaits["ch6"]
    assert entry.spec["terrain"]["kind"] == "rough" and entry.spec["terrain"]["seed"] == 3
    assert entry.spec["pushes"] == [{"t0": 1.0, "t1": 1.1, "fx": -20.0, "fy": 0.0}]
    n = entry.array("t").size
    assert entry.array("x").shape == (n, 10) and entry.array("u").shape == (n, 4)
    assert entry.array("points").shape == (n, 6, 2) and entry.unit("points") == "m"
    assert entry.array("phase").shape == (n,) and entry.unit("phase") == "rad"
    assert entry.array("reference").shape == (n,)
    kinds = {e["kind"] for e in entry.meta["events"]}
    assert {"touchdown", "lift_off", "push_start", "push_end"} <= kinds
    td = entry.array("touchdowns")
    assert td.shape[1] == 3 and np.all(np.diff(td[:, 1]) > 0)
    # the terrain is stored and under every touch-down
    tx, ty = entry.array("terrain/x"), entry.array("terrain/y")
    np.testing.assert_allclose(np.interp(td[:, 1], tx, ty), td[:, 2], atol=1e-7)
    again = json.loads(run_cli(*args).stdout)
    assert again["id"] == out["id"] and again["cached"] is True
    forced = json.loads(run_cli(*args, "--force").stdout)
    assert forced["id"] == out["id"] and forced["cached"] is False


def test_level_terrains_are_the_flat_run(run_cli, lib_path, sim_gaits):
    """Zero-amplitude rough ground and a 0 degree slope are flat ground: one run entry."""
    gid = sim_gaits["ch6"][:10]
    base = ("--library", str(lib_path), "--json", "simulate", gid, "--duration", "0.5")
    flat = json.loads(run_cli(*base).stdout)
    assert flat["spec"]["terrain"] == {"kind": "flat", "height": 0.0}
    for extra in (("--terrain", "rough", "--delta", "0", "--seed", "4"),
                  ("--terrain", "slope", "--slope-deg", "0")):
        same = json.loads(run_cli(*base, *extra).stdout)
        assert same["id"] == flat["id"] and same["cached"] is True, extra
    rough = json.loads(run_cli(*base, "--terrain", "rough", "--delta", "0.001").stdout)
    assert rough["id"] != flat["id"] and rough["spec"]["terrain"]["kind"] == "rough"


def test_simulate_human_summary_and_fail_on_fall(run_cli, lib_path, sim_gaits):
    gid = sim_gaits["ch6"][:10]
    res = run_cli("--library", str(lib_path), "simulate", gid, "--duration", "4",
                  "--push", "1.0:1.3:-600:0")
    assert res.exit_code == 0, res.output
    assert "outcome" in res.stdout and "fell" in res.stdout
    res = run_cli("--library", str(lib_path), "simulate", gid, "--duration", "4",
                  "--push", "1.0:1.3:-600:0", "--fail-on-fall")
    assert res.exit_code == 1
    assert "fell" in res.stderr and len(res.stderr.strip().splitlines()) <= 2


@pytest.mark.parametrize(
    "extra,needle",
    [
        (("--duration", "-1"), "--duration"),
        (("--controller", "pid"), "--controller 'pid' unknown"),
        (("--terrain", "rough", "--delta", "0.2"), "--delta"),
        (("--terrain", "moon"), "--terrain 'moon'"),
        (("--push", "1:0.5:10:0"), "push"),
        (("--gains", "fast"), "--gains"),
        (("--method", "Euler"), "Euler"),
        (("--ds-allocation", "pinv"), "--ds-allocation: only with --controller task-fl"),
        (("--friction", "0.6"), "--friction: only with --controller task-fl"),
        (("--switch-blend", "0"), "--switch-blend: only with --controller vslipsl or vs-ba"),
        (("--landing-speed", "0"), "--landing-speed: only with --controller vslipsl"),
        (("--liftoff", "first"), "--liftoff: only with --controller vslipsl or vs-ba"),
        (("--ds-control", "fl"), "--ds-control: only with --controller vs-ba"),
        (("--gravity-fade",), "--gravity-fade: only with --controller vs-ba"),
        (("--contact-limits",), "--contact-limits: only with --controller vs-ba"),
        (("--ss-allocation", "cop"), "--ss-allocation: only with --controller task-fl"),
    ],
)
def test_bad_options_exit_2_and_write_nothing(run_cli, lib_path, sim_gaits, extra, needle):
    before = _files(lib_path)
    res = run_cli("--library", str(lib_path), "simulate", sim_gaits["ch6"][:10], *extra)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert _files(lib_path) == before


def test_unknown_gait_exit_2(run_cli, lib_path):
    before = _files(lib_path)
    res = run_cli("--library", str(lib_path), "simulate", "no-such-gait")
    assert res.exit_code == 2
    assert "no-such-gait" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    res = run_cli("--library", str(lib_path), "simulate", "ffffffff")
    assert res.exit_code == 2
    assert _files(lib_path) == before


def test_simulate_help_has_examples(run_cli):
    res = run_cli("simulate", "--help")
    assert res.exit_code == 0
    assert "Examples" in res.stdout and "--controller" in res.stdout


@pytest.mark.parametrize(("extra", "needle"), [
    (("--ds-allocation", "bogus"), "ds_allocation 'bogus'"),
    (("--ds-ankle", "left"), "ds_ankle 'left'"),
    (("--weighting", "both"), "weighting 'both'"),
])
def test_task_fl_double_stance_options_are_checked(run_cli, shipped_library, tmp_path, extra,
                                                   needle):
    res = run_cli("--library", str(tmp_path / "lib"), "simulate", "slipsl-A",
                  "--controller", "task-fl", *extra)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "lib" / "entries").exists() or not any(
        (tmp_path / "lib" / "entries").iterdir())


def test_task_fl_double_stance_options_reach_the_run(run_cli, shipped_library, tmp_path):
    args = ("--library", str(tmp_path / "lib"), "--json", "simulate", "slipsl-A",
            "--controller", "task-fl", "--duration", "0.5")
    runs = {}
    for extra in ((), ("--ds-allocation", "pinv", "--ds-ankle", "front",
                       "--weighting", "joint", "--friction", "0.6")):
        res = run_cli(*args, *extra)
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        runs[extra] = open_library(tmp_path / "lib").get(out["id"]).spec["settings"]
    default, chosen = runs.values()
    assert (default["ds_allocation"], default["ds_ankle"], default["weighting"],
            default["friction"]) == ("contact", "rear", "generalized", None)
    assert (chosen["ds_allocation"], chosen["ds_ankle"], chosen["weighting"],
            chosen["friction"]) == ("pinv", "front", "joint", 0.6)


@pytest.mark.parametrize(("controller", "extra", "needle"), [
    ("vslipsl", ("--liftoff", "bogus"), "liftoff 'bogus' unknown; allowed: first, template"),
    ("vslipsl", ("--torso-acc", "free"), "torso_acc 'free' unknown"),
    ("vslipsl", ("--switch-blend", "-1"), "--switch-blend -1.0 s is out of range"),
    ("vs-ba", ("--liftoff", "first"), "--liftoff 'first' unknown; allowed: template, force"),
    ("vs-ba", ("--switch-blend", "-0.1"), "--switch-blend -0.1 s is out of range"),
    ("vs-ba", ("--ds-control", "pid"), "'pid'"),
    ("vs-ba", ("--torso-acc", "consistent"), "--torso-acc: only with --controller vslipsl"),
])
def test_robot_on_template_options_are_checked(run_cli, shipped_library, tmp_path, controller,
                                               extra, needle):
    res = run_cli("--library", str(tmp_path / "lib"), "simulate", "slipsl-ch3",
                  "--controller", controller, *extra)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_vslipsl_robot_options_reach_the_run(run_cli, shipped_library, tmp_path):
    base = ("--library", str(tmp_path / "lib"), "--json", "simulate", "slipsl-ch3",
            "--controller", "vslipsl", "--duration", "0.3")
    res = run_cli(*base)
    assert res.exit_code == 0, res.output
    default_id = json.loads(res.stdout)["id"]
    default = open_library(tmp_path / "lib").get(default_id).spec
    assert (default["settings"]["switch_blend"], default["settings"]["torso_acc"],
            default["settings"]["liftoff"], default["settings"]["landing_speed"]) == (
                0.1, "consistent", "first", 0.05)
    res = run_cli(*base, "--switch-blend", "0", "--torso-acc", "min-norm", "--liftoff",
                  "template", "--landing-speed", "0")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    written = open_library(tmp_path / "lib").get(out["id"]).spec["settings"]
    assert (written["switch_blend"], written["torso_acc"], written["liftoff"],
            written["landing_speed"]) == (0.0, "min-norm", "template", 0.0)
    assert out["id"] != default_id  # a different run (the settings are in the cache key)


def test_vsba_double_stance_options_reach_the_run(run_cli, shipped_library, tmp_path):
    res = run_cli("--library", str(tmp_path / "lib"), "--json", "simulate", "slipsl-vsba",
                  "--controller", "vs-ba", "--duration", "0.3", "--ds-control", "pd-gravity",
                  "--gravity-fade")
    assert res.exit_code == 0, res.output
    spec = open_library(tmp_path / "lib").get(json.loads(res.stdout)["id"]).spec
    assert spec["controller"]["ds_control"] == "pd-gravity"
    assert spec["controller"]["gravity_fade"] is True
