"""Convergence figure of a ``tune`` entry (``bipedcli report plot <tune-id>``).

Left: the criterion of every evaluation against its index (walked: dots coloured by
generation; falls: crosses on the top edge, their penalty is off the scale), the best value
so far, and the named gain sets evaluated beside the search (dashed). Right: the best
point so far in the unit box of the search, ``(gain - lower) / (upper - lower)``, one line
per gain: where the swarm or the CMA-ES mean settled, and which gains sit on a bound.
A task-fl tune (history ``com_rms``, ``swing_rms``, ``trunk_rms``) adds a third panel, the
trade-off: CoM against swing-foot RMS error of every walking evaluation (colour: trunk RMS;
open markers: the CoP left the foot in some sample), the non-dominated ones of those that
keep the CoP in the foot joined, the
named gain sets and issue 16's goal box (:data:`bipedcli.tune.problem.TASK_GOAL`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedcli.errors import InputError
from bipedcli.report.plots import _save, check_output
from bipedcli.store import Entry


def plot_tune(entry: Entry, path: Path) -> Path:
    """Draw a tune entry's convergence into ``path``.

    Parameters
    ----------
    entry : Entry
        A ``tune`` entry.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).

    Returns
    -------
    Path
        The file written.
    """
    if entry.kind != "tune":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}, not a tune")
    path = Path(path)
    check_output(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    value = entry.array("history/value")
    outcome = entry.array("history/outcome")
    gen = entry.array("history/generation")
    gains = entry.array("history/gains")
    lo, hi = entry.array("lower"), entry.array("upper")
    unit = entry.unit("history/value")
    crit = entry.metrics["criterion"]
    walked = outcome == 1
    k = np.arange(value.size)
    tasks = "history/com_rms" in entry.arrays
    fig, axes = plt.subplots(1, 3 if tasks else 2, figsize=(17.0 if tasks else 11.5, 4.3))
    ax_v, ax_z = axes[0], axes[1]
    if walked.any():
        sc = ax_v.scatter(k[walked], value[walked], c=gen[walked], s=12, cmap="viridis",
                          label="evaluation (walked)")
        fig.colorbar(sc, ax=ax_v, label="generation")
        best_walk = np.where(walked, value, np.inf)
        run_best = np.minimum.accumulate(best_walk)
        ok = np.isfinite(run_best)
        ax_v.step(k[ok], run_best[ok], where="post", color="k", lw=1.5, label="best so far")
        ref = [b["value"] for b in entry.meta.get("baselines", {}).values()
               if b["outcome"] == 1]
        vals = np.concatenate([value[walked], ref])
        span = np.ptp(vals) or abs(vals[0]) or 1.0
        top = min(float(np.quantile(value[walked], 0.9)), float(vals.max())) + 0.1 * span
        ax_v.set_ylim(float(vals.min()) - 0.05 * span, max(top, max(ref, default=top)
                                                               + 0.05 * span))
    else:
        ax_v.set_ylim(0.0, 1.0)
    ymax = ax_v.get_ylim()[1]
    fell = ~walked
    if fell.any():
        ax_v.plot(k[fell], np.full(int(fell.sum()), ymax), "x", color="C3", clip_on=False,
                  label=f"fell ({int(fell.sum())}, penalty off scale)")
    for i, (name, b) in enumerate(entry.meta.get("baselines", {}).items()):
        if b["outcome"] == 1:
            ax_v.axhline(b["value"], ls="--", color=f"C{i + 1}", lw=1.0,
                         label=f"{name}: {b['value']:.4g}")
    ax_v.set_xlabel("evaluation")
    ax_v.set_ylabel(f"{crit} [{unit}]")
    ax_v.set_title(f"{entry.subkind} on {entry.spec['controller']} gains: best "
                   f"{entry.metrics['best_value']:.4g}")
    ax_v.legend(fontsize=7, loc="upper right")
    order = np.argmin(np.where(walked, value, np.inf)[None, :]
                      + np.where(np.tri(value.size, dtype=bool), 0.0, np.inf), axis=1)
    z_best = (gains[order] - lo) / np.where(hi > lo, hi - lo, 1.0)
    if not walked.any():
        z_best = (gains - lo) / np.where(hi > lo, hi - lo, 1.0)
    for j, name in enumerate(entry.meta.get("gain_names", [])):
        ax_z.plot(k, z_best[:, j], lw=1.2, color=f"C{j % 10}",
                  ls="-" if j < 5 else "--", label=name)
    ax_z.set_ylim(-0.03, 1.03)
    ax_z.set_xlabel("evaluation")
    ax_z.set_ylabel("best gains so far, (g - lower) / (upper - lower)")
    ax_z.set_title("where the best point sits in the box")
    ax_z.legend(fontsize=7, ncol=2, loc="best")
    if tasks:
        _tradeoff(fig, axes[2], entry)
    return _save(fig, path)


def pareto_mask(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points not dominated in (a, b), both minimized (NaN: never on the front)."""
    ok = np.isfinite(a) & np.isfinite(b)
    front = np.zeros(a.size, dtype=bool)
    for i in np.flatnonzero(ok):
        worse = ok & (a <= a[i]) & (b <= b[i]) & ((a < a[i]) | (b < b[i]))
        front[i] = not worse.any()
    return front


