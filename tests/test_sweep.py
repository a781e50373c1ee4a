"""``bipedcli sweep``: delta-bar robustness sweeps (thesis 6.4.3) and the push-map front end.

Real simulations of the shipped chapter 6 gait ``ch6-ba`` on a tiny grid (r = 1, 3; kappa_bar
= 0, 150 Nm; seed 0; delta resolution 1 cm; 5 s walks, about 0.3 s per run): the default
model walks up to 2 cm on seed 0, and (r, kappa_bar) = (3, 150 Nm) cannot walk flat ground
(the actuators saturate, as in the thesis's dark-blue region of Fig. 6.10).
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bipedcli.analysis.sweep import bisect_search, step_search
from bipedcli.store import open_library

# The readings before 2026-12-22 (torso outputs, strict rules): on this grid their outcomes
# are monotone, so bisection and stepping agree. Under the defaults (joint outputs, knee
# stop) they are not: at r 1, no springs, seed 0 falls at 7 cm but walks 8 cm (stepping 6 cm,
# bisection 8 cm).
READINGS = ("--phase-outputs", "torso", "--fall-rules", "strict")
TINY = ("--r", "1,3", "--kappa-bar", "0,150", "--seeds", "0", "--resolution", "0.01",
        "--duration", "5", *READINGS)


def _files(path: Path) -> list[str]:
    d = path / "entries"
    return sorted(p.name for p in d.iterdir() if p.suffix == ".h5") if d.is_dir() else []


@pytest.fixture(scope="module")
def cli(tmp_path_factory: pytest.TempPathFactory):
    """``cli(*args)``: the real app (module scope; tests also ask for ``shipped_library``,
    which the autouse ``_isolated_home`` hides in every test)."""
    from bipedcli.cli.app import app

    root = tmp_path_factory.mktemp("sweep")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(root / "home"))
        mp.setenv("XDG_DATA_HOME", str(root / "home" / ".local" / "share"))
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(root / "cache")))
        mp.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        runner = CliRunner()
        yield lambda *args: runner.invoke(app, list(args), catch_exceptions=False)


def _sweep(cli, lib: Path, *extra: str) -> dict:
    res = cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba", *TINY, *extra)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def serial(cli, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The tiny sweep by bisection in this process (library path, --json output)."""
    lib = tmp_path_factory.mktemp("serial") / "lib"
    return lib, _sweep(cli, lib, "--executor", "serial")


# ---------------------------------------------------------------------- the searches
@pytest.mark.parametrize("n", [1, 10, 100])
def test_bisection_equals_stepping_when_monotone_and_never_undershoots(n):
    for threshold in range(n + 1):  # walks on k <= threshold
        calls: list[int] = []

        def walks(k: int, t: int = threshold, log: list[int] = calls) -> bool:
            log.append(k)
            return k <= t

        assert bisect_search(walks, n) == threshold
        assert len(calls) <= math.ceil(math.log2(n + 1))
        assert step_search(lambda k, t=threshold: k <= t, n) == threshold
    # not monotone: one isolated fall at k = 3 of 10; stepping stops there, bisection may not
    # but it never returns less than stepping, and its answer walked with a fall just above
    outcome = [k != 3 and k <= 7 for k in range(11)]
    stepped = step_search(lambda k: outcome[k], 10)
    bisected = bisect_search(lambda k: outcome[k], 10)
    assert stepped == 2 and bisected >= stepped
    assert outcome[bisected] and not outcome[bisected + 1]


