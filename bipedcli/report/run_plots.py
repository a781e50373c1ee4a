"""Figures of stored closed-loop runs: named time series, references, limits, events, snapshots.

One mechanism for every run kind (``phase``, ``ffpd``, ``task-fl``, ``vslipsl-robot``,
``vs-ba`` and the ``slipsl``/``vslipsl`` template runs): :func:`run_panels` turns the arrays
the entry stores into panels of named channels (``meta.q_names``, ``meta.u_names``,
``meta.stiffness_names``; the documented column meanings of the other arrays), one unit per
panel, each with its references dashed where the run stores or implies them (``q_ref``;
ffpd: ``x + error``, the error being ``theta* - theta``; phase: the outputs ``T q`` of eq.
6.17 with ``T q + error``; task-fl: the template's CoM and swing-foot positions), its limits
(the torque limit of the spec, the foot's heel and toe on the CoP panel, the fall rules the
run used and its gait's joint bounds: :mod:`bipedcli.report.run_limits`) and robust axis
limits where short spikes would flatten a curve (the stiffness of a landing). Touch-downs are
thin vertical lines, pushes shaded spans, a fall a red line. The last panel draws the robot
where it walked: stick figures at every touch-down over the terrain profile, pushes as
arrows. For chapter 7 the panels are Figs. 7.5-7.10: tracking, motor torques and the
biarticular stiffness inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError, LibraryError
from bipedcli.report.plots import (
    PlotOptions,
    _save,
    channel_label,
    check_channels,
    check_output,
    clip_note,
    column_units,
    gait_name,
    outside_legend,
    pyplot,
    torque_limit,
)
from bipedcli.report.run_limits import (
    KNEES,
    Limit,
    draw_limits,
    fall_limits,
    gait_bounds,
    knee_flexions,
)
from bipedcli.store import Entry

_TEMPLATES = ("slipsl", "vslipsl")
#: Documented column names of arrays without ``meta`` names (docs/library-format.md).
_COLUMNS: dict[str, tuple[str, ...]] = {
    "u_ba": ("u_ba_st", "u_ba_sw"),
    "u_template": ("u1", "u2", "u3", "u4", "u5"),
    "tau_spring": ("tau_ba_st", "tau_ba_sw"),
    "grf_stance": ("F_x stance", "F_y stance"),
    "grf_front": ("F_x front", "F_y front"),
    "grf_rear": ("F_x rear", "F_y rear"),
}
_ERRORS = {
    "task-fl": ("e_CoM_x", "e_CoM_y", "e_swing_x", "e_swing_y", "e_trunk"),
    "slipsl": ("h1", "h2", "h3"), "vslipsl": ("h1", "h2", "h3"),
    "phase": ("e_knee_st", "e_hip_sw", "e_knee_sw", "e_torso"),
}


@dataclass
class Curve:
    """One channel: ``name`` (for --channels), label, values, optional dashed reference."""

    name: str
    label: str
    y: np.ndarray
    ref: np.ndarray | None = None
    step: bool = False


@dataclass
class Panel:
    """One axis: a title, a unit, curves, limit lines, the torque limit [Nm] (drawn by
    :func:`~bipedcli.report.plots.torque_limit`) and whether spikes are clipped."""

    key: str
    title: str
    unit: str
    curves: list[Curve]
    limits: list[Limit] = field(default_factory=list)
    robust: bool = False
    note: str = ""
    torque: float | None = None


def _cols(entry: Entry, name: str) -> tuple[np.ndarray, list[str]]:
    a = entry.array(name)
    a = a.reshape(len(a), -1)
    units = column_units(entry, name)
    return a, units * a.shape[1] if len(units) == 1 else units


def _names(entry: Entry, name: str, n: int) -> list[str]:
    meta = {"x": "q_names", "u": "u_names", "stiffness": "stiffness_names"}.get(name)
    if entry.subkind in _TEMPLATES and name == "u":
        names = list(_COLUMNS["u_template"])
    elif name == "error":
        names = list(_ERRORS.get(entry.subkind, ()))
        if entry.subkind == "ffpd":
            names = [f"e_{q}" for q in entry.meta.get("q_names", [])]
        elif entry.subkind == "vs-ba":  # eq. 7.20: the actuated joints, in u_names order
            names = [f"e_{u[2:]}" for u in entry.meta.get("u_names", [])]
    elif name == "tau_spring" and n == len(entry.meta.get("q_names", [])):
        names = [f"on {q}" for q in entry.meta["q_names"]]
    elif meta and entry.meta.get(meta):
        names = list(entry.meta[meta])
    else:
        names = list(_COLUMNS.get(name, ()))
    if len(names) < n:
        names += [f"{name}[{i}]" for i in range(len(names), n)]
    return names[:n]


def _by_unit(entry: Entry, name: str, title: str, key: str | None = None,
             refs: np.ndarray | None = None, **kw: Any) -> list[Panel]:
    """Panels of one array, split by the units of its columns (none if it is not stored)."""
    if name not in entry.arrays:
        return []
    a, units = _cols(entry, name)
    if len(units) != a.shape[1]:
        return []
    names = _names(entry, name, a.shape[1])
    out = []
    for unit in dict.fromkeys(units):
        cols = [i for i in range(a.shape[1]) if units[i] == unit]
        curves = [Curve(names[i], channel_label(names[i]), a[:, i],
                        None if refs is None else refs[:, i]) for i in cols]
        if np.all([np.all(~np.isfinite(c.y)) for c in curves]):
            continue
        out.append(Panel(key or name, title, unit, curves, **kw))
    return out


def run_panels(entry: Entry, gait: Entry | None = None) -> list[Panel]:
    """The panels a run entry gets (before ``--channels``); ``gait``: the run's gait, for
    its joint bounds."""
    if entry.kind != "run":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}, not a run")
    arrays, sub, m = entry.arrays, entry.subkind, entry.metrics
    limit = entry.spec.get("torque_limit")
    falls, bounds = fall_limits(entry), gait_bounds(gait)

    def limits(key: str) -> list[Limit]:
        return bounds.get(key, []) + falls.get(key, [])
    panels: list[Panel] = []
    if "x" in arrays and column_units(entry, "x")[:5] == ["rad"] * 5:
        x = entry.array("x")
        n = 5
        names = _names(entry, "x", x.shape[1])
        off = names.index("theta1") if "theta1" in names else 0  # floating base: x_st, y_st
        ref = None
        if "q_ref" in arrays:
            ref = entry.array("q_ref")[:, :n]
        elif sub == "ffpd" and "error" in arrays:
            ref = x[:, off:off + n] + entry.array("error")[:, :n]
        curves = [Curve(names[off + i], channel_label(names[off + i]), x[:, off + i],
                        None if ref is None else ref[:, i]) for i in range(n)]
        panels.append(Panel("x", "link angles", "rad", curves, limits("x")))
        knees = knee_flexions(x[:, off:off + n])
        panels.append(Panel("knees", "knee flexions", "rad", [
            Curve(name, f"{name} flexion", knees[:, k]) for k, name in enumerate(KNEES)],
            limits("knees")))
        if sub == "phase" and "error" in arrays:
            q = x[:, off:off + n]
            tq = np.stack([q[:, 0] - q[:, 1], q[:, 4] - q[:, 2], q[:, 3] - q[:, 2], q[:, 4]], 1)
            e = entry.array("error")
            lab = ("knee_st flexion", "hip_sw flexion", "knee_sw flexion", "torso theta5")
            panels.append(Panel("outputs", "outputs T q (eq. 6.17)", "rad", [
                Curve(f"y_{k}", lab[k], tq[:, k], tq[:, k] + e[:, k]) for k in range(4)]))
    if sub == "task-fl" and "com" in arrays and "reference" in arrays:
        com, ref = entry.array("com"), entry.array("reference")
        sw = entry.array("swing_foot") if "swing_foot" in arrays else None
        panels.append(Panel("com", "CoM height", "m",
                            [Curve("com_y", "CoM y", com[:, 1], ref[:, 1])]))
        if sw is not None:  # the template has a swing foot in its single stance only
            ss = entry.array("template_phase") < 0.5 if "template_phase" in arrays else True
            panels.append(Panel("swing", "swing-foot height", "m", [
                Curve("swing_y", "swing foot y", sw[:, 1], np.where(ss, ref[:, 3], np.nan))]))
    if sub in _TEMPLATES and "com" in arrays:
        com = entry.array("com")
        panels.append(Panel("com", "template CoM height", "m",
                            [Curve("com_y", "CoM y", com[:, 1])], limits("com")))
    if "error" in arrays and sub in _TEMPLATES and "phase" in arrays:
        e, ds = entry.array("error"), entry.array("phase") > 0.5
        def part(col: int, mask: np.ndarray) -> np.ndarray:
            return np.where(mask, e[:, col], np.nan)
        panels.append(Panel("error", "tracking error, outputs (eqs. 3.13, 3.18)", "m", [
            Curve("h1", "h1 (ss)", part(0, ~ds)), Curve("h2", "h2 (ss)", part(1, ~ds)),
            Curve("h3", "h3 (ss)", part(2, ~ds)), Curve("h4", "h4 (ds)", part(0, ds))],
            robust=True))
        panels.append(Panel("error", "speed output (eq. 3.18)", "m/s",
                            [Curve("h5", "h5 (ds)", part(1, ds))], robust=True))
    elif "error" in arrays and sub not in ("ffpd", "phase"):
        panels += _by_unit(entry, "error", "tracking error", robust=True)
    if "u" in arrays:
        title = "stiffness inputs" if sub in _TEMPLATES else "joint torques"
        for p in _by_unit(entry, "u", title, robust=sub in _TEMPLATES):
            if p.unit == "Nm":
                p.torque = float(limit) if limit else None
                for c in p.curves:
                    c.step = True
            panels.append(p)
    panels += _by_unit(entry, "u_ba", "biarticular stiffness inputs", robust=True)
    panels += _by_unit(entry, "tau_spring", "biarticular spring torques")
    panels += _by_unit(entry, "stiffness", "template stiffnesses", robust=True)
    for name, label in (("zmp", "ZMP"), ("cop", "CoP")):
        if name in arrays:
            foot = (m.get("foot_heel"), m.get("foot_toe"))
            lims = [Limit(foot, "foot heel / toe")] if None not in foot else []
            panels.append(Panel(name, f"{label} from the ankle", "m",
                                [Curve(name, label, entry.array(name).reshape(-1))], lims,
                                robust=True))
    for name in ("grf_stance", "grf_front", "grf_rear"):
        if name in arrays:
            panels += _by_unit(entry, name, "ground force", key="grf", robust=True)
    return _merge(panels)


def _merge(panels: list[Panel]) -> list[Panel]:
    """The ground forces of several feet share one panel."""
    out: list[Panel] = []
    for p in panels:
        same = next((q for q in out if q.key == p.key == "grf" and q.unit == p.unit), None)
        if same is not None:
            same.curves += p.curves
        else:
            out.append(p)
    return out


def _touchdowns(entry: Entry) -> np.ndarray:
    """Touch-down times [s]: the ``touchdowns`` array, else the recorded events."""
    if "touchdowns" in entry.arrays:
        return np.atleast_2d(np.asarray(entry.array("touchdowns")))[:, 0]
    return np.array([float(e["t"]) for e in entry.meta.get("events", [])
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


def run_settings(entry: Entry) -> list[str]:
    """The key settings of a run, for titles: terrain, springs, ground, pushes, limits."""
    s = entry.spec
    out = []
    ter = s.get("terrain") or {}
    kind = ter.get("kind")
    if kind == "rough":
        out.append(f"rough terrain δ = {100 * float(ter.get('delta', 0)):g} cm, seed "
                   f"{ter.get('seed')}")
    elif kind == "steps":
        hs = ", ".join(f"{100 * float(h):+g}" for h in ter.get("heights", []))
        out.append(f"steps {hs} cm")
    elif kind == "slope":
        out.append(f"slope {ter.get('angle_deg', ter.get('slope_deg', '?'))}°")
    elif kind == "csv":
        out.append("terrain from CSV")
    if s.get("springs"):
        out.append(f"springs r = {s['springs']['r']:g}, κ̄ = {s['springs']['kappa_bar']:g} Nm")
    g = s.get("ground") or {}
    if g.get("kind") == "soft":
        out.append(f"soft ground k = {g.get('k'):g} N/m")
    for p in s.get("pushes", []):
        out.append(f"push [{p['fx']:g}, {p['fy']:g}] N at {p['t0']:g}-{p['t1']:g} s")
    ctrl = s.get("controller") or {}
    if ctrl.get("stiffness_control") is False:
        out.append("stiffness control off")
    if ctrl.get("template_response") is False:
        out.append("no template response (eq. 3.35)")
    if ctrl.get("gains") and entry.subkind in ("ffpd", "phase"):
        out.append(f"gains {ctrl['gains']}")
    lim = s.get("torque_limit")
    if lim and float(lim) != 200.0:
        out.append(f"torque limit {lim:g} Nm")
    return out


def run_title(entry: Entry, library: Any = None) -> str:
    """``ch6-ba under phase (rough terrain δ = 2.5 cm, seed 3): walked 4 s``."""
    m = entry.metrics
    outcome = m.get("outcome", entry.status)
    if m.get("fall_time") is not None:
        outcome = f"fell at {m['fall_time']:.2f} s ({m.get('fall_reason', '')})"
    elif outcome == "walked":
        outcome = f"walked {float(m.get('t_end') or entry.array('t')[-1]):.3g} s"
    settings = run_settings(entry)
    extra = f" ({'; '.join(settings)})" if settings else ""
    return f"{gait_name(entry, library)} under {entry.subkind}{extra}: {outcome}"


def channel_names(panels: list[Panel]) -> list[str]:
    """Every name ``--channels`` accepts for these panels (channels and panel keys)."""
    names = []
    for p in panels:
        names += [p.key] + [c.name for c in p.curves]
    return [*names, "snapshots"]


def select(panels: list[Panel], channels: tuple[str, ...]) -> list[Panel]:
    """Keep the chosen channels (a panel key keeps its whole panel)."""
    if not channels:
        return panels
    out = []
    for p in panels:
        if p.key in channels:
            out.append(p)
            continue
        curves = [c for c in p.curves if c.name in channels]
        if curves:
            out.append(Panel(p.key, p.title, p.unit, curves, p.limits, p.robust, p.note,
                             p.torque))
    return out


def plot_run(entry: Entry, path: Path, opts: PlotOptions | None = None, library: Any = None,
             window: str | None = None) -> Path:
    """Draw a run entry into ``path``.

    Parameters
    ----------
    entry : Entry
        A ``run`` entry (any controller or template).
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).
    opts : PlotOptions, optional
        ``--channels`` (channel or panel names, ``snapshots``), ``--window``, dpi, style.
    library : Library, optional
        To name the run's gait in the title.
    window : str, optional
        ``t0:t1`` [s] (overrides ``opts.window``; kept for the older call).

    Returns
    -------
    Path
        The file written.
    """
    opts = (opts or PlotOptions()).validate()
    window = window if window is not None else opts.window
    all_panels = run_panels(entry, _gait(entry, library))
    check_channels(opts, channel_names(all_panels), f"run {entry.id[:10]} ({entry.subkind})")
    panels = select(all_panels, opts.channels)
    t = entry.array("t")
    t0, t1 = parse_window(window, float(t[-1]))
    path = Path(path)
    check_output(path)
    from bipedcli.report.stick import run_points

    want = not opts.channels or "snapshots" in opts.channels
    pts = run_points(entry) if want else None
    slip = want and entry.subkind in _TEMPLATES and "main_mass" in entry.arrays
    if slip:
        pts = np.zeros((0, 6, 2))  # a marker: the snapshot panel draws the template
    if not panels and pts is None:
        raise InputError(f"run {entry.id[:12]} ({entry.subkind}): nothing to plot for "
                         f"--channels {','.join(opts.channels)}")
    plt = pyplot(opts.style)
    sel = (t >= t0) & (t <= t1)
    n = len(panels)
    height = 1.75 * n + (3.4 if pts is not None else 0.0) + 0.8
    fig = plt.figure(figsize=(9.0, height))
    grid = fig.add_gridspec(n + (1 if pts is not None else 0), 1,
                            height_ratios=[1.0] * n + ([2.0] if pts is not None else []))
    axes = [fig.add_subplot(grid[i, 0]) for i in range(n)]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    tds = _touchdowns(entry)
    tds = tds[(tds >= t0) & (tds <= t1)]
    pushes = [p for p in entry.spec.get("pushes", []) if p["t1"] >= t0 and p["t0"] <= t1]
    fall = entry.metrics.get("fall_time")
    any_ref = False
    for ax, panel in zip(axes, panels, strict=True):
        data = []
        for k, c in enumerate(panel.curves):
            color = f"C{k % 10}"
            draw = ax.step if c.step else ax.plot
            kw = {"where": "post"} if c.step else {}
            draw(t[sel], c.y[sel], lw=1.0, color=color, label=c.label, **kw)
            data.append(c.y[sel])
            if c.ref is not None:
                ax.plot(t[sel], c.ref[sel], "--", lw=0.8, color=color)
                any_ref = True
        values = np.concatenate(data) if data else np.array([])
        torque_limit(ax, values, panel.torque)
        draw_limits(ax, values, panel.limits)
        if panel.robust and not panel.limits and panel.torque is None:
            clip_note(ax, values, panel.unit)
        for p in pushes:
            ax.axvspan(max(p["t0"], t0), min(p["t1"], t1), color="#f2c9a0", alpha=0.6,
                       zorder=0)
        for td in tds:
            ax.axvline(td, color="0.7", lw=0.5, zorder=0)
        if fall is not None and t0 <= fall <= t1:
            ax.axvline(fall, color="C3", lw=1.2)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_ylabel(f"{panel.title}\n[{panel.unit}]", fontsize=7)
        if any(c.ref is not None for c in panel.curves):
            ax.plot([], [], "--", color="0.3", lw=0.8, label="reference")
        outside_legend(ax)
    if axes:
        axes[-1].set_xlabel("time [s]")
        axes[0].set_xlim(t0, t1)
    if slip:
        _slip_snapshots(fig.add_subplot(grid[n, 0]), entry, t, t0, t1)
    elif pts is not None:
        _snapshots(fig.add_subplot(grid[n, 0]), entry, pts, t, t0, t1)
    marks = ["thin lines: touch-downs"]
    if pushes:
        marks.append("orange: pushes")
    if fall is not None:
        marks.append("red: fall")
    if any_ref:
        marks.append("dashed: references")
    fig.suptitle(f"{run_title(entry, library)}\n({', '.join(marks)})", fontsize=8.5)
    return _save(fig, path, opts.dpi)


def _gait(entry: Entry, library: Any) -> Entry | None:
    """The run's gait from the library (for its joint bounds), None if it is not there."""
    gid = entry.spec.get("gait")
    if library is None or not gid:
        return None
    try:
        return library.get(str(gid))
    except (InputError, LibraryError):  # a figure without the gait's bounds
        return None


