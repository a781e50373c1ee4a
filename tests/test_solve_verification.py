"""Solve-time verification: a gait that IPOPT solves but that fails ``verify --physics``'s
re-integration is stored as ``inaccurate`` and the command exits 1 (issue 15/16).

Real solves on grids too coarse for the physics: chapter 4 nominal min-SR with N = 4
elements (each ~0.2 s long; re-integration error ~0.3 rad/s) and trajectory A with N = 2
per phase (~3e-3).
"""

from __future__ import annotations

import json

import pytest

from bipedcli.store import open_library


def _solve(run_cli, lib, *args):
    res = run_cli("--library", str(lib), "--json", "optimize", *args)
    out = json.loads(res.stdout[: res.stdout.rindex("}") + 1])
    return res, out, open_library(lib).get(out["id"])


@pytest.mark.slow
def test_coarse_walk_is_stored_inaccurate_and_exits_1(run_cli, tmp_library):
    from bipedcli.optimize.gaits.reintegrate import TOLERANCE, reintegration_errors

    res, out, entry = _solve(run_cli, tmp_library, "walk", "--chapter", "4", "--criterion",
                             "min-sr", "--nodes", "4")
    assert res.exit_code == 1
    assert "inaccurate" in res.stderr and "re-integration error" in res.stderr
    assert out["status"] == entry.status == "inaccurate"
    assert entry.solver["status"] == "Solve_Succeeded"  # IPOPT alone would have said ok
    ver = entry.solver["verification"]
    assert not ver["passed"] and ver["problems"]
    # the recorded errors are verify --physics's own numbers for the stored entry
    err = reintegration_errors(entry)
    assert err["element_error"] > TOLERANCE
    assert ver["errors"]["element_error"] == pytest.approx(err["element_error"], rel=1e-6)
    # asking again returns the stored verdict (and exits 1 again) without solving
    again = run_cli("--library", str(tmp_library), "optimize", "walk", "--chapter", "4",
                    "--criterion", "min-sr", "--nodes", "4")
    assert again.exit_code == 1 and "found in the library" in again.stderr
    # an inaccurate gait is not offered as a warm start by `nearest`
    lib = open_library(tmp_library)
    assert [s.id for s in lib.list(kind="gait", status="ok")] == []


@pytest.mark.slow
def test_coarse_slipsl_is_stored_inaccurate_and_exits_1(run_cli, tmp_library):
    res, out, entry = _solve(run_cli, tmp_library, "slipsl", "--trajectory", "A", "--nodes",
                             "2")
    assert res.exit_code == 1
    assert out["status"] == entry.status == "inaccurate"
    assert entry.solver["status"] == "Solve_Succeeded"
    assert not entry.solver["verification"]["passed"]
    # `library verify --physics` reports nothing for it: only `ok` gaits are claimed accurate
    ver = run_cli("--library", str(tmp_library), "library", "verify", "--physics")
    assert ver.exit_code == 0, ver.stdout