# ---------------------------------------------------------------------- the sweep
def test_tiny_sweep_bisection_equals_stepping_and_is_cached(cli, serial, shipped_library,
                                                           tmp_path):
    lib, out = serial
    assert out["kind"] == "sweep" and out["subkind"] == "delta-bar" and not out["cached"]
    assert out["r"] == [1.0, 3.0] and out["kappa_bar"] == [0.0, 150.0] and out["seeds"] == [0]
    db = np.array(out["delta_bar"])  # (r, kappa, seed) [m]
    walks_flat = np.array(out["walks_flat"])
    # huge springs saturate the +-200 Nm actuators: no walking even on flat ground (thesis)
    assert walks_flat.tolist() == [[True, True], [True, False]]
    assert db[1, 1, 0] == 0.0 and out["sr_flat"][1][1] is None
    # kappa_bar = 0 is the default model whatever r is
    assert db[0, 0, 0] == db[1, 0, 0] and out["sr_flat"][0][0] == out["sr_flat"][1][0]
    assert 0.0 < db[0, 0, 0] < 0.1  # neither flat-only nor capped: the search had work to do
    # springs cost energy on flat ground (eq. 6.18): SR grows with kappa_bar
    assert out["sr_flat"][0][1] > out["sr_flat"][0][0] > 0
    # bisection: at most ceil(log2(11)) = 4 runs per search
    assert np.max(out["runs_per_search"]) <= 4
    # the thesis's stepping search gives the same delta_bar here (the outcome is monotone)
    step = _sweep(cli, lib, "--search", "step")
    assert step["id"] != out["id"] and not step["cached"]
    assert step["delta_bar"] == out["delta_bar"] and step["walks_flat"] == out["walks_flat"]
    walked = np.array(step["runs_per_search"])[walks_flat]
    # up to the first fall, or the whole grid (10 runs) where it walks at delta_max (capped)
    n_grid = 10
    assert (walked[:, 0] == np.minimum(np.rint(db[walks_flat][:, 0] / 0.01) + 1, n_grid)).all()
    # every search result agrees with single runs: walks at delta_bar, falls one step above
    for delta, status in ((db[0, 0, 0], "ok"), (db[0, 0, 0] + 0.01, "fell")):
        res = cli("--library", str(tmp_path / "single"), "--json", "simulate", "ch6-ba",
                  *READINGS, "--springs", "1,0", "--terrain", "rough", "--delta",
                  f"{delta:.3f}", "--seed", "0", "--duration", "5")
        assert json.loads(res.stdout)["status"] == status
    # Fig. 6.12's SR at delta = 2.5 cm (off the 1 cm grid: one more run per search) is the
    # single run's SR where it walks, NaN (null) where it falls or the point fell on flat
    srr = out["sr_rough"]
    assert out["metrics"]["sr_delta"] == 0.025 and srr[1][1][0] is None
    res = cli("--library", str(tmp_path / "single"), "--json", "simulate", "ch6-ba",
              *READINGS, "--springs", "1,0", "--terrain", "rough", "--delta", "0.025",
              "--seed", "0", "--duration", "5")
    single = json.loads(res.stdout)
    if single["status"] == "ok":
        assert srr[0][0][0] == pytest.approx(single["metrics"]["sr"], rel=1e-12)
        assert out["sr_rough_mean"][0][0] == pytest.approx(srr[0][0][0])
    else:
        assert srr[0][0][0] is None and out["sr_rough_mean"][0][0] is None
    # asked again: read back, nothing simulated, nothing written; the figure from the entry
    n_files = len(_files(lib))
    png = tmp_path / "fig.png"
    again = _sweep(cli, lib, "--plot", str(png))
    assert again["cached"] and again["simulated"] == 0 and again["id"] == out["id"]
    assert again["delta_bar"] == out["delta_bar"] and len(_files(lib)) == n_files
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = cli("--library", str(lib), "report", "plot", out["id"][:12], "-o",
              str(tmp_path / "report.svg"))
    assert res.exit_code == 0 and (tmp_path / "report.svg").stat().st_size > 5000
    # the stored entry: units on the arrays, the trace, verify clean
    entry = open_library(lib).get(out["id"])
    assert entry.unit("delta_bar") == "m" and entry.unit("kappa_bar") == "Nm"
    assert entry.unit("speed_flat") == "m/s" and entry.unit("trace/delta") == "m"
    assert len(entry.array("trace/delta")) == int(np.sum(out["runs_per_search"]))
    assert entry.solver["wall_time_s"] > 0
    res = cli("--library", str(lib), "library", "verify")
    assert res.exit_code == 0, res.output
    # people get a table: rows r, columns kappa_bar, mean delta_bar in cm
    res = cli("--library", str(lib), "sweep", "delta-bar", "ch6-ba", *TINY)
    assert res.exit_code == 0 and "fell (flat)" in res.stdout and "[cm]" in res.stdout


