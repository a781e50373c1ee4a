"""Figures of stored 5-link gaits for papers: joint angles, torques and a stick-figure strip.

Matplotlib with the non-interactive Agg backend (no screen needed); the file format follows
the output file's suffix (``.png``, ``.pdf``, ``.svg``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError, LibraryError
from bipedcli.store import Entry

#: Output formats matplotlib writes without extra packages.
FORMATS = (".png", ".pdf", ".svg")

_CHAIN = ("stance_foot", "stance_knee", "hip", "swing_knee", "swing_foot")


def check_output(path: Path) -> None:
    """Refuse an output file of an unknown format or in a missing folder (exit 2)."""
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"plot file {str(path)!r}: unknown format {path.suffix or '(none)'!r}; "
                         f"allowed: {', '.join(FORMATS)}")
    if not path.parent.exists():
        raise InputError(f"plot file {str(path)!r}: folder {str(path.parent)!r} does not exist")


def column_units(entry: Entry, name: str) -> list[str]:
    """The stored units of an array's columns (its ``unit`` attribute split at commas)."""
    return [u.strip() for u in entry.unit(name).split(",")]


def _save(fig: Any, path: Path) -> Path:
    """Write and close a figure; an unwritable file is a one-line error."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    try:
        fig.savefig(path, dpi=150)
    except OSError as exc:
        raise LibraryError(f"cannot write plot file {str(path)!r}: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return path


def plot_gait(entry: Entry, path: Path, snapshots: int = 7) -> Path:
    """Draw a 5-link gait entry (walk or stepdown) into ``path``.

    Three panels: absolute link angles [rad] and joint torques [Nm] against time [s], and
    ``snapshots`` stick figures evenly spaced over the step, drawn side by side in the
    sagittal plane [m].

    Parameters
    ----------
    entry : Entry
        A gait entry of subkind ``walk`` or ``stepdown``.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``; its folder must exist).
    snapshots : int
        Number of stick figures (2-30).

    Returns
    -------
    Path
        The file written.
    """
    from bipedcli.optimize.gaits.runner import build_model
    from bipedcli.optimize.gaits.trajectory import dense, result_from_entry

    if entry.kind != "gait" or entry.subkind not in ("walk", "stepdown"):
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}; "
                         "plots exist for 5-link gaits (walk, stepdown)")
    if not 2 <= snapshots <= 30:
        raise InputError(f"--snapshots {snapshots!r} out of range; allowed 2-30")
    path = Path(path)
    check_output(path)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, x, u = dense(result_from_entry(entry), samples=401)
    model = build_model(entry.spec["model"])
    n_q = model.n_q
    fig, (ax_q, ax_u, ax_s) = plt.subplots(3, 1, figsize=(7.0, 8.5),
                                           gridspec_kw={"height_ratios": [1, 1, 1.2]})
    for i, name in enumerate(model.q_names):
        ax_q.plot(t, x[:, i], label=name)
    ax_q.set_ylabel("angle [rad]" if "x_wm" not in model.q_names else "q [rad, m]")
    ax_q.legend(ncol=3, fontsize=7)
    for i, name in enumerate(model.u_names):
        ax_u.step(t, u[:, i], where="post", label=name)
    ax_u.set_xlabel("time [s]")
    ax_u.set_ylabel("input [Nm] (u_wm [N])")
    ax_u.legend(ncol=3, fontsize=7)
    stride = 1.2 * max(abs(entry.metrics.get("step_length", 0.3)), 0.3)
    for k, idx in enumerate(np.linspace(0, len(t) - 1, snapshots).astype(int)):
        pts = model.points(x[idx, :n_q])
        off = np.array([k * stride, 0.0])
        leg = np.array([pts[name] for name in _CHAIN]) + off
        torso = np.array([pts["hip"], pts["torso_top"]]) + off
        ax_s.plot(leg[:, 0], leg[:, 1], "-o", ms=2, color="C0", lw=1.5)
        ax_s.plot(torso[:, 0], torso[:, 1], "-", color="C3", lw=2)
    ax_s.axhline(0.0, color="0.5", lw=0.8)
    ax_s.set_aspect("equal")
    ax_s.set_xlabel("x [m] (figures spaced for clarity)")
    ax_s.set_ylabel("y [m]")
    m = entry.metrics
    fig.suptitle(f"{entry.subkind} {entry.id[:12]}: T = {m.get('step_time', float('nan')):.3f} s, "
                 f"v = {m.get('avg_speed', float('nan')):.3f} m/s, "
                 f"SR = {m.get('sr', float('nan')):.3g}", fontsize=10)
    return _save(fig, path)


def plot_poincare(entry: Entry, path: Path) -> Path:
    """Draw a Poincaré analysis: section points with step numbers, multipliers vs unit circle.

    Parameters
    ----------
    entry : Entry
        A ``poincare`` entry.
    path : Path
        Output file (``.png``, ``.pdf`` or ``.svg``).

    Returns
    -------
    Path
        The file written.
    """
    if entry.kind != "poincare":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}, not a poincare analysis")
    path = Path(path)
    check_output(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = entry.array("section_points")
    names = entry.meta.get("section_names", ["z1", "z2"])
    fig, (ax_s, ax_m) = plt.subplots(1, 2, figsize=(10.0, 4.5))
    if len(pts):
        ax_s.plot(pts[:, 0], pts[:, 1], "-o", ms=3, color="C0")
        for k, p in enumerate(pts):
            ax_s.annotate(str(k + 1), (p[0], p[1]), textcoords="offset points", xytext=(3, 3),
                          fontsize=7)
    units = column_units(entry, "section_points")
    if len(units) >= 2:  # the stored units of the section coordinates
        ax_s.set_xlabel(f"{names[0]} [{units[0]}]")
        ax_s.set_ylabel(f"{names[1]} [{units[1]}]")
    else:
        ax_s.set_xlabel(names[0])
        ax_s.set_ylabel(names[1])
    ax_s.set_title(f"section points ({entry.subkind})")
    ax_s.ticklabel_format(useOffset=False)
    plt.setp(ax_s.get_xticklabels(), rotation=30, ha="right")
    circle = np.linspace(0.0, 2.0 * np.pi, 400)
    ax_m.plot(np.cos(circle), np.sin(circle), color="0.6", lw=1)
    if "multipliers" in entry.arrays:
        m = entry.array("multipliers")
        ax_m.plot(m[:, 0], m[:, 1], "x", color="C3", ms=8)
    ax_m.set_aspect("equal")
    ax_m.set_xlabel("Re")
    ax_m.set_ylabel("Im")
    verdict = entry.solver.get("verdict", entry.status)
    ax_m.set_title(f"Floquet multipliers: {verdict}")
    return _save(fig, path)
