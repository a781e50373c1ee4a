"""The command tree's general option handling: numeric ranges and global options anywhere.

:func:`install_limits` gives every numeric option of every subcommand the range of
:mod:`bipedcli.limits` (an out-of-range or non-finite value is an ``InputError``: one line
naming the option and its range, exit 2; the range is appended to the option's ``--help``).
:func:`hoist_global_options` lets ``--json``, ``--quiet``, ``--debug`` and ``--library``
follow the subcommand, as the ``--help`` examples write them.
"""

from __future__ import annotations

from typing import Any

from bipedcli.limits import OPTION_LIMITS, option_limit

#: Flags of the root command that may also come after the subcommand.
GLOBAL_FLAGS = ("--json", "--quiet", "-q", "--debug")
#: Root options with a value.
GLOBAL_VALUED = ("--library",)


def hoist_global_options(args: list[str]) -> list[str]:
    """``args`` with the global options moved in front of the subcommand.

    Tokens after ``--`` stay where they are.
    """
    front: list[str] = []
    rest: list[str] = []
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--":
            rest += args[i:]
            break
        if a in GLOBAL_FLAGS or any(a.startswith(f"{v}=") for v in GLOBAL_VALUED):
            front.append(a)
        elif a in GLOBAL_VALUED and i + 1 < len(args):
            front += [a, args[i + 1]]
            i += 1
        else:
            rest.append(a)
        i += 1
    return front + rest


def _numeric(param: Any) -> type | None:
    desc = getattr(param, "type_descriptor", None)
    kind = getattr(desc, "validation_annotation", None)
    return kind if kind in (int, float) else None


def _checked(callback: Any, flag: str, limit: Any) -> Any:
    def check(ctx: Any, param: Any, value: Any) -> Any:
        if value is not None:  # InputError: "error: --duration 1e+308 s is out of range; ..."
            limit.check(flag, value)
        return callback(ctx, param, value) if callback is not None else value

    return check


def install_limits(group: Any, path: str = "") -> None:
    """Range-check every numeric option below ``group`` (once per command object)."""
    for name, cmd in getattr(group, "commands", {}).items():
        here = f"{path} {name}".strip()
        install_limits(cmd, here)
        if getattr(cmd, "_biped_limits", False):
            continue
        cmd._biped_limits = True
        for param in cmd.params:
            if _numeric(param) is None or not getattr(param, "opts", None):
                continue
            flag = max(param.opts, key=len)
            limit = option_limit(here, flag)
            param.callback = _checked(param.callback, flag, limit)
            if f"{here} {flag}" in OPTION_LIMITS or flag in OPTION_LIMITS:
                param.help = f"{(param.help or '').rstrip()} [allowed: {limit.describe()}]"
