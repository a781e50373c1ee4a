"""Figures of stored entries for papers: shared options, labels, limits; gait and Poincaré plots.

Matplotlib with the non-interactive Agg backend (no screen needed); the file format follows
the output file's suffix (``.png``, ``.pdf``, ``.svg``). Every figure of ``bipedcli report
plot`` takes the same :class:`PlotOptions` (``--channels``, ``--dpi``, ``--style``) and names
its curves from the entry's ``meta`` names (``q_names``, ``u_names``, ``stiffness_names``,
``section_names``), its axes with the stored units, and its title from the entry's
reference name (tag ``reference:<name>``) and key settings rather than the bare hash.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError, LibraryError
from bipedcli.store import Entry

#: Output formats matplotlib writes without extra packages.
FORMATS = (".png", ".pdf", ".svg")

#: Our own styles (``--style``), besides matplotlib's named styles and ``.mplstyle`` files.
STYLES: dict[str, dict[str, Any]] = {
    "default": {"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8,
                "legend.fontsize": 7, "xtick.labelsize": 7, "ytick.labelsize": 7,
                "axes.grid": True, "grid.alpha": 0.25, "legend.framealpha": 0.8},
    "paper": {"font.family": "serif", "font.size": 9, "axes.titlesize": 9,
              "axes.labelsize": 9, "legend.fontsize": 7.5, "xtick.labelsize": 8,
              "ytick.labelsize": 8, "axes.grid": True, "grid.alpha": 0.2,
              "lines.linewidth": 1.2, "legend.framealpha": 0.9},
}

#: Thesis link names of the absolute angles (links 1..5, ``docs/conventions.md``).
LINK_NAMES = {"theta1": "stance shank", "theta2": "stance thigh", "theta3": "swing thigh",
              "theta4": "swing shank", "theta5": "torso", "x_wm": "wobbling mass",
              "x_st": "stance foot x", "y_st": "stance foot y"}

#: Colours of the stance and the swing leg in every stick figure (two colours, issue #21).
STANCE, SWING, TORSO = "#1f4e9c", "#d9541e", "0.25"

_CHAIN = ("stance_foot", "stance_knee", "hip", "swing_knee", "swing_foot")


@dataclass(frozen=True)
class PlotOptions:
    """What every ``report plot`` figure takes.

    Attributes
    ----------
    channels : tuple of str
        Only these channels (names from the entry's ``meta`` names or array names, e.g.
        ``theta1``, ``u_ankle``, ``u``, ``zmp``); empty: all.
    dpi : int
        Raster resolution [dots per inch] (``.png``).
    style : str
        ``default`` | ``paper`` | a matplotlib style name | a ``.mplstyle`` file.
    snapshots : int
        Gaits: stick figures drawn over the step.
    window : str or None
        Runs: ``t0:t1`` [s].
    """

    channels: tuple[str, ...] = ()
    dpi: int = 150
    style: str = "default"
    snapshots: int = 7
    window: str | None = None

    def validate(self) -> PlotOptions:
        """Check the values (one-line errors, exit 2); returns self."""
        if not 50 <= self.dpi <= 1200:
            raise InputError(f"--dpi {self.dpi!r} out of range; allowed 50-1200")
        if not 2 <= self.snapshots <= 30:
            raise InputError(f"--snapshots {self.snapshots!r} out of range; allowed 2-30")
        style_params(self.style)
        return self


def parse_channels(text: str | None) -> tuple[str, ...]:
    """``--channels a,b,c`` -> ``("a", "b", "c")`` (None or empty: all)."""
    if not text:
        return ()
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    if not names:
        raise InputError(f"--channels {text!r}: expected comma-separated names, e.g. "
                         "theta1,u_ankle")
    return names


def style_params(style: str) -> Any:
    """The rcParams (dict) or matplotlib style (name, file) ``--style`` stands for."""
    if style in STYLES:
        return STYLES[style]
    import matplotlib.style

    if style in matplotlib.style.available:
        return style
    if style.endswith(".mplstyle"):
        if not Path(style).is_file():
            raise InputError(f"--style {style!r}: no such file")
        return style
    raise InputError(f"--style {style!r} unknown; allowed: {', '.join(STYLES)}, a matplotlib "
                     "style (e.g. seaborn-v0_8-paper, ggplot) or a .mplstyle file")


def pyplot(style: str = "default") -> Any:
    """``matplotlib.pyplot`` on the Agg backend with ``style`` applied (our defaults first)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcdefaults()
    plt.rcParams.update(STYLES["default"])
    plt.style.use(style_params(style))
    plt.rcParams["svg.fonttype"] = "none"  # SVG text stays text (editable, searchable)
    return plt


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


