"""One vocabulary: renamed options keep working one release, with a deprecation warning."""

from __future__ import annotations

import tomllib

import pytest
import typer

from bipedcli.cli.aliases import RENAMED, rewrite_deprecated
from bipedcli.cli.app import app


def test_rewrite_maps_old_names_after_the_command_words() -> None:
    seen: list[str] = []
    args = ["--json", "--library", "L", "sweep", "push", "g", "--grid=fx=0:1:1", "--window",
            "1:2", "--grid", "x", "--", "--grid"]
    out = rewrite_deprecated(args, seen.append)
    assert out == ["--json", "--library", "L", "sweep", "push", "g", "--push-grid=fx=0:1:1",
                   "--push-window", "1:2", "--push-grid", "x", "--", "--grid"]
    assert len(seen) == 2 and "use --push-grid" in seen[0]


def test_other_commands_are_untouched() -> None:
    args = ["simulate", "ch6-ba", "--seed", "3", "--push-grid", "fx=0:1:1"]
    assert rewrite_deprecated(args, pytest.fail) == args


def test_every_new_name_exists_and_no_old_name_is_shown() -> None:
    root = typer.main.get_command(app)
    for path, names in RENAMED.items():
        cmd = root
        for word in path.split():
            cmd = cmd.get_command(None, word)
        opts = {o for p in cmd.params for o in getattr(p, "opts", ())}
        for old, new in names.items():
            assert new in opts, f"{path}: {new} missing"
            assert old not in opts, f"{path}: {old} still declared (it would show in --help)"


def test_old_name_through_the_cli(run_cli) -> None:
    res = run_cli("sweep", "delta-bar", "ch6-ba", "--r", "2.2", "--kappa", "0,105",
                  "--print-spec")
    assert res.exit_code == 0, res.output
    assert tomllib.loads(res.stdout)["kappa"] == "0,105"
    assert "--kappa is deprecated in 'bipedcli sweep delta-bar'; use --kappa-bar" in res.stderr
