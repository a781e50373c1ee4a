"""Chapter 6's other local optimum, ``ch6-ba-default-start``: the optimized BA problem solved
from the default guess only (docs/chapter6.md, "Which local optimum")."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.report import claims as cl
from bipedcli.report.reference import reference_gaits

NAME = "ch6-ba-default-start"


def _show(run_cli, library: Path, name: str) -> dict:
    res = run_cli("--json", "--library", str(library), "library", "show", name)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_declared_as_ch6_ba_from_the_default_guess_only() -> None:
    refs = {r.name: r for r in reference_gaits()}
    ref, best = refs[NAME], refs["ch6-ba"]
    assert ref.request.starts == ("default",) and best.request.starts is None
    assert ref.request == dataclasses.replace(best.request, starts=("default",))
    assert ref.thesis == best.thesis and ref.stepdown and ref.nominal == "ch6-default"


def test_shipped_by_name_with_other_springs_than_ch6_ba(shipped_library, tmp_library,
                                                        run_cli) -> None:
    other, best = _show(run_cli, tmp_library, NAME), _show(run_cli, tmp_library, "ch6-ba")
    assert other["layer"] == "shipped" and other["status"] == "ok"
    assert f"reference:{NAME}" in other["tags"]
    assert other["metrics"]["kappa_bar"] > 60 and best["metrics"]["kappa_bar"] < 40
    assert other["metrics"]["r"] > 1.95 and best["metrics"]["r"] < 1.9
    # ch6-ba is the better of its two starts; its default start is exactly this gait
    starts = {s["start"]: s for s in best["solver"]["starts"]}
    assert starts["default"]["objective"] == pytest.approx(other["solver"]["objective"],
                                                           rel=1e-9)
    assert best["solver"]["objective"] < other["solver"]["objective"]
    # the plain command with --starts default returns it (cached) and names this reference
    res = run_cli("--json", "--library", str(tmp_library), "optimize", "walk", "--chapter",
                  "6", "--biarticular", "--starts", "default")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["id"] == other["id"] and out["cached"] is True
    assert out["thesis"]["reference"] == NAME
    rows = json.loads(run_cli("--json", "report", "table", "--chapter", "6").stdout)
    row = next(r for r in rows if r["name"] == NAME)
    assert row["id"] == other["id"] and row["ours"]["kappa_bar"] > 60


def test_simulate_finds_its_own_stepping_down_gait(shipped_library, tmp_library,
                                                   run_cli) -> None:
    sd = _show(run_cli, tmp_library, f"{NAME}-stepdown")
    walk = _show(run_cli, tmp_library, NAME)
    assert sd["spec"]["from"] == walk["id"] and sd["layer"] == "shipped"
    assert sd["id"] != _show(run_cli, tmp_library, "ch6-ba-stepdown")["id"]
    res = run_cli("--json", "--library", str(tmp_library), "simulate", NAME, "--duration",
                  "0.2")
    assert res.exit_code == 0, res.output
    spec = json.loads(res.stdout)["spec"]
    assert spec["gait"] == walk["id"] and spec["controller"]["stepdown"] == sd["id"]


def test_claims_of_chapter_6_list_it_by_both_searches(shipped_library, tmp_library) -> None:
    rows = cl.evaluate(cl.select(6), tmp_library, cached_only=True)  # computes nothing
    keys = [r["key"] for r in rows]
    assert keys.index("ch6-delta-bar-default-start") == keys.index(
        "ch6-delta-bar-torso-thesis-rules") + 1
    row = rows[keys.index("ch6-delta-bar-default-start")]
    assert NAME in row["claim"] and "default guess only" in row["claim"]
    assert row["thesis"] == rows[keys.index("ch6-delta-bar")]["thesis"]
    assert set(row["requests"]) == {"sweep", "step"}
    assert all(f"sweep of {NAME} under phase" in d for d in row["requests"].values())
    assert "search step" in row["requests"]["step"]
    assert "search" not in row["requests"]["sweep"]
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())


def test_default_start_claim_reads_both_searches_without_a_verdict() -> None:
    claim = next(c for c in cl.claims() if c.key == "ch6-delta-bar-default-start")
    bis = np.zeros((1, 2, 10))
    bis[0, 0], bis[0, 1] = 0.02, 0.05
    step = bis.copy()
    step[0, 1, 3] = 0.04  # one search stops at an earlier fall
    text, agrees = claim.ours({"sweep": {"delta_bar": bis}, "step": {"delta_bar": step}})
    assert agrees is None
    # the thesis's search first, bisection beside it
    assert text.startswith("stepping search (the thesis's) 2.00 / 4.90 cm (+145.0 %); "
                           "bisection 2.00 / 5.00 cm (+150.0 %), differs on 1 of 20 searches")
    assert text.endswith("seeds 0-9, 1 mm grid, fall rules 'knee-stop'")
