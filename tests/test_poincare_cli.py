"""``bipedcli poincare`` on shipped gaits: verdicts, entries, plots, probes, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest


def _poincare(run_cli, lib, *args):
    res = run_cli("--json", "--library", str(lib), "poincare", *args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return tmp_path_factory.mktemp("poincare-lib")


def test_ch6_gait_under_phase_control_is_stable_and_cached(shipped_library, run_cli, lib,
                                                           tmp_path):
    out = _poincare(run_cli, lib, "ch6-ba", "--plot", str(tmp_path / "pc.png"))
    assert out["verdict"] == "stable" and out["status"] == "ok" and not out["cached"]
    moduli = np.array(out["moduli"])
    assert 0 < moduli.max() < 1 - 1e-3 and out["metrics"]["margin"] == pytest.approx(
        1 - moduli.max())
    assert out["metrics"]["fixed_point_residual"] < 1e-8
    assert out["metrics"]["refinement"] < 1e-3  # halving the step changes nothing visible
    assert len(out["section_points"]) >= 10 and out["section_names"][0] == "theta_p"
    d = out["distance_to_last"]
    assert d[0] > d[len(d) // 2] > d[-2]  # converging section points
    assert (tmp_path / "pc.png").stat().st_size > 10_000
    again = _poincare(run_cli, lib, "ch6-ba")
    assert again["cached"] and again["id"] == out["id"]
    # the same analysis from the run it used; its section points are the engine's vlo events
    from_run = _poincare(run_cli, lib, out["run"])
    assert from_run["id"] == out["id"]
    from bipedcli.store import open_library

    events = open_library(lib).get(out["run"]).meta["events"]
    vlo = [e for e in events if e["kind"] == "vlo"]
    touchdowns = [e for e in events if e["kind"] == "touchdown"]
    assert len(vlo) == len(out["section_points"]) and abs(len(vlo) - len(touchdowns)) <= 1
    assert all(v["t"] < td["t"] for v, td in zip(vlo, touchdowns, strict=False))


def test_alpha_section_lists_one_point_per_step(shipped_library, run_cli, lib):
    out = _poincare(run_cli, lib, "ch6-ba", "--section", "alpha=0.0")
    assert out["section"] == "alpha" and len(out["section_points"]) >= 10
    vlo = _poincare(run_cli, lib, "ch6-ba")
    assert out["metrics"]["max_modulus"] == pytest.approx(vlo["metrics"]["max_modulus"])
    assert out["distance_to_last"][0] > out["distance_to_last"][-2]


def test_gain_sets_give_verdicts_on_the_ch4_gait(shipped_library, run_cli, lib):
    ok = _poincare(run_cli, lib, "ch4-min-sr-ba", "--controller", "ffpd", "--gains", "550-40")
    assert ok["verdict"] == "stable"
    bad = _poincare(run_cli, lib, "ch4-min-sr-ba", "--controller", "ffpd", "--gains",
                    "table-4.3", "--section", "touchdown")
    # On the min-SR BA gait of the previous chapter 4 readings (knee 5 deg, relative rate
    # bound) the Table 4.3 gains were unstable (max |lambda| > 1.1); on the gait of the
    # readings now shipped (docs/chapter4.md) they are stable: the verdict follows the moduli
    assert bad["verdict"] == ("unstable" if max(bad["moduli"]) > 1.0 else "stable")
    assert len(bad["section_points"][0]) == 10  # post-impact states


def test_basin_probe_runs_in_processes(shipped_library, run_cli, lib):
    # ch6-ba (T = 0.41 s) with the torso outputs contracts by its largest multiplier 0.83 per
    # step, so a sample returns within the probe's 1e-3 after its 10 steps from perturbations
    # below about 0.006 (with the default joint outputs 0.89: 0.89**10 = 0.31, a smaller basin
    # at this tolerance)
    out = _poincare(run_cli, lib, "ch6-ba", "--perturb", "2", "--scale", "0.0005",
                    "--workers", "2", "--phase-outputs", "torso")
    assert out["metrics"]["basin_fraction"] == 1.0


@pytest.mark.parametrize(("args", "message"), [
    (["ch6-ba", "--section", "apex"], "allowed: touchdown, vlo"),
    (["ch6-ba", "--steps", "1"], "at least 2 steps"),
    (["ch6-ba", "--section", "alpha=2"], "alpha must be a number in (-1, 1) rad"),
    (["ch6-ba", "--h", "0"], "--h 0.0 is out of range"),
    (["ch6-ba", "--perturb", "3", "--scale", "2"], "--scale 2.0 is out of range"),
    (["ch6-ba", "--plot", "x.bmp"], "unknown format"),
    (["no-such-gait"], "neither an id"),
])
def test_bad_input_is_rejected_before_anything_runs(shipped_library, run_cli, tmp_path, args,
                                                    message):
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "poincare", *args)
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error:") and message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (lib / "entries").exists() or not any((lib / "entries").iterdir())


def test_a_run_that_fell_is_rejected_clearly(shipped_library, run_cli, lib):
    sim = run_cli("--json", "--library", str(lib), "simulate", "ch4-min-sr-ba", "--controller",
                  "ffpd", "--gains", "30,3", "--duration", "3")
    run = json.loads(sim.stdout)
    assert run["status"] == "fell"
    before = sorted(p.name for p in (lib / "entries").iterdir())
    res = run_cli("--library", str(lib), "poincare", run["id"][:12])
    assert res.exit_code == 2 and "needs a run that walked" in res.stderr
    assert sorted(p.name for p in (lib / "entries").iterdir()) == before


def test_zero_dynamics_multiplier_for_phase_control_only(shipped_library, run_cli, lib, tmp_path):
    out = _poincare(run_cli, lib, "ch6-ba", "--zero-dynamics")
    zd = out["metrics"]["zero_dynamics_multiplier"]
    m = out["metrics"]
    assert 0 < zd < 1 and m["zero_dynamics_refinement"] < 1e-4
    assert m["fixed_point_residual"] < 1e-10 and m["max_modulus"] < 1
    # the run's own section points approach the fixed point by the largest multiplier per
    # step (0.89 with the default joint outputs: 12 steps end 2.6e-3 away, not within 1e-3)
    assert m["section_converged"] is (m["last_distance"] < 1e-3)
    other = tmp_path / "lib"
    res = run_cli("--library", str(other), "poincare", "ch4-min-sr-ba", "--controller", "ffpd",
                  "--zero-dynamics")
    assert res.exit_code == 2 and "needs the phase controller" in res.stderr
    assert not (other / "entries").exists() or not any((other / "entries").iterdir())
