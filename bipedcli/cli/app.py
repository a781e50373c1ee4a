"""The ``bipedcli`` Typer application: global options and subcommand registration.

Errors are mapped to exit codes in exactly one place, :class:`BipedGroup.invoke`, using
:func:`bipedcli.errors.exit_code_for`; this holds for the console script and for Typer's
``CliRunner`` alike.
"""

from __future__ import annotations

import inspect
import re
import traceback
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from bipedcli import __version__, notices
from bipedcli.cli.help_sections import SimulateCommand
from bipedcli.cli.output import err_console, info, warn
from bipedcli.cli.spec_files import add_spec_options
from bipedcli.cli.state import STATE, CliState, env_library
from bipedcli.errors import EXIT_INTERNAL, BipedError, exit_code_for

notices.set_sinks(warn=warn, info=info)  # core messages styled like the CLI's own

_PASS_THROUGH: tuple[type[BaseException], ...] = (typer.Exit, typer.Abort)
try:  # typer vendors click from 0.2x on; older versions use click itself
    from typer._click.exceptions import ClickException as _ClickException
except ImportError:  # pragma: no cover - depends on the installed typer
    from click.exceptions import ClickException as _ClickException
_PASS_THROUGH = (*_PASS_THROUGH, _ClickException)


#: Longest command summary in a ``--help`` listing [characters]; longer ones end at a clause.
SUMMARY_MAX = 100


def command_summary(help_text: str | None) -> str:
    """The summary of a command for a ``--help`` listing: its help's first paragraph, whole.

    Click cuts summaries mid-sentence at the terminal width ("... section points,...") and at
    the first full stop even inside "Figs. 6.10". Here the first paragraph is kept; only one
    longer than :data:`SUMMARY_MAX` ends at its last ``;`` or sentence end before the limit.
    """
    text = " ".join(inspect.cleandoc(help_text or "").split("\n\n")[0].split())
    if len(text) <= SUMMARY_MAX:
        return text
    cuts, depth = [], 0
    for i, ch in enumerate(text[:SUMMARY_MAX]):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if depth == 0 and (ch == ";" or re.match(r"\.\s+[A-Z`]", text[i:i + 3])):
            cuts.append(i)
    return text[: cuts[-1]] + "." if cuts else text


class SummaryGroup(TyperGroup):
    """A command group whose ``--help`` lists each command with its whole summary line."""

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        """The subcommand, with ``--spec`` / ``--print-spec`` where it takes a spec file."""
        cmd = super().get_command(ctx, cmd_name)
        if cmd is None or hasattr(cmd, "commands"):
            return cmd
        parts, c = [cmd_name], ctx
        while c is not None and c.parent is not None:
            parts.insert(0, c.info_name)
            c = c.parent
        return add_spec_options(cmd, " ".join(parts))

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        """Write the command list; summaries wrap instead of being cut (see ``command_summary``)."""
        rows = []
        for name in self.list_commands(ctx):
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, cmd.short_help or command_summary(cmd.help)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


class BipedGroup(SummaryGroup):
    """Root command group that turns exceptions into one-line errors and exit codes.

    It also range-checks every numeric option of every subcommand
    (:func:`bipedcli.cli.limits.install_limits`) and accepts the global options after the
    subcommand too (:func:`bipedcli.cli.limits.hoist_global_options`).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        from bipedcli.cli.limits import install_limits

        install_limits(self)

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        """Global options to the front, deprecated option names to their new ones (``aliases``)."""
        from bipedcli.cli.aliases import rewrite_deprecated
        from bipedcli.cli.limits import hoist_global_options

        return super().parse_args(ctx, rewrite_deprecated(hoist_global_options(args), warn))

    def invoke(self, ctx: Any) -> Any:
        """Run the command; map anticipated errors to their exit code (see ``errors``)."""
        from bipedcli.store.interrupts import interrupt_recorded, record_interrupts

        record_interrupts()
        try:
            result = super().invoke(ctx)
            if interrupt_recorded():  # a Ctrl-C whose KeyboardInterrupt was swallowed
                raise KeyboardInterrupt
            return result
        except (*_PASS_THROUGH, BrokenPipeError):  # a closed stdout pipe: main() ends quietly
            raise
        except (Exception, KeyboardInterrupt) as exc:
            code = exit_code_for(exc)
            if STATE.debug:
                err_console.print(traceback.format_exc(), markup=False, highlight=False)
            if isinstance(exc, BipedError):
                err_console.print(f"error: {exc}", markup=False, style="red")
            elif isinstance(exc, KeyboardInterrupt):
                _ignore_further_interrupts()
                err_console.print("interrupted", markup=False)
            else:
                err_console.print(
                    f"internal error: {type(exc).__name__}: {exc} "
                    "(rerun with --debug for a traceback and please report it)",
                    markup=False,
                    style="red",
                )
            raise typer.Exit(code if code else EXIT_INTERNAL) from exc


def _ignore_further_interrupts() -> None:
    """After a Ctrl-C the command only exits (130): a second one must not turn the exit into
    a traceback or a death by signal."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


HELP = """Optimize, simulate and analyse planar biped gaits with a shared HDF5 gait library.

Examples:

\b
  bipedcli library ls --kind gait
  bipedcli optimize walk --chapter 6 --biarticular
  bipedcli simulate ch6-ba --terrain rough --delta 0.02 --seed 3
  bipedcli poincare ch6-ba --plot ch6-ba.png
  bipedcli sweep delta-bar ch6-ba --r 1.0,2.2 --kappa-bar 0,105 --seeds 0:3 --workers 2
  bipedcli --json report table
  bipedcli report claims --chapter 7
"""

app = typer.Typer(
    cls=BipedGroup,
    help=HELP,
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion (bash, zsh, fish)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help text is plain: "[m]", "[s]" are units, not styles
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"bipedcli {__version__}")
        raise typer.Exit()


@app.callback()
def main_callback(
    library: Annotated[
        Path | None,
        typer.Option(
            "--library",
            help="User gait library folder (env BIPEDCLI_LIBRARY). New entries are written "
            "here; the shipped reference library is always readable too.",
            show_default=False,
        ),
    ] = None,
    json_output: Annotated[
        bool, typer.Option("--json", help="Print machine-readable JSON on stdout.")
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress or messages on stderr.")
    ] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version_callback, is_eager=True, help="Show the version."
        ),
    ] = False,
) -> None:
    """Global options (before or after the subcommand)."""
    new = CliState(library=library or env_library(), json=json_output, quiet=quiet, debug=debug)
    for field in ("library", "json", "quiet", "debug"):
        setattr(STATE, field, getattr(new, field))


def register_subcommands() -> None:
    """Attach every implemented subcommand (only those that do something)."""
    # Subcommand modules are imported here so `--help` lists exactly what exists.
    from bipedcli.cli.library import library_app
    from bipedcli.cli.optimize import app as optimize_app
    from bipedcli.cli.poincare import poincare
    from bipedcli.cli.report import app as report_app
    from bipedcli.cli.simulate import simulate
    from bipedcli.cli.sweep import app as sweep_app
    from bipedcli.cli.tune import tune

    app.add_typer(library_app, name="library", cls=SummaryGroup)
    app.add_typer(optimize_app, name="optimize", cls=SummaryGroup)
    app.add_typer(report_app, name="report", cls=SummaryGroup)
    app.command("poincare")(poincare)
    app.command("simulate", cls=SimulateCommand)(simulate)
    app.add_typer(sweep_app, name="sweep", cls=SummaryGroup)
    app.command("tune")(tune)


register_subcommands()
