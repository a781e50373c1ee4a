"""``bipedcli report``: comparison tables and gait figures through the real CLI."""

from __future__ import annotations

import json

import pytest

from bipedcli.report.reference import reference_gaits


def test_table_json_has_every_reference_with_ours_and_thesis(shipped_library, run_cli):
    res = run_cli("--json", "report", "table")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["name"] for r in rows] == [ref.name for ref in reference_gaits()]
    row = next(r for r in rows if r["name"] == "ch4-min-sr-ba")
    assert row["status"] == "ok" and row["thesis"]["sr"] == 0.02
    assert row["ours"]["sr"] > 0 and row["ours"]["kappa_bar"] is not None


def test_table_chapter_filter_and_markdown(shipped_library, run_cli):
    res = run_cli("report", "table", "--chapter", "5", "--markdown")
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0].startswith("| gait |") and len(lines) == 2 + 6
    assert all(line.count("|") == lines[0].count("|") for line in lines)


def test_table_chapter_2_lists_the_slipsl_gaits_beside_figure_2_7(shipped_library, run_cli):
    res = run_cli("--json", "report", "table", "--chapter", "2")
    assert res.exit_code == 0, res.output
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert list(rows)[:4] == ["slipsl-A", "slipsl-B", "slipsl-C", "slipsl-D"]
    assert {"slipsl-A-slow", "slipsl-ch3", "slipsl-vsba"} <= set(rows)
    a = rows["slipsl-A"]
    assert a["status"] == "ok" and a["thesis"]["cot"] == 0.75 and a["thesis"]["k0_ss"] == 15000
    assert a["ours"]["step_length"] == pytest.approx(0.25, abs=1e-6)
    assert rows["slipsl-A-slow"]["thesis"]["cot"] is None  # not a Figure 2.7 trajectory
    md = run_cli("report", "table", "--chapter", "2", "--markdown").stdout.strip().splitlines()
    assert md[0].startswith("| gait | status | cot [-] ours / thesis") and len(md) == 2 + len(rows)


def test_table_without_gaits_says_not_built(run_cli, tmp_library):
    res = run_cli("--json", "--library", str(tmp_library), "report", "table", "--chapter", "6")
    assert res.exit_code == 0
    assert {r["status"] for r in json.loads(res.stdout)} == {"not built"}


def test_plot_writes_a_figure(shipped_library, run_cli, tmp_path):
    out = tmp_path / "gait.png"
    res = run_cli("report", "plot", "ch6-ba-stepdown", "-o", str(out), "--snapshots", "4")
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert str(out) in res.stdout


def _run_id(run_cli, lib, *args) -> str:
    res = run_cli("--library", str(lib), "--json", "--quiet", "simulate", *args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)["id"]


def test_plot_a_run_draws_its_stored_series(shipped_library, tmp_library, run_cli, tmp_path):
    """A 5-link run gets link angles and torques; a template run its stiffness inputs split
    by unit (N/m and N m/rad) and no state panel (its units change with the phase)."""
    from bipedcli.report.run_plots import run_panels
    from bipedcli.store import open_library

    lib = open_library(tmp_library)
    robot = _run_id(run_cli, tmp_library, "ch4-min-sr-ba", "--controller", "ffpd",
                    "--duration", "1.5", "--push", "0.5:0.6:-50:0")
    panels = [(p.key, p.unit) for p in run_panels(lib.get(robot))]
    assert panels[:3] == [("x", "rad"), ("knees", "rad"), ("u", "Nm")]
    template = _run_id(run_cli, tmp_library, "slipsl-A", "--model", "vslipsl", "--duration", "1")
    panels = [(p.key, p.unit) for p in run_panels(lib.get(template))]
    assert ("u", "N/m") in panels and ("u", "N*m/rad") in panels
    assert all(name != "x" for name, _ in panels)
    for rid, window in ((robot, "0.2:1.0"), (template, None)):
        out = tmp_path / f"{rid[:8]}.png"
        args = ["--library", str(tmp_library), "report", "plot", rid[:10], "-o", str(out)]
        res = run_cli(*args, *(["--time-window", window] if window else []))
        assert res.exit_code == 0, res.output
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


@pytest.mark.parametrize(("window", "message"), [
    ("1:0.5", "need 0 <= t0 < t1"), ("a:b", "expected t0:t1"), ("5:6", "the run ends at 1.5 s")])
def test_plot_run_bad_window(shipped_library, tmp_library, run_cli, tmp_path, window, message):
    rid = _run_id(run_cli, tmp_library, "ch4-min-sr-ba", "--controller", "ffpd", "--duration",
                  "1.5")
    out = tmp_path / "run.png"
    res = run_cli("--library", str(tmp_library), "report", "plot", rid[:10], "-o", str(out),
                  "--time-window", window)
    assert res.exit_code == 2 and message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["report", "plot", "ch6-ba", "-o", "x.gif"], "unknown format '.gif'"),
    (["report", "html", "-o", "x.png"], "expected a .html file"),
    (["report", "plot", "ch6-ba", "-o", "/no/such/folder/x.png"], "does not exist"),
    (["report", "plot", "ch6-ba", "-o", "x.png", "--snapshots", "1"], "allowed 2-30"),
    (["report", "plot", "no-such-gait", "-o", "x.png"], "neither an id"),
    (["report", "table", "--chapter", "3"], "allowed: 2, 4, 5, 6"),
    (["report", "plot", "ch6-ba", "-o", "x.png", "--time-window", "0:1"],
     "--time-window applies to runs"),
])
def test_bad_report_input_is_one_line_exit_2(shipped_library, run_cli, tmp_path, monkeypatch,
                                             args, message):
    monkeypatch.chdir(tmp_path)
    res = run_cli(*args)
    assert res.exit_code == 2
    assert res.stderr.startswith("error:") and message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
