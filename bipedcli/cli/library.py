"""``bipedcli library``: list, show, export, import, verify, remove and clean gait entries."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Group
from rich.text import Text

from bipedcli.cli.output import emit, info, print_json, table, to_jsonable, warn
from bipedcli.cli.state import STATE
from bipedcli.cli.units import metric_text
from bipedcli.errors import InputError, JobFailedError

LIBRARY_HELP = """Inspect and manage the gait library (user library plus shipped reference gaits).

Reads see the user library (--library, BIPEDCLI_LIBRARY or ~/.local/share/bipedcli/library)
and the read-only shipped library; writes go to the user library only.

Examples:

\b
  bipedcli library ls --kind gait
  bipedcli --json library show 3fa2
  bipedcli --library ~/gaits library verify
"""

library_app = typer.Typer(
    help=LIBRARY_HELP,
    no_args_is_help=True,
    rich_markup_mode=None,  # help text is plain: "[m]", "[s]" are units, not styles
)


def _lib():
    from bipedcli.store import open_library

    return open_library(STATE.library)


def _metric_text(metrics: dict[str, Any], limit: int = 3) -> str:
    """The first ``limit`` metrics as ``key=value unit`` (delta-bar in cm, see cli/units)."""
    parts = [metric_text(key, metrics[key]) for key in list(metrics)[:limit]]
    if len(metrics) > limit:
        parts.append("...")
    return " ".join(parts)


def _warn_bad(bad: list[tuple[Path, str]]) -> None:
    from bipedcli.store.library import warn_unreadable

    for path, problem in bad:
        warn_unreadable(path, problem)


@library_app.command("ls")
def ls_command(
    kind: Annotated[str | None, typer.Option("--kind", help="gait, run, sweep or poincare.")
                    ] = None,
    subkind: Annotated[
        str | None,
        typer.Option("--subkind", help="Subkind, e.g. walk, stepdown, slipsl."),
    ] = None,
    status: Annotated[str | None, typer.Option("--status", help="e.g. ok, infeasible, fell.")
                      ] = None,
    tag: Annotated[str | None, typer.Option("--tag", help="Only entries with this tag.")
                   ] = None,
    where: Annotated[list[str] | None, typer.Option(
        "--where", metavar="KEY=VALUE",
        help="Only entries whose spec or metric field equals VALUE, e.g. spec.settings.chapter=6, "
        "metrics.avg_speed=0.61 (dotted path into the JSON of 'library show'; numbers "
        "compared to 11 digits); repeatable.")] = None,
) -> None:
    """List the entries of the user and shipped libraries, newest first.

    Unreadable entry files are skipped with a warning naming them. The metrics column shows
    values with their units, delta-bar in cm; --json keeps the stored SI values (m).

    Examples:

    \b
      bipedcli library ls
      bipedcli library ls --kind gait --subkind walk --status ok
      bipedcli library ls --kind run --where spec.terrain.kind=rough --where status=fell
      bipedcli --json library ls --tag family:speed
    """
    lib = _lib()
    rows = lib.list(kind=kind, subkind=subkind, status=status, tag=tag,  # warns on bad files
                    where=parse_where(where or []) or None)
    data = [r.to_dict() for r in rows]
    render = table(
        f"{len(rows)} entries ({lib.path})",
        ["id", "kind", "subkind", "status", "created", "layer", "tags", "metrics"],
        [[r.id[:12], r.kind, r.subkind, r.status, r.created.replace("T", " ")[:16], r.layer,
          ",".join(r.tags), _metric_text(r.metrics)] for r in rows],
    )
    for col in render.columns[:4]:
        col.no_wrap = True
    render.columns[4].min_width = 10
    emit(data, render)


def parse_where(items: list[str]) -> dict[str, Any]:
    """``["spec.settings.chapter=6", "status=ok"]`` -> ``{"spec.settings.chapter": 6, ...}``.

    Values are read as JSON where they parse (numbers, ``true``, ``null``, lists), else kept
    as strings.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--where {item!r}: expected KEY=VALUE, e.g. spec.settings.chapter=6")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


