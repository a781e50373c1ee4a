"""``--spec FILE.toml`` and ``--print-spec``: one spec-file mechanism for entry-making commands."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from bipedcli.cli.spec_files import SPEC_COMMANDS, format_spec, read_spec_file

#: A valid command line per spec command (only printed here, never run).
LINES = {
    "simulate": ["simulate", "ch6-ba", "--terrain", "rough", "--delta", "0.02", "--seed", "3",
                 "--push", "5:5.1:-100:0"],
    "poincare": ["poincare", "ch6-ba", "--section", "touchdown"],
    "sweep delta-bar": ["sweep", "delta-bar", "ch6-ba", "--r", "1,2.2", "--kappa-bar", "0,105"],
    "sweep push": ["sweep", "push", "ch6-ba", "--push-grid", "fx=-300:300:100,fy=-300:300:100"],
    "optimize stepdown": ["optimize", "stepdown", "--from", "8c4c", "--drop", "0.1"],
    "optimize slipsl": ["optimize", "slipsl", "--trajectory", "C"],
    "sweep vsba-gaits": ["sweep", "vsba-gaits", "--speeds", "0.33", "--step-lengths", "0.3"],
    "tune": ["tune", "ch4-min-sr-ba", "--criterion", "sr", "--method", "pso", "--budget", "20"],
}


def test_every_listed_command_exists() -> None:
    assert set(LINES) <= SPEC_COMMANDS
    assert set(LINES) == SPEC_COMMANDS


@pytest.mark.parametrize("path", sorted(LINES))
def test_print_then_read_is_a_fixed_point(run_cli, tmp_path: Path, path: str) -> None:
    first = run_cli(*LINES[path], "--print-spec")
    assert first.exit_code == 0, first.output
    spec = tmp_path / "job.toml"
    spec.write_text(first.output)
    data = tomllib.loads(first.output)
    assert data, "the spec holds the command's options"
    args = path.split()
    again = run_cli(*args, "--spec", str(spec), "--print-spec")
    assert again.exit_code == 0, again.output
    assert again.output == first.output


def test_flags_override_the_file(run_cli, tmp_path: Path) -> None:
    spec = tmp_path / "run.toml"
    spec.write_text('gait = "ch6-ba"\nterrain = "rough"\ndelta = 0.02\nseed = 3\n')
    res = run_cli("simulate", "--spec", str(spec), "--seed", "5", "--print-spec")
    data = tomllib.loads(res.output)
    assert (data["gait"], data["terrain"], data["delta"], data["seed"]) == ("ch6-ba", "rough",
                                                                            0.02, 5)


def test_dashes_and_underscores_are_the_same(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text('torque-limit = 50.0\n')
    assert read_spec_file(spec, {"torque_limit"}) == {"torque_limit": 50.0}


@pytest.mark.parametrize("content, words", [
    ("bogus = 1\n", "unknown key(s) bogus"),
    ("delta = \n", "not a readable TOML file"),
    ("[terrain]\nkind = 'rough'\n", "hold a table"),
])
def test_bad_spec_files_are_usage_errors(run_cli, tmp_path: Path, content: str,
                                         words: str) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text(content)
    res = run_cli("simulate", "--spec", str(spec))
    assert res.exit_code == 2 and words in res.output


@pytest.mark.parametrize("target", ["dir", "/dev/zero"])
def test_spec_that_is_not_a_file(run_cli, tmp_path: Path, target: str) -> None:
    path = str(tmp_path) if target == "dir" else target
    res = run_cli("simulate", "--spec", path)
    assert res.exit_code == 2 and "'--spec'" in res.output


def test_format_spec_writes_toml_values() -> None:
    text = format_spec("bipedcli x", {"a": 1, "b": 0.5, "c": "q\"uote", "d": [1, 2],
                                      "e": None, "f": float("inf"), "g": True, "h": Path("/p")})
    assert tomllib.loads(text) == {"a": 1, "b": 0.5, "c": 'q"uote', "d": [1, 2],
                                   "f": float("inf"), "g": True, "h": "/p"}


@pytest.mark.slow
def test_simulate_round_trip_gives_the_same_run(run_cli, shipped_library, tmp_library,
                                                tmp_path: Path) -> None:
    line = ["simulate", "ch6-ba", "--terrain", "rough", "--delta", "0.01", "--seed", "2",
            "--duration", "1"]
    direct = run_cli("--library", str(tmp_library), "--json", *line)
    assert direct.exit_code == 0, direct.output
    spec = tmp_path / "run.toml"
    spec.write_text(run_cli(*line, "--print-spec").stdout)
    again = run_cli("--library", str(tmp_library), "--json", "simulate", "--spec", str(spec))
    assert again.exit_code == 0, again.output
    first, second = json.loads(direct.stdout), json.loads(again.stdout)
    assert second["id"] == first["id"] and second["cached"] is True
