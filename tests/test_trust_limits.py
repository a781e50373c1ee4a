"""Huge or absurd numbers are usage errors naming the option and its range (issue 15, item 4).

Every numeric option of every command (found by walking the command tree, so an option added
later is covered too) gets 1e308, -1e308, nan (floats) or 10^11 (integers): exit 2, one error
line naming the option and its allowed range, no traceback. The cases of the issue run as real
processes, including the compound values (``--push``, ``--set``, ``--family``) and
``--spec`` pointing at a directory or ``/dev/zero``.
"""

from __future__ import annotations

import pytest
import typer
from trust_helpers import cli

from bipedcli.cli.app import app
from bipedcli.limits import DEFAULT_LIMIT, OPTION_LIMITS, option_limit


def _numeric_options() -> list[tuple[str, str, type]]:
    out = []

    def walk(cmd, path):
        for name, sub in getattr(cmd, "commands", {}).items():
            walk(sub, [*path, name])
        for p in cmd.params:
            kind = getattr(getattr(p, "type_descriptor", None), "validation_annotation", None)
            if kind in (int, float) and p.opts:
                out.append((" ".join(path), max(p.opts, key=len), kind))

    walk(typer.main.get_command(app), [])
    return out


OPTIONS = _numeric_options()


def test_the_walk_finds_the_known_numeric_options():
    found = {(c, f) for c, f, _ in OPTIONS}
    assert ("simulate", "--duration") in found and ("optimize walk", "--nodes") in found
    assert len(found) >= 40
    # every numeric option has a range chosen for it, not just the default
    unlisted = sorted(f"{c} {f}" for c, f, _ in OPTIONS if option_limit(c, f) is DEFAULT_LIMIT)
    assert unlisted == [], f"add these options to bipedcli.limits.OPTION_LIMITS: {unlisted}"


def _args(command: str) -> list[str]:
    needs_arg = {"simulate", "poincare", "sweep delta-bar", "sweep push", "report plot"}
    return [*command.split(), *(["xxxx"] if command in needs_arg else [])]


ROOT = typer.main.get_command(app)  # built once: CliRunner would rebuild it per call


@pytest.mark.parametrize(("command", "flag", "kind"), OPTIONS,
                         ids=[f"{c} {f}" for c, f, _ in OPTIONS])
def test_every_numeric_option_refuses_absurd_values(tmp_library, capsys, command, flag, kind):
    value = "100000000000" if kind is int else "1e308"
    limit = option_limit(command, flag)
    rc = ROOT.main(["--library", str(tmp_library), *_args(command), flag, value],
                   prog_name="bipedcli", standalone_mode=False)
    assert rc == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: {flag} {float(value) if kind is float else value}"), line
    assert line.endswith(f"allowed: {limit.describe()}"), line
    assert not tmp_library.exists()


@pytest.mark.parametrize("value", ["nan", "-inf", "-1e308"])
def test_non_finite_and_negative_huge_values_are_refused(run_cli, value):
    res = run_cli("simulate", "ch6-ba", "--torque-limit", value)
    assert res.exit_code == 2 and f"error: --torque-limit {float(value)!r} Nm" in res.output
    assert "0 < x <= 10000 Nm" in res.output


def test_limits_are_shown_in_help(run_cli):
    res = run_cli("simulate", "--help")
    assert f"[allowed: {OPTION_LIMITS['--duration'].describe()}]" in " ".join(res.output.split())


ISSUE_CASES = [
    (["simulate", "ch6-ba", "--duration", "1e308"], "--duration"),
    (["simulate", "ch6-ba", "--duration", "1e12"], "--duration"),
    (["simulate", "ch6-ba", "--push", "0.5:0.6:1e200:0"], "--push fx"),
    (["simulate", "ch6-ba", "--max-step", "1e-12"], "--max-step"),
    (["optimize", "walk", "--nodes", "100000000000"], "--nodes"),
    (["optimize", "walk", "--set", "step_length=1e308"], "setting step_length"),
    (["optimize", "walk", "--family", "step_length=0:1e308:1e-300"], "--family"),
    (["optimize", "walk", "--spec", "/dev/zero"], "spec file"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("args", "named"), ISSUE_CASES, ids=[" ".join(a) for a, _ in ISSUE_CASES])
def test_issue_cases_as_real_processes(tmp_library, args, named):
    res = cli(*args, library=tmp_library, shipped=True, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.lower().startswith("error")]
    assert len(lines) == 1 and named in lines[0]
    assert "allowed" in lines[0] or "give a text file" in lines[0]
    assert "warning" not in res.stderr.lower() and "Traceback" not in res.stderr
    assert not (tmp_library / "entries").exists()


def test_spec_directory_is_refused(run_cli, tmp_path):
    res = run_cli("--library", str(tmp_path / "lib"), "optimize", "walk", "--spec", str(tmp_path))
    assert res.exit_code == 2 and "is a directory" in res.output
