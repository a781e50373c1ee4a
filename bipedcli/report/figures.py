"""Which figure each entry kind gets: the one table that ``report plot`` and ``report html``
both dispatch through.

:data:`PLOTTERS` maps ``(kind, subkind)`` to a drawing function with one signature,
``draw(entry, path, opts, library) -> path``; the subkind ``*`` stands for every subkind of
its kind (every run controller, every Poincaré section, every tune method). An entry no row
matches is a one-line :class:`~bipedcli.errors.InputError` listing the plottable kinds. The
figure modules are imported when a figure is drawn, not with this table.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from bipedcli.errors import InputError
from bipedcli.report.plots import PlotOptions
from bipedcli.store import Entry

#: ``draw(entry, path, opts, library) -> path`` (``library``: to name gaits; may be None).
PlotFunction = Callable[[Entry, Path, PlotOptions, Any], Path]


def _gait(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.gait_plots import plot_gait

    return plot_gait(entry, path, opts)


def _slipsl(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.gait_plots import plot_slipsl

    return plot_slipsl([entry], path, opts)


def _run(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.run_plots import plot_run

    return plot_run(entry, path, opts, library)


def _delta_bar(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.sweep_plots import plot_delta_bar

    return plot_delta_bar(entry, path, opts, library)


def _push_map(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.sweep_plots import plot_push_map

    return plot_push_map(entry, path, opts, library)


def _poincare(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.poincare_plots import plot_poincare

    return plot_poincare(entry, path, opts, library)


def _tune(entry: Entry, path: Path, opts: PlotOptions, library: Any) -> Path:
    from bipedcli.report.tune_plots import plot_tune

    return plot_tune(entry, path)


#: ``(kind, subkind)`` -> drawing function; subkind ``*``: any subkind of the kind.
PLOTTERS: dict[tuple[str, str], PlotFunction] = {
    ("gait", "walk"): _gait,
    ("gait", "stepdown"): _gait,
    ("gait", "slipsl"): _slipsl,  # Fig. 2.7 (several in one figure: plot_slipsl)
    ("run", "*"): _run,
    ("sweep", "delta-bar"): _delta_bar,  # Figs. 6.10-6.12
    ("sweep", "push-map"): _push_map,  # Fig. 3.11
    ("poincare", "*"): _poincare,
    ("tune", "*"): _tune,
}


def plottable() -> list[str]:
    """The plottable kinds as ``kind/subkind`` (``run``: any subkind)."""
    return [kind if sub == "*" else f"{kind}/{sub}" for kind, sub in PLOTTERS]


def plotter(entry: Entry) -> PlotFunction:
    """The drawing function of an entry's kind.

    Raises
    ------
    InputError
        No figure exists for the entry's kind and subkind.
    """
    draw = PLOTTERS.get((entry.kind, entry.subkind)) or PLOTTERS.get((entry.kind, "*"))
    if draw is None:
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}: no figure "
                         f"for it; plottable: {', '.join(plottable())}")
    return draw


def plot_entry(entry: Entry, path: Path, opts: PlotOptions | None = None,
               library: Any = None) -> Path:
    """Draw any plottable entry into ``path`` (``.png``, ``.pdf`` or ``.svg``).

    Parameters
    ----------
    entry : Entry
        A stored entry of a kind in :data:`PLOTTERS`.
    path : Path
        Output file (its folder must exist).
    opts : PlotOptions, optional
        ``--channels``, ``--dpi``, ``--style``, snapshots, window.
    library : Library, optional
        To name gaits in titles and read a run's gait bounds.

    Returns
    -------
    Path
        The file written.
    """
    return plotter(entry)(entry, Path(path), (opts or PlotOptions()).validate(), library)


__all__ = ["PLOTTERS", "PlotFunction", "plot_entry", "plottable", "plotter"]
