"""Figures of stored gaits: 5-link walking and stepping-down gaits, SLIP-SL gaits (Fig. 2.7).

A 5-link gait gets its absolute link angles (link names, the torso bounds of the problem),
the knee flexions against their bounds, the joint torques against the torque limit, the
biarticular spring torques (a BA model) and stick figures where the robot was over the step
(stance leg and swing leg in two colours, springs drawn, the ground, the stepping-down gait's
lower level and the swing-foot obstacle ellipse of eq. 4.23). A SLIP-SL gait is drawn as
thesis Fig. 2.7: its parameters, CoT, speed and step length beside ``y_CoM(t)`` with the
double stance shaded grey.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError
from bipedcli.report.plots import (
    PlotOptions,
    _save,
    channel_label,
    check_channels,
    check_output,
    draw_limit,
    outside_legend,
    pyplot,
    reference_name,
    torque_limit,
    wanted,
)
from bipedcli.report.stick import POINTS, WalkerArtist
from bipedcli.store import Entry

_KNEES = ("knee_st", "knee_sw")


def gait_title(entry: Entry) -> str:
    """``ch6-ba (walk, chapter 6, min-effort): T = ... s, v = ... m/s, SR = ...``."""
    m, st = entry.metrics, entry.spec.get("settings", {})
    name = reference_name(entry) or entry.id[:12]
    bits = [entry.subkind]
    if st.get("chapter"):
        bits.append(f"chapter {st['chapter']}")
    if st.get("criterion"):
        bits.append(str(st["criterion"]))
    model = entry.spec.get("model", {})
    if model.get("biarticular") and "p_model" in entry.arrays:
        p = entry.array("p_model")
        bits.append(f"BA kappa_bar = {p[0]:.1f} Nm, r = {p[1]:.2f}")
    if model.get("wobbling_mass"):
        bits.append(f"wobbling mass {model['wobbling_mass']}")
    if entry.subkind == "stepdown" and "landing_height" in m:
        bits.append(f"step down {-100 * m['landing_height']:.0f} cm")
    nums = []
    for key, fmt in (("step_time", "T = {:.3f} s"), ("avg_speed", "v = {:.3f} m/s"),
                     ("step_length", "L = {:.3f} m"), ("sr", "SR = {:.3g}"),
                     ("cot", "CoT = {:.3g}")):
        if m.get(key) is not None:
            nums.append(fmt.format(m[key]))
    return f"{name} ({', '.join(bits)})\n{', '.join(nums)}"


def _model(entry: Entry) -> Any:
    from bipedcli.optimize.gaits.model_spec import build_model

    return build_model(entry.spec["model"])


def plot_gait(entry: Entry, path: Path, opts: PlotOptions | None = None) -> Path:
    """Draw a 5-link gait entry (walk or stepdown) into ``path``.

    Parameters
    ----------
    entry : Entry
        A gait entry of subkind ``walk`` or ``stepdown``.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).
    opts : PlotOptions, optional
        Channels (``theta1``.., ``knee_st``, ``u_ankle``.., ``spring``, ``snapshots``), dpi,
        style, number of stick figures.

    Returns
    -------
    Path
        The file written.
    """
    from bipedcli.optimize.gaits.trajectory import dense, result_from_entry

    opts = (opts or PlotOptions()).validate()
    if entry.kind != "gait" or entry.subkind not in ("walk", "stepdown"):
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}; "
                         "plots exist for gaits (walk, stepdown, slipsl), runs, sweeps and "
                         "Poincaré analyses")
    path = Path(path)
    check_output(path)
    model = _model(entry)
    q_names, u_names = list(model.q_names), list(model.u_names)
    springs = bool(entry.spec.get("model", {}).get("biarticular"))
    known = [*q_names, "q", *_KNEES, "knees", *u_names, "u", "snapshots"]
    known += ["spring"] if springs else []
    check_channels(opts, known, f"gait {entry.id[:10]} (a {entry.subkind} gait)")
    plt = pyplot(opts.style)
    t, x, u = dense(result_from_entry(entry), samples=401)
    n_q = model.n_q
    p = entry.array("p_model") if "p_model" in entry.arrays else None
    st = entry.spec.get("settings", {})
    limit = float(entry.metrics.get("torque_limit") or st.get("torque_limit") or np.inf)

    panels: list[str] = []
    if any(wanted(opts, n, "q") for n in q_names):
        panels.append("q")
    if any(wanted(opts, n, "knees") for n in _KNEES):
        panels.append("knees")
    if any(wanted(opts, n, "u") for n in u_names):
        panels.append("u")
    if "x_wm" in q_names and wanted(opts, "x_wm", "q"):
        panels.append("x_wm")  # the wobbling mass (chapter 5): its own units, its own panels
    if "u_wm" in u_names and wanted(opts, "u_wm", "u"):
        panels.append("u_wm")
    if springs and wanted(opts, "spring"):
        panels.append("spring")
    strip = wanted(opts, "snapshots")
    rows = len(panels) + (2 if strip else 0)
    if rows == 0:
        raise InputError("--channels selects nothing to draw")
    fig = plt.figure(figsize=(9.0, 1.8 * len(panels) + (3.2 if strip else 0) + 0.6))
    grid = fig.add_gridspec(rows, 1)
    axes = [fig.add_subplot(grid[i, 0]) for i in range(len(panels))]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    for ax, kind in zip(axes, panels, strict=True):
        if kind == "q":
            for i, name in enumerate(q_names):
                if wanted(opts, name, "q") and name != "x_wm":
                    ax.plot(t, x[:, i], label=channel_label(name), color=f"C{i}")
            if wanted(opts, "theta5", "q") and st.get("torso"):
                draw_limit(ax, tuple(st["torso"]), "torso bounds")
            ax.set_ylabel("link angle [rad]")
            ax.set_title("absolute link angles from the vertical (docs/conventions.md)",
                         fontsize=8, loc="left")
        elif kind == "knees":
            ja = np.atleast_2d(model.joint_angles(x[:, :n_q], p=p))
            for k, (name, col) in enumerate(((n, 1 + 2 * j) for j, n in enumerate(_KNEES))):
                if not wanted(opts, name, "knees"):
                    continue
                ax.plot(t, ja[:, col], color=f"C{k}", label=f"{name} flexion")
                bounds = st.get(name)
                if bounds:
                    for b in bounds:
                        ax.axhline(b, color=f"C{k}", ls="-.", lw=0.8)
            ax.plot([], [], color="0.4", ls="-.", lw=0.8, label="bounds (problem)")
            ax.set_ylabel("knee flexion [rad]")
        elif kind == "u":
            data = []
            for i, name in enumerate(u_names):
                if not wanted(opts, name, "u") or name == "u_wm" or name.startswith("u_ba"):
                    continue
                ax.step(t, u[:, i], where="post", label=name, color=f"C{i}")
                data.append(u[:, i])
            if data:
                torque_limit(ax, np.concatenate(data), limit)
            ax.set_ylabel("joint torque [Nm]")
        elif kind == "x_wm":
            ax.plot(t, x[:, q_names.index("x_wm")], color="C9", label=channel_label("x_wm"))
            ax.set_ylabel("x_wm [m]")
        elif kind == "u_wm":
            ax.step(t, u[:, u_names.index("u_wm")], where="post", color="C9", label="u_wm")
            ax.set_ylabel("u_wm [N]")
        elif kind == "spring":
            tau = np.atleast_2d(model.spring_torque(x[:, :n_q], p=p))
            for i, name in enumerate(q_names[:5]):
                if np.any(np.abs(tau[:, i]) > 1e-9):
                    ax.plot(t, tau[:, i], color=f"C{i}", label=f"on {name}")
            ax.set_ylabel("spring torque [Nm]")
            ax.set_title("biarticular spring generalized torques (eq. 6.1)", fontsize=8,
                         loc="left")
        outside_legend(ax)
    if axes:
        axes[-1].set_xlabel("time [s]")
    if strip:
        _strip(fig.add_subplot(grid[len(panels):, 0]), entry, model, x, p, opts.snapshots,
               springs)
    fig.suptitle(gait_title(entry), fontsize=9)
    return _save(fig, path, opts.dpi)


def _strip(ax: Any, entry: Entry, model: Any, x: np.ndarray, p: Any, n: int, springs: bool
           ) -> None:
    """Stick figures where the robot was (stance foot at x = 0), early ones lighter."""
    from matplotlib.patches import Ellipse

    n_q = model.n_q
    idx = np.linspace(0, len(x) - 1, n).astype(int)
    for k, i in enumerate(idx):
        pts = model.points(x[i, :n_q], p=p)
        art = WalkerArtist(ax, springs=springs, alpha=0.3 + 0.7 * k / max(n - 1, 1), lw=1.6)
        art.set({name: pts[name] for name in POINTS})
        if "wobbling_mass" in pts:
            ax.plot(*pts["wobbling_mass"], "s", color="C9", ms=4)
    m = entry.metrics
    L = float(m.get("step_length", 0.3))
    drop = float(m.get("landing_height", 0.0))
    left, right = -L - 0.25, L + 0.35
    if entry.subkind == "stepdown" and drop < -1e-3:
        edge = 0.5 * L  # the problem does not place the edge; drawn half-way
        ax.fill_between([left, edge, edge, right], [0, 0, drop, drop], drop - 0.15,
                        color="0.88", lw=0, zorder=0, step=None)
        ax.plot([left, edge, edge, right], [0, 0, drop, drop], color="0.35", lw=0.9)
        ax.text(edge + 0.01, drop + 0.01, f"step {-100 * drop:.0f} cm (edge position "
                "schematic)", fontsize=6, color="0.3")
    else:
        ax.fill_between([left, right], [0, 0], -0.15, color="0.88", lw=0, zorder=0)
        ax.axhline(0.0, color="0.35", lw=0.9)
    obst = entry.spec.get("settings", {}).get("obstacle")
    if obst:
        d, w, h = (float(v) for v in obst)
        ax.add_patch(Ellipse((d, 0.0), 2 * w, 2 * h, fill=False, ls="--", lw=0.8,
                             color="0.4", zorder=2))
        ax.text(d, h + 0.01, "swing-foot obstacle (eq. 4.23)", fontsize=6, ha="center",
                color="0.35")
    ax.plot([], [], color="#1f4e9c", lw=2, label="stance leg")
    ax.plot([], [], color="#d9541e", lw=2, label="swing leg")
    if springs:
        ax.plot([], [], color="0.3", lw=0.7, label="biarticular springs (schematic)")
    outside_legend(ax)
    ax.set_xlim(left, right)
    top = max(float(model.points(x[i, :n_q], p=p)["torso_top"][1]) for i in idx)
    ax.set_ylim(min(drop, 0.0) - 0.1, top + 0.08)
    ax.set_aspect("equal")
    ax.set_xlabel("x from the stance foot [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{n} snapshots over the step, light to dark", fontsize=8, loc="left")


# ---------------------------------------------------------------------- SLIP-SL (Fig. 2.7)
_PARAMS = (("k0_ss", "k_{0,ss}", "N/m", "{:.0f}"), ("k0_ds", "k_{0,ds}", "N/m", "{:.0f}"),
           ("k_swLeg", "k_{swLeg}", "Nm/rad", "{:.0f}"),
           ("k_swFoot", "k_{swFoot}", "N/m", "{:.0f}"), ("L0_ss", "L_{0,ss}", "m", "{:.2f}"),
           ("L0_ds", "L_{0,ds}", "m", "{:.2f}"), ("r0", "r_0", "m", "{:.2f}"),
           ("theta0", r"\theta_0", "rad", "{:.2f}"))


def plot_slipsl(entries: list[Entry], path: Path, opts: PlotOptions | None = None) -> Path:
    """SLIP-SL gaits as thesis Fig. 2.7: one row per gait, parameters beside ``y_CoM(t)``.

    Parameters
    ----------
    entries : list of Entry
        ``gait/slipsl`` entries (one row each).
    path : Path
        Output file.
    opts : PlotOptions, optional
        dpi and style (``--channels``: ``y_com``, ``x_com``, ``swing_foot``).

    Returns
    -------
    Path
        The file written.
    """
    opts = (opts or PlotOptions()).validate()
    for e in entries:
        if (e.kind, e.subkind) != ("gait", "slipsl"):
            raise InputError(f"entry {e.id[:12]} is a {e.kind}/{e.subkind}, not a SLIP-SL gait")
    check_channels(opts, ["y_com", "x_com", "swing_foot"], "a SLIP-SL gait")
    path = Path(path)
    check_output(path)
    plt = pyplot(opts.style)
    n = len(entries)
    fig, axes = plt.subplots(n, 2, figsize=(7.5, 2.0 * n + 0.5), squeeze=False,
                             gridspec_kw={"width_ratios": [0.7, 2.2]})
    for row, e in zip(axes, entries, strict=True):
        _slipsl_row(row[0], row[1], e, opts)
    axes[-1, 1].set_xlabel("time [s]")
    title = "SLIP-SL gaits (thesis Fig. 2.7)" if n > 1 else \
        f"SLIP-SL gait {reference_name(entries[0]) or entries[0].id[:12]} (as thesis Fig. 2.7)"
    fig.suptitle(title + "; grey: double stance", fontsize=9)
    return _save(fig, path, opts.dpi)


def _slipsl_row(ax_t: Any, ax: Any, e: Entry, opts: PlotOptions) -> None:
    m = e.metrics
    lines = [f"${sym} = {fmt.format(m[k])}$ [{unit}]" for k, sym, unit, fmt in _PARAMS
             if m.get(k) is not None]
    lines += ["", f"CoT = {m.get('cot', float('nan')):.2f}",
              f"avg. vel. = {m.get('avg_speed', float('nan')):.2f} [m/s]",
              f"step length = {m.get('step_length', float('nan')):.2f} [m]"]
    ax_t.axis("off")
    ax_t.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=6.5,
              transform=ax_t.transAxes)
    ax_t.set_title(reference_name(e) or e.id[:12], fontsize=8, loc="left")
    t, com, phase = e.array("t"), e.array("com"), e.array("phase")
    ds = phase > 0.5
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ds.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="0.88", zorder=0, lw=0)
    if wanted(opts, "y_com"):
        ax.plot(t, com[:, 1], color="C0", label="y_CoM")
        ax.set_ylabel("y_CoM [m]")
    extra = [("x_com", com[:, 0], "x_CoM")]
    if "swing_foot" in e.arrays:
        extra.append(("swing_foot", e.array("swing_foot")[:, 1], "swing foot y"))
    extra = [c for c in extra if c[0] in opts.channels]  # only on request (Fig. 2.7: y_CoM)
    if extra:
        tw = ax.twinx() if wanted(opts, "y_com") else ax
        for k, (_, v, label) in enumerate(extra):
            tw.plot(t, v, color=f"C{k + 1}", label=label)
        tw.set_ylabel("position [m]")
        tw.legend(fontsize=6, loc="lower right")
    ax.set_xlim(t[0], t[-1])
    ax.legend(fontsize=6, loc="upper right")


__all__ = ["gait_title", "plot_gait", "plot_slipsl"]
