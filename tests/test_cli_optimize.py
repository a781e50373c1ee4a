"""``bipedcli optimize`` behaviour through the real CLI and real HDF5 libraries.

Cache hits, ``--force``, failed solves, ``--spec`` files and bad options. One coarse chapter
6 gait (N = 6, under a second) is solved once per module; the physics of solved gaits is
checked in ``test_optimize_gaits.py``.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from bipedcli.optimize.solve import Solver
from bipedcli.store import open_library

BASE = ("walk", "--chapter", "6", "--nodes", "6")


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    from bipedcli.cli.app import app

    home = tmp_path_factory.mktemp("cli_opt_home")
    runner = CliRunner()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(home / "cache")))
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        # N = 6 re-integrates to ~1e-2: above verify --physics's tolerance, so it would be
        # stored "inaccurate". These tests are about the CLI and the cache, not accuracy
        # (tests/test_solve_verification.py), so the coarse grid is accepted here.
        mp.setattr("bipedcli.optimize.gaits.reintegrate.TOLERANCE", 1.0)

        def _run(*args):
            return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)

        yield _run


@pytest.fixture(scope="module")
def base(cli, tmp_path_factory):
    """A library holding one solved coarse chapter 6 walking gait."""
    root = tmp_path_factory.mktemp("cli_opt") / "lib"
    res = cli("--library", root, "--json", "optimize", *BASE)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    out = json.loads(res.stdout)
    assert out["cached"] is False and out["status"] == "ok"
    return SimpleNamespace(root=root, out=out, id=out["id"])


def snapshot(root: Path) -> dict[str, str]:
    """Content hashes of every file under ``root`` (``.index.json`` is only a cache)."""
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".index.json"}


def entries(root: Path) -> list[str]:
    return sorted(p.stem for p in (root / "entries").glob("*.h5"))


@pytest.fixture
def count_solves(monkeypatch):
    """Count IPOPT calls (through every cached Solver object)."""
    calls = []
    original = Solver.solve

    def counting(self, *a, **kw):
        calls.append(1)
        return original(self, *a, **kw)

    monkeypatch.setattr(Solver, "solve", counting)
    return calls


@pytest.fixture
def no_solve(monkeypatch):
    def forbidden(self, *a, **kw):
        raise AssertionError("IPOPT was called on a cache hit")

    monkeypatch.setattr(Solver, "solve", forbidden)


def one_line_error(res, code: int, *needles: str) -> None:
    assert res.exit_code == code, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_second_call_is_a_cache_hit_without_solving(cli, base, no_solve):
    before = snapshot(base.root)
    res = cli("--library", base.root, "--json", "optimize", *BASE)
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["id"] == base.id and out["cached"] is True and out["status"] == "ok"
    assert out["metrics"] == base.out["metrics"]
    assert "found in the library" in res.stderr
    assert snapshot(base.root) == before
    # human output says so too
    res = cli("--library", base.root, "optimize", *BASE)
    assert res.exit_code == 0 and "cached" in res.stdout


def test_force_resolves_and_replaces_the_entry(cli, base, count_solves, tmp_path):
    root = tmp_path / "lib"
    first = json.loads(cli("--library", root, "--json", "optimize", *BASE).stdout)
    n_first = len(count_solves)
    assert n_first >= 1 and first["id"] == base.id
    path = root / "entries" / f"{base.id}.h5"
    created = open_library(root).get(base.id).created
    res = cli("--library", root, "--json", "optimize", *BASE, "--force")
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["cached"] is False and out["id"] == base.id
    assert len(count_solves) > n_first
    assert out["solver"]["iterations"] > 0
    assert entries(root) == [base.id] and path.exists()
    assert open_library(root).get(base.id).created >= created
    assert out["metrics"]["avg_speed"] == pytest.approx(first["metrics"]["avg_speed"], rel=1e-6)


def test_failed_solve_is_stored_flagged_and_exits_1(cli, base, count_solves):
    before = entries(base.root)
    res = cli("--library", base.root, "--json", "optimize", *BASE, "--set", "max_iter=2")
    assert res.exit_code == 1, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    err = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(err) == 1 and "failed" in err[0] and "Maximum_Iterations_Exceeded" in err[0]
    out = json.loads(res.stdout)
    assert out["status"] == "failed" and out["cached"] is False
    assert out["solver"]["iterations"] == 2
    assert entries(base.root) == sorted([*before, out["id"]])
    stored = open_library(base.root).get(out["id"])
    assert stored.status == "failed" and stored.solver["success"] is False
    assert stored.spec["settings"]["max_iter"] == 2
    ls = json.loads(cli("--library", base.root, "--json", "library", "ls").stdout)
    assert {r["id"]: r["status"] for r in ls}[out["id"]] == "failed"
    # asking again returns the stored failure (no solve) and still exits 1
    n = len(count_solves)
    again = cli("--library", base.root, "--json", "optimize", *BASE, "--set", "max_iter=2")
    assert again.exit_code == 1 and json.loads(again.stdout)["cached"] is True
    assert len(count_solves) == n
    # a failed gait cannot seed a stepping-down gait
    snap = snapshot(base.root)
    one_line_error(cli("--library", base.root, "optimize", "stepdown", "--from",
                       out["id"][:10]), 2, "'failed'")
    assert snapshot(base.root) == snap


def test_spec_toml_is_equivalent_to_flags(cli, base, tmp_path, no_solve):
    spec = tmp_path / "walk.toml"
    spec.write_text('[walk]\nchapter = 6\nnodes = 6\n')
    res = cli("--library", base.root, "--json", "optimize", "walk", "--spec", spec)
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["id"] == base.id and out["cached"] is True
    # flags given on the command line win over the file
    spec.write_text('chapter = 6\nnodes = 9\n')
    res = cli("--library", base.root, "--json", "optimize", "walk", "--spec", spec,
              "--nodes", "6")
    assert json.loads(res.stdout)["id"] == base.id


def test_spec_set_table_is_equivalent_to_set_flags(cli, base, tmp_path):
    flags = cli("--library", base.root, "--json", "optimize", *BASE,
                "--set", "max_iter=3", "--set", "knee_st_max_deg=30")
    assert flags.exit_code == 1
    spec = tmp_path / "walk.toml"
    spec.write_text('[walk]\nchapter = 6\nnodes = 6\n[walk.set]\nmax_iter = 3\n'
                    'knee_st_max_deg = 30\n')
    res = cli("--library", base.root, "--json", "optimize", "walk", "--spec", spec)
    assert res.exit_code == 1
    a, b = json.loads(flags.stdout), json.loads(res.stdout)
    assert a["id"] == b["id"] and b["cached"] is True


def test_spec_types_match_flags_fixed_springs_and_list_ranges(cli, base, tmp_path):
    """TOML integers for float options and [lo, hi] lists for ranges give the flags' id."""
    flags = cli("--library", base.root, "--json", "optimize", *BASE, "--biarticular",
                "--kappa-bar", "10", "--r", "2", "--set", "max_iter=2",
                "--set", "knee_st_deg=5:40")
    assert flags.exit_code == 1, flags.stderr
    spec = tmp_path / "walk.toml"
    spec.write_text('[walk]\nchapter = 6\nnodes = 6\nbiarticular = true\nkappa_bar = 10\n'
                    'r = 2\n[walk.set]\nmax_iter = 2\nknee_st_deg = [5, 40]\n')
    res = cli("--library", base.root, "--json", "optimize", "walk", "--spec", spec)
    assert res.exit_code == 1, res.stderr
    a, b = json.loads(flags.stdout), json.loads(res.stdout)
    assert a["id"] == b["id"] and b["cached"] is True


