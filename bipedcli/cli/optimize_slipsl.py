"""``bipedcli optimize slipsl``: SLIP-SL template gaits (thesis section 2.2, Figure 2.7)."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from bipedcli.cli.naming import NameOption, naming_library, refuse_name
from bipedcli.cli.output import emit, info, table
from bipedcli.cli.progress import IpoptProgress
from bipedcli.cli.state import STATE
from bipedcli.cli.units import metric_header
from bipedcli.errors import InputError, JobFailedError
from bipedcli.store import Entry, open_library

#: Metrics shown in the table, in order.
_SHOWN = ("cot", "avg_speed", "step_length", "step_time", "t_ss", "t_ds", "k0_ss", "k0_ds",
          "k_swLeg", "k_swFoot", "L0_ss", "L0_ds", "r0", "theta0", "objective", "foot_term",
          "y_com_min", "y_com_max", "x_com_monotonic", "max_violation")


def _thesis(name: str | None) -> dict[str, Any] | None:
    """Figure 2.7's numbers of a named trajectory (package data thesis_results.toml)."""
    if name is None:
        return None
    import tomllib
    from importlib.resources import files

    data = tomllib.loads(files("bipedcli.data").joinpath("thesis_results.toml").read_text())
    for tr in data["ch2"]["slipsl"]["trajectories"]:
        if tr["name"] == name:
            return {k: v for k, v in tr.items() if k not in ("name", "constraint")}
    return None


def _summary(entry: Entry, cached: bool, trajectory: str | None = None) -> dict[str, Any]:
    return {
        "id": entry.id, "kind": entry.kind, "subkind": entry.subkind,
        "status": entry.status, "cached": cached, "trajectory": trajectory,
        "tags": list(entry.tags), "metrics": entry.metrics,
        "solver": {k: entry.solver.get(k) for k in
                   ("status", "iterations", "objective", "max_violation", "t_build_s",
                    "t_solve_s", "t_total_s", "verification")
                   if k in entry.solver or k != "verification"},
        "thesis": _thesis(trajectory),
    }


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _render(entry: Entry, cached: bool, trajectory: str | None) -> None:
    s = entry.solver
    rows: list[tuple[str, Any]] = [
        ("id", entry.id),
        ("gait", f"slipsl{' ' + trajectory if trajectory else ''} "
                 f"({'cached' if cached else 'solved'})"),
        ("status", f"{entry.status} ({s.get('status')}, {s.get('iterations')} iterations)"),
        ("wall time [s]", f"build {s.get('t_build_s', 0):.2f}, solve {s.get('t_solve_s', 0):.2f}"),
    ]
    rows += [(metric_header(k), _fmt(entry.metrics[k])) for k in _SHOWN if k in entry.metrics]
    summary = _summary(entry, cached, trajectory)
    thesis = summary["thesis"] or {}
    for k, v in thesis.items():
        if isinstance(v, dict):
            rows += [(f"thesis {kk}", vv) for kk, vv in v.items()]
        else:
            rows.append((f"thesis {k}", v))
    emit(summary, table(None, ["quantity", "value"], rows))


