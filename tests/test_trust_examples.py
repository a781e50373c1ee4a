"""Every command and snippet of README.md and of the ``--help`` example sections runs (issue 15).

The examples are parsed from the README and from ``--help`` at test time (the README is
rewritten now and then). Each ``bipedcli`` example runs in-process against a fresh temporary
user library (plus the shipped one) in a temporary folder and must exit 0; ``| jq ...`` is
dropped and the output must then be JSON. Examples whose run takes long (IPOPT solves, grids
of simulations, the claims table, SLIP-SL robot runs, ...) are listed in :data:`PARSE_ONLY`
with the reason: they are still parsed by the real command tree (every option exists, every
value has the right type and range), only the command body is not run. Ids in the examples
that are not in the shipped library (``3fa2``, ``<walk-id>``) stand for one of the reader's
gaits: they are replaced by the id of a gait copied into the temporary user library.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path

import pytest
import typer
from trust_helpers import SHARED_CACHE
from typer.testing import CliRunner

from bipedcli.cli.app import app

README = Path(__file__).resolve().parents[1] / "README.md"
#: The start page and the Python API guide (the README's snippet moved there): their shell
#: commands and Python snippets all run.
PAGES = (README, README.parent / "docs" / "models.md", README.parent / "docs" / "library.md")

#: (pattern, reason): examples matching a pattern are parsed, not run (first match wins).
PARSE_ONLY: list[tuple[str, str]] = [
    (r"^make ", "a make target: the demo, the whole suite or the reference gaits"),
    (r"\bch6-fast\b", "uses the name given by the 'library tag' example before it"),
    (r"\btune:kp-kd\b", "uses the name given by the 'tune --name' example before it"),
    (r"^bipedcli \[", "the synopsis line, not a command"),
    (r"\bsweep (delta-bar|push)\b", "a grid of closed-loop simulations (minutes)"),
    (r"--push-grid|--perturb", "a grid of simulations or a basin probe (minutes)"),
    (r"report claims|--compute-claims",
     "runs the claims' simulations (about a minute per chapter; ten CPU minutes for all)"),
    (r"\bsweep vsba-gaits\b", "a grid of chapter 7 robot runs (about 6 CPU minutes)"),
    (r"\btune .*--budget [1-9]\d\d", "a gain search of hundreds of 10 s runs (3-6 CPU minutes; "
     "tests/test_tune.py runs the same code on budgets of 4-12)"),
    (r"--force|--family|--warm-start|--spec |--criterion min-torque|"
     r"--chapter 5|--set |optimize slipsl|optimize stepdown|--biarticular --criterion",
     "an IPOPT solve (tens of seconds to minutes)"),
    (r"--controller (task-fl|vslipsl|vs-ba)|--model (slipsl|vslipsl)",
     "a SLIP-SL robot or template simulation (10-60 s)"),
    (r"--physics", "re-integrates every stored gait (minutes)"),
    (r"\bpoincare\b", "12 simulated steps plus the Floquet analysis (about 40 s CPU)"),
    (r"report (plot|animate) .*(7843a75|5e3a9c|3c1f0a)",
     "draws a run or sweep of the reader's library"),
    (r"--duration 20|--springs|--ground soft|--push |--controller phase --terrain",
     "a further 10-20 s closed-loop run (flat, rough and ffpd runs are executed)"),
    (r"--chapter 4 --markdown|--chapter 2$|report plot ch6-ba-stepdown",
     "a variant of an executed report command"),
]

#: Parse-only examples that cannot run on their own (the rest are parse-only for their cost
#: and run for real under ``make test-heavy``, :func:`test_costly_example_runs`).
NOT_STANDALONE = (r"^make ", r"\bch6-fast\b", r"\btune:kp-kd\b", r"^bipedcli \[",
                  r"(7843a75|5e3a9c|3c1f0a)")

#: Files an example names that a reader would have: made in the temporary folder.
FILES = {"/tmp/3fa2c81d.h5": "gait.h5"}


def _join(lines: list[str]) -> list[str]:
    out, cur = [], ""
    for line in lines:
        cur += line.rstrip()
        if cur.endswith("\\"):
            cur = cur[:-1] + " "
            continue
        out.append(cur)
        cur = ""
    return out


def _strip_comment(cmd: str) -> str:
    return re.sub(r"\s+#\s.*$", "", cmd).strip()


def readme_examples() -> tuple[list[str], list[str]]:
    """(``bipedcli``/``make`` command lines, Python snippets) of README.md and :data:`PAGES`."""
    commands, snippets = [], []
    text = "\n".join(page.read_text() for page in PAGES)
    for lang, body in re.findall(r"^```(\w*)\n(.*?)^```", text, re.M | re.S):
        if lang == "python":
            snippets.append(body)
        elif lang in ("sh", "bash", ""):
            commands += [_strip_comment(c) for c in _join(body.splitlines())
                         if c.strip().startswith(("bipedcli ", "make "))]
    return commands, snippets


def help_examples() -> list[str]:
    """The example lines of every command's ``--help``."""
    runner, out = CliRunner(), []

    def walk(cmd, path):
        text = runner.invoke(app, [*path, "--help"], catch_exceptions=False).output
        if "Examples:" in text:
            out.extend(_strip_comment(s) for s in map(str.strip,
                                                        text.split("Examples:", 1)[1]
                                                        .splitlines())
                       if s.startswith("bipedcli "))
        for name, sub in getattr(cmd, "commands", {}).items():
            walk(sub, [*path, name])

    walk(typer.main.get_command(app), [])
    return out