def test_warm_start_sources_of_other_structures(cli, base, tmp_path):
    """A BA gait seeds a nominal problem (trajectory only); other states/inputs are refused."""
    root = tmp_path / "lib"
    ba = cli("--library", root, "--json", "optimize", *BASE, "--biarticular")
    assert ba.exit_code == 0, ba.stderr
    ba_id = json.loads(ba.stdout)["id"]
    res = cli("--library", root, "--json", "optimize", *BASE, "--warm-start", ba_id[:8])
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["status"] == "ok" and out["id"] != base.id
    # the same (local) optimum as the cold start here; a different one would be legitimate
    # but is not what this grid does
    assert out["metrics"]["objective"] == pytest.approx(base.out["metrics"]["objective"],
                                                        rel=1e-2)
    ch4 = cli("--library", root, "--json", "optimize", "walk", "--chapter", "4", "--nodes", "6",
              "--set", "max_iter=2")
    ch4_id = json.loads(ch4.stdout)["id"]
    before = snapshot(root)
    one_line_error(cli("--library", root, "optimize", *BASE, "--warm-start", ch4_id[:10]), 2,
                   ch4_id[:12], "actuation full")
    assert snapshot(root) == before


def test_fixed_springs_are_used_not_optimized(cli, tmp_path):
    root = tmp_path / "lib"
    res = cli("--library", root, "--json", "optimize", *BASE, "--biarticular",
              "--kappa-bar", "100", "--r", "2")
    assert res.exit_code == 0, res.stderr
    entry = open_library(root).get(json.loads(res.stdout)["id"])
    assert entry.spec["optimize_ba"] is False
    assert entry.spec["model"]["springs"] == {"kappa_bar": 100.0, "r": 2.0}
    assert list(entry.array("p_model")[:2]) == [100.0, 2.0]
    assert entry.array("p").size == 0 and "kappa_bar" not in entry.metrics