def test_processes_and_dask_give_identical_results(cli, serial, shipped_library, tmp_path):
    lib, out = serial
    procs = _sweep(cli, tmp_path / "procs", "--workers", "2")
    dask = _sweep(cli, tmp_path / "dask", "--executor", "dask", "--workers", "2")
    a = open_library(lib).get(out["id"])
    for other in (procs, dask):
        assert not other["cached"] and other["id"] == out["id"]
        assert other["delta_bar"] == out["delta_bar"] and other["sr_flat"] == out["sr_flat"]
    b = open_library(tmp_path / "procs").get(procs["id"])
    c = open_library(tmp_path / "dask").get(dask["id"])
    assert b.solver["executor"] == "processes" and c.solver["executor"] == "dask"
    for name in a.arrays:
        np.testing.assert_array_equal(a.array(name), b.array(name), err_msg=name)
        np.testing.assert_array_equal(a.array(name), c.array(name), err_msg=name)


# ---------------------------------------------------------------------- the springs override
def _run(cli, lib: Path, *extra: str) -> tuple[dict, object]:
    res = cli("--library", str(lib), "--json", "simulate", "ch6-ba", "--duration", "3", *extra)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    return out, open_library(lib).get(out["id"])


def test_springs_override_swaps_the_springs_of_the_same_gait(cli, shipped_library, tmp_path):
    from bipedcli.control import PhaseController
    from bipedcli.models import five_link
    from bipedcli.simulate.runs import RunRequest, find_gait, find_stepdown, make_options
    from bipedcli.simulate.terrain import flat
    from bipedcli.simulate.walker import ClosedLoop

    lib = tmp_path / "lib"
    plain, e_plain = _run(cli, lib)
    assert "springs" not in plain["spec"]  # runs without --springs keep their keys
    walk = find_gait(open_library(lib), "ch6-ba")
    kb, r = (float(v) for v in walk.array("p_model")[:2])
    own, e_own = _run(cli, lib, "--springs", f"{r!r},{kb!r}")
    assert own["id"] != plain["id"] and own["spec"]["springs"] == {"r": r, "kappa_bar": kb}
    np.testing.assert_array_equal(e_own.array("u"), e_plain.array("u"))  # same robot
    # kappa_bar = 0 removes the springs whatever r is: the default model (tau = 0, eq. 6.1)
    z1, e_z1 = _run(cli, lib, "--springs", "1,0")
    _, e_z3 = _run(cli, lib, "--springs", "3,0")
    np.testing.assert_array_equal(e_z1.array("u"), e_z3.array("u"))
    nominal = five_link(preset="table_2_3", actuation="under", biarticular=None)
    ctrl = PhaseController(nominal, nominal.p_default, walk,
                           find_stepdown(open_library(lib), walk))
    loop = ClosedLoop(nominal, nominal.p_default, ctrl, flat(),
                      options=make_options(RunRequest(gait="ch6-ba")))
    wr = loop.run(3.0)
    assert wr.walked and z1["status"] == "ok"
    smp = loop.samples(wr)
    np.testing.assert_allclose(smp["x"], e_z1.array("x"), atol=1e-9)
    np.testing.assert_allclose(smp["u"], e_z1.array("u"), atol=1e-6)
    # the feedback linearization (eq. 6.15) cancels the spring torques: without saturation
    # the motion is the same for any springs, the torques (and so SR) are not
    assert z1["metrics"]["sr"] > plain["metrics"]["sr"]  # these springs save energy
    np.testing.assert_allclose(e_z1.array("x"), e_plain.array("x"), atol=1e-8)
    assert np.max(np.abs(e_z1.array("u") - e_plain.array("u"))) > 10.0
    assert e_z1.array("p_model")[0] == 0.0 and e_z1.unit("p_model").startswith("Nm")
    # huge springs: the actuators saturate at once and the robot falls on flat ground
    big, _ = _run(cli, lib, "--springs", "5,2000")
    assert big["status"] == "fell" and big["metrics"]["max_abs_u"] == pytest.approx(200.0)
    assert big["metrics"]["saturated_fraction"] > 0.5