README_COMMANDS, README_SNIPPETS = readme_examples()
EXAMPLES = sorted(set(README_COMMANDS) | set(help_examples()))


def _reason(cmd: str) -> str | None:
    return next((why for pat, why in PARSE_ONLY if re.search(pat, cmd)), None)


def test_examples_were_found_and_every_parse_only_entry_is_used():
    assert len(README_COMMANDS) >= 15 and len(EXAMPLES) >= 60 and README_SNIPPETS
    unused = [pat for pat, _ in PARSE_ONLY if not any(re.search(pat, c) for c in EXAMPLES)]
    assert unused == [], f"PARSE_ONLY patterns that match no example: {unused}"
    assert sum(_reason(c) is None for c in EXAMPLES) >= 25  # most run for real


@pytest.fixture(scope="module")
def base_library(tmp_path_factory):
    """A user library holding a copy of the shipped ch6-ba gait (a gait of 'the reader')."""
    import os

    from bipedcli.store import open_library
    from bipedcli.store.paths import shipped_library_path

    old = os.environ.pop("BIPEDCLI_SHIPPED_LIBRARY", None)
    try:
        shipped = open_library(tmp_path_factory.mktemp("none") / "lib")
        eid = shipped.resolve("ch6-ba")[0]
        assert shipped_library_path() is not None
    finally:
        if old is not None:
            os.environ["BIPEDCLI_SHIPPED_LIBRARY"] = old
    root = tmp_path_factory.mktemp("base") / "lib"
    lib = open_library(root)
    lib.user.copy_in(shipped.shipped.entry_path(eid), eid)
    shipped_ids = shipped.shipped.ids()
    return root, eid, shipped_ids


def _placeholder(tok: str, shipped_ids: list[str]) -> bool:
    """An id of the reader's library: ``<walk-id>`` or hex digits no shipped id starts with."""
    if tok in ("<walk-id>", "<run-id>"):
        return True
    try:
        float(tok)  # 90e3 is a number
        return False
    except ValueError:
        pass
    return bool(re.fullmatch(r"[0-9a-f]{4,64}", tok)) and not any(
        s.startswith(tok) for s in shipped_ids)


def _prepare(cmd: str, base) -> list[str]:
    """The argument list of an example (``| jq`` dropped), placeholders filled in."""
    _, eid, shipped_ids = base
    args = [FILES.get(t, t) for t in shlex.split(cmd.split(" | ")[0])[1:]]
    return [eid[:8] if _placeholder(t, shipped_ids) else t for t in args]


@pytest.fixture
def example_env(base_library, tmp_path, monkeypatch, shipped_library):
    root, eid, _ = base_library
    user = tmp_path / "lib"
    shutil.copytree(root, user)
    home = tmp_path / "home"
    shutil.copytree(root, home / "gaits")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("BIPEDCLI_LIBRARY", str(user))
    monkeypatch.setenv("BIPEDCLI_CACHE", SHARED_CACHE)
    monkeypatch.chdir(tmp_path)
    shutil.copyfile(root / "entries" / f"{eid}.h5", tmp_path / "gait.h5")
    return tmp_path


def _parse_only(args: list[str]) -> int:
    """Run the real command tree with every command body replaced by a no-op."""
    root = typer.main.get_command(app)

    def stub(cmd):
        for sub in getattr(cmd, "commands", {}).values():
            stub(sub)
        if not getattr(cmd, "commands", None) and cmd.callback is not None:
            cmd.callback = lambda *a, **k: None

    stub(root)
    return root.main(args, prog_name="bipedcli", standalone_mode=False) or 0


@pytest.mark.slow
@pytest.mark.parametrize("cmd", EXAMPLES)
def test_example_runs(example_env, base_library, cmd):
    if cmd.startswith("make "):
        pytest.skip(_reason(cmd))  # make targets are what CI itself runs
    args = _prepare(cmd, base_library)
    reason = _reason(cmd)
    if reason is not None:
        if cmd.startswith("bipedcli ["):
            return
        assert _parse_only(args) == 0, f"{cmd} does not parse"
        return
    res = CliRunner().invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 0, f"{cmd}\n{res.output}"
    if "|" in cmd or "--json" in args:
        json.loads(res.stdout)


COSTLY = [c for c in EXAMPLES if _reason(c) is not None
          and not any(re.search(p, c) for p in NOT_STANDALONE)]


@pytest.mark.heavy
@pytest.mark.parametrize("cmd", COSTLY)
def test_costly_example_runs(example_env, base_library, cmd):
    """The examples parsed only in CI for their cost, run for real (``make test-heavy``)."""
    res = CliRunner().invoke(app, _prepare(cmd, base_library), catch_exceptions=False)
    assert res.exit_code == 0, f"{cmd}\n{res.output}"


def test_costly_examples_are_found_and_every_not_standalone_pattern_is_used():
    assert len(COSTLY) >= 20
    unused = [p for p in NOT_STANDALONE if not any(re.search(p, c) for c in EXAMPLES)]
    assert unused == []


@pytest.mark.parametrize("snippet", README_SNIPPETS)
def test_readme_python_snippets_run(snippet, monkeypatch, tmp_path):
    monkeypatch.setenv("BIPEDCLI_CACHE", SHARED_CACHE)
    exec(compile(snippet, str(README), "exec"), {"__name__": "readme"})
