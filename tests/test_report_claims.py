"""``bipedcli report claims``: the thesis's closed-loop claims beside ours, from real runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bipedcli.report import claims as cl
from bipedcli.report.reference import thesis_results
from bipedcli.simulate.walker import FALL_RULES, limits_from_spec
from bipedcli.store import open_library


def _entries(lib: Path) -> list[str]:
    return sorted(p.name for p in (lib / "entries").iterdir()) if (lib / "entries").exists() \
        else []


def test_every_claim_names_valid_runs_of_shipped_gaits(shipped_library: Path) -> None:
    """Every run a claim asks for passes the CLI's option checks and its gait is shipped
    (so the full report cannot fail on a typo after minutes of simulation)."""
    from bipedcli.analysis.sweep import sweep_key
    from bipedcli.analysis.template_poincare import TemplatePoincareRequest
    from bipedcli.simulate.runs import check_options, find_gait
    from bipedcli.simulate.template import TemplateRequest

    lib = open_library(shipped_library)
    keys = [c.key for c in cl.claims()]
    assert len(keys) == len(set(keys))
    assert {c.chapter for c in cl.claims()} == set(cl.CHAPTERS)
    for c in cl.claims():
        assert c.runs and c.thesis and c.claim, c.key
        for _, req in c.runs:
            if isinstance(req, cl.SweepAsk):
                sweep_key(req.base, req.grid, lib)  # the sweep's own validation
                req = req.base
            if isinstance(req, TemplatePoincareRequest):
                req.validate()
            elif not isinstance(req, TemplateRequest):
                check_options(req)
            assert find_gait(lib, req.gait).kind == "gait", (c.key, req.gait)


def test_thesis_side_is_read_from_the_results_file() -> None:
    t = thesis_results()
    by_key = {c.key: c for c in cl.claims()}
    assert by_key["ch7-push"].thesis == t["ch7"]["push"]["with_vs_controller"]
    assert by_key["ch7-no-stiffness"].thesis == t["ch7"]["push"]["without"]
    assert by_key["ch3-slipsl-push"].thesis == t["ch3"]["slipsl_push"]["slipsl"]
    assert str(t["ch4"]["controller_pso"]["sr"]) in by_key["ch4-ffpd-pso"].thesis
    assert str(t["ch2"]["fivelink_tracking"]["tracked_cot"]) in by_key["ch2-task-fl"].thesis
    assert str(t["ch6"]["sr_flat"]["robust_ba"]) in by_key["ch6-sr-flat"].thesis


def test_cli_chapter_4_runs_once_then_reads_the_library(shipped_library: Path,
                                                        tmp_library: Path, run_cli) -> None:
    args = ("--library", str(tmp_library), "--json", "report", "claims", "--chapter", "4")
    res = run_cli(*args)
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["key"] for r in rows] == ["ch4-ffpd-550-40", "ch4-ffpd-pso"]
    lib = open_library(tmp_library)
    for r in rows:
        assert r["chapter"] == 4 and r["cached"] is False
        entry = lib.get(r["runs"]["run"])
        assert entry.kind == "run" and entry.subkind == "ffpd"
        m = entry.metrics
        # ours is read from the stored run, the verdict from its outcome
        assert f"SR {m['sr']:.3f} at {m['avg_speed']:.3f} m/s" in r["ours"]
        assert r["agrees"] is (m["outcome"] == "walked")
        assert r["metrics"]["run"]["sr"] == pytest.approx(m["sr"], rel=1e-12)  # for scripts
    assert rows[0]["runs"]["run"] != rows[1]["runs"]["run"]  # two gain sets, two runs
    files = _entries(tmp_library)
    again = json.loads(run_cli(*args).stdout)
    assert all(r["cached"] for r in again)
    assert [r["ours"] for r in again] == [r["ours"] for r in rows]
    assert _entries(tmp_library) == files


@pytest.mark.heavy  # fourteen delta-bar sweeps of the 0.41 s gaits (seven by stepping): minutes
def test_cli_chapter_6_verdicts_follow_the_runs(shipped_library: Path, tmp_library: Path,
                                                run_cli) -> None:
    """Rough ground, soft ground, springs replaced and delta-bar sweeps (of ch6-ba and of
    ch6-ba-default-start): one run (or sweep) per distinct request; a claim's verdict is its
    runs' outcome against the thesis's (walks / falls), none for the delta-bar numbers."""
    res = run_cli("--library", str(tmp_library), "--json", "report", "claims", "--chapter",
                  "6", "--workers", "2")
    assert res.exit_code == 0, res.output
    rows = {r["key"]: r for r in json.loads(res.stdout)}
    readings = {"ch6-delta-bar": ("joints", "knee-stop"),
                "ch6-delta-bar-strict": ("joints", "strict"),
                "ch6-delta-bar-thesis-rules": ("joints", "thesis"),
                "ch6-delta-bar-torso": ("torso", "knee-stop"),
                "ch6-delta-bar-torso-strict": ("torso", "strict"),
                "ch6-delta-bar-torso-thesis-rules": ("torso", "thesis")}
    assert set(rows) == {"ch6-flat", "ch6-sr-flat", "ch6-rough", "ch6-delta-bar-default-start",
                         "ch6-soft-works", "ch6-soft-fails", *readings}
    lib = open_library(tmp_library)
    other = rows.pop("ch6-delta-bar-default-start")
    assert other["agrees"] is None and set(other["runs"]) == {"sweep", "step"}
    for label, search in (("sweep", "bisect"), ("step", "step")):
        sw = lib.get(other["runs"][label])
        assert sw.spec["search"] == search
        assert sw.spec["base"]["spec"]["gait"] == lib.get("ch6-ba-default-start").id
    for key, (outputs, rules) in readings.items():
        row = rows[key] if key == "ch6-delta-bar" else rows.pop(key)
        assert row["agrees"] is None and set(row["runs"]) == {"sweep", "step"}
        for label, search in (("sweep", "bisect"), ("step", "step")):
            sw = lib.get(row["runs"][label])
            assert sw.spec["search"] == search
            base = sw.spec["base"]["spec"]
            assert base["controller"].get("outputs", "torso") == outputs
            assert limits_from_spec(base["limits"]) == FALL_RULES[rules]
    db = rows.pop("ch6-delta-bar")
    sweep = lib.get(db["runs"]["sweep"])
    assert (sweep.kind, sweep.subkind) == ("sweep", "delta-bar")
    d = sweep.array("delta_bar")
    assert d.shape == (1, 2, 10)  # r 2.2; kappa_bar 0, 105; 10 seeds
    st = lib.get(db["runs"]["step"]).array("delta_bar")
    # the thesis's stepping search first, bisection beside it
    assert db["ours"].startswith("stepping search (the thesis's) "
                                 f"{100 * st[0, 0].mean():.2f} / {100 * st[0, 1].mean():.2f} cm")
    assert f"bisection {100 * d[0, 0].mean():.2f} / {100 * d[0, 1].mean():.2f} cm" in db["ours"]
    assert db["agrees"] is None
    outcome = {k: {label: lib.get(eid).metrics["outcome"] for label, eid in r["runs"].items()}
               for k, r in rows.items()}
    assert rows["ch6-soft-works"]["agrees"] is (outcome["ch6-soft-works"]["soft"] == "walked")
    assert rows["ch6-soft-fails"]["agrees"] is (outcome["ch6-soft-fails"]["soft"] == "fell")
    walked = sum(o == "walked" for o in outcome["ch6-rough"].values())
    assert f"walks on {walked} of 4 terrains" in rows["ch6-rough"]["ours"]
    assert rows["ch6-rough"]["agrees"] is (walked >= 2)  # the thesis shows one terrain
    assert rows["ch6-sr-flat"]["agrees"] is None and len(rows["ch6-sr-flat"]["runs"]) == 3
    specs = [lib.get(eid).spec for eid in rows["ch6-sr-flat"]["runs"].values()]
    assert len({json.dumps(s["springs"], sort_keys=True) for s in specs}) == 3  # springs differ
    n_runs = len({eid for r in rows.values() for eid in r["runs"].values()})
    assert n_runs == 1 + 3 + 4 + 2
    # and the fourteen sweeps (both outputs x three rule sets, ch6-ba-default-start under the
    # defaults; each by bisection and by stepping), runs not stored
    assert len(_entries(tmp_library)) == n_runs + 14


@pytest.mark.parametrize(("walked", "agrees", "tail"), [
    (4, True, ""), (3, True, "; the other falls after 9 steps"),
    (2, True, "; the others fall after 9-12 steps"), (1, False, "; the others fall")])
def test_rough_claim_holds_on_at_least_half_the_terrains(walked, agrees, tail) -> None:
    """The thesis walks the one 5 cm terrain it shows; the verdict asks half of ours."""
    claim = next(c for c in cl.claims() if c.key == "ch6-rough")
    steps = [9, 12, 10]
    m = {f"seed {s}": ({"outcome": "walked", "steps": 24} if s < walked
                       else {"outcome": "fell", "steps": steps[s - walked]})
         for s in range(4)}
    text, verdict = claim.ours(m)
    assert verdict is agrees and text.startswith(f"walks on {walked} of 4 terrains (seeds 0-3)")
    assert tail in text


def test_cli_markdown_and_bad_chapter(shipped_library: Path, tmp_library: Path,
                                      run_cli) -> None:
    md = run_cli("--library", str(tmp_library), "report", "claims", "--chapter", "4",
                 "--markdown")
    assert md.exit_code == 0, md.output
    lines = md.stdout.strip().splitlines()
    assert lines[0] == "| ch. | claim | thesis | ours | agrees |" and len(lines) == 4
    bad = run_cli("--library", str(tmp_library), "report", "claims", "--chapter", "5")
    assert bad.exit_code == 2
    assert len(bad.output.strip().splitlines()) == 1 and "'5'" not in bad.output
    assert "5" in bad.output and "2, 3, 4, 6, 7" in bad.output


@pytest.mark.parametrize("args", [("--workers", "0"), ("--executor", "threads")])
def test_cli_bad_executor_options(shipped_library: Path, tmp_library: Path, run_cli,
                                  args: tuple[str, ...]) -> None:
    res = run_cli("--library", str(tmp_library), "report", "claims", "--chapter", "4", *args)
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1
    assert _entries(tmp_library) == []


def test_sweeps_beside_runs_on_one_pool_equal_serial(shipped_library: Path,
                                                    tmp_path: Path) -> None:
    """The claims' runs and sweeps computed together on two worker processes (the sweeps
    mapping from threads of this process) give the entries a serial evaluation gives."""
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.analysis.sweep import make_grid
    from bipedcli.simulate.runs import RunRequest

    base = RunRequest("ch6-ba", "phase", duration=2.0)
    asks = [cl.SweepAsk(base, make_grid("2.2", "0,105", "0:1", delta_max=0.04,
                                        resolution=0.01)),
            cl.SweepAsk(base, make_grid("2.2", "105", "0", delta_max=0.04, resolution=0.01,
                                        search="step")),
            base, RunRequest("ch6-ba", "phase", duration=2.0, terrain="rough", delta=0.02)]
    got = {}
    for kind, workers in (("serial", 1), ("processes", 2)):
        root = tmp_path / kind
        got[kind] = cl._compute(list(asks), root, executor_spec(kind, workers), False, None)
        assert [r[2] for r in got[kind]] == [False] * len(asks)  # all computed
    for a, b in zip(got["serial"], got["processes"], strict=True):
        assert a[0] == b[0]  # same entry ids
    lib_s, lib_p = (open_library(tmp_path / k) for k in ("serial", "processes"))
    for (eid, _, _), ask in zip(got["serial"], asks, strict=True):
        if isinstance(ask, cl.SweepAsk):
            for name in ("delta_bar", "trace/delta", "trace/outcome"):
                assert (lib_s.get(eid).array(name) == lib_p.get(eid).array(name)).all()
        else:
            assert lib_s.get(eid).metrics["t_end"] == lib_p.get(eid).metrics["t_end"]


def test_trajectory_a_row_reads_both_torque_limits(shipped_library: Path,
                                                   tmp_library: Path) -> None:
    """The chapter 3 robot on trajectory A (the reading 'trajectory-a'): the thesis's pushed
    run within its ±200 Nm and within the 500 Nm above what A needs; the verdict is the run
    within the thesis's limit, the text names both outcomes and the second run's peak."""
    claim = next(c for c in cl.claims() if c.key == "ch3-robot-push-trajectory-a")
    limits = [req.torque_limit for _, req in claim.runs]
    assert limits == [thesis_results()["ch3"]["torque_limit"], cl.CH3_TRAJECTORY_A_LIMIT]
    assert {req.gait for _, req in claim.runs} == {cl.CH3_ROBOT_GAITS["trajectory-a"]}
    (row,) = cl.evaluate([claim], tmp_library)
    lib = open_library(tmp_library)
    within, above = (lib.get(row["runs"][label]).metrics for label, _ in claim.runs)
    assert row["agrees"] is (within["outcome"] == "walked")
    assert f"peak {above['max_abs_u_raw']:.0f} Nm" in row["ours"]
    assert ("walks 12 s" in row["ours"]) is (above["outcome"] == "walked")


def test_chapter_7_longer_runs_report_each_outcome(shipped_library: Path,
                                                   tmp_library: Path) -> None:
    """The chapter 7 runs past the thesis's 12 s window: four runs (stiffness control on /
    off, pushed / unpushed), each outcome in the text as its stored run has it, no verdict."""
    claim = next(c for c in cl.claims() if c.key == "ch7-longer")
    reqs = dict(claim.runs)
    assert {r.duration for r in reqs.values()} == {cl.CH7_LONGER_RUN}
    assert [bool(r.pushes) for r in reqs.values()] == [True, False, True, False]
    assert [r.stiffness_control for r in reqs.values()] == [True, True, False, False]
    (row,) = cl.evaluate([claim], tmp_library)
    assert row["agrees"] is None
    lib = open_library(tmp_library)
    for label in reqs:
        m = lib.get(row["runs"][label]).metrics
        said = (f"walks {m['t_end']:g} s" if m["outcome"] == "walked"
                else f"falls at {m['fall_time']:.2f} s")
        assert f"{label}: {said}" in row["ours"]


def test_chapter_7_claim_holds_on_the_shipped_gait(shipped_library: Path,
                                                   tmp_library: Path) -> None:
    """Section 7.3 on the shipped slipsl-vsba with the thesis's controller: the pushed robot
    walks the 12 s with stiffness control and falls after the push without it (measured
    2026-12-22: walks; falls at 11.48 s), each run read from its stored entry."""
    selected = [c for c in cl.claims() if c.key in ("ch7-push", "ch7-no-stiffness")]
    rows = {r["key"]: r for r in cl.evaluate(selected, tmp_library)}
    lib = open_library(tmp_library)
    on = lib.get(rows["ch7-push"]["runs"]["on"]).metrics
    off = lib.get(rows["ch7-no-stiffness"]["runs"]["off"]).metrics
    assert on["outcome"] == "walked" and rows["ch7-push"]["agrees"] is True
    assert off["outcome"] == "fell" and off["fall_time"] > 10.0
    assert rows["ch7-no-stiffness"]["agrees"] is True
    assert 0.0 <= on["stiffness_min"] <= on["stiffness_max"] <= 150e3  # physical range
