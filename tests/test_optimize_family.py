"""Continuation families and nearest-gait warm starts (real IPOPT solves on a coarse grid)."""

from __future__ import annotations

import itertools
import json

import pytest

from bipedcli.optimize.gaits.runner import WalkRequest, nearest_gait, resolve
from bipedcli.store import open_library

COARSE = ("--chapter", "6", "--nodes", "6")


@pytest.fixture(scope="module", autouse=True)
def _coarse_grid_accepted():
    """N = 6 re-integrates to ~1e-2, above verify --physics's tolerance (it would be stored
    "inaccurate"); these tests are about families and warm starts, not accuracy
    (tests/test_solve_verification.py), so the coarse grid is accepted here."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("bipedcli.optimize.gaits.reintegrate.TOLERANCE", 1.0)
        yield


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    """A three-member step-length family solved once through the real CLI."""
    from typer.testing import CliRunner

    from bipedcli.cli.app import app

    lib = tmp_path_factory.mktemp("family")
    res = CliRunner().invoke(app, ["--json", "--library", str(lib), "optimize", "walk", *COARSE,
                                   "--family", "step_length=0.22:0.26:0.02"])
    assert res.exit_code == 0, res.output
    return lib, json.loads(res.stdout)


def test_family_members_are_warm_started_in_order(family):
    lib, out = family
    members = out["members"]
    assert out["key"] == "step_length"
    assert [m["value"] for m in members] == ["0.22", "0.24", "0.26"]
    assert all(m["status"] == "ok" and not m["cached"] for m in members)
    library = open_library(lib)
    entries = [library.get(m["id"]) for m in members]
    assert entries[0].spec["warm_start"] is None
    for prev, cur in itertools.pairwise(entries):
        assert cur.spec["warm_start"] == prev.id
    lengths = [e.metrics["step_length"] for e in entries]
    assert lengths == pytest.approx([0.22, 0.24, 0.26], abs=1e-6)
    assert all("family:step_length" in e.tags for e in entries)


def test_nearest_gait_is_the_closest_member_of_the_same_family(family):
    lib, out = family
    library = open_library(lib)
    spec, _ = resolve(WalkRequest(chapter=6, nodes=6, overrides={"step_length": "0.245"}))
    near = nearest_gait(spec, library)
    assert near is not None and near.id == out["members"][1]["id"]  # 0.24
    other, _ = resolve(WalkRequest(chapter=6, nodes=8))  # another grid: another family
    assert nearest_gait(other, library) is None


def test_warm_start_nearest_records_the_source(run_cli, family, tmp_path):
    lib, out = family
    res = run_cli("--json", "--library", str(lib), "optimize", "walk", *COARSE,
                  "--set", "step_length=0.25", "--warm-start", "nearest")
    assert res.exit_code == 0, res.output
    entry = open_library(lib).get(json.loads(res.stdout)["id"])
    assert entry.spec["warm_start"] in {m["id"] for m in out["members"]}
    empty = tmp_path / "empty"
    res = run_cli("--json", "--library", str(empty), "optimize", "walk", *COARSE,
                  "--warm-start", "nearest")
    assert res.exit_code == 0, res.output
    assert open_library(empty).get(json.loads(res.stdout)["id"]).spec["warm_start"] is None


@pytest.mark.parametrize("bad", ["step_length", "step_length=0.3:0.2:0.05", "step_length=a,b",
                                 "no_such_key=1,2", "step_length=0.2:0.3:0"])
def test_bad_family_is_rejected_before_any_solve(run_cli, tmp_path, bad):
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "optimize", "walk", *COARSE, "--family", bad)
    assert res.exit_code == 2
    assert res.stderr.startswith("error:") and len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.output
    assert not (lib / "entries").exists() or not any((lib / "entries").iterdir())
