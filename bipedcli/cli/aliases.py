"""One option name for one thing across commands; the old names kept one release as aliases.

:data:`RENAMED` maps, per command path, a deprecated option name to its new one. The root group
rewrites the command line before parsing (:func:`rewrite_deprecated`), so an old Makefile keeps
working and sees one warning line per old name; the old names are not in ``--help``.

The vocabulary (docs/cli.md):

* push maps: ``--push-grid`` / ``--push-window`` (``simulate`` and ``sweep push``);
* time windows of a stored run: ``--time-window`` (``report plot``, ``report animate``);
* spring constants: ``--kappa-bar`` [Nm] and ``--r`` [-] (``optimize walk``, ``sweep delta-bar``);
* families of problems: ``--family`` (``optimize walk`` and ``optimize slipsl``);
* random seeds: ``--seed`` is the terrain's; the basin probe's is ``--probe-seed``;
* entry subkinds: ``--subkind`` (``library ls``).
"""

from __future__ import annotations

from collections.abc import Callable

#: Command path -> {deprecated option: new option}.
RENAMED: dict[str, dict[str, str]] = {
    "sweep push": {"--grid": "--push-grid", "--window": "--push-window"},
    "sweep delta-bar": {"--kappa": "--kappa-bar"},
    "report plot": {"--window": "--time-window"},
    "report animate": {"--window": "--time-window"},
    "optimize walk": {"--continuation": "--family"},
    "poincare": {"--seed": "--probe-seed"},
    "library ls": {"--model": "--subkind"},
}
#: Root options that take a value (skipped when locating the command words).
ROOT_VALUED = ("--library",)
#: Commands that are groups of subcommands.
GROUPS = ("library", "optimize", "report", "sweep")


def _command_path(args: list[str]) -> tuple[str, int]:
    """The command path named by ``args`` and the index where its own options start."""
    i = 0
    while i < len(args) and args[i].startswith("-"):
        i += 2 if args[i] in ROOT_VALUED else 1
    if i >= len(args):
        return "", i
    words = [args[i]]
    i += 1
    if words[0] in GROUPS and i < len(args) and not args[i].startswith("-"):
        words.append(args[i])
        i += 1
    return " ".join(words), i


def rewrite_deprecated(args: list[str], warn: Callable[[str], None]) -> list[str]:
    """``args`` with deprecated option names replaced by the current ones (one warning each).

    Parameters
    ----------
    args : list of str
        The command line without the program name (global options in front).
    warn : callable
        Receives one message per deprecated name used.
    """
    path, start = _command_path(args)
    renamed = RENAMED.get(path)
    if not renamed:
        return args
    out = list(args[:start])
    warned: set[str] = set()
    for i, arg in enumerate(args[start:], start):
        if arg == "--":
            out += args[i:]
            break
        name, sep, value = arg.partition("=")
        new = renamed.get(name)
        if new is None:
            out.append(arg)
            continue
        if name not in warned:
            warned.add(name)
            warn(f"{name} is deprecated in 'bipedcli {path}'; use {new} (the old name goes in "
                 "the next release)")
        out.append(f"{new}{sep}{value}" if sep else new)
    return out
