"""The CLI frame: help, version, global options and the exit-code table."""

from __future__ import annotations

import subprocess
import sys

import pytest
import typer

from bipedcli import __version__
from bipedcli.cli.app import app
from bipedcli.errors import (
    EXIT_INTERNAL,
    EXIT_JOB_FAILED,
    EXIT_USAGE,
    InputError,
    JobFailedError,
    NotFoundError,
    exit_code_for,
)


def test_version_through_console_script() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "bipedcli", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"bipedcli {__version__}"


def test_reading_runs_back_does_not_import_the_integrators(shipped_library) -> None:
    """A cached `simulate` needs the request's spec, not SciPy's ODE solvers (whose import
    took 0.35 s of a 0.9 s lookup): the CLI, the run preparation and the engine modules load
    without scipy.integrate; building a solver loads it."""
    code = (
        "import sys\n"
        "import bipedcli.cli.app, bipedcli.simulate.runs, bipedcli.simulate.walker\n"
        "import bipedcli.simulate.rk45c, bipedcli.simulate.dense\n"
        "from bipedcli.simulate.runs import RunRequest, prepare\n"
        "from bipedcli.store import open_library\n"
        "prepare(RunRequest(gait='ch6-ba'), open_library(sys.argv[1]))\n"
        "print('scipy.integrate' in sys.modules)\n"
        "from bipedcli.simulate.hybrid import solver_class\n"
        "print(solver_class('RK45').__module__.startswith('scipy.integrate'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(shipped_library)],
                         capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"], out.stderr


def test_help_lists_global_options(run_cli) -> None:
    result = run_cli("--help")
    assert result.exit_code == 0
    for option in ("--library", "--json", "--quiet", "--debug", "--version"):
        assert option in result.stdout


def test_unknown_subcommand_is_usage_error(run_cli) -> None:
    result = run_cli("no-such-command")
    assert result.exit_code == EXIT_USAGE


@pytest.mark.parametrize(
    ("exc", "code"),
    [
        (InputError("bad value 'x'"), EXIT_USAGE),
        (NotFoundError("no gait 'abcd'"), EXIT_USAGE),
        (JobFailedError("infeasible"), EXIT_JOB_FAILED),
        (RuntimeError("bug"), EXIT_INTERNAL),
        (KeyboardInterrupt(), 130),
    ],
)
def test_exit_code_table(exc: BaseException, code: int) -> None:
    assert exit_code_for(exc) == code


def _install_failing_command(exc: BaseException) -> None:
    @app.command("_raise", hidden=True)
    def _raise() -> None:
        raise exc


@pytest.fixture
def failing_command():
    """Register a hidden command raising a given exception; remove it afterwards."""
    before = list(app.registered_commands)
    yield _install_failing_command
    app.registered_commands[:] = before


@pytest.mark.parametrize(
    ("exc", "code", "prefix"),
    [
        (InputError("unknown preset 'foo' (allowed: table_2_3)"), EXIT_USAGE, "error: unknown"),
        (JobFailedError("solve infeasible"), EXIT_JOB_FAILED, "error: solve"),
        (ZeroDivisionError("division by zero"), EXIT_INTERNAL, "internal error: ZeroDivision"),
    ],
)
def test_errors_are_one_line_without_traceback(run_cli, failing_command, exc, code, prefix):
    failing_command(exc)
    result = run_cli("_raise")
    assert result.exit_code == code
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(prefix)
    assert "Traceback" not in result.stderr
    assert result.stdout == ""


def test_debug_shows_traceback(run_cli, failing_command) -> None:
    failing_command(InputError("bad"))
    result = run_cli("--debug", "_raise")
    assert result.exit_code == EXIT_USAGE
    assert "Traceback" in result.stderr


def test_typer_exit_passes_through(run_cli, failing_command) -> None:
    failing_command(typer.Exit(4))
    assert run_cli("_raise").exit_code == 4


def test_error_messages_are_printed_verbatim(run_cli, tmp_path):
    """User input in an error is not interpreted as rich markup or emoji codes."""
    res = run_cli("--library", str(tmp_path / "lib"), "optimize", "walk", "--family",
                  "step_length=0.7:abc:0.1")
    assert res.exit_code == 2
    assert "'step_length=0.7:abc:0.1'" in res.stderr


@pytest.mark.parametrize("command", [["simulate"], ["optimize", "walk"], ["poincare"],
                                     ["report", "table"], ["library", "ls"]])
def test_help_has_examples_and_keeps_bracketed_units(run_cli, command):
    res = run_cli(*command, "--help")
    assert res.exit_code == 0 and "Examples:" in res.stdout
    assert "bipedcli " in res.stdout.split("Examples:")[1]


def test_units_in_brackets_survive_in_help(run_cli):
    assert "[m]" in run_cli("simulate", "--help").stdout
