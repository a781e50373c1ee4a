"""``bipedcli report``: our results beside the thesis's; figures, animations and an HTML report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from bipedcli.cli.output import emit, table
from bipedcli.cli.state import STATE
from bipedcli.cli.sweep import _EXECUTOR_HELP, _SCHEDULER_HELP, _WORKERS_HELP
from bipedcli.errors import InputError
from bipedcli.store import open_library

app = typer.Typer(help="Tables of our results beside the thesis's; figures, animations and an HTML "
                  "report of stored entries.",
                  no_args_is_help=True)


@app.command("table")
def table_command(
    chapter: Annotated[int | None, typer.Option(
        help="Only the reference gaits of this chapter (4, 5 or 6); 2: the SLIP-SL gaits "
             "beside Figure 2.7.")] = None,
    markdown: Annotated[bool, typer.Option(
        help="Print a Markdown table (as in docs/claims.md) instead of a rich table.")] = False,
) -> None:
    """Reference gaits in the library beside the thesis's numbers (Tables 4.1, 5.3, ch. 6;
    --chapter 2: the SLIP-SL gaits beside Figure 2.7).

    Each row is the best stored solve of a reference problem (see `make gaits`); a problem
    with no stored solve is listed as "not built".

    Examples:

    \b
      bipedcli report table
      bipedcli report table --chapter 4 --markdown
      bipedcli report table --chapter 2
      bipedcli --json report table | jq '.[] | {name, ours}'
    """
    from bipedcli.report.reference import (
        COLUMNS,
        SLIPSL_COLUMNS,
        comparison_rows,
        fmt_value,
        markdown_table,
        slipsl_rows,
    )

    if chapter is not None and chapter not in (2, 4, 5, 6):
        raise InputError(f"--chapter {chapter!r} unknown; allowed: 2, 4, 5, 6")
    lib = open_library(STATE.library)
    if chapter == 2:
        rows, columns = slipsl_rows(lib), SLIPSL_COLUMNS
    else:
        rows, columns = comparison_rows(lib, chapter), COLUMNS
    if markdown and not STATE.json:
        typer.echo(markdown_table(rows, columns))
        return
    cells: list[list[Any]] = []
    for row in rows:
        pairs = [f"{fmt_value(row['ours'].get(k))} / {fmt_value(row['thesis'].get(k))}"
                 for k, _ in columns]
        cells.append([row["name"], row["status"], *pairs])
    emit(rows, table("ours / thesis", ["gait", "status"] + [h for _, h in columns], cells))


@app.command("claims")
def claims_command(
    chapter: Annotated[int | None, typer.Option(
        help="Only the claims of this chapter (2, 3, 4, 6 or 7).")] = None,
    markdown: Annotated[bool, typer.Option(
        help="Print a Markdown table (as in docs/claims.md) instead of a rich table.")] = False,
    workers: Annotated[int, typer.Option(help=_WORKERS_HELP)] = 1,
    executor: Annotated[str, typer.Option(help=_EXECUTOR_HELP)] = "processes",
    scheduler: Annotated[str | None, typer.Option(help=_SCHEDULER_HELP)] = None,
    force: Annotated[bool, typer.Option(help="Re-run even when the runs are stored.")] = False,
) -> None:
    """The thesis's closed-loop claims beside ours: walks, falls, survives a push; CoT,
    speed, ZMP, solver times (chapters 2, 3, 4, 6, 7).

    Each claim is tested by ordinary runs of the shipped gaits at the package defaults
    (unless the claim names a setting), simulated on first use and then read from the
    library (25 runs, six delta-bar sweeps and two template Poincaré analyses: about 3
    minutes of CPU for all, cold).
    "agrees" is about the outcome (walks, falls, recovers), not the numbers beside it; "-"
    for a claim that is only a number. docs/claims.md explains the differences.

    Examples:

    \b
      bipedcli report claims
      bipedcli report claims --chapter 7 --workers 2
      bipedcli report claims --markdown
      bipedcli --json report claims --chapter 4 | jq '.[] | {key, thesis, ours, agrees}'
    """
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.cli.progress import GridProgress
    from bipedcli.report.claims import evaluate, select, verdict
    from bipedcli.report.claims import markdown as claims_markdown

    chosen = select(chapter)
    ex = executor_spec(executor, workers, scheduler)
    lib = open_library(STATE.library)
    with GridProgress("claims", "runs") as progress:
        rows = evaluate(chosen, lib.user.root, ex, force=force, progress=progress)
    if markdown and not STATE.json:
        typer.echo(claims_markdown(rows))
        return
    cells = [[r["key"], r["claim"], r["thesis"], r["ours"], verdict(r["agrees"])]
             for r in rows]
    emit(rows, table("the thesis's closed-loop claims beside ours",
                     ["key", "claim", "thesis", "ours", "agrees"], cells))


_CHANNELS_HELP = ("Only these channels, comma-separated: names from the entry (theta1, "
                  "u_ankle, u_ba_st, k_st_ss, ...), arrays or panels (x, knees, u, zmp, grf), "
                  "snapshots; a Poincaré analysis: section coordinates.")
_STYLE_HELP = ("default | paper | a matplotlib style (e.g. seaborn-v0_8-paper, ggplot) | a "
               ".mplstyle file.")


@app.command("plot")
def plot_command(
    entry_id: Annotated[str, typer.Argument(
        metavar="ID", help="Gait id, prefix or name; a run, sweep or poincare id; several "
                           "SLIP-SL gaits comma-separated (one row each, as Fig. 2.7) or "
                           "several push maps (side by side, as Fig. 3.11).")],
    output: Annotated[Path, typer.Option("--output", "-o",
                                         help="Figure file: .png, .pdf or .svg.")],
    snapshots: Annotated[int, typer.Option(help="Gaits: stick figures drawn over the step.")
                         ] = 7,
    window: Annotated[str | None, typer.Option(
        "--time-window", help="Runs: only the part t0:t1 [s] (default: the whole run).")] = None,
    channels: Annotated[str | None, typer.Option(help=_CHANNELS_HELP)] = None,
    dpi: Annotated[int, typer.Option(help="Raster resolution [dots per inch], 50-1200.")
                   ] = 150,
    style: Annotated[str, typer.Option(help=_STYLE_HELP)] = "default",
) -> None:
    """Draw a stored entry, whatever its kind: a 5-link gait (link angles, knee flexions
    against their bounds, torques against the limit, spring torques, stick figures over the
    step); a SLIP-SL gait (Fig. 2.7); a run (named series with references dashed, limits,
    touch-downs, pushes and falls marked, the robot at each touch-down over its terrain;
    Figs. 7.5-7.10 for vs-ba); a delta-bar sweep (Figs. 6.10-6.12); a push map (Fig. 3.11);
    a Poincaré analysis (every section coordinate, convergence, multipliers on the unit
    circle).

    Examples:

    \b
      bipedcli report plot ch6-ba -o ch6-ba.png
      bipedcli report plot ch6-ba-stepdown -o stepdown.pdf --snapshots 9
      bipedcli report plot slipsl-A,slipsl-B,slipsl-C,slipsl-D -o fig2-7.png
      bipedcli report plot 3c1f0a,9e27d4 -o fig3-11.png
      bipedcli report plot 7843a75 -o fig7-8.png --time-window 9.5:12 --channels x,u_ba
      bipedcli report plot 5e3a9c -o fig6-11.png --style paper --dpi 300
    """
    from bipedcli.report.figures import plot_entry
    from bipedcli.report.plots import PlotOptions, parse_channels

    opts = PlotOptions(parse_channels(channels), dpi, style, snapshots, window).validate()
    lib = open_library(STATE.library)
    if "," in entry_id:  # SLIP-SL gaits (Fig. 2.7: A-D) or push maps (Fig. 3.11) side by side
        from bipedcli.report.gait_plots import plot_slipsl
        from bipedcli.report.sweep_plots import plot_push_map

        entries = [lib.get(part.strip()) for part in entry_id.split(",")]
        if all((e.kind, e.subkind) == ("sweep", "push-map") for e in entries):
            path = plot_push_map(entries, output, opts, lib)
        else:
            path = plot_slipsl(entries, output, opts)
        emit({"id": [e.id for e in entries], "file": str(path)}, str(path))
        return
    entry = lib.get(entry_id)
    if window is not None and entry.kind != "run":
        raise InputError(f"--time-window applies to runs; {entry.id[:12]} is a "
                         f"{entry.kind}/{entry.subkind}")
    path = plot_entry(entry, output, opts, lib)
    emit({"id": entry.id, "file": str(path)}, str(path))


@app.command("animate")
def animate_command(
    run_id: Annotated[str, typer.Argument(metavar="RUN", help="A run id or prefix.")],
    output: Annotated[Path, typer.Option("--output", "-o",
                                         help="Animation file: .gif, or .mp4 with ffmpeg.")],
    speed: Annotated[float, typer.Option(help="Playback speed, 1 = real time (0.05-20).")
                     ] = 1.0,
    fps: Annotated[float, typer.Option(help="Frames per second of the file (1-60).")] = 25.0,
    window: Annotated[str | None, typer.Option(
        "--time-window", help="Only the part t0:t1 [s] (default: the whole run).")] = None,
    dpi: Annotated[int, typer.Option(help="Frame resolution [dots per inch], 30-300.")] = 90,
    style: Annotated[str, typer.Option(help=_STYLE_HELP)] = "default",
) -> None:
    """Animate a stored run: the robot (or template) over its terrain, a time stamp,
    pushes as arrows; frames are the stored 1 kHz samples, real time by default.

    Examples:

    \b
      bipedcli report animate 7843a75 -o walk.gif
      bipedcli report animate 7843a75 -o push.gif --time-window 9:12 --speed 0.5
      bipedcli report animate 7843a75 -o walk.mp4 --fps 30
    """
    from bipedcli.cli.progress import GridProgress
    from bipedcli.report.animate import animate_run
    from bipedcli.report.plots import style_params

    style_params(style)
    entry = open_library(STATE.library).get(run_id)
    with GridProgress(f"animation {entry.id[:10]}", "frames") as progress:
        out = animate_run(entry, output, speed=speed, fps=fps, window=window, dpi=dpi,
                          style=style, progress=progress)
    emit({"id": entry.id, **out}, f"{out['file']}: {out['frames']} frames, "
         f"{out['duration']:.1f} s at {out['fps']:g} fps (x{out['speed']:g})")


@app.command("html")
def html_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="The page: a .html file.")],
    compute_claims: Annotated[bool, typer.Option(
        help="Simulate the claims' runs that are not stored (default: list them as "
             "missing).")] = False,
    figures: Annotated[bool, typer.Option(help="Draw the figures (--no-figures: tables only)."
                                          )] = True,
    dpi: Annotated[int, typer.Option(help="Figure resolution [dots per inch], 50-300.")] = 70,
) -> None:
    """One self-contained HTML page (images embedded) with the gait tables, the claims
    table and the figures of the reference gaits and claim runs, read from the library;
    it opens offline.

    Examples:

    \b
      bipedcli report html -o report.html
      bipedcli report html -o report.html --compute-claims
      bipedcli report html -o tables.html --no-figures
    """
    from bipedcli.cli.progress import GridProgress
    from bipedcli.report.html import write_html

    lib = open_library(STATE.library)
    with GridProgress("report html", "figures") as progress:
        path = write_html(lib, output, compute_claims=compute_claims, figures=figures, dpi=dpi,
                          progress=progress)
    emit({"file": str(path), "bytes": path.stat().st_size}, str(path))