@library_app.command("tag")
def tag_command(
    entry_id: Annotated[str, typer.Argument(metavar="ID", help="Entry id, prefix or name.")],
    name: Annotated[str, typer.Argument(metavar="NAME", help="The new name, e.g. my-fast-gait.")],
) -> None:
    """Name an entry: the name then works wherever an id does (simulate, show, plot ...).

    Names are unique across the user and shipped libraries (reference names included); a
    shipped entry gets a named copy in the user library.

    Examples:

    \b
      bipedcli library tag 8c4c ch6-fast
      bipedcli simulate ch6-fast --terrain rough --delta 0.02
      bipedcli library ls --tag name:ch6-fast
    """
    entry = _lib().name_entry(entry_id, name)
    emit({"id": entry.id, "name": name, "tags": entry.tags},
         f"entry {entry.id[:12]} is now also '{name}'")


@library_app.command("show")
def show_command(
    entry_id: Annotated[str, typer.Argument(metavar="ID", help="Entry id or unique prefix.")],
) -> None:
    """Show one entry: provenance, spec, metrics, solver statistics and arrays with units.

    Examples:

    \b
      bipedcli library show 3fa2
      bipedcli --json library show 3fa2c81d
    """
    from bipedcli.store.export import entry_document

    entry = _lib().get(entry_id)
    doc = entry_document(entry)
    if STATE.json:
        print_json(doc)
        return
    head = table(f"entry {entry.id}", ["field", "value"], [
        ["kind", entry.kind], ["subkind", entry.subkind], ["status", entry.status],
        ["created", entry.created], ["host", entry.host], ["layer", entry.layer],
        ["path", entry.path], ["schema", entry.schema_version],
        ["algorithm", entry.algorithm_version], ["tags", ", ".join(entry.tags) or None],
        ["versions", " ".join(f"{k}={v}" for k, v in sorted(entry.versions.items()) if v)],
        ["spec", json.dumps(entry.spec, sort_keys=True)],
    ])
    parts: list[Any] = [head]
    if entry.metrics:
        parts.append(table("metrics", ["name", "value"], sorted(entry.metrics.items())))
    if entry.solver:
        parts.append(table("solver", ["name", "value"], [
            [k, json.dumps(to_jsonable(v)) if isinstance(v, (dict, list)) else v]
            for k, v in sorted(entry.solver.items())]))
    if entry.meta:
        parts.append(Text(f"meta: {json.dumps(to_jsonable(entry.meta), sort_keys=True)}"))
    parts.append(table("arrays", ["name", "shape", "dtype", "unit"], [
        [n, "x".join(map(str, a["shape"])) or "scalar", a["dtype"], a["unit"]]
        for n, a in doc["arrays"].items()]))
    emit(doc, Group(*parts))


@library_app.command("export")
def export_command(
    entry_id: Annotated[str, typer.Argument(metavar="ID", help="Entry id or unique prefix.")],
    fmt: Annotated[str, typer.Option("--format", "-f", help="json, csv or h5.")] = "json",
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Output file (json/csv default: stdout; "
                     "h5 default: ./<id>.h5)."),
    ] = None,
) -> None:
    """Export an entry: JSON (metadata and arrays as lists), CSV (the time series) or h5.

    CSV holds the dataset ``t`` and every dataset with as many rows, one column per
    component, headers ``name [unit]``. ``h5`` is a byte copy of the entry file.

    Examples:

    \b
      bipedcli library export 3fa2 --format csv -o gait.csv
      bipedcli library export 3fa2 --format json | jq .metrics
      bipedcli library export 3fa2 --format h5 -o gait.h5
    """
    from bipedcli.store.export import (
        FORMATS,
        copy_file_atomic,
        entry_csv,
        entry_document,
        write_text_atomic,
    )

    if fmt not in FORMATS:
        raise InputError(f"export format {fmt!r} is not allowed; use one of {', '.join(FORMATS)}")
    entry = _lib().get(entry_id)
    if fmt == "h5":
        target = output or Path(f"{entry.id}.h5")
        copy_file_atomic(entry.path, target)
        info(f"wrote {target}")
        return
    if fmt == "csv":
        text = entry_csv(entry)
    else:
        text = json.dumps(to_jsonable(entry_document(entry, with_data=True)), indent=2,
                          allow_nan=False) + "\n"
    if output is None or str(output) == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        write_text_atomic(output, text)
        info(f"wrote {output}")


