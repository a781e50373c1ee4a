"""The ``continuation`` start of chapter 4 (issue 16): a problem under other readings than the
previous ones is also solved from the previous readings' optimum, which is solved and stored
on the way. One real coarse solve (N = 6, d = 4, as in ``test_optimize_gaits.py``) through the
CLI into a real library."""

from __future__ import annotations

import json
import math

import pytest

from bipedcli.optimize.gaits.runner import WalkRequest, continuation_request, resolve
from bipedcli.optimize.gaits.settings import CH4_PREVIOUS_READINGS
from bipedcli.store import open_library

#: The thesis's readings of eqs. 4.15 and 4.17 (docs/chapter4.md; the defaults, given explicitly).
THESIS_READINGS = ("--set", "knee_st_min_deg=0", "--set", "rate_bound=absolute")


def test_the_continuation_problem_is_the_same_one_under_the_previous_readings():
    req = WalkRequest(chapter=4, criterion="min-torque", biarticular=True,
                      overrides={"knee_st_min_deg": "0", "rate_bound": "absolute",
                                 "nodes": "8"})
    prev = continuation_request(req)
    assert prev is not None and prev.overrides["nodes"] == "8"
    spec, st = resolve(prev)
    assert st.knee_st[0] == pytest.approx(5 * math.pi / 180) and st.rate_bound == "relative"
    assert spec["settings"]["nodes"] == 8 and spec["model"]["biarticular"]
    assert "continuation" not in spec["starts"]  # the previous readings' problem: no further
    assert resolve(req)[0]["starts"] == ["default", "contained", "continuation"]
    same = WalkRequest(chapter=4, overrides=dict(CH4_PREVIOUS_READINGS))
    assert continuation_request(same) is None
    assert continuation_request(WalkRequest(chapter=6)) is None


def test_continuation_is_refused_where_it_is_not_defined(run_cli, tmp_library):
    res = run_cli("--library", str(tmp_library), "optimize", "walk", "--chapter", "4",
                  "--set", "knee_st_min_deg=5", "--set", "rate_bound=relative",
                  "--starts", "continuation")
    assert res.exit_code == 2 and "other readings than the previous" in res.stderr
    assert not tmp_library.exists()


def test_a_thesis_reading_solve_starts_from_the_previous_readings_optimum(run_cli, tmp_path):
    """Plain command under the thesis's readings: both starts recorded, the continuation one
    from the stored optimum of the previous readings' problem, the best kept."""
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "--json", "optimize", "walk", "--chapter", "4",
                  "--criterion", "min-sr", "--nodes", "6", "--degree", "4",
                  *THESIS_READINGS)
    out = json.loads(res.stdout[: res.stdout.rindex("}") + 1])
    entry = open_library(lib).get(out["id"])
    starts = {s["start"]: s for s in entry.solver["starts"]}
    assert set(starts) == {"default", "continuation"}
    assert entry.spec["starts"] == ["default", "continuation"]
    before = open_library(lib).get(starts["continuation"]["from"])
    st = before.spec["settings"]
    assert st["knee_st"][0] == pytest.approx(5 * math.pi / 180)
    assert "rate_bound" not in st  # relative, the legacy value: the previous spec and id
    assert entry.spec["settings"]["rate_bound"] == "absolute"
    assert before.solver["success"] and starts["continuation"]["status"] in ("ok", "inaccurate")
    # used: from the previous optimum IPOPT needs a few iterations, from the default guess
    # many (18 vs 165 here)
    assert starts["continuation"]["iterations"] < starts["default"]["iterations"] / 3
    # (on this coarse grid both solves re-integrate above the tolerance: stored inaccurate,
    # so the first start is kept and the command exits 1; the thesis grid is in the docs)
    ok = [s for s in starts.values() if s["status"] == "ok"]
    kept = min(ok, key=lambda s: s["quality"])["start"] if ok else "default"
    assert entry.solver["start"] == kept
    assert res.exit_code == (0 if entry.status == "ok" else 1)


def test_a_fixed_spring_gait_seeds_optimized_springs_at_its_own_springs(run_cli, tmp_path):
    """Embedding a gait without optimized springs: its own fixed springs (a feasible point of
    the problem with optimized ones), a nominal gait at kappa_bar = 0."""
    from bipedcli.optimize.gaits.model_spec import BA_GUESS
    from bipedcli.optimize.gaits.runner import _embedded_springs

    lib = tmp_path / "lib"
    ids = []
    for springs in (("--biarticular", "--kappa-bar", "100", "--r", "2"), ()):
        res = run_cli("--library", str(lib), "--json", "optimize", "walk", "--chapter", "6",
                      "--nodes", "4", "--set", "max_iter=1", *springs)
        ids.append(json.loads(res.stdout[: res.stdout.rindex("}") + 1])["id"])
    fixed, nominal = (open_library(lib).get(i) for i in ids)
    assert _embedded_springs(fixed) == pytest.approx([100.0, 2.0])
    assert _embedded_springs(nominal) == pytest.approx([0.0, BA_GUESS["r"]])