def _tradeoff(fig: object, ax: object, entry: Entry) -> None:
    """Third panel of a task-fl tune: CoM vs swing-foot RMS [mm] (module docstring)."""
    from bipedcli.tune.problem import TASK_GOAL

    com = 1e3 * entry.array("history/com_rms")
    sw = 1e3 * entry.array("history/swing_rms")
    tr = 1e3 * entry.array("history/trunk_rms")
    inside = entry.array("history/cop_violation_fraction") == 0
    ok = np.isfinite(com) & np.isfinite(sw)
    vmax = float(np.nanmax(tr[ok])) if ok.any() else 1.0
    if (ok & inside).any():
        sc = ax.scatter(sw[ok & inside], com[ok & inside], c=tr[ok & inside], s=22,
                        cmap="plasma", vmin=0.0, vmax=vmax, label="walked, CoP in the foot")
        fig.colorbar(sc, ax=ax, label="trunk RMS [mrad]")
    if (ok & ~inside).any():
        ax.scatter(sw[ok & ~inside], com[ok & ~inside], s=22, facecolors="none",
                   edgecolors="0.4", label="walked, CoP left the foot")
    keep = ok & inside  # the goal asks for the CoP in the foot: the front of those runs
    front = pareto_mask(np.where(keep, sw, np.nan), np.where(keep, com, np.nan))
    order = np.flatnonzero(front)[np.argsort(sw[front])]
    ax.plot(sw[order], com[order], "-", color="k", lw=0.8,
            label="non-dominated (CoP in the foot)")
    for i, (name, b) in enumerate(entry.meta.get("baselines", {}).items()):
        if b.get("com_rms") is not None:
            ax.plot(1e3 * b["swing_rms"], 1e3 * b["com_rms"], "*", ms=11, color=f"C{i + 1}",
                    label=f"{name} (trunk {1e3 * b['trunk_rms']:.1f} mrad)")
    gx, gy = 1e3 * TASK_GOAL["swing_rms"], 1e3 * TASK_GOAL["com_rms"]
    ax.fill_between([0.0, gx], 0.0, gy, color="C2", alpha=0.15,
                    label=f"goal (and trunk <= {1e3 * TASK_GOAL['trunk_rms']:.0f} mrad)")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("swing-foot RMS error [mm]")
    ax.set_ylabel("CoM RMS error [mm]")
    ax.set_title("trade-off of the walking evaluations")
    ax.legend(fontsize=7, loc="upper right")


__all__ = ["pareto_mask", "plot_tune"]
