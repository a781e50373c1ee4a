"""Figures of Poincaré analyses (``poincare`` entries: 5-link walkers and SLIP-SL templates).

Every section coordinate gets its own small panel of ``z_k - z_last`` against the step k in
its stored unit (the last point's value in the panel title), so the axes show the data's real
spread; a coordinate whose spread is round-off (below 1e-9 of its value) is said to be
constant instead of drawing the noise. Beside them: the relative distance to the last point
on a log axis (the convergence of thesis Figs. 2.12, 4.9) and the Floquet multipliers in the
complex plane with the unit circle and every modulus written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError, LibraryError
from bipedcli.report.plots import (
    PlotOptions,
    _save,
    check_channels,
    check_output,
    column_units,
    pyplot,
)
from bipedcli.store import Entry

#: Relative spread below which a coordinate counts as constant (round-off).
ROUND_OFF = 1e-9


def poincare_title(entry: Entry, library: Any = None) -> str:
    """The analysed gait or run by name, the section, the verdict."""
    from bipedcli.report.plots import reference_name

    spec = entry.spec
    what = ""
    if library is not None:
        try:
            if "gait" in spec:
                g = library.get(spec["gait"])
                what = f"{reference_name(g) or g.id[:10]} ({spec.get('model', 'template')})"
            elif "run" in spec:
                r = library.get(spec["run"])
                g = library.get(r.spec["gait"])
                what = f"{reference_name(g) or g.id[:10]} under {r.subkind}"
        except (InputError, LibraryError, KeyError):  # a title falls back to the ids
            what = ""
    if not what:
        what = str(spec.get("gait") or spec.get("run") or entry.id)[:10]
    verdict = entry.solver.get("verdict", entry.status)
    section = entry.meta.get("map_section", entry.subkind)
    return f"Poincaré analysis of {what}: section {entry.subkind} (map {section}), {verdict}"


def plot_poincare(entry: Entry, path: Path, opts: PlotOptions | None = None,
                  library: Any = None) -> Path:
    """Draw a Poincaré analysis into ``path``.

    Parameters
    ----------
    entry : Entry
        A ``poincare`` entry.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``).
    opts : PlotOptions, optional
        ``--channels``: section coordinates by name (``meta.section_names``); dpi, style.
    library : Library, optional
        To name the analysed gait in the title.

    Returns
    -------
    Path
        The file written.
    """
    opts = (opts or PlotOptions()).validate()
    if entry.kind != "poincare":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}, not a poincare analysis")
    path = Path(path)
    check_output(path)
    pts = np.atleast_2d(entry.array("section_points"))
    n = pts.shape[1] if pts.size else 0
    names = list(entry.meta.get("section_names", [f"z{i + 1}" for i in range(n)]))[:n]
    units = column_units(entry, "section_points")
    units = units * n if len(units) == 1 else units
    check_channels(opts, names, "the section coordinates")
    cols = [i for i, name in enumerate(names) if not opts.channels or name in opts.channels]
    plt = pyplot(opts.style)
    ncol = 2 if len(cols) > 3 else 1
    nrow = max(int(np.ceil(len(cols) / ncol)), 2)
    fig = plt.figure(figsize=(4.0 * ncol + 4.2, max(1.35 * nrow + 0.8, 5.0)))
    grid = fig.add_gridspec(nrow, ncol + 2, width_ratios=[1] * ncol + [0.08, 1.4])
    steps = np.arange(1, len(pts) + 1)
    for k, i in enumerate(cols):
        ax = fig.add_subplot(grid[k // ncol, k % ncol])
        _coordinate(ax, steps, pts[:, i], names[i], units[i] if i < len(units) else "")
        if k // ncol == nrow - 1 or k + ncol >= len(cols):
            ax.set_xlabel("step k")
    half = nrow // 2
    ax_d = fig.add_subplot(grid[:half, ncol + 1])
    dist = entry.array("distance_to_last") if "distance_to_last" in entry.arrays else None
    if dist is not None and len(dist):
        d = np.asarray(dist, float)
        ok = d > 0
        ax_d.semilogy(steps[:len(d)][ok], d[ok], "-o", ms=3, color="C0")
        ax_d.set_xlabel("step k")
        from matplotlib.ticker import MaxNLocator

        ax_d.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax_d.set_ylabel("distance to last [-]")
        ax_d.set_title("convergence: relative distance to the last point", fontsize=8, loc="left")
    else:
        ax_d.axis("off")
    ax_m = fig.add_subplot(grid[half:, ncol + 1])
    _multipliers(ax_m, entry)
    fig.suptitle(poincare_title(entry, library), fontsize=9)
    return _save(fig, path, opts.dpi)


def _coordinate(ax: Any, k: np.ndarray, z: np.ndarray, name: str, unit: str) -> None:
    """One section coordinate as ``z_k - z_last`` in its unit (round-off said, not drawn)."""
    last = float(z[-1])
    dev = z - last
    spread = float(np.ptp(z)) if len(z) else 0.0
    ax.set_title(f"{name}: last {last:.6g} {unit}", fontsize=7, loc="left")
    if spread <= ROUND_OFF * max(abs(last), 1.0):
        ax.plot(k, np.zeros_like(dev), "-o", ms=2.5, color="C0")
        ax.set_ylim(-1.0, 1.0)
        ax.set_yticks([0.0])
        ax.text(0.5, 0.62, f"constant to round-off (spread {spread:.1e} {unit})",
                transform=ax.transAxes, ha="center", fontsize=6.5, color="0.3")
    else:
        ax.plot(k, dev, "-o", ms=2.5, color="C0")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3), useOffset=False)
        ax.yaxis.get_offset_text().set_fontsize(6)
    ax.set_ylabel(f"Δ{name} [{unit}]", fontsize=7)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def _multipliers(ax: Any, entry: Entry) -> None:
    """Multipliers in the complex plane, unit circle, and each modulus written."""
    circle = np.linspace(0.0, 2.0 * np.pi, 400)
    ax.plot(np.cos(circle), np.sin(circle), color="0.6", lw=1, label="unit circle")
    verdict = entry.solver.get("verdict", entry.status)
    if "multipliers" in entry.arrays:
        m = np.atleast_2d(entry.array("multipliers"))
        mod = entry.array("moduli") if "moduli" in entry.arrays else np.hypot(m[:, 0], m[:, 1])
        big = np.asarray(mod) > 1e-6
        ax.plot(m[big, 0], m[big, 1], "x", color="C3", ms=8, mew=1.5,
                label=f"multipliers (|λ| > 1e-6: {int(big.sum())} of {len(mod)})")
        order = np.argsort(-np.asarray(mod))
        text = "\n".join(f"|λ{j + 1}| = {mod[i]:.4f}" for j, i in enumerate(order[:6])
                         if mod[i] > 1e-6)
        ax.text(1.02, 0.98, text, transform=ax.transAxes, va="top", fontsize=6.5,
                family="monospace")
        r = max(1.1, float(np.max(mod)) * 1.1)
    else:
        ax.text(0.5, 0.5, f"no multipliers ({entry.solver.get('reason', verdict)})",
                transform=ax.transAxes, ha="center", fontsize=7)
        r = 1.1
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel("Re λ [-]")
    ax.set_ylabel("Im λ [-]")
    ax.legend(fontsize=6, loc="lower left")
    ax.set_title(f"Floquet multipliers: {verdict}", fontsize=8, loc="left")


__all__ = ["plot_poincare", "poincare_title"]
