"""Spec files for commands: ``--spec FILE.toml`` reads options, ``--print-spec`` writes them.

One mechanism for every command that makes an entry. A spec file is a flat TOML table whose
keys are the command's parameter names (``terrain``, ``delta``, ``push``, the positional
``gait``; dashes and underscores are the same), read into Click's ``default_map``: the file
replaces the defaults and the flags of the command line still override the file.
``--print-spec`` prints the resolved parameters of a command line as such a file and exits
without running anything, so ``cmd ARGS --print-spec > run.toml`` then ``cmd --spec run.toml``
runs exactly ``cmd ARGS`` (same entry id; tested for each command). The format is described in
``docs/spec-files.md`` and ``schemas/spec-file.schema.json``.
"""

from __future__ import annotations

import enum
import functools
import math
import os
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

try:  # typer vendors click from 0.2x on; older versions use click itself
    from typer._click.globals import get_current_context
except ImportError:  # pragma: no cover - depends on the installed typer
    from click import get_current_context

#: Commands (by path below ``bipedcli``) that take a spec file; ``optimize walk`` keeps its
#: own ``--spec`` (a problem file, see docs/optimize.md) and so is not listed.
SPEC_COMMANDS = frozenset({
    "simulate", "poincare", "sweep delta-bar", "sweep push", "sweep vsba-gaits",
    "optimize stepdown", "optimize slipsl", "tune",
})
#: Largest spec file read [bytes]: a spec is a few lines; this refuses /dev/zero and the like.
MAX_SPEC_BYTES = 1 << 20
#: Parameters never written by ``--print-spec`` (they do not describe the job; ``name`` labels
#: the entry, it is not part of its spec or id, see :mod:`bipedcli.cli.naming`).
NOT_IN_SPEC = frozenset({"help", "name"})
_PRINT = "bipedcli.print_spec"


class SpecFileError(typer.BadParameter):
    """A spec file that cannot be used (unreadable, not TOML, unknown keys, bad values)."""


def _key(name: str) -> str:
    return name.strip().replace("-", "_")


def read_spec_file(path: Path, allowed: set[str]) -> dict[str, Any]:
    """Read a spec file into ``{parameter name: value}``.

    Parameters
    ----------
    path : Path
        The TOML file (a flat table; ``[options]`` is accepted as its only table too).
    allowed : set of str
        The command's parameter names.

    Raises
    ------
    SpecFileError
        Naming the file and what is wrong with it.
    """
    if not path.is_file():
        what = "a directory" if path.is_dir() else "not a regular file"
        raise SpecFileError(f"{path}: {what}; give a TOML spec file", param_hint="'--spec'")
    if path.stat().st_size > MAX_SPEC_BYTES:
        raise SpecFileError(f"{path}: larger than {MAX_SPEC_BYTES} bytes; a spec file is a few "
                            "lines of TOML", param_hint="'--spec'")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SpecFileError(f"{path}: not a readable TOML file ({exc})",
                            param_hint="'--spec'") from None
    if set(data) == {"options"} and isinstance(data["options"], dict):
        data = data["options"]
    out = {_key(k): v for k, v in data.items()}
    unknown = sorted(set(out) - allowed)
    if unknown:
        raise SpecFileError(f"{path}: unknown key(s) {', '.join(unknown)}; allowed: "
                            f"{', '.join(sorted(allowed))}", param_hint="'--spec'")
    nested = sorted(k for k, v in out.items() if isinstance(v, dict))
    if nested:
        raise SpecFileError(f"{path}: key(s) {', '.join(nested)} hold a table; values are "
                            "strings, numbers, booleans or lists of them", param_hint="'--spec'")
    return out


def _toml_value(value: Any) -> str | None:
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        items = [_toml_value(v) for v in value]
        return None if any(i is None for i in items) else "[" + ", ".join(items) + "]"
    return None


def format_spec(command_path: str, params: dict[str, Any]) -> str:
    """The spec file of resolved ``params`` (``None`` values and unknown types are left out).

    Parameters
    ----------
    command_path : str
        E.g. ``"bipedcli simulate"``, written as a comment heading the file.
    params : dict
        Parameter name -> resolved value (``ctx.params``).
    """
    lines = [f"# {command_path} --spec FILE (flags on the command line override these)"]
    for name in sorted(params):
        text = None if name in NOT_IN_SPEC or params[name] is None else _toml_value(params[name])
        if text is not None:
            lines.append(f"{name} = {text}")
    return "\n".join(lines) + "\n"


def _load_spec(ctx: Any, _param: Any, value: Path | None) -> None:
    if value is None:
        return
    allowed = {p.name for p in ctx.command.params if p.expose_value and p.name}
    ctx.default_map = {**(ctx.default_map or {}), **read_spec_file(Path(value), allowed)}


def _want_print(ctx: Any, _param: Any, value: bool) -> None:
    if value:
        ctx.meta[_PRINT] = True


def _printing(callback: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(callback)
    def run(*args: Any, **kwargs: Any) -> Any:
        ctx = get_current_context()
        if ctx.meta.get(_PRINT):
            typer.echo(format_spec(ctx.command_path, dict(ctx.params)), nl=False)
            return None
        return callback(*args, **kwargs)

    return run


def _spec_params() -> list[Any]:
    """Fresh ``--spec`` and ``--print-spec`` parameters, built by Typer itself."""
    holder = typer.Typer(add_completion=False)

    @holder.command()
    def _options(
        spec: Annotated[Path | None, typer.Option(
            "--spec", is_eager=True, expose_value=False, callback=_load_spec,
            metavar="FILE.toml", show_default=False,
            help="Read this command's options from a TOML spec file (keys: the option "
            "names); flags on the command line override it. See docs/spec-files.md.")] = None,
        print_spec: Annotated[bool, typer.Option(
            "--print-spec", expose_value=False, callback=_want_print,
            help="Print the spec file of this command line (every option resolved) and exit "
            "without running it.")] = False,
    ) -> None:  # pragma: no cover - never called, only its parameters are used
        pass

    return list(typer.main.get_command(holder).params)


def add_spec_options(command: Any, path: str) -> Any:
    """Give ``command`` the ``--spec`` and ``--print-spec`` options if it is in SPEC_COMMANDS.

    Parameters
    ----------
    command : click.Command
        A leaf command as built by Typer (rebuilt on every invocation).
    path : str
        Its path below ``bipedcli`` (``"sweep push"``).
    """
    names = {opt for p in command.params for opt in getattr(p, "opts", ())}
    if path not in SPEC_COMMANDS or "--spec" in names or command.callback is None:
        return command
    command.params.extend(_spec_params())
    command.callback = _printing(command.callback)
    return command