BAD_WALK = [
    (("--chapter", "7"), ["chapter 7"]),
    (("--criterion", "fastest"), ["'fastest'"]),
    (("--chapter", "4", "--criterion", "min-effort"), ["'min-effort'", "chapter 4"]),
    (("--set", "criterion=min-sr"), ["'min-sr'", "chapter 6"]),
    (("--set", "bogus=1"), ["'bogus'"]),
    (("--set", "novalue"), ["'novalue'"]),
    (("--set", "knee_st_max_deg=abc"), ["'abc'", "knee_st_max_deg"]),
    (("--set", "nodes=2.5"), ["'2.5'"]),
    (("--set", "torque_limit=-5"), ["torque_limit", "-5"]),
    (("--set", "step_length=0"), ["step_length", "0"]),
    (("--set", "max_iter=0"), ["max_iter", "0"]),
    (("--set", "knee_st_min_deg=50"), ["knee_st_min_deg=50", "empty range"]),
    (("--set", "t_bounds=2:1"), ["t_bounds", "empty range"]),
    (("--set", "grf_y_min=inf"), ["grf_y_min", "inf"]),
    (("--set", "scheme=gauss"), ["'gauss'"]),
    (("--set", "torque_bounds=soft"), ["torque_bounds", "'soft'", "constraint, variable"]),
    (("--nodes", "1"), ["--nodes 1 is out of range"]),
    (("--degree", "12"), ["12"]),
    (("--wobbling-mass", "heavy"), ["'heavy'"]),
    (("--wobbling-mass", "active"), ["--chapter 5"]),
    (("--linear-solver", "foo"), ["'foo'"]),
    (("--biarticular", "--kappa-bar", "10"), ["--kappa-bar"]),
    (("--kappa-bar", "10", "--r", "2"), ["--biarticular"]),
    (("--warm-start", "deadbeef"), ["'deadbeef'"]),
]


@pytest.mark.parametrize(("args", "needles"), BAD_WALK,
                         ids=[" ".join(a) for a, _ in BAD_WALK])