@library_app.command("import")
def import_command(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="An entry file (.h5).")],
) -> None:
    """Validate an entry file (schema, checksums, id) and add it to the user library.

    Examples:

    \b
      bipedcli library import gait.h5
      bipedcli --library ~/gaits library import /tmp/3fa2c81d.h5
    """
    from bipedcli.store import check_file
    from bipedcli.store.h5io import read_metadata

    if not file.is_file():
        raise InputError(f"cannot import {file}: no such file")
    problems = check_file(file)
    if problems:
        raise InputError(f"cannot import {file}: not a valid bipedcli entry ({problems[0]})")
    doc = read_metadata(file)
    lib = _lib()
    added = lib.user.copy_in(file, doc["id"])
    result = {"id": doc["id"], "added": added, "path": str(lib.user.entry_path(doc["id"]))}
    info(f"{'imported' if added else 'already present'}: {doc['id']}")
    emit(result, doc["id"])


#: Modules that register physics checks with :func:`bipedcli.store.register_check`.
PHYSICS_CHECK_MODULES = ("bipedcli.optimize.gaits.reintegrate",
                         "bipedcli.optimize.slipsl.reintegrate")


def load_physics_checks() -> None:
    """Import the modules whose import registers the physics checks."""
    import importlib

    for name in PHYSICS_CHECK_MODULES:
        importlib.import_module(name)


@library_app.command("verify")
def verify_command(
    physics: Annotated[
        bool, typer.Option("--physics", help="Also run the registered physics checks.")
    ] = False,
) -> None:
    """Check every entry: readability, schema, checksums, units, ids; exit 1 if any is bad.

    Examples:

    \b
      bipedcli library verify
      bipedcli --library ~/gaits library verify --physics
    With --physics every stored 5-link gait is re-integrated with SciPy from its stored inputs
    (element by element; see bipedcli.optimize.gaits.reintegrate for the tolerance).
    """
    if physics:
        load_physics_checks()
    lib = _lib()
    report = lib.verify(physics=physics)
    if physics and not report.physics_available:
        warn("no physics checks are registered; only schema, checksums and ids were verified")
    data = {
        "ok": report.ok, "checked": report.checked, "physics_checked": report.physics_checked,
        "problems": [{"path": str(p.path), "layer": p.layer, "message": p.message}
                     for p in report.problems],
        "temp_files": [str(p) for p in report.temp_files],
    }
    if report.temp_files:
        info(f"{len(report.temp_files)} temporary file(s) of running or crashed writers "
             "(ignored; 'bipedcli library gc' removes stale ones)")
    if STATE.json:
        print_json(data)
    for p in report.problems:
        warn(f"{p.path}: {p.message}")
    if not report.ok:
        raise JobFailedError(
            f"verify found {len(report.problems)} problem(s) in {len(report.bad_files)} "
            f"file(s): {', '.join(str(p) for p in report.bad_files[:5])}"
        )
    if not STATE.json:
        extra = f", {report.physics_checked} with physics checks" if physics else ""
        typer.echo(f"ok: {report.checked} entries verified{extra}")


@library_app.command("rm")
def rm_command(
    entry_id: Annotated[str, typer.Argument(metavar="ID", help="Entry id or unique prefix.")],
) -> None:
    """Remove an entry from the user library (shipped reference entries are read-only).

    Examples:

    \b
      bipedcli library rm 3fa2
      bipedcli --library ~/gaits library rm 3fa2c81d
    """
    eid = _lib().rm(entry_id)
    info(f"removed {eid}")
    emit({"removed": eid}, eid)


@library_app.command("gc")
def gc_command(
    outcomes: Annotated[bool, typer.Option(
        "--outcomes", help="Also delete the sweeps' outcome records (outcomes/, a cache of "
        "finished runs' metrics: later sweeps simulate those runs again).")] = False,
) -> None:
    """Remove stale temporary files of crashed writers and rebuild the index cache.

    Unreadable entry files are reported, not deleted (use ``library rm``).

    Examples:

    \b
      bipedcli library gc
      bipedcli library gc --outcomes
      bipedcli --json --library ~/gaits library gc
    """
    report = _lib().gc(outcomes=outcomes)
    _warn_bad(report.bad_files)
    data = {"removed_temp": [str(p) for p in report.removed_temp], "entries": report.entries,
            "bad_files": [str(p) for p, _ in report.bad_files],
            "removed_outcomes": report.removed_outcomes}
    emit(data, f"removed {len(report.removed_temp)} temporary file(s)"
               f"{f' and {report.removed_outcomes} outcome record(s)' if outcomes else ''}; "
               f"{report.entries} entries")