# ---------------------------------------------------------------------- the push front end
def test_push_front_end_is_the_simulate_push_grid_entry(cli, shipped_library, tmp_path):
    args = ("ch6-ba", "--duration", "2.5")
    lib = tmp_path / "a"
    res = cli("--library", str(lib), "--json", "simulate", *args, "--push-grid",
              "fx=-300:0:300", "--push-window", "1.0:1.1")
    assert res.exit_code == 0, res.output
    simulated = json.loads(res.stdout)
    assert simulated["simulated"] == 2
    res = cli("--library", str(lib), "--json", "sweep", "push", *args,
              "--push-grid", "fx=-300:0:300",
              "--push-window", "1.0:1.1")
    assert res.exit_code == 0, res.output
    again = json.loads(res.stdout)
    assert again["cached"] and again["id"] == simulated["id"]
    # a fresh library on a Dask LocalCluster computes the same map
    res = cli("--library", str(tmp_path / "b"), "--json", "sweep", "push", *args, "--push-grid",
              "fx=-300:0:300", "--push-window", "1.0:1.1", "--executor", "dask", "--workers", "2")
    assert res.exit_code == 0, res.output
    dask = json.loads(res.stdout)
    assert not dask["cached"] and dask["id"] == simulated["id"]
    assert dask["points"] == simulated["points"] and dask["outcome"] == simulated["outcome"]


# ---------------------------------------------------------------------- bad input
_DB = ("sweep", "delta-bar", "ch6-ba")


@pytest.mark.parametrize("args,needle", [
    ((*_DB, "--r", "1:5"), "START:STOP:STEP"),
    ((*_DB, "--r", "6"), "--r value 6 is out of range; allowed: 0.01 to 5"),
    ((*_DB, "--r", "0"), "allowed: 0.01 to 5"),
    ((*_DB, "--kappa-bar", "0,2500"),
     "--kappa-bar value 2500 Nm is out of range; allowed: 0 to 2000 Nm"),
    ((*_DB, "--kappa-bar", "0:10:0"), "STEP must be > 0"),
    ((*_DB, "--r", "2,2"), "repeated"),
    ((*_DB, "--seeds", "1.5"), "integers >= 0"),
    ((*_DB, "--seeds", "3:1"), "empty range"),
    ((*_DB, "--search", "golden"), "allowed: bisect, step"),
    ((*_DB, "--executor", "mpi"), "--executor 'mpi' unknown; allowed: serial, processes, dask"),
    ((*_DB, "--scheduler", "tcp://x:1"), "applies to --executor dask only"),
    ((*_DB, "--workers", "0"), "--workers 0"),
    ((*_DB, "--delta-max", "0.2"), "--delta-max 0.2 m is out of range"),
    ((*_DB, "--resolution", "0"), "--resolution 0.0 m is out of range"),
    ((*_DB, "--sr-delta", "0.5"), "--sr-delta 0.5 m is out of range"),
    ((*_DB, "--duration", "0"), "duration"),
    ((*_DB, "--plot", "fig.gif"), "unknown format '.gif'"),
    (("sweep", "delta-bar", "no-such-gait"), "'no-such-gait' not found"),
    (("sweep", "push", "ch6-ba", "--push-grid", "fx=0:10:0"), "--push-grid 'fx=0:10:0': fx step 0"),
    (("sweep", "push", "ch6-ba", "--push-grid", "fx=0:10:5", "--push-window", "2:1"),
     "--push-window '2:1'"),
    (("sweep", "push", "slipsl-A", "--model", "slipsl", "--push-grid", "fx=0",
      "--springs", "1,1"),
     "--springs do(es) not apply"),
    (("sweep", "push", "ch6-ba", "--push-grid", "fx=0", "--executor", "threads"),
     "allowed: serial"),
    (("simulate", "ch6-ba", "--springs", "6,10"), "r = 6 is out of range; allowed: 0.01 to 5"),
    (("simulate", "ch6-ba", "--springs", "1,-1"), "kappa_bar = -1 Nm is out of range"),
    (("simulate", "ch6-ba", "--springs", "1"), "must be R,KAPPA_BAR"),
    (("simulate", "slipsl-A", "--controller", "task-fl", "--springs", "1,10"),
     "--springs: only with --controller ffpd or phase"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(run_cli, shipped_library, tmp_path,
                                                         monkeypatch, args, needle):
    monkeypatch.chdir(tmp_path)
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), *args)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr and res.stderr.startswith("error:"), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert _files(lib) == [] and not (tmp_path / "fig.gif").exists()


def test_dask_executor_without_distributed_is_a_clear_error(run_cli, shipped_library, tmp_path,
                                                            monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), *_DB, *TINY, "--executor", "dask")
    assert res.exit_code == 2
    assert "pip install 'bipedcli[distributed]'" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and _files(lib) == []


