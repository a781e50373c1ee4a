"""``--name NAME`` on every command that writes an entry (bipedcli.cli.naming).

Real commands against the shipped library on the smallest cases (0.5 s runs, a two-point
push map, a one-point delta-bar sweep on a 1 cm grid, a two-evaluation tune); cached shipped
gaits for optimize. A clash is refused before anything runs: the library is unchanged.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from bipedcli.store import Entry, open_library

#: A small case of each writing command and the (kind, subkind) of the entry it stores.
CASES = {
    "simulate": (["simulate", "ch6-ba", "--duration", "0.5"], ("run", "phase")),
    "simulate template": (["simulate", "slipsl-A", "--model", "slipsl", "--duration", "0.5"],
                          ("run", "slipsl")),
    "simulate push map": (["simulate", "ch6-ba", "--push-grid", "fx=-100:0:100",
                           "--push-window", "0.2:0.3", "--duration", "0.5"],
                          ("sweep", "push-map")),
    "sweep push": (["sweep", "push", "ch6-ba", "--push-grid", "fx=-100:0:100",
                    "--push-window", "0.2:0.3", "--duration", "0.5"], ("sweep", "push-map")),
    "sweep delta-bar": (["sweep", "delta-bar", "ch6-ba", "--r", "2.2", "--kappa-bar", "105",
                         "--seeds", "0", "--delta-max", "0.01", "--resolution", "0.01",
                         "--duration", "0.5", "--sr-delta", "0"], ("sweep", "delta-bar")),
    "tune": (["tune", "ch6-ba", "--controller", "phase", "--duration", "0.5", "--budget", "2",
              "--pop", "2", "--executor", "serial"], ("tune", "pso")),
    "poincare": (["poincare", "slipsl-A", "--model", "slipsl"],
                 ("poincare", "template-liftoff")),
    # the shipped reference problems: found cached, the name goes on a user copy
    "optimize walk": (["optimize", "walk", "--chapter", "6", "--biarticular"],
                      ("gait", "walk")),
    "optimize stepdown": (["optimize", "stepdown", "--from", "ch6-ba"], ("gait", "stepdown")),
    "optimize slipsl": (["optimize", "slipsl", "--trajectory", "A"], ("gait", "slipsl")),
}
#: Commands refused before computing only (a real vsba-gaits search takes minutes).
REFUSED_ONLY = {"sweep vsba-gaits": ["sweep", "vsba-gaits", "--speeds", "0.33",
                                     "--step-lengths", "0.3", "--push-times", "0.5",
                                     "--duration", "1"]}


def _files(root: Path) -> dict[str, float]:
    entries = root / "entries"
    return ({p.name: p.stat().st_mtime_ns for p in entries.iterdir()} if entries.is_dir()
            else {})


@pytest.mark.parametrize("case", sorted(CASES))
def test_name_names_the_entry_written(run_cli, shipped_library, tmp_library, case) -> None:
    args, (kind, subkind) = CASES[case]
    res = run_cli("--library", str(tmp_library), "--json", *args, "--name", "my-entry")
    assert res.exit_code == 0, res.output
    shown = run_cli("--library", str(tmp_library), "--json", "library", "show", "my-entry")
    assert shown.exit_code == 0, shown.output
    doc = json.loads(shown.stdout)
    assert (doc["kind"], doc["subkind"], doc["layer"]) == (kind, subkind, "user")
    assert "name:my-entry" in doc["tags"]
    assert json.loads(res.stdout)["id"] == doc["id"]
    # the same command again finds its entry, which already has the name: not a clash
    again = run_cli("--library", str(tmp_library), "--json", *args, "--name", "my-entry")
    assert again.exit_code == 0, again.output


@pytest.mark.parametrize("case", sorted(CASES) + sorted(REFUSED_ONLY))
def test_a_taken_name_is_refused_before_anything_runs(run_cli, shipped_library, tmp_library,
                                                      case) -> None:
    lib = open_library(tmp_library)
    other = lib.put(Entry(kind="run", subkind="hzd", spec={"x": 1}, status="ok",
                          arrays={"t": (np.zeros(2), "s")}))
    assert run_cli("--library", str(tmp_library), "library", "tag", other[:8],
                   "taken").exit_code == 0
    args = CASES[case][0] if case in CASES else REFUSED_ONLY[case]
    before = _files(tmp_library)
    shipped = lib.get("ch4-min-sr-ba").id  # a name on a shipped entry
    for name, holder in (("taken", other), ("ch4-min-sr-ba", shipped)):
        res = run_cli("--library", str(tmp_library), *args, "--name", name)
        assert res.exit_code == 2, res.output
        assert res.stderr.strip().splitlines() == [
            f"error: name {name!r} already names entry {holder[:12]}; choose another"]
    bad = run_cli("--library", str(tmp_library), *args, "--name", "Not A Name")
    assert bad.exit_code == 2 and "is not allowed" in bad.stderr
    assert _files(tmp_library) == before  # nothing simulated, solved or renamed


def test_a_name_of_another_run_is_refused_before_simulating(run_cli, shipped_library,
                                                            tmp_library) -> None:
    """Same kind and subkind: checked against the id the command would store."""
    base = ("--library", str(tmp_library), "--json", "simulate", "ch6-ba")
    assert run_cli(*base, "--duration", "0.5", "--name", "short").exit_code == 0
    before = _files(tmp_library)
    res = run_cli(*base, "--duration", "0.6", "--name", "short")
    assert res.exit_code == 2 and "'short' already names entry" in res.stderr
    assert _files(tmp_library) == before


def test_poincare_of_a_gait_checks_the_name_before_simulating_its_run(
        run_cli, shipped_library, tmp_library) -> None:
    lib = ("--library", str(tmp_library))
    assert run_cli(*lib, "poincare", "slipsl-A", "--model", "slipsl", "--name",
                   "held").exit_code == 0
    before = _files(tmp_library)
    res = run_cli(*lib, "poincare", "ch6-ba", "--steps", "2", "--name", "held")
    assert res.exit_code == 2 and "'held' already names entry" in res.stderr
    assert _files(tmp_library) == before  # the gait's run was not simulated


def test_families_refuse_a_name(run_cli, tmp_library) -> None:
    res = run_cli("--library", str(tmp_library), "optimize", "walk", "--family",
                  "step_length=0.2:0.3:0.05", "--name", "fam")
    assert res.exit_code == 2 and "--family stores several" in res.stderr
    res = run_cli("--library", str(tmp_library), "optimize", "slipsl", "--family",
                  "speed=0.7:0.8:0.1", "--name", "fam")
    assert res.exit_code == 2 and "--family stores several" in res.stderr
    assert not _files(tmp_library)


def test_name_from_a_spec_file_but_not_in_print_spec(run_cli, shipped_library, tmp_library,
                                                     tmp_path) -> None:
    args = ["simulate", "ch6-ba", "--duration", "0.5"]
    printed = run_cli(*args, "--name", "from-flags", "--print-spec")
    assert printed.exit_code == 0 and "name" not in tomllib.loads(printed.output)
    spec = tmp_path / "run.toml"
    spec.write_text(printed.output + 'name = "from-file"\n')
    res = run_cli("--library", str(tmp_library), "--json", "simulate", "--spec", str(spec))
    assert res.exit_code == 0, res.output
    named = open_library(tmp_library).get("from-file")
    assert named.id == json.loads(res.stdout)["id"]
