"""Figures of ``delta-bar`` sweep entries (thesis Figs. 6.11 and 6.12 style).

Left: the mean ``delta_bar`` [cm] against ``kappa_bar`` [Nm], one line per lever-arm ratio r
(Fig. 6.11; grid points that fall on flat ground are drawn at 0 with an open marker). Right:
``1/SR`` (eq. 6.18) against ``kappa_bar``, one line per r: on rough terrain at the sweep's
``sr_delta`` (Fig. 6.12: delta = 2.5 cm; mean over the seeds that walked) when the sweep
measured it, else on flat ground (the SR values the text quotes: 0.27 / 0.18 / 0.65).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedcli.errors import InputError
from bipedcli.report.plots import _save, check_output
from bipedcli.store import Entry


def plot_delta_bar(entry: Entry, path: Path) -> Path:
    """Draw a delta-bar sweep entry into ``path``.

    Parameters
    ----------
    entry : Entry
        A ``sweep`` entry of subkind ``delta-bar``.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).

    Returns
    -------
    Path
        The file written.
    """
    if entry.kind != "sweep" or entry.subkind != "delta-bar":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}, not a "
                         "delta-bar sweep")
    path = Path(path)
    check_output(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r, kb = entry.array("r"), entry.array("kappa_bar")
    mean, wf = entry.array("delta_bar_mean"), entry.array("walks_flat")
    sr_delta = entry.metrics.get("sr_delta")
    rough = sr_delta is not None and "sr_rough_mean" in entry.arrays
    sr = entry.array("sr_rough_mean") if rough else entry.array("sr_flat")
    where = f"delta = {100 * sr_delta:g} cm" if rough else "flat ground"
    n_seeds = len(entry.array("seeds"))
    fig, (ax_d, ax_s) = plt.subplots(1, 2, figsize=(11.0, 4.3))
    for i, ri in enumerate(r):
        color = f"C{i % 10}"
        ax_d.plot(kb, 100.0 * mean[i], "-o", ms=4, color=color, label=f"r = {ri:g}")
        if not wf[i].all():
            ax_d.plot(kb[~wf[i]], np.zeros(int((~wf[i]).sum())), "o", ms=6, mfc="white",
                      color=color)
        with np.errstate(divide="ignore", invalid="ignore"):
            ax_s.plot(kb, 1.0 / sr[i], "-o", ms=4, color=color, label=f"r = {ri:g}")
    ax_d.set_xlabel("kappa_bar [Nm]")
    ax_d.set_ylabel("delta_bar [cm]")
    ax_d.set_title(f"mean over {n_seeds} terrain(s) ({entry.spec.get('search')}; "
                   "open: falls on flat)", fontsize=9)
    ax_d.grid(alpha=0.3)
    ax_d.legend(fontsize=8)
    ax_s.set_xlabel("kappa_bar [Nm]")
    ax_s.set_ylabel(f"1 / SR, {where} [-]")
    ax_s.set_title(f"efficiency (eq. 6.18, {where}; missing: fell)", fontsize=9)
    ax_s.grid(alpha=0.3)
    return _save(fig, path)


__all__ = ["plot_delta_bar"]