def test_wide_sweep_prints_one_row_per_r(cli, shipped_library, tmp_path):
    """More kappa_bar values than a terminal holds: one row per r with its best point, not
    a column per kappa_bar; --json keeps every value."""
    args = ("sweep", "delta-bar", "ch6-ba", "--r", "2.2", "--kappa-bar", "0:120:10",
            "--seeds", "0", "--resolution", "0.02", "--duration", "1", "--sr-delta", "0")
    res = cli("--library", str(tmp_path / "lib"), *args)
    assert res.exit_code == 0, res.output
    assert "best per r" in res.stdout and "120" not in res.stdout  # no column per kappa_bar
    rows = [ln for ln in res.stdout.splitlines() if ln.strip().startswith("│ 2.2")]
    assert len(rows) == 1, res.stdout
    out = json.loads(cli("--library", str(tmp_path / "lib"), "--json", *args).stdout)
    assert out["cached"] and len(out["kappa_bar"]) == 13
    best = int(np.argmax(np.array(out["delta_bar_mean"])[0]))
    assert f"{out['kappa_bar'][best]:g}" in rows[0]


def test_estimate_leaves_out_the_searches_of_points_that_fell_on_flat_ground(cli, serial,
                                                                            shipped_library):
    """Once the flat runs are recorded, a point that fell has no searches to estimate: the
    tiny grid's (r 3, kappa_bar 150) falls, so 3 of its 4 points' seeds are searched."""
    lib, out = serial
    coarser = tuple("0.02" if a == "0.01" else a for a in TINY)  # a sweep not stored yet
    res = cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba", *coarser,
              "--search", "step", "--dry-run")
    assert res.exit_code == 0, res.output
    est = json.loads(res.stdout)["estimate"]
    fell = sum(not w for row in out["walks_flat"] for w in row)
    assert fell == 1 and est["points"] == 4 and est["recorded_runs"] == 4 and not est["cached"]
    assert est["searches"] == 3 and est["runs"] == 4 + round(3 * est["runs_per_search"])


def test_stepping_estimate_uses_the_delta_bar_measured_on_this_gait(cli, serial,
                                                                    shipped_library):
    """The stepping search costs delta_bar / resolution + 1 runs per search: the estimate
    takes delta_bar from the stored sweeps of the same gait and settings (the tiny bisection
    sweep here, over its points that walked on flat ground), and says so; other settings (a
    longer walk) have no such sweep, so the assumed 3 cm is used and named."""
    import math

    lib, out = serial
    coarser = tuple("0.02" if a == "0.01" else a for a in TINY)
    est = json.loads(cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba",
                         *coarser, "--search", "step", "--dry-run").stdout)["estimate"]
    d = np.array(out["delta_bar"], dtype=float)
    walked = d[np.array(out["walks_flat"], dtype=bool)]
    want = min(5, math.floor(walked.mean() / 0.02 + 1e-9) + 1)  # delta_max 0.1 m / 0.02 m
    extra = 1 if walked.mean() < 0.025 else 0  # the sr_delta run when not on the path
    assert est["runs_per_search"] == want + extra
    assert "measured on this gait" in est["runs_per_search_basis"]
    assert out["id"][:12] in est["runs_per_search_basis"]
    other = tuple("6" if a == "5" else a for a in coarser)  # --duration 6: another base
    est2 = json.loads(cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba",
                          *other, "--search", "step", "--dry-run").stdout)["estimate"]
    assert "assumed" in est2["runs_per_search_basis"]
