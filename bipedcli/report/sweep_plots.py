"""Figures of sweep entries: delta-bar maps (thesis Figs. 6.10-6.12) and push maps (Fig. 3.11).

Delta-bar (``sweep/delta-bar``): top, the mean ``delta_bar`` [cm] over (r, kappa_bar) as a
heat map (Fig. 6.10 seen from above; hatched: falls on flat ground); below, the same per r
against ``kappa_bar`` (Fig. 6.11; lines that coincide are drawn with distinct markers and
dashes so that none hides another) and ``1/SR`` (eq. 6.18, Fig. 6.12) on rough terrain at the
sweep's ``sr_delta`` (mean over the seeds that walked) when the sweep measured it, else on
flat ground; a point with no SR (every run fell) is listed, so an empty panel says why.

Push map (``sweep/push-map``): survived (filled) and fell (cross) over (fx, fy) [N], as
Fig. 3.11, each point's grid cell coloured (green survived, red fell): the survived area;
several maps side by side, one panel each (Fig. 3.11: without and with the responses).
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError
from bipedcli.report.plots import PlotOptions, _save, check_output, gait_name, pyplot
from bipedcli.store import Entry

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")
_DASHES = ("-", "--", "-.", ":")


def _no_channels(opts: PlotOptions, what: str) -> None:
    if opts.channels:
        raise InputError(f"--channels applies to gaits, runs and Poincaré analyses, not to "
                         f"{what}")


def plot_delta_bar(entry: Entry, path: Path, opts: PlotOptions | None = None,
                   library: Any = None) -> Path:
    """Draw a delta-bar sweep entry into ``path``.

    Parameters
    ----------
    entry : Entry
        A ``sweep`` entry of subkind ``delta-bar``.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).
    opts : PlotOptions, optional
        dpi and style.
    library : Library, optional
        To name the swept gait.

    Returns
    -------
    Path
        The file written.
    """
    opts = (opts or PlotOptions()).validate()
    if entry.kind != "sweep" or entry.subkind != "delta-bar":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}, not a "
                         "delta-bar sweep")
    _no_channels(opts, "a delta-bar sweep")
    path = Path(path)
    check_output(path)
    plt = pyplot(opts.style)
    r, kb = entry.array("r"), entry.array("kappa_bar")
    mean, wf = entry.array("delta_bar_mean"), entry.array("walks_flat").astype(bool)
    sr_delta = entry.metrics.get("sr_delta")
    rough = sr_delta is not None and "sr_rough_mean" in entry.arrays
    sr = entry.array("sr_rough_mean") if rough else entry.array("sr_flat")
    where = f"δ = {100 * sr_delta:g} cm" if rough else "flat ground"
    n_seeds = len(entry.array("seeds"))
    fig = plt.figure(figsize=(10.0, 7.0))
    grid = fig.add_gridspec(2, 2, height_ratios=[1.0, 1.05])
    ax_h = fig.add_subplot(grid[0, :])
    ax_d, ax_s = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
    _heatmap(ax_h, fig, r, kb, 100.0 * mean, wf)
    missing = []
    # up to 8 r values: one styled, labelled line each; more (the thesis's 21): lines coloured
    # by r on one colour bar per panel instead of a legend that would not fit
    many = len(r) > 8
    cmap = plt.get_cmap("plasma")
    norm = plt.Normalize(float(np.min(r)), float(np.max(r)) if len(r) > 1 else float(r[0]) + 1)
    for i, ri in enumerate(r):
        style = ({"color": cmap(norm(ri)), "ls": "-", "lw": 1.1, "marker": "."
                  if len(kb) < 30 else None} if many else
                 {"color": f"C{i % 10}", "marker": _MARKERS[i % len(_MARKERS)],
                  "ls": _DASHES[i % len(_DASHES)], "ms": 6 - 3.0 * i / max(len(r), 1) + 1,
                  "mfc": "none" if i % 2 else None, "lw": 1.6 - 0.8 * i / max(len(r), 1)})
        ax_d.plot(kb, 100.0 * mean[i], label=f"r = {ri:g}", zorder=3 + len(r) - i, **style)
        if not wf[i].all():
            ax_d.plot(kb[~wf[i]], np.zeros(int((~wf[i]).sum())), "x", ms=7, color="k",
                      zorder=10)
        y = np.full(len(kb), np.nan)
        ok = np.isfinite(sr[i]) & (sr[i] > 0)
        y[ok] = 1.0 / sr[i][ok]
        missing += [f"r {ri:g}, κ̄ {kb[j]:g}" for j in np.flatnonzero(~ok)]
        if ok.any():
            ax_s.plot(kb, y, label=f"r = {ri:g}", zorder=3 + len(r) - i, **style)
    ax_d.set_xlabel("κ̄ (kappa_bar) [Nm]")
    ax_d.set_ylabel("δ̄ mean [cm]")
    capped = int(entry.metrics.get("n_capped") or 0)
    cap = (f"; {capped} of {int(np.size(entry.array('capped')))} searches walked at δ_max: "
           "lower bounds" if capped and "capped" in entry.arrays else "")
    # two lines: the note on capped searches would run into the Fig. 6.12 panel's title
    ax_d.set_title(f"Fig. 6.11: mean over {n_seeds} terrain(s) ({entry.spec.get('search')} "
                   f"search; ×: falls on flat ground)" + (f"\n{cap[2:]}" if cap else ""),
                   fontsize=8, loc="left")
    if many:
        for ax in (ax_d, ax_s):
            mappable = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
            fig.colorbar(mappable, ax=ax, label="r [-]", pad=0.01)
    else:
        ax_d.legend(fontsize=7)
    ax_s.set_xlabel("κ̄ (kappa_bar) [Nm]")
    ax_s.set_ylabel(f"1 / SR, {where} [-]")
    ax_s.set_title(f"Fig. 6.12: efficiency (eq. 6.18), {where}", fontsize=8, loc="left")
    if missing:
        why = ("every rough run fell" if rough else "the flat run fell")
        ax_s.text(0.02, 0.02, f"no SR ({why}) at: " + "; ".join(missing[:6])
                  + (" …" if len(missing) > 6 else ""), transform=ax_s.transAxes,
                  fontsize=6, color="0.3", wrap=True)
    if ax_s.lines:
        if not many:
            ax_s.legend(fontsize=7)
    else:
        ax_s.text(0.5, 0.5, f"no point walked at {where}: no SR to draw",
                  transform=ax_s.transAxes, ha="center", fontsize=8)
    base = entry.spec.get("base", {})
    gname = gait_name(Entry(kind="run", subkind="phase", spec=base.get("spec", {})), library)
    fig.suptitle(f"delta-bar sweep of {gname}: δ_max = {100 * entry.spec.get('delta_max', 0):g}"
                 f" cm, resolution {1000 * entry.spec.get('resolution', 0):g} mm", fontsize=9)
    return _save(fig, path, opts.dpi)


def edges(v: np.ndarray, width: float = 1.0) -> np.ndarray:
    """Cell edges around grid values (a single value: a cell of ``width``)."""
    v = np.asarray(v, float)
    if len(v) == 1:
        return np.array([v[0] - 0.5 * width, v[0] + 0.5 * width])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _heatmap(ax: Any, fig: Any, r: np.ndarray, kb: np.ndarray, cm: np.ndarray,
             wf: np.ndarray) -> None:
    """Fig. 6.10 from above: delta_bar [cm] over kappa_bar (x) and r (y)."""
    mesh = ax.pcolormesh(edges(kb), edges(r), cm, cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=ax, label="δ̄ mean [cm]", pad=0.01)
    ii, jj = np.nonzero(~wf)
    if len(ii):
        ms = 6 if cm.size <= 200 else 3  # the thesis's 21 x 41 grid: small marks
        ax.plot(kb[jj], r[ii], "x", color="white", ms=ms, label="falls on flat ground")
        ax.legend(fontsize=6, loc="upper right")
    best = np.unravel_index(np.nanargmax(cm), cm.shape)
    ax.plot(kb[best[1]], r[best[0]], "*", color="red", ms=10)
    ax.annotate(f"best {cm[best]:.2f} cm (r {r[best[0]]:g}, κ̄ {kb[best[1]]:g} Nm)",
                (kb[best[1]], r[best[0]]), xytext=(6, 6), textcoords="offset points",
                fontsize=7, color="white",
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "black", "alpha": 0.6,
                      "linewidth": 0})  # readable on every colour of the map
    ax.set_xlabel("κ̄ (kappa_bar) [Nm]")
    ax.set_ylabel("r [-]")
    ax.set_title("Fig. 6.10 seen from above: δ̄ mean over (r, κ̄)", fontsize=8, loc="left")


def plot_push_map(entries: Entry | Sequence[Entry], path: Path,
                  opts: PlotOptions | None = None, library: Any = None) -> Path:
    """Draw push-map entries as thesis Fig. 3.11: survived/fell over (fx, fy) [N], one panel
    per map side by side (Fig. 3.11: without and with the template's responses).

    Parameters
    ----------
    entries : Entry or sequence of Entry
        ``sweep`` entries of subkind ``push-map``.
    path : Path
        Output file.
    opts : PlotOptions, optional
        dpi and style.
    library : Library, optional
        To name the base runs' gaits.

    Returns
    -------
    Path
        The file written.
    """
    maps = [entries] if isinstance(entries, Entry) else list(entries)
    opts = (opts or PlotOptions()).validate()
    for entry in maps:
        if entry.kind != "sweep" or entry.subkind != "push-map":
            raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}, not a "
                             "push map")
    _no_channels(opts, "a push map")
    path = Path(path)
    check_output(path)
    plt = pyplot(opts.style)
    fig, axes = plt.subplots(1, len(maps), figsize=(0.4 + 4.6 * len(maps) + 1.6, 5.0),
                             sharey=True, squeeze=False)
    for ax, entry in zip(axes[0], maps, strict=True):
        _push_panel(ax, entry, library)
    axes[0][0].set_ylabel("F_y push force [N] (positive up)")
    handles: dict[str, Any] = {}  # every panel's markers (one map may have no falls)
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    axes[0][-1].legend(list(handles.values()), list(handles), fontsize=7, loc="upper left",
                       bbox_to_anchor=(1.01, 1.0))
    return _save(fig, path, opts.dpi)


def _push_panel(ax: Any, entry: Entry, library: Any) -> None:
    """One push map on ``ax``: each grid point's cell green survived, red fell, grey failed
    (the "area" of Fig. 3.11), the run's gait, controller and settings in the title."""
    from matplotlib.colors import ListedColormap

    from bipedcli.report.run_plots import run_settings

    fx, fy, out = entry.array("fx"), entry.array("fy"), entry.array("outcome")
    X, Y = np.meshgrid(fx, fy)
    ax.pcolormesh(edges(fx, 50.0), edges(fy, 50.0), out, shading="flat", vmin=-1, vmax=1,
                  cmap=ListedColormap(["0.85", "#f4c7c3", "#b9dcb0"]), zorder=0)
    for code, mk, color, label in ((1, "o", "C2", "survived"), (0, "x", "C3", "fell"),
                                   (-1, "s", "0.4", "failed (integrator)")):
        sel = out == code
        if sel.any():
            ax.plot(X[sel], Y[sel], mk, color=color, ms=6, mew=1.5, label=label, ls="none")
    ax.set_xlabel("F_x push force [N] (positive forward)")
    base = entry.spec.get("base", {})
    fake = Entry(kind="run", subkind=base.get("subkind", "run"), spec=base.get("spec", {}))
    w = entry.spec.get("window", {})
    m = entry.metrics
    settings = textwrap.fill("; ".join(run_settings(fake)), 60)
    ax.set_title(f"push map (as Fig. 3.11): {gait_name(fake, library)} under "
                 f"{base.get('subkind')}" + (f"\n({settings})" if settings else "")
                 + f"\npush {w.get('t0', 0):g}-{w.get('t1', 0):g} s: {m.get('n_survived')}/"
                 f"{m.get('n_points')} survived, area {m.get('survived_area', 0):.3g} N²",
                 fontsize=8)
    ax.grid(alpha=0.3)


__all__ = ["plot_delta_bar", "plot_push_map"]