def _snapshots(ax: Any, entry: Entry, pts: np.ndarray, t: np.ndarray, t0: float, t1: float
               ) -> None:
    """The robot at every touch-down (and the window's ends) over the terrain, world x."""
    from bipedcli.report.plots import STANCE, SWING
    from bipedcli.report.stick import (
        WalkerArtist,
        draw_terrain,
        has_springs,
        points_dict,
        run_terrain,
    )

    tds = _touchdowns(entry)
    times = [t0, *[td for td in tds if t0 < td < t1], t1]
    idx = sorted({int(min(np.searchsorted(t, s), len(t) - 1)) for s in times})
    if len(idx) > 16:  # a long window: at most 16 figures
        idx = [idx[int(i + 0.5)] for i in np.linspace(0, len(idx) - 1, 16)]
    xs = pts[idx][:, :, 0]
    lo, hi = float(xs.min()) - 0.3, float(xs.max()) + 0.3
    tx, ty = run_terrain(entry, (lo, hi))
    draw_terrain(ax, tx, ty, (lo, hi))
    springs = has_springs(entry)
    for i in idx:
        WalkerArtist(ax, springs=springs, lw=1.3).set(points_dict(pts[i]))
    for p in entry.spec.get("pushes", []):
        if t0 <= p["t0"] <= t1:
            i = int(np.searchsorted(t, p["t0"]))
            hip = pts[i, 2]
            f = np.array([p["fx"], p["fy"]], float)
            d = 0.25 * f / max(np.hypot(*f), 1e-9)
            ax.annotate("", xy=hip, xytext=hip - d,
                        arrowprops={"arrowstyle": "->", "color": "C3", "lw": 1.5})
            ax.text(*(hip - d), f"{np.hypot(*f):g} N", fontsize=6, color="C3", ha="center")
    ax.plot([], [], color=STANCE, lw=2, label="stance leg")
    ax.plot([], [], color=SWING, lw=2, label="swing leg")
    outside_legend(ax)
    ax.set_xlim(lo, hi)
    ymin = float(np.min(ty[(tx >= lo - 0.5) & (tx <= hi + 0.5)])) if len(tx) > 2 else 0.0
    ax.set_ylim(min(ymin, 0.0) - 0.08, float(pts[idx][:, :, 1].max()) + 0.08)
    ax.set_aspect("equal")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("the robot at each touch-down, over the terrain profile", fontsize=7,
                 loc="left")