def _save(fig: Any, path: Path, dpi: int = 150) -> Path:
    """Write and close a figure; an unwritable file is a one-line error."""
    import matplotlib.pyplot as plt

    top = 1.0 - 0.5 / float(fig.get_size_inches()[1])  # room for a two-line title
    with contextlib.suppress(ValueError, RuntimeError):  # crowded: keep matplotlib's layout
        fig.tight_layout(rect=(0.0, 0.0, 1.0, top if fig._suptitle is not None else 1.0))
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as exc:
        raise LibraryError(f"cannot write plot file {str(path)!r}: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return path


def reference_name(entry: Entry) -> str | None:
    """The entry's reference name (tag ``reference:<name>``), else None."""
    for tag in list(entry.tags) + list(entry.meta.get("gait_tags", [])):
        if tag.startswith("reference:"):
            return tag[len("reference:"):]
    return None


def gait_name(entry: Entry, library: Any = None) -> str:
    """A run's gait as a name: its reference name if the library knows it, else a short id."""
    gid = str(entry.spec.get("gait", ""))
    name = reference_name(entry) if entry.meta.get("gait_tags") else None
    if name:
        return name
    if library is not None and gid:
        try:
            name = reference_name(library.get(gid))
        except (InputError, LibraryError):  # a title falls back to the id
            name = None
    return name or gid[:10]


def channel_label(name: str) -> str:
    """``theta1`` -> ``theta1 (stance shank)``; other names unchanged."""
    link = LINK_NAMES.get(name)
    return f"{name} ({link})" if link else name


def wanted(opts: PlotOptions, *names: str) -> bool:
    """Whether a channel is selected: any of ``names`` (channel, array) is in --channels."""
    return not opts.channels or any(n in opts.channels for n in names)


def check_channels(opts: PlotOptions, known: list[str], what: str) -> None:
    """Refuse --channels names the figure does not have (one line, the names it has)."""
    unknown = [c for c in opts.channels if c not in known]
    if unknown:
        raise InputError(f"--channels {','.join(unknown)}: not in {what}; known: "
                         f"{', '.join(dict.fromkeys(known))}")


def robust_limits(values: np.ndarray, lo_q: float = 2.0, hi_q: float = 98.0,
                  spread: float = 4.0) -> tuple[float, float] | None:
    """Axis limits that keep short spikes from flattening a curve, or None (no clipping).

    The limits are the ``lo_q``-``hi_q`` percentile band widened by its width; they
    are used only when the full range is more than ``spread`` times that band (e.g. the
    2e6 N/m stiffness spikes of a landing), and the figure then says what was cut.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 10:
        return None
    lo, hi = np.percentile(v, [lo_q, hi_q])
    band = hi - lo
    if band <= 0:
        band = max(abs(hi), 1e-12)
    if (v.max() - v.min()) <= spread * band:
        return None
    return float(lo - band), float(hi + band)


def clip_note(ax: Any, values: np.ndarray, unit: str) -> None:
    """Apply :func:`robust_limits` to ``ax`` and write what lies outside in its corner."""
    lim = robust_limits(values)
    if lim is None:
        return
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    ax.set_ylim(*lim)
    ax.text(0.99, 0.03, f"axis clipped (spikes); range {v.min():.3g} … {v.max():.3g} "
            f"{unit}", transform=ax.transAxes, ha="right", va="bottom", fontsize=6,
            color="0.3", bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1})


def draw_limit(ax: Any, values: tuple[float | None, ...], label: str, color: str = "0.35"
               ) -> None:
    """Horizontal limit lines (dash-dot), labelled once in the legend."""
    first = True
    for v in values:
        if v is None or not np.isfinite(v):
            continue
        ax.axhline(v, color=color, lw=0.9, ls="-.", label=label if first else None, zorder=1)
        first = False


def torque_limit(ax: Any, values: np.ndarray, limit: float | None) -> None:
    """The ±limit lines [Nm] with the axis range including them, or, when every torque is
    below 30 % of the limit (the lines would flatten the curves), a note saying so."""
    if limit is None or not np.isfinite(limit):
        return
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    big = float(np.max(np.abs(v))) if v.size else 0.0
    if big >= 0.3 * limit:
        draw_limit(ax, (-limit, limit), f"torque limit ±{limit:g} Nm", "C3")
        ax.set_ylim(-1.08 * limit, 1.08 * limit)
    else:
        ax.text(0.01, 0.03, f"torque limit ±{limit:g} Nm off scale (|u| ≤ {big:.0f} Nm)",
                transform=ax.transAxes, fontsize=6, color="C3")


def outside_legend(ax: Any, **kw: Any) -> None:
    """The legend to the right of the axis (it never covers a curve)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=6, borderaxespad=0,
                  **kw)