def slipsl(
    trajectory: Annotated[str | None, typer.Option(
        help="Figure 2.7 trajectory: A (step length 0.25 m), B, C, D (average speed 1.0, "
             "1.25, 1.5 m/s).")] = None,
    avg_speed: Annotated[float | None, typer.Option(
        help="Average speed constraint in m/s (0.1 to 3).")] = None,
    step_length: Annotated[float | None, typer.Option(
        help="Step length constraint in m (0.05 to 1).")] = None,
    family_: Annotated[str | None, typer.Option(
        "--family", metavar="KEY=START:STOP:STEP",
        help="Solve a family by continuation along speed (m/s) or step (m) "
             "(KEY=START:STOP:STEP or KEY=v1,v2,...), each member warm-started from the "
             "previous one; all are stored with a family tag.")] = None,
    nodes: Annotated[int | None, typer.Option(
        help="Finite elements per phase (default 10, as in the thesis).")] = None,
    degree: Annotated[int | None, typer.Option(help="Collocation degree d (default 3).")
                      ] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a setting, e.g. y_com_max=0.85, foot_weight=0.05, "
                      "t_ss=0.1:0.8.")] = None,
    warm_start: Annotated[str | None, typer.Option(
        help="slipsl gait id (prefix) whose solution is the initial guess.")] = None,
    linear_solver: Annotated[str, typer.Option(help="IPOPT linear solver: mumps | spral.")
                             ] = "mumps",
    force: Annotated[bool, typer.Option(help="Re-solve even if the gait is stored.")] = False,
    name: NameOption = None,
) -> None:
    """Optimize a periodic SLIP-SL gait: parameters and trajectory together.

    Thesis section 2.2 (eqs. 2.16-2.28): single then double stance, free
    durations; k0_ss, k0_ds, k_swLeg, k_swFoot, L0_ss, L0_ds, r0, theta0 and
    the initial state are optimized within eq. 2.17. Cost: CoT (absolute
    spring power per weight and distance) plus a swing-foot-near-ground term.
    Give exactly one of --trajectory, --avg-speed, --step-length, --family.
    A stored gait is returned without solving (--force re-solves); failed
    solves are stored too and exit with code 1.

    Examples:

    \b
      bipedcli optimize slipsl --trajectory A
      bipedcli optimize slipsl --avg-speed 1.1
      bipedcli --json optimize slipsl --step-length 0.3 --nodes 20
      bipedcli optimize slipsl --family speed=0.7:1.5:0.1
      bipedcli optimize slipsl --trajectory B --set y_com_max=0.85 --force
      bipedcli optimize slipsl --avg-speed 1.1 --name slipsl-1.1
    """
    from bipedcli.optimize.slipsl.runner import (
        SlipslRequest,
        family,
        optimize_slipsl,
        parse_family,
        resolve,
        trajectory_request,
    )

    given = [n for n, v in (("--trajectory", trajectory), ("--avg-speed", avg_speed),
                            ("--step-length", step_length), ("--family", family_))
             if v is not None]
    if len(given) != 1:
        raise InputError("give exactly one of --trajectory, --avg-speed, --step-length, "
                         f"--family (got {', '.join(given) if given else 'none'})")
    sets: dict[str, str] = {}
    for item in set_ or []:
        if "=" not in item:
            raise InputError(f"--set {item!r} must look like name=value (e.g. y_com_max=0.85)")
        k, v = item.split("=", 1)
        sets[k.strip()] = v.strip()
    common = dict(nodes=nodes, degree=degree, overrides=sets, linear_solver=linear_solver,
                  warm_start=warm_start)
    traj = None
    if trajectory is not None:
        request = trajectory_request(trajectory, **common)
        traj = trajectory.strip().upper()
    elif avg_speed is not None:
        request = SlipslRequest(target="avg_speed", value=avg_speed, **common)
    elif step_length is not None:
        request = SlipslRequest(target="step_length", value=step_length, **common)
    else:
        target, values = parse_family(family_ or "")
        base = SlipslRequest(target=target, value=values[0], **common)
        refuse_name(name, "--family")
        lib = open_library(STATE.library)
        with IpoptProgress(f"slipsl family {target}") as progress:
            members = family(base, target, values, lib, force=force, progress=progress)
        _finish_family(target, values, members)
        return
    resolve(request)  # validate before touching the library
    lib = naming_library(open_library(STATE.library), name, "gait", "slipsl")
    with IpoptProgress(f"slipsl {traj or request.target}") as progress:
        entry, cached = optimize_slipsl(request, lib, force=force, progress=progress,
                                        tags=[f"trajectory:{traj}"] if traj else None)
    if cached:
        info(f"gait {entry.id[:12]} found in the library (no solve; --force re-solves)")
    _render(entry, cached, traj)
    if entry.status != "ok":
        from bipedcli.optimize.verified import why_not_ok

        raise JobFailedError(f"slipsl gait {entry.id[:12]} {entry.status} "
                             f"({why_not_ok(entry)}); stored for inspection, rerun with --force")


def _finish_family(target: str, values: list[float], members: list[tuple[Entry, bool]]
                   ) -> None:
    rows = [(f"{v:g}", e.id[:12], e.status, "cached" if hit else "solved",
             _fmt(e.metrics.get("avg_speed")), _fmt(e.metrics.get("step_length")),
             _fmt(e.metrics.get("cot")), e.solver.get("iterations"))
            for v, (e, hit) in zip(values, members, strict=True)]
    emit({"target": target,
          "members": [dict(_summary(e, hit), value=v)
                      for v, (e, hit) in zip(values, members, strict=True)]},
         table(f"slipsl family along {target}",
               [metric_header(target), "id", "status", "source", "speed [m/s]", "step [m]",
                "CoT [-]", "iterations"], rows))
    bad = [f"{v:g}" for v, (e, _) in zip(values, members, strict=True) if e.status != "ok"]
    if bad:
        raise JobFailedError(f"{len(bad)} of {len(values)} members failed ({target} = "
                             f"{', '.join(bad)}); stored for inspection")
