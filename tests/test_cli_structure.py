"""Structure of the package and the CLI surface: layering, completion, command summaries."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest
import typer

from bipedcli.cli.app import app, command_summary

PKG = Path(__file__).resolve().parents[1] / "bipedcli"
CORE = ("store", "codegen", "models", "optimize", "simulate", "control", "analysis", "report")


def _imported_modules(path: Path) -> set[str]:
    """Every module named by an import statement in ``path`` (top level or inside functions)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
    return found


def test_core_never_imports_the_cli() -> None:
    offenders = sorted(
        f"{p.relative_to(PKG.parent)} imports {m}"
        for sub in CORE for p in (PKG / sub).rglob("*.py")
        for m in _imported_modules(p) if m == "bipedcli.cli" or m.startswith("bipedcli.cli.")
    )
    assert not offenders, "; ".join(offenders)


def _complete(shell: str, words: str, cword: int) -> str:
    env = {**os.environ, "_BIPEDCLI_COMPLETE": f"complete_{shell}", "COMP_WORDS": words,
           "COMP_CWORD": str(cword), "_TYPER_COMPLETE_ARGS": words}
    code = "from bipedcli.cli.main import main; main()"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_bash_completion_of_commands_and_options() -> None:
    assert _complete("bash", "bipedcli sim", 1).split() == ["simulate"]
    assert "--terrain" in _complete("bash", "bipedcli simulate ch6-ba --terr", 3).split()


def test_zsh_completion_names_the_command() -> None:
    assert "simulate" in _complete("zsh", "bipedcli sim", 1)


@pytest.mark.parametrize("shell", ["bash", "zsh", "fish"])
def test_completion_script_for_each_shell(run_cli, monkeypatch, shell: str) -> None:
    # Typer detects the user's shell (shellingham), which fails without a parent shell (CI,
    # background jobs); with detection off, --show-completion takes the shell by name
    monkeypatch.setenv("_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION", "1")
    res = run_cli("--show-completion", shell, prog_name="bipedcli")
    assert res.exit_code == 0, res.output
    assert "_BIPEDCLI_COMPLETE" in res.output


def test_command_summaries_are_whole() -> None:
    root = typer.main.get_command(app)
    groups = [root, *(c for c in root.commands.values() if hasattr(c, "commands"))]
    for group in groups:
        for name, cmd in group.commands.items():
            summary = command_summary(cmd.help)
            assert summary and not summary.endswith("..."), name


def test_long_summary_ends_at_a_clause_outside_parentheses() -> None:
    text = "Draw a thing (a, b; c) with care; then much more text " + "x" * 120 + "."
    assert command_summary(text) == "Draw a thing (a, b; c) with care."


def test_completion_options_only_on_the_root(run_cli) -> None:
    assert "--install-completion" in run_cli("--help").output
    for command in (["simulate"], ["poincare"], ["sweep", "push"], ["library", "ls"]):
        assert "--install-completion" not in run_cli(*command, "--help").output, command


def test_every_simulate_option_has_a_section(run_cli) -> None:
    from bipedcli.cli.help_sections import SIMULATE_SECTIONS

    root = typer.main.get_command(app)
    simulate = root.get_command(None, "simulate")
    listed = {n for names in SIMULATE_SECTIONS.values() for n in names} - {"help"}
    options = {p.name for p in simulate.params if p.param_type_name == "option"} - {"help"}
    assert options - listed == set(), "add these simulate options to SIMULATE_SECTIONS"
    assert listed - options == set(), "SIMULATE_SECTIONS names options simulate does not have"
    text = run_cli("simulate", "--help").output
    for title in SIMULATE_SECTIONS:
        assert f"{title}:" in text
    assert "Other options:" not in text


def _runtime_imports(path: Path) -> set[str]:
    """Modules imported by ``path`` at run time (``if TYPE_CHECKING:`` blocks left out)."""
    tree = ast.parse(path.read_text())
    skipped = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
               and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING"
               for n in ast.walk(node)}
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def test_no_import_circles() -> None:
    """No module reaches itself through imports (top level or inside functions)."""
    modules = {".".join(p.relative_to(PKG.parent).with_suffix("").parts).removesuffix(
        ".__init__"): p for p in PKG.rglob("*.py")}
    graph = {m: {d for d in _runtime_imports(p) if d in modules and d != m
                 and modules[d].name != "__init__.py"} for m, p in modules.items()}
    circles = []
    for start in graph:
        stack, seen = [(start, [start])], set()
        while stack:
            node, path = stack.pop()
            for nxt in graph[node]:
                if nxt == start:
                    circles.append(" -> ".join([*path, start]))
                elif nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, [*path, nxt]))
    assert not circles, "import circles: " + "; ".join(sorted(set(circles))[:5])
