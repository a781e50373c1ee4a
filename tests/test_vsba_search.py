"""The chapter 7 gait search (``bipedcli sweep vsba-gaits``, :mod:`bipedcli.analysis.vsba_search`).

One real search on a tiny grid: the slow SLIP-SL gait of the vs-ba tests (0.33 m/s, steps
<= 0.3 m, optimized once per module), one push, short runs.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bipedcli.errors import InputError
from bipedcli.store import open_library


@pytest.fixture(scope="module")
def slow(slipsl_gait_in_fresh_library) -> dict[str, object]:
    return slipsl_gait_in_fresh_library("vsbasearch", "--avg-speed", "0.33", "--set",
                                        "step_length_max=0.3")


@pytest.mark.parametrize("kw", [
    {"speeds": (), "step_lengths": (0.3,)},
    {"speeds": (0.33,), "step_lengths": (-0.3,)},
    {"speeds": (0.33,), "step_lengths": (0.3,), "push_times": (11.95,)},  # ends after 12 s
    {"speeds": (0.33,), "step_lengths": (0.3,), "push_length": 0.0},
])
def test_grid_is_validated(kw: dict[str, object]) -> None:
    from bipedcli.analysis.vsba_search import GaitSearchGrid

    with pytest.raises(InputError):
        GaitSearchGrid(**kw)


def test_classify() -> None:
    from bipedcli.analysis.vsba_search import classify

    walk = {"outcome": "survived", "fall_time": None}
    assert classify({"outcome": "fell", "fall_time": 3.0}, walk, 10.0) == "on fell"
    assert classify(walk, walk, 10.0) == "both walk"
    assert classify(walk, {"outcome": "fell", "fall_time": 5.8}, 10.0) == (
        "off fell before the push")
    assert classify(walk, {"outcome": "fell", "fall_time": 10.7}, 10.0) == "agrees"
    reach = {"outcome": "out of reach", "fall_time": None}
    assert classify(reach, reach, 10.0) == "out of reach"


@pytest.mark.slow
def test_a_gait_out_of_reach_is_a_point_not_an_abort(tmp_library, run_cli) -> None:
    """0.28 m/s with steps up to 0.36 m starts outside the Table 7.1 robot's reach (measured:
    the decoder does not converge). The search stores the map with that point "out of reach"
    (code -2, no run entry, the decoder's message kept) instead of failing as `simulate` does."""
    args = ("--library", str(tmp_library), "--json")
    res = run_cli(*args, "sweep", "vsba-gaits", "--speeds", "0.28", "--step-lengths", "0.36",
                  "--duration", "0.8", "--push-times", "0.3")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    (p,) = d["points"]
    assert p["outcome"] == "out of reach" and p["on"]["run"] is None
    assert "reach" in p["on"]["fall_reason"]
    assert d["metrics"]["n_out_of_reach"] == 1 and d["metrics"]["n_agrees"] == 0
    lib = open_library(tmp_library)
    assert lib.get(d["id"]).array("outcome")[0, 0, 0] == -2
    assert not [s for s in lib.list(kind="run")]  # no run entry for it
    sim = run_cli("--library", str(tmp_library), "simulate", p["gait"][:12], "--controller",
                  "vs-ba", "--duration", "0.8")
    assert sim.exit_code == 2 and "out of the Table 7.1 robot's reach" in sim.output


@pytest.mark.slow
def test_search_stores_a_map_of_ordinary_runs(slow: dict[str, object], tmp_path, run_cli
                                              ) -> None:
    """A 1 x 1 x 1 search (push before the first touch-down, 0.8 s runs): the gait is read
    back (same optimization request), both runs are ordinary vs-ba run entries that
    ``simulate`` reads back, the outcome code is the one of the two runs, the map is cached,
    and the CLI gives the same entry and draws it."""
    from bipedcli.analysis.vsba_search import CODES, GaitSearchGrid, plot_search, search

    lib = open_library(slow["lib"])
    grid = GaitSearchGrid((0.33,), (0.3,), (0.3,), duration=0.8)
    res = search(grid, lib)
    e = res.entry
    assert not res.cached and e.subkind == "vsba-gait-search"
    assert e.meta["gaits"][0]["gait"] == slow["id"]
    (p,) = e.meta["points"]
    assert e.array("outcome")[0, 0, 0] == CODES[p["outcome"]]
    for key, sc in (("on", True), ("off", False)):
        run = lib.get(p[key]["run"])
        assert run.subkind == "vs-ba" and run.spec["controller"]["stiffness_control"] is sc
        assert run.spec["pushes"][0]["t0"] == pytest.approx(0.3)
        k = run.array("u_ba")
        assert np.all(75e3 + k >= 0) and np.all(75e3 + k <= 150e3)
    again = search(grid, lib)
    assert again.cached and again.entry.id == e.id
    png = plot_search(e, tmp_path / "map.png")
    assert png.stat().st_size > 5000
    out = run_cli("--library", str(slow["lib"]), "--json", "sweep", "vsba-gaits", "--speeds",
                  "0.33", "--step-lengths", "0.3", "--push-times", "0.3", "--duration", "0.8",
                  "--plot", str(tmp_path / "cli.png"))
    assert out.exit_code == 0, out.output
    d = json.loads(out.stdout)
    assert d["cached"] and d["id"] == e.id and (tmp_path / "cli.png").exists()
    # the point's run is the one `simulate` gives
    sim = json.loads(run_cli("--library", str(slow["lib"]), "--json", "simulate",
                             slow["id"][:12], "--controller", "vs-ba", "--duration", "0.8",
                             "--push", "0.3:0.4:-100.0:0.0").stdout)
    assert sim["cached"] and sim["id"] == p["on"]["run"]


def test_cli_rejects_bad_lists(tmp_library, run_cli) -> None:
    res = run_cli("--library", str(tmp_library), "sweep", "vsba-gaits", "--speeds", "fast")
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1