def test_bad_walk_options_one_line_error_exit_2_library_unchanged(cli, base, args, needles):
    before = snapshot(base.root)
    one_line_error(cli("--library", base.root, "optimize", "walk", "--chapter", "6", *args),
                   2, *needles)
    assert snapshot(base.root) == before


def test_bad_options_on_a_missing_library_create_nothing(cli, tmp_path):
    root = tmp_path / "never"
    one_line_error(cli("--library", root, "optimize", "walk", "--degree", "12"), 2, "12")
    one_line_error(cli("--library", root, "optimize", "walk", "--set", "max_iter=0"), 2,
                   "max_iter")
    assert not root.exists()


def test_bad_stepdown_options(cli, base):
    before = snapshot(base.root)
    lib = ("--library", base.root, "optimize", "stepdown")
    one_line_error(cli(*lib, "--from", "deadbeef"), 2, "'deadbeef'")
    one_line_error(cli(*lib, "--from", base.id[:8], "--drop", "0.5"), 2, "0.5")
    one_line_error(cli(*lib, "--from", base.id[:8], "--drop", "-0.1"), 2, "-0.1")
    one_line_error(cli(*lib, "--from", base.id[:8], "--set", "bogus=1"), 2, "'bogus'")
    one_line_error(cli(*lib, "--from", base.id[:8], "--set", "torque_limit=0"), 2,
                   "torque_limit")
    assert snapshot(base.root) == before


def test_bad_spec_files(cli, base, tmp_path):
    before = snapshot(base.root)
    run = ("--library", base.root, "optimize", "walk", "--spec")
    bad = tmp_path / "bad.toml"
    bad.write_text("[walk\nchapter = 6\n")
    one_line_error(cli(*run, bad), 2, str(bad), "not valid TOML")
    missing = tmp_path / "missing.toml"
    one_line_error(cli(*run, missing), 2, str(missing))
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[walk]\nchapter = 6\nspeed = 1.2\n")
    one_line_error(cli(*run, unknown), 2, "'speed'")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[walk]\nchapter = 6\ncriterion = 'min-sr'\n")
    one_line_error(cli(*run, wrong), 2, "'min-sr'")
    for body, needle in [('chapter = "six"', "'six'"), ("chapter = 6.5", "6.5"),
                         ('biarticular = "no"', "'no'"), ("set = 3", "set = 3"),
                         ('set = ["a=1"]', "set = ['a=1']"), ("warm_start = 12", "12"),
                         ("nodes = true", "nodes = True"), ("set = {x = {a = 1}}", "set.x")]:
        wrong.write_text(f"[walk]\n{body}\n")
        one_line_error(cli(*run, wrong), 2, str(wrong), needle)
    wrong.write_text("walk = 3\n")
    one_line_error(cli(*run, wrong), 2, "'walk' must be a table")
    assert snapshot(base.root) == before


def test_exit_codes_in_a_real_process(tmp_path):
    """The console script: a failed solve exits 1, a bad option 2, both without traceback."""
    exe = Path(sys.executable).with_name("bipedcli")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "bipedcli"]
    env = {**os.environ, "BIPEDCLI_SHIPPED_LIBRARY": "",
           "BIPEDCLI_CACHE": str(tmp_path / "cache")}
    lib = ["--library", str(tmp_path / "lib")]
    failed = subprocess.run([*cmd, *lib, "--json", "optimize", *BASE, "--set", "max_iter=1"],
                            capture_output=True, text=True, timeout=300, env=env)
    assert failed.returncode == 1, failed.stderr
    assert json.loads(failed.stdout)["status"] == "failed"
    bad = subprocess.run([*cmd, *lib, "optimize", *BASE, "--set", "knee_st_max_deg=x"],
                         capture_output=True, text=True, timeout=300, env=env)
    assert bad.returncode == 2 and "'x'" in bad.stderr
    assert "Traceback" not in failed.stderr + bad.stderr
