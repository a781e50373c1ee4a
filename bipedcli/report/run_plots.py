"""Figures of stored closed-loop runs: the stored time series, one panel per quantity and unit.

One mechanism for every run kind (``phase``, ``ffpd``, ``task-fl``, ``vslipsl-robot``,
``vs-ba``, and the ``slipsl``/``vslipsl`` template runs): the panels are the arrays of
:data:`PANELS` that the entry stores, each split by the units of its columns (a template's
stiffness inputs are N/m and N m/rad, so two panels). A stored reference is drawn dashed over
its quantity (``q_ref`` over the link angles: thesis Figs. 7.5 and 7.8), the touch-downs as
thin vertical lines and the pushes as shaded spans. For chapter 7 the panels are Figs.
7.5-7.10: tracking, motor torques and the biarticular stiffness inputs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedcli.errors import InputError
from bipedcli.report.plots import _save, check_output, column_units
from bipedcli.store import Entry

#: ``(array, title, reference array or None)`` in drawing order; absent arrays are skipped.
PANELS: tuple[tuple[str, str, str | None], ...] = (
    ("x", "link angles", "q_ref"),
    ("u", "inputs", None),
    ("u_ba", "biarticular stiffness inputs", None),
    ("stiffness", "template stiffnesses", None),
    ("zmp", "ZMP", None),
    ("cop", "CoP", None),
    ("grf_stance", "stance-foot ground force", None),
)


def _units(entry: Entry, name: str, n_cols: int) -> list[str]:
    """The unit of each column (a single unit applies to all)."""
    parts = column_units(entry, name)
    return parts * n_cols if len(parts) == 1 else parts


def run_panels(entry: Entry) -> list[tuple[str, str, str, list[int]]]:
    """The panels a run entry gets: ``(array, title, unit, columns)``.

    The state ``x`` is drawn only where its first five columns are angles (the 5-link
    robots; a template's state mixes units by phase), and only those five.
    """
    if entry.kind != "run":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}, not a run")
    panels = []
    for name, title, _ in PANELS:
        if name not in entry.arrays:
            continue
        a = entry.array(name)
        n = 1 if a.ndim == 1 else a.shape[1]
        units = _units(entry, name, n)
        if len(units) != n:
            continue  # a unit string that does not describe the columns (e.g. phase-dependent)
        if name == "x":
            if units[:5] != ["rad"] * 5:
                continue
            n, units = 5, units[:5]
        for unit in dict.fromkeys(units):
            panels.append((name, title, unit, [i for i in range(n) if units[i] == unit]))
    return panels


def _touchdowns(entry: Entry) -> np.ndarray:
    """Touch-down times [s]: the ``touchdowns`` array, else the recorded events."""
    if "touchdowns" in entry.arrays:
        return np.asarray(entry.array("touchdowns"))[:, 0]
    events = entry.meta.get("events", [])
    return np.array([float(e["t"]) for e in events
                     if "touchdown" in (e.get("name"), e.get("kind")) and "t" in e])


def parse_window(text: str | None, t_end: float) -> tuple[float, float]:
    """``--window t0:t1`` [s] within the run; None: the whole run."""
    if text is None:
        return 0.0, t_end
    try:
        t0, t1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--window {text!r}: expected t0:t1 in seconds, e.g. 9.5:11") from None
    if not (0.0 <= t0 < t1):
        raise InputError(f"--window {text!r}: need 0 <= t0 < t1 [s]")
    if t0 >= t_end:
        raise InputError(f"--window {text!r}: the run ends at {t_end:g} s")
    return t0, min(t1, t_end)


def plot_run(entry: Entry, path: Path, window: str | None = None) -> Path:
    """Draw a run entry into ``path``.

    Parameters
    ----------
    entry : Entry
        A ``run`` entry (any controller or template).
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).
    window : str, optional
        ``t0:t1`` [s]: only this part of the run.

    Returns
    -------
    Path
        The file written.
    """
    panels = run_panels(entry)
    if not panels:
        raise InputError(f"run {entry.id[:12]} ({entry.subkind}) stores no array to plot")
    t = entry.array("t")
    t0, t1 = parse_window(window, float(t[-1]))
    path = Path(path)
    check_output(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = (t >= t0) & (t <= t1)
    refs = {name: ref for name, _, ref in PANELS}
    tds = _touchdowns(entry)
    tds = tds[(tds >= t0) & (tds <= t1)]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 1.9 * len(panels) + 0.8),
                             sharex=True, squeeze=False)
    for ax, (name, title, unit, cols) in zip(axes[:, 0], panels, strict=True):
        a = entry.array(name).reshape(len(t), -1)
        ref = refs[name]
        for k, c in enumerate(cols):
            ax.plot(t[sel], a[sel, c], lw=1.0, color=f"C{k % 10}", label=f"{name}[{c}]")
            if ref is not None and ref in entry.arrays:
                ax.plot(t[sel], entry.array(ref).reshape(len(t), -1)[sel, c], "--", lw=0.8,
                        color=f"C{k % 10}")
        for p in entry.spec.get("pushes", []):
            ax.axvspan(max(p["t0"], t0), min(p["t1"], t1), color="0.85", zorder=0)
        for td in tds:
            ax.axvline(td, color="0.75", lw=0.5, zorder=0)
        ax.set_ylabel(f"{title}\n[{unit}]", fontsize=8)
        if len(cols) > 1:
            ax.legend(ncol=min(len(cols), 5), fontsize=6, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    m = entry.metrics
    outcome = m.get("outcome", entry.status)
    fall = f", fell at {m['fall_time']:.2f} s" if m.get("fall_time") is not None else ""
    dashed = ", dashed: references" if any(refs[n] in entry.arrays for n, *_ in panels
                                          if refs[n]) else ""
    fig.suptitle(f"run/{entry.subkind} {entry.id[:12]} on {str(entry.spec.get('gait'))[:12]}: "
                 f"{outcome}{fall} (shaded: pushes, lines: touch-downs{dashed})", fontsize=9)
    return _save(fig, path)


__all__ = ["PANELS", "parse_window", "plot_run", "run_panels"]
