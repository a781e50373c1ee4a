"""``bipedcli tune``: gains by PSO / CMA-ES over cached closed-loop runs.

Real runs of the shipped gaits on tiny budgets: the chapter 6 gait ``ch6-ba`` with the phase
controller (two gains; 1.5 s walks, about 0.1 s each) and, once, the chapter 4 gait
``ch4-min-sr-ba`` with the ten FF+PD gains (0.5 s walks).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bipedcli.store import open_library
from bipedcli.tune.optimizers import make_optimizer
from bipedcli.tune.problem import FALL_PENALTY, gain_space, penalty

PHASE = ("tune", "ch6-ba", "--controller", "phase", "--duration", "1.5", "--budget", "6",
         "--pop", "3", "--bounds", "Kp=5000:15000,Kd=100:400")


def _runs(path: Path) -> int:
    d = path / "entries"
    return (sum(1 for p in d.iterdir() if p.suffix == ".h5" and not p.name.startswith("."))
            if d.is_dir() else 0)  # not the ".tmp." files of a write in progress


@pytest.fixture(scope="module")
def cli(tmp_path_factory: pytest.TempPathFactory):
    """``cli(*args)``: the real app with the shipped library visible (module scope)."""
    from bipedcli.cli.app import app

    root = tmp_path_factory.mktemp("tune")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(root / "home"))
        mp.setenv("XDG_DATA_HOME", str(root / "home" / ".local" / "share"))
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(root / "cache")))
        mp.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        runner = CliRunner()
        yield lambda *args: runner.invoke(app, list(args), catch_exceptions=False)


def _tune(cli, lib: Path, *args: str) -> dict:
    res = cli("--library", str(lib), "--json", *args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def serial(cli, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    lib = tmp_path_factory.mktemp("serial") / "lib"
    return lib, _tune(cli, lib, *PHASE, "--executor", "serial")


# ---------------------------------------------------------------------- the problem
def test_penalty_orders_every_fall_after_every_walk_and_later_falls_first():
    assert penalty(0, 9.0, 10.0) < penalty(0, 1.0, 10.0) < penalty(-1, None, 10.0)
    assert penalty(0, 10.0, 10.0) == FALL_PENALTY  # the best fall is still infeasible


def test_bounds_overrides_groups_and_single_gains():
    s = gain_space("ffpd", "Kp=0:800,Kd5=0:50")
    assert s.lower == (0.0,) * 10 and s.upper[:5] == (800.0,) * 5
    assert s.upper[5:] == (100.0,) * 4 + (50.0,)
    assert gain_space("task-fl", "KD=1:2").lower == (0.0, 1.0) * 3


@pytest.mark.parametrize("method", ["pso", "cma"])
def test_optimizers_stay_in_the_box_and_repeat_per_seed(method):
    space = gain_space("ffpd", "Kp=100:200,Kd=1:2")
    lo, hi = np.asarray(space.lower), np.asarray(space.upper)
    target = np.linspace(-0.5, 1.5, space.dim)  # partly outside: pushes to the bounds

    def history(seed: int) -> np.ndarray:
        opt = make_optimizer(method, space.dim, 6, seed)
        out = []
        for _ in range(15):
            Z = opt.ask()
            np.random.seed(123)  # a disturbance of the global stream between asks
            out += [space.to_gains(z) for z in Z]
            opt.tell(((Z - target) ** 2).sum(axis=1))
        return np.array(out)

    h = history(4)
    assert np.all(h >= lo) and np.all(h <= hi)
    assert np.any(np.isclose(h, hi)) and np.any(np.isclose(h, lo))  # it reached the bounds
    np.testing.assert_array_equal(h, history(4))
    assert not np.array_equal(h, history(5))


# ---------------------------------------------------------------------- the tune
def test_tiny_phase_tune_entry_baselines_and_read_back(cli, serial, shipped_library):
    lib, out = serial
    e = open_library(lib).get(out["id"])
    assert e.kind == "tune" and e.subkind == "pso" and e.status == "ok"
    g = e.array("history/gains")
    assert g.shape == (6, 2) and e.unit("history/gains") == "1/s^2,1/s"
    assert np.all(g >= [5000, 100]) and np.all(g <= [15000, 400])
    v = e.array("history/value")
    assert e.metrics["best_value"] == v.min() == e.array("history/best_value")[-1]
    np.testing.assert_array_equal(e.array("best_gains"), g[int(np.argmin(v))])
    # each evaluation is the ordinary run of `simulate --gains`
    run = open_library(lib).get(e.metrics["best_run"])
    assert run.spec["controller"]["kp"] == g[int(np.argmin(v))][0]
    assert run.metrics["sr"] == pytest.approx(v.min())
    assert out["baselines"]["default"]["outcome"] == 1  # 9700, 220 walks
    # a second identical call reads the tune back; simulate --gains tune:ID uses its gains
    again = _tune(cli, lib, *PHASE, "--executor", "serial")
    assert again["cached"] and again["id"] == out["id"]
    res = _tune(cli, lib, "simulate", "ch6-ba", "--duration", "1.5", "--gains",
                f"tune:{out['id'][:10]}")
    assert res["id"] == e.metrics["best_run"] and res["cached"]
    assert cli("--library", str(lib), "library", "verify").exit_code == 0


def test_report_plot_draws_the_convergence(cli, serial, shipped_library, tmp_path):
    lib, out = serial
    png = tmp_path / "tune.png"
    res = cli("--library", str(lib), "report", "plot", out["id"][:12], "-o", str(png))
    assert res.exit_code == 0, res.output
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_same_seed_same_history_on_every_executor(cli, serial, shipped_library, tmp_path):
    lib, out = serial
    a = open_library(lib).get(out["id"])
    for name, extra in (("procs", ("--workers", "2")),
                        ("dask", ("--executor", "dask", "--workers", "2"))):
        other = _tune(cli, tmp_path / name, *PHASE, *extra)
        assert not other["cached"] and other["id"] == out["id"]
        b = open_library(tmp_path / name).get(other["id"])
        assert b.solver["executor"] == ("dask" if name == "dask" else "processes")
        for name in a.arrays:
            np.testing.assert_array_equal(a.array(name), b.array(name), err_msg=name)
    c = _tune(cli, tmp_path / "seed1", *PHASE, "--executor", "serial", "--seed", "1")
    assert c["id"] != out["id"] and c["history"]["gains"] != out["history"]["gains"]


@pytest.mark.slow
def test_cma_tunes_the_ten_ffpd_gains(cli, shipped_library, tmp_path):
    out = _tune(cli, tmp_path / "lib", "tune", "ch4-min-sr-ba", "--method", "cma",
                "--duration", "0.5", "--budget", "4", "--pop", "2", "--executor", "serial")
    assert out["subkind"] == "cma" and len(out["best_gains"]) == 10
    assert set(out["baselines"]) == {"550-40", "table-4.3"}
    assert np.all(np.array(out["history"]["gains"]) <= [1000] * 5 + [100] * 5)


def test_falling_candidates_are_penalised_and_their_gains_refused(cli, shipped_library,
                                                                  tmp_path):
    lib = tmp_path / "lib"
    out = _tune(cli, lib, "tune", "ch6-ba", "--controller", "phase", "--duration", "1.5",
                "--budget", "4", "--pop", "2", "--bounds", "Kp=0:1,Kd=0:1",
                "--executor", "serial")
    h = out["history"]
    assert out["status"] == "infeasible" and h["outcome"] == [0, 0, 0, 0]
    assert all(FALL_PENALTY < v <= FALL_PENALTY + 1.5 for v in h["value"])
    assert all(0 < t < 1.5 for t in h["fall_time"])
    res = cli("--library", str(lib), "simulate", "ch6-ba", "--gains", f"tune:{out['id']}")
    assert res.exit_code == 2 and "found no walking gains" in res.stderr


def test_delta_bar_criterion_is_minus_the_amplitude_walked(cli, shipped_library, tmp_path):
    out = _tune(cli, tmp_path / "lib", *PHASE[:-4], "--budget", "2", "--pop", "2",
                "--bounds", "Kp=9000:10000,Kd=200:240", "--criterion", "delta-bar",
                "--delta-max", "0.02", "--resolution", "0.01", "--executor", "serial")
    h = out["history"]
    assert set(h["delta_bar"]) <= {0.0, 0.01, 0.02} and h["outcome"] == [1, 1]
    assert h["value"] == [-d for d in h["delta_bar"]]
    assert out["spec"]["criterion"]["terrain_seeds"] == [0]


@pytest.mark.slow
def test_task_goal_is_the_worst_task_error_over_its_goal(cli, shipped_library, tmp_path):
    lib = tmp_path / "lib"
    out = _tune(cli, lib, "tune", "slipsl-A", "--controller", "task-fl", "--criterion",
                "task-goal", "--duration", "0.6", "--budget", "2", "--pop", "2",
                "--executor", "serial")
    h, e = out["history"], open_library(lib).get(out["id"])
    assert e.unit("history/value") == "1" and e.unit("history/swing_rms") == "m"
    assert out["spec"]["criterion"]["goal"] == {"com_rms": 0.01, "swing_rms": 0.03,
                                                "trunk_rms": 0.02}
    for m, value in zip(e.meta["runs"], h["value"], strict=True):
        run = open_library(lib).get(m).metrics
        if run["outcome"] != "walked":
            assert value > FALL_PENALTY
            continue
        worst = max(run["com_rms"] / 0.01, run["swing_rms"] / 0.03, run["trunk_rms"] / 0.02)
        assert value == pytest.approx(worst + (100.0 if run["cop_violation"] else 0.0))
        i = e.meta["runs"].index(m)
        assert h["com_rms"][i] == run["com_rms"] and h["trunk_rms"][i] == run["trunk_rms"]
    base = out["baselines"]["table-2.2"]
    run = open_library(lib).get(base["run"]).metrics
    assert base["outcome"] == 1 and base["swing_rms"] == run["swing_rms"]
    assert base["value"] == pytest.approx(max(run["com_rms"] / 0.01, run["swing_rms"] / 0.03,
                                              run["trunk_rms"] / 0.02)
                                          + (100.0 if run["cop_violation"] else 0.0))
    png = tmp_path / "tune.png"  # with the trade-off panel: three panels, 17 x 4.3 in
    res = cli("--library", str(lib), "report", "plot", out["id"][:12], "-o", str(png))
    assert res.exit_code == 0, res.output
    from PIL import Image

    w, h_px = Image.open(png).size
    assert w / h_px > 3.5  # the two-panel figure is 11.5 x 4.3 in (2.7)


def test_pareto_mask_keeps_the_non_dominated_points():
    from bipedcli.report.tune_plots import pareto_mask

    a = np.array([1.0, 2.0, 3.0, 2.5, np.nan, 1.0])
    b = np.array([3.0, 2.0, 1.0, 2.5, 0.0, 3.5])
    assert pareto_mask(a, b).tolist() == [True, True, True, False, False, False]


@pytest.mark.slow
def test_a_killed_tune_resumes_from_its_stored_runs(shipped_library, tmp_path):
    lib = tmp_path / "lib"
    env = {**os.environ, "BIPEDCLI_CACHE": os.environ.get("BIPEDCLI_TEST_CACHE",
                                                          str(tmp_path / "cache"))}
    env.pop("BIPEDCLI_SHIPPED_LIBRARY", None)
    args = [sys.executable, "-m", "bipedcli", "--library", str(lib), "--json", *PHASE,
            "--budget", "24", "--executor", "serial"]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while _runs(lib) < 4 and proc.poll() is None and time.monotonic() - t0 < 900:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    stored = _runs(lib)
    assert 4 <= stored < 25, stored  # killed in the middle: 1 baseline + 24 evaluations
    done = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    out = json.loads(done.stdout)
    assert not out["cached"] and out["solver"]["read_back"] >= stored
    assert out["solver"]["simulated"] + out["solver"]["read_back"] == 25
    assert len(out["history"]["value"]) == 24


@pytest.mark.parametrize(("args", "needle"), [
    (("--method", "bayes"), "--method 'bayes' unknown; allowed: pso, cma"),
    (("--budget", "7"), "--budget 7 must be a multiple of --pop 3"),
    (("--pop", "1"), "--pop 1 is out of range; allowed: 2 <= x <= 1000"),
    (("--bounds", "Kp=3:1"), "need 0 <= LO < HI"),
    (("--bounds", "Kx=0:1"), "--bounds name 'Kx' unknown for phase"),
    (("--bounds", "Kp0:1"), "must be NAME=LO:HI"),
    (("--criterion", "speed"), "--criterion 'speed' unknown"),
    (("--controller", "vs-ba"), "cannot be tuned; allowed: ffpd, phase, task-fl"),
    (("--criterion", "task-goal"), "--criterion task-goal: only with --controller task-fl"),
    (("--executor", "mpi"), "--executor 'mpi' unknown"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(run_cli, shipped_library, tmp_path,
                                                         args, needle):
    lib = tmp_path / "lib"
    base = [a for a in PHASE if a not in ("--bounds", "Kp=5000:15000,Kd=100:400")]
    res = run_cli("--library", str(lib), *base, *args)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr and res.stderr.startswith("error:"), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and _runs(lib) == 0


def test_simulate_gains_tune_refuses_other_entries_and_controllers(cli, serial,
                                                                   shipped_library):
    lib, out = serial
    res = cli("--library", str(lib), "simulate", "ch4-min-sr-ba", "--controller", "ffpd",
              "--gains", f"tune:{out['id']}")
    assert res.exit_code == 2 and "tuned --controller phase, not ffpd" in res.stderr
    run = out["metrics"]["best_run"]
    res = cli("--library", str(lib), "simulate", "ch6-ba", "--gains", f"tune:{run}")
    assert res.exit_code == 2 and "is a run, not a tune" in res.stderr



def test_shipped_tunes_name_the_unit_of_their_criterion(shipped_library, tmp_path):
    lib = open_library(tmp_path / "user")
    # task-fl's tracking_rms sums metres (CoM, swing foot) and radians (trunk)
    assert lib.get("slipsl-a-taskfl-pso").unit("history/value") == "m+rad"
    assert lib.get("ch4-min-sr-ba-pso").unit("history/value") == "1"
