"""Disturbance maps: ``bipedcli simulate ... --push-grid`` (thesis Fig. 3.11).

Cheap: the constant-stiffness SLIP-SL template on gait A (about 1 s per 5 s run); a 3 x 2
grid shows both outcomes (the unpushed point walks, pushes of 50 N make it fall).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.analysis.pushmap import parse_push_grid, parse_push_window
from bipedcli.errors import InputError
from bipedcli.store import open_library

GRID = "fx=-50:50:50,fy=0:50:50"
BASE = ("simulate", "slipsl-A", "--model", "slipsl", "--duration", "5")


def _files(path: Path) -> list[str]:
    d = path / "entries"
    return sorted(p.name for p in d.iterdir() if p.suffix == ".h5") if d.is_dir() else []


def _map(run_cli, lib: Path, *extra: str) -> dict:
    res = run_cli("--library", str(lib), "--json", *BASE, "--push-grid", GRID, *extra)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


# ---------------------------------------------------------------------- parsing
def test_grid_parsing():
    g = parse_push_grid("fx=-150:150:25,fy=-150:150:25")
    assert g.shape == (13, 13) and g.fx.values[0] == -150 and g.fx.values[-1] == 150
    g = parse_push_grid("fx=0:0.3:0.1")  # no float noise, stop included, fy = 0
    assert g.fx.values == (0.0, 0.1, 0.2, 0.3) and g.fy.values == (0.0,)
    assert parse_push_grid("fy=5, fx=0:10:4").fx.values == (0.0, 4.0, 8.0)
    assert parse_push_window("10.0:10.1") == (10.0, 10.1)
    with pytest.raises(InputError, match="at most 2000"):
        parse_push_grid("fx=0:100:1,fy=0:100:1")
    with pytest.raises(InputError, match="at most 2000"):  # counted, not built
        parse_push_grid("fx=0:1e12:1e-3")


# ---------------------------------------------------------------------- the map
def test_map_agrees_with_single_runs_and_is_cached(run_cli, tmp_library, shipped_library,
                                                   tmp_path):
    out = _map(run_cli, tmp_library)
    assert out["kind"] == "sweep" and out["subkind"] == "push-map" and not out["cached"]
    assert out["fx"] == [-50.0, 0.0, 50.0] and out["fy"] == [0.0, 50.0]
    assert out["simulated"] == 6
    flat = [c for row in out["outcome"] for c in row]
    assert "survived" in flat and "fell" in flat, out["outcome"]
    assert out["outcome"][0][1] == "survived"  # no push: the natural gait walks
    assert out["metrics"]["n_survived"] == flat.count("survived")
    # every point agrees with the same push simulated as a single run in a fresh library
    fresh = tmp_path / "fresh"
    for p in out["points"][:2] + out["points"][3:5]:
        res = run_cli("--library", str(fresh), "--json", *BASE,
                      "--push", f"2.0:2.1:{p['fx']}:{p['fy']}")
        single = json.loads(res.stdout)
        assert single["cached"] is False and single["id"] == p["run"]
        assert single["outcome"] == {"survived": "walked"}.get(p["outcome"], p["outcome"])
        assert single["metrics"]["fall_time"] == p["fall_time"]
    # the map entry: datasets with units, verify clean
    entry = open_library(tmp_library).get(out["id"])
    assert entry.array("outcome").shape == (2, 3) and entry.unit("fall_time") == "s"
    assert entry.spec["window"] == {"t0": 2.0, "t1": 2.1}
    assert entry.spec["base"]["subkind"] == "slipsl"
    n_files = len(_files(tmp_library))
    assert n_files == 1  # the map only (no --keep-runs)
    # second call: read back, nothing simulated, nothing written
    again = _map(run_cli, tmp_library)
    assert again["cached"] is True and again["simulated"] == 0
    assert again["outcome"] == out["outcome"] and again["id"] == out["id"]
    assert len(_files(tmp_library)) == n_files
    # the table: rows fy (largest first), columns fx
    res = run_cli("--library", str(tmp_library), *BASE, "--push-grid", GRID)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("│")]
    cells = [[c.strip() for c in ln.strip("│").split("│")] for ln in lines]
    assert [c[0] for c in cells] == ["50", "0"]
    sym = {"survived": "o", "fell": "x"}
    assert cells[1][1:] == [sym[c] for c in out["outcome"][0]]
    assert cells[0][1:] == [sym[c] for c in out["outcome"][1]]
    res = run_cli("--library", str(tmp_library), "library", "verify")
    assert res.exit_code == 0, res.output


def test_workers_give_identical_results(run_cli, tmp_path, shipped_library):
    """Serial vs two worker processes (which also store the point runs: --keep-runs)."""
    serial = _map(run_cli, tmp_path / "serial")
    parallel = _map(run_cli, tmp_path / "parallel", "--workers", "2", "--keep-runs")
    assert parallel["cached"] is False and parallel["simulated"] == 6
    assert len(_files(tmp_path / "parallel")) == 7  # six runs (stored by the workers), map
    p = parallel["points"][4]
    res = run_cli("--library", str(tmp_path / "parallel"), "--json", *BASE,
                  "--push", f"2.0:2.1:{p['fx']}:{p['fy']}")
    single = json.loads(res.stdout)
    assert single["cached"] is True and single["id"] == p["run"]
    assert parallel["id"] == serial["id"]
    assert parallel["outcome"] == serial["outcome"]
    assert parallel["points"] == serial["points"]  # run ids, fall times, reasons
    a = open_library(tmp_path / "serial").get(serial["id"])
    b = open_library(tmp_path / "parallel").get(parallel["id"])
    np.testing.assert_array_equal(a.array("outcome"), b.array("outcome"))
    np.testing.assert_array_equal(a.array("fall_time"), b.array("fall_time"))


@pytest.mark.parametrize(
    "extra,needle",
    [
        (("--push-grid", "fx=-150:150"), "START:STOP:STEP"),
        (("--push-grid", "fz=0:10:5"), "'fz=0:10:5'"),
        (("--push-grid", "fx=0:10:0"), "step 0 must be > 0"),
        (("--push-grid", "fx=10:0:5"), "empty"),
        (("--push-grid", "fx=a:10:5"), "'a' is not a number"),
        (("--push-grid", ""), "malformed"),
        (("--push-grid", "fx=0:1000:10,fy=0:1000:10"), "at most 2000"),
        (("--push-grid", "fx=0:10:5,fx=0:10:5"), "twice"),
        (("--push-grid", "fx=0:10:5", "--push-window", "2.1:2.0"), "--push-window"),
        (("--push-grid", "fx=0:10:5", "--workers", "0"), "--workers"),
        (("--push-grid", "fx=0:10:5", "--push-window", "4:5.5"), "--duration 5 s"),
        (("--push-window", "2:2.1"), "--push-grid maps only"),
        (("--keep-runs",), "--push-grid maps only"),
        (("--push-grid", "fx=0:10:5", "--fail-on-fall"), "--fail-on-fall"),
    ],
)
def test_bad_grids_exit_2_and_write_nothing(run_cli, tmp_library, shipped_library, extra,
                                            needle):
    res = run_cli("--library", str(tmp_library), *BASE, *extra)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert _files(tmp_library) == []


def test_five_link_map_uses_the_thesis_window_and_longer_runs(run_cli, tmp_library,
                                                              shipped_library):
    """5-link phase runs: window 10.0-10.1 s by default, runs of 10.1 + 5 s without --duration.
    (-600 N: the 0.61 m/s ch6-ba survives -300 N.)"""
    res = run_cli("--library", str(tmp_library), "--json", "simulate", "ch6-ba", "--controller",
                  "phase", "--push-grid", "fx=-600:0:600", "--keep-runs")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["spec"]["window"] == {"t0": 10.0, "t1": 10.1}
    assert out["spec"]["base"]["subkind"] == "phase"
    assert out["spec"]["base"]["spec"]["duration"] == pytest.approx(15.1)
    assert out["fy"] == [0.0] and out["outcome"] == [["fell", "survived"]]
    fell = out["points"][0]
    assert 10.0 < fell["fall_time"] < 15.1 and fell["fall_reason"]
    run = open_library(tmp_library).get(fell["run"])
    assert run.kind == "run" and run.spec["pushes"] == [
        {"t0": 10.0, "t1": 10.1, "fx": -600.0, "fy": 0.0}]


def test_run_types_without_pushes_are_refused_before_running(run_cli, tmp_library,
                                                             shipped_library):
    res = run_cli("--library", str(tmp_library), "simulate", "slipsl-A", "--controller",
                  "task-fl", "--push-grid", "fx=0:10:10", "--duration", "11")
    assert res.exit_code == 2, res.output
    assert "push" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert _files(tmp_library) == []
