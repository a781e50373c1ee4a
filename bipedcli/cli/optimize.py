"""``bipedcli optimize``: direct-collocation gaits into the library (thesis chapters 4-6)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any

import typer

from bipedcli.cli.naming import NameOption, naming_library, refuse_name
from bipedcli.cli.output import emit, info, table
from bipedcli.cli.progress import IpoptProgress
from bipedcli.cli.state import STATE
from bipedcli.cli.units import metric_header
from bipedcli.errors import InputError, JobFailedError
from bipedcli.ranges import parse_values, split_key
from bipedcli.store import Entry, open_library

app = typer.Typer(
    help="Optimize gaits by direct collocation (CasADi + IPOPT) and store them in the library.",
    no_args_is_help=True,
)

_WALK_KEYS = ("chapter", "criterion", "biarticular", "kappa_bar", "r", "wobbling_mass",
              "nodes", "degree", "linear_solver", "warm_start", "set")

#: Expected TOML type of each spec key (types, description for the error message).
_SPEC_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "chapter": ((int,), "an integer"), "criterion": ((str,), "a string"),
    "biarticular": ((bool,), "true or false"), "kappa_bar": ((int, float), "a number"),
    "r": ((int, float), "a number"), "wobbling_mass": ((str,), "a string"),
    "nodes": ((int,), "an integer"), "degree": ((int,), "an integer"),
    "linear_solver": ((str,), "a string"), "warm_start": ((str,), "a string (gait id)"),
    "set": ((dict,), "a table of name = value"),
}


def _parse_sets(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--set {item!r} must look like name=value (e.g. knee_st_max_deg=30)")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _read_spec_file(path: Path) -> dict[str, Any]:
    from bipedcli.limits import read_text_file

    text = read_text_file(path, "spec file")  # not a directory, device or huge file
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise InputError(f"spec file {str(path)!r} is not valid TOML: {exc}") from None
    table_ = data.get("walk", data)
    if not isinstance(table_, dict):
        raise InputError(f"spec file {str(path)!r}: 'walk' must be a table, got {table_!r}")
    unknown = sorted(set(table_) - set(_WALK_KEYS))
    if unknown:
        raise InputError(
            f"spec file {str(path)!r}: unknown key {unknown[0]!r}; allowed: {', '.join(_WALK_KEYS)}"
        )
    for key, value in table_.items():
        want = _SPEC_TYPES[key]
        if not isinstance(value, want[0]) or (isinstance(value, bool) and bool not in want[0]):
            raise InputError(f"spec file {str(path)!r}: {key} = {value!r} must be {want[1]}")
    for key in ("kappa_bar", "r"):  # as the float flags, so a spec and its flags share an id
        if key in table_:
            table_[key] = float(table_[key])
    sets = dict(table_.get("set", {}))
    for key, value in sets.items():
        if isinstance(value, list) and all(isinstance(v, (int, float))
                                           and not isinstance(v, bool) for v in value):
            sets[key] = ":".join(str(v) for v in value)  # a range/tuple: [lo, hi]
        elif not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise InputError(f"spec file {str(path)!r}: set.{key} = {value!r} must be a "
                             "number, a string or a list of numbers")
    if "set" in table_:
        table_["set"] = sets
    return table_


def _summary(entry: Entry, cached: bool) -> dict[str, Any]:
    from bipedcli.report.reference import thesis_for_spec

    return {
        "id": entry.id,
        "kind": entry.kind,
        "subkind": entry.subkind,
        "status": entry.status,
        "cached": cached,
        "metrics": entry.metrics,
        "solver": {k: entry.solver.get(k) for k in
                   ("status", "iterations", "objective", "max_violation", "t_build_s",
                    "t_solve_s", "t_total_s", "verification", "start", "starts")
                   if k in entry.solver or k not in ("verification", "start", "starts")},
        "thesis": thesis_for_spec(entry.spec) if entry.subkind == "walk" else None,
    }


def _render(entry: Entry, cached: bool) -> None:
    s = entry.solver
    rows: list[tuple[str, Any]] = [
        ("id", entry.id),
        ("gait", f"{entry.subkind} ({'cached' if cached else 'solved'})"),
        ("status", f"{entry.status} ({s.get('status')}, {s.get('iterations')} iterations)"),
        ("wall time [s]", f"build {s.get('t_build_s', 0):.2f}, solve {s.get('t_solve_s', 0):.2f}"),
    ]
    rows += [(metric_header(k), v) for k, v in entry.metrics.items()]
    summary = _summary(entry, cached)
    thesis = summary["thesis"] or {}
    rows += [(f"thesis {k}", v) for k, v in thesis.items()]
    emit(summary, table(None, ["quantity", "value"], rows))


def _finish(entry: Entry, cached: bool) -> None:
    _render(entry, cached)
    if entry.status != "ok":
        from bipedcli.optimize.verified import why_not_ok

        raise JobFailedError(
            f"{entry.subkind} gait {entry.id[:12]} {entry.status} "
            f"({why_not_ok(entry)}); stored for inspection, rerun with --force"
        )


def _parse_family(text: str) -> tuple[str, list[str]]:
    """``KEY=START:STOP:STEP`` (inclusive of STOP within rounding) or ``KEY=v1,v2,...``."""
    key, rhs = split_key(text, "--family", "KEY=START:STOP:STEP or KEY=v1,v2,...")
    return key, [f"{v:.10g}" for v in parse_values(rhs, "--family", text)]


def resolve_request(request: Any, key: str, values: list[str]) -> None:
    """Validate every family member before solving any (bad values change nothing)."""
    from dataclasses import replace

    from bipedcli.optimize.gaits.runner import resolve

    for v in values:
        resolve(replace(request, overrides={**request.overrides, key: v}))


def _finish_family(key: str, values: list[str], members: list[tuple[Entry, bool]]) -> None:
    rows = [(v, e.id[:12], e.status, "cached" if hit else "solved",
             e.metrics.get("avg_speed"), e.metrics.get("sr"), e.solver.get("iterations"))
            for v, (e, hit) in zip(values, members, strict=True)]
    emit({"key": key, "members": [dict(_summary(e, hit), value=v)
                                  for v, (e, hit) in zip(values, members, strict=True)]},
         table(f"family along {key}", [metric_header(key), "id", "status", "source",
                                       "speed [m/s]", "SR [-]", "iterations"], rows))
    bad = [v for v, (e, _) in zip(values, members, strict=True) if e.status != "ok"]
    if bad:
        raise JobFailedError(f"{len(bad)} of {len(values)} members failed ({key} = "
                             f"{', '.join(bad)}); stored for inspection")


@app.command("walk")
def walk(
    ctx: typer.Context,
    chapter: Annotated[int, typer.Option(help="Thesis chapter: 4 (fully actuated), 5 "
                                         "(point foot, wobbling mass), 6 (point foot).")] = 6,
    criterion: Annotated[str | None, typer.Option(
        help="ch. 4: min-sr | max-speed | min-torque; ch. 5: max-speed; ch. 6: min-effort.")
    ] = None,
    biarticular: Annotated[bool, typer.Option(
        "--biarticular/--nominal", help="Model with biarticular RF/HA springs.")] = False,
    kappa_bar: Annotated[float | None, typer.Option(
        help="Fix the spring stiffness kappa_bar [Nm] (with --r) instead of optimizing it.")
    ] = None,
    r: Annotated[float | None, typer.Option(help="Fix the lever ratio r [-] (with --kappa-bar).")
                 ] = None,
    wobbling_mass: Annotated[str, typer.Option(
        help="Chapter 5 wobbling mass: none | locked | active.")] = "none",
    nodes: Annotated[int | None, typer.Option(help="Finite elements N (default: chapter's).")
                     ] = None,
    degree: Annotated[int | None, typer.Option(help="Collocation degree d (default 3).")] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a setting, e.g. knee_st_max_deg=30, torque_limit=80.")] = None,
    warm_start: Annotated[str | None, typer.Option(
        help="Gait id (prefix) or name whose solution is the initial guess, or 'nearest' "
             "(the stored gait of the same problem family with the closest settings).")
    ] = None,
    starts: Annotated[str | None, typer.Option(
        "--starts", metavar="LIST",
        help="Starts to solve from, best kept (comma list of default, contained, "
             "continuation, nearest; default: default, + contained with optimized springs, "
             "+ continuation for chapter 4 under other than the previous readings).")] = None,
    continuation: Annotated[str | None, typer.Option(
        "--family", metavar="KEY=START:STOP:STEP",
        help="Solve a family along one --set key (or KEY=v1,v2,...), each member "
             "warm-started from the previous one; all are stored.")] = None,
    linear_solver: Annotated[str, typer.Option(help="IPOPT linear solver: mumps | spral.")
                             ] = "mumps",
    spec: Annotated[Path | None, typer.Option(
        help="TOML file with these options (a [walk] table); flags given here win.")] = None,
    force: Annotated[bool, typer.Option(help="Re-solve even if the gait is stored.")] = False,
    name: NameOption = None,
) -> None:
    """Optimize a periodic walking gait (one step, impact + relabelling, eqs. 4.14-4.24).

    A gait already in the library is returned without solving (use --force to re-solve).
    Chapter 4's defaults are the thesis's readings of eqs. 4.15 and 4.17 (stance knee to 0
    deg, absolute link rates; min torque on N = 24); --set knee_st_min_deg=5 --set
    rate_bound=relative gives the previous ones. A problem with optimized springs is solved
    from the default guess and from the optimum of the nominal problem it contains, a
    chapter 4 problem under other readings than the previous ones also from that problem's
    optimum, and the best gait is kept (--starts changes that; every start is recorded in
    the entry).
    Each solved gait is re-integrated (verify --physics's check) before it is stored.
    Failed, infeasible or inaccurate (re-integration fails) solves are stored too and exit
    with code 1.

    Examples:

    \b
      bipedcli optimize walk --chapter 6 --biarticular
      bipedcli optimize walk --chapter 4 --biarticular --criterion min-sr
      bipedcli optimize walk --chapter 5 --wobbling-mass active --biarticular
      bipedcli --json optimize walk --chapter 6 --set knee_st_max_deg=30 --nodes 24 --force
      bipedcli optimize walk --chapter 4 --criterion min-sr --family step_length=0.2:0.3:0.05
      bipedcli optimize walk --chapter 6 --set step_length=0.3 --warm-start nearest
      bipedcli optimize walk --chapter 4 --biarticular --starts default,contained,nearest
      bipedcli optimize walk --chapter 4 --set knee_st_min_deg=5 --set rate_bound=relative
      bipedcli optimize walk --chapter 6 --set step_length=0.3 --name ch6-long-step
    """
    from bipedcli.optimize.gaits.runner import WalkRequest, optimize_walk
    from bipedcli.optimize.gaits.runner import continuation as solve_family

    values: dict[str, Any] = _read_spec_file(spec) if spec else {}
    given = {k for k, v in ctx.params.items()
             if ctx.get_parameter_source(k).name not in ("DEFAULT", "DEFAULT_MAP")}
    flags = {"chapter": chapter, "criterion": criterion, "biarticular": biarticular,
             "kappa_bar": kappa_bar, "r": r, "wobbling_mass": wobbling_mass, "nodes": nodes,
             "degree": degree, "linear_solver": linear_solver, "warm_start": warm_start,
             "starts": starts}
    for k, v in flags.items():
        if k in given or k not in values:
            values[k] = v
    sets = {str(k): str(v) for k, v in dict(values.pop("set", {}) or {}).items()}
    sets.update(_parse_sets(set_ or []))
    wm = values["wobbling_mass"]
    if wm not in ("none", "locked", "active", None):
        raise InputError(f"--wobbling-mass {wm!r} unknown; allowed: none, locked, active")
    request = WalkRequest(
        chapter=int(values["chapter"]), criterion=values["criterion"],
        biarticular=bool(values["biarticular"]), kappa_bar=values["kappa_bar"], r=values["r"],
        wobbling_mass=None if wm in ("none", None) else wm, overrides=sets,
        nodes=values["nodes"], degree=values["degree"],
        linear_solver=values["linear_solver"], warm_start=values["warm_start"],
        starts=None if values["starts"] is None else tuple(
            x for x in str(values["starts"]).split(",") if x.strip()) or ("",),
    )
    if continuation is not None:
        refuse_name(name, "--family")
    lib = naming_library(open_library(STATE.library), name, "gait", "walk")
    label = f"walk ch{request.chapter}{' BA' if request.biarticular else ''}"
    if continuation is not None:
        key, family = _parse_family(continuation)
        resolve_request(request, key, family)
        with IpoptProgress(f"{label} {key}") as progress:
            members = solve_family(request, lib, key, family, force=force, progress=progress)
        _finish_family(key, family, members)
        return
    with IpoptProgress(label) as progress:
        entry, cached = optimize_walk(request, lib, force=force, progress=progress)
    if cached:
        info(f"gait {entry.id[:12]} found in the library (no solve; --force re-solves)")
    _finish(entry, cached)


@app.command("stepdown")
def stepdown(
    from_: Annotated[str, typer.Option("--from", help="Chapter 6 walking gait id (prefix).")],
    drop: Annotated[float, typer.Option(help="Step-down height [m]; lands within 1 cm below.")
                    ] = 0.10,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a setting, e.g. knee_st_max_deg=50.")] = None,
    force: Annotated[bool, typer.Option(help="Re-solve even if the gait is stored.")] = False,
    name: NameOption = None,
) -> None:
    """Optimize the stepping-down gait that continues a walking gait (thesis section 6.2.2).

    It starts at the walking gait's final state, keeps its spring parameters and lands the
    swing foot between -drop-0.01 and -drop m.

    Examples:

    \b
      bipedcli optimize stepdown --from f956 --drop 0.10
      bipedcli --json optimize stepdown --from f956 --force
    """
    from bipedcli.optimize.gaits.runner import optimize_stepdown

    lib = naming_library(open_library(STATE.library), name, "gait", "stepdown")
    with IpoptProgress("stepdown") as progress:
        entry, cached = optimize_stepdown(from_, lib, drop=drop, force=force,
                                          progress=progress, overrides=_parse_sets(set_ or []))
    if cached:
        info(f"gait {entry.id[:12]} found in the library (no solve; --force re-solves)")
    _finish(entry, cached)


def _register_slipsl() -> None:
    """``optimize slipsl`` lives in :mod:`bipedcli.cli.optimize_slipsl` (thesis chapter 2)."""
    from bipedcli.cli.optimize_slipsl import slipsl

    app.command("slipsl")(slipsl)


_register_slipsl()