def _slip_snapshots(ax: Any, entry: Entry, t: np.ndarray, t0: float, t1: float) -> None:
    """The template at every touch-down and lift-off (and the window's ends), world x."""
    from bipedcli.report.stick import SlipArtist

    mass, sw = entry.array("main_mass"), entry.array("swing_foot")
    st, ph = entry.array("stance"), entry.array("phase")
    change = np.flatnonzero(np.diff(ph) != 0) + 1
    idx = sorted({int(np.searchsorted(t, t0)), min(int(np.searchsorted(t, t1)), len(t) - 1),
                  *[int(i) for i in change if t0 <= t[i] <= t1]})
    if len(idx) > 16:
        idx = [idx[int(i + 0.5)] for i in np.linspace(0, len(idx) - 1, 16)]
    for i in idx:
        SlipArtist(ax).set(mass[i], float(st[i]), sw[i], bool(ph[i] > 0.5))
    lo = float(min(mass[idx, 0].min(), sw[idx, 0].min(), st[idx].min())) - 0.3
    hi = float(max(mass[idx, 0].max(), sw[idx, 0].max(), st[idx].max())) + 0.3
    ax.fill_between([lo, hi], [0, 0], -0.1, color="0.88", lw=0, zorder=0)
    ax.axhline(0.0, color="0.35", lw=0.9)
    ax.set_xlim(lo, hi)
    ax.set_ylim(-0.1, float(mass[idx, 1].max()) + 0.15)
    ax.set_aspect("equal")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("the template at each touch-down and lift-off (double stance: two leg "
                 "springs)", fontsize=7, loc="left")


__all__ = ["Curve", "Panel", "parse_window", "plot_run", "run_panels", "run_title"]
