"""Stick figures of the robots and templates where they walked (world coordinates, metres).

One drawing per model family, shared by the gait strips (:mod:`bipedcli.report.plots`), the
run snapshots (:mod:`bipedcli.report.run_plots`) and the animations
(:mod:`bipedcli.report.animate`): the stance leg and the swing leg in two colours
(:data:`~bipedcli.report.plots.STANCE`, :data:`~bipedcli.report.plots.SWING`), springs as
zig-zags, the terrain as a filled profile.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bipedcli.report.plots import STANCE, SWING, TORSO
from bipedcli.store import Entry

POINTS = ("stance_foot", "stance_knee", "hip", "swing_knee", "swing_foot", "torso_top")


def zigzag(p0: np.ndarray, p1: np.ndarray, turns: int = 6, width: float = 0.025,
           end: float = 0.15) -> np.ndarray:
    """A spring drawn between two points [m]: straight ends, ``turns`` zig-zags between.

    Returns
    -------
    numpy.ndarray
        (K, 2) polyline [m].
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    n = np.hypot(*d)
    if n < 1e-9:
        return np.array([p0, p1])
    u, v = d / n, np.array([-d[1], d[0]]) / n
    s = np.concatenate([[0.0, end], np.linspace(end, 1 - end, 2 * turns + 1)[1:-1],
                        [1 - end, 1.0]])
    off = np.zeros_like(s)
    off[2:-2] = width * np.where(np.arange(len(s) - 4) % 2 == 0, 1.0, -1.0)
    return p0 + np.outer(s * n, u) + np.outer(off, v)


class WalkerArtist:
    """A 5-link stick figure on an axis, updated in place (animations) or drawn once.

    Parameters
    ----------
    ax : matplotlib Axes
    springs : bool
        Draw the biarticular springs (torso to shank, over hip and knee; schematic).
    alpha : float
        Opacity (snapshot strips fade the early figures).
    """

    def __init__(self, ax: Any, springs: bool = False, alpha: float = 1.0, lw: float = 2.0
                 ) -> None:
        kw = {"alpha": alpha, "solid_capstyle": "round", "zorder": 4}
        self.stance, = ax.plot([], [], "-o", color=STANCE, lw=lw, ms=2.5, **kw)
        self.swing, = ax.plot([], [], "-o", color=SWING, lw=lw, ms=2.5, **kw)
        self.torso, = ax.plot([], [], "-", color=TORSO, lw=lw + 1.0, **kw)
        self.springs = [ax.plot([], [], "-", color="0.45", lw=0.5, alpha=0.8 * alpha,
                                zorder=3)[0] for _ in (STANCE, SWING)] if springs else []

    def set(self, pts: dict[str, np.ndarray]) -> list[Any]:
        """Move the figure to the points (name -> (2,) [m]); returns the changed artists."""
        st = np.array([pts["stance_foot"], pts["stance_knee"], pts["hip"]])
        sw = np.array([pts["hip"], pts["swing_knee"], pts["swing_foot"]])
        to = np.array([pts["hip"], pts["torso_top"]])
        self.stance.set_data(st[:, 0], st[:, 1])
        self.swing.set_data(sw[:, 0], sw[:, 1])
        self.torso.set_data(to[:, 0], to[:, 1])
        hip, top = pts["hip"], pts["torso_top"]
        anchor = hip + 0.3 * (top - hip)
        for line, knee, foot in zip(self.springs, ("stance_knee", "swing_knee"),
                                    ("stance_foot", "swing_foot"), strict=False):
            shank = pts[knee] + 0.3 * (pts[foot] - pts[knee])
            z = zigzag(anchor, shank, turns=4, width=0.012, end=0.3)
            line.set_data(z[:, 0], z[:, 1])
        return [self.stance, self.swing, self.torso, *self.springs]


class SlipArtist:
    """A SLIP-SL stick figure: main mass, stance-leg spring, swing leg to the swing foot."""

    def __init__(self, ax: Any, alpha: float = 1.0) -> None:
        self.leg, = ax.plot([], [], "-", color=STANCE, lw=1.2, alpha=alpha, zorder=4)
        self.trail, = ax.plot([], [], "-", color=STANCE, lw=1.2, alpha=alpha, zorder=4)
        self.swing, = ax.plot([], [], "-", color=SWING, lw=1.5, alpha=alpha, zorder=4)
        self.mass, = ax.plot([], [], "o", color=TORSO, ms=9, alpha=alpha, zorder=6)
        self.foot, = ax.plot([], [], "s", color=SWING, ms=3, alpha=alpha, zorder=6)

    def set(self, mass: np.ndarray, stance_x: float, swing: np.ndarray, double: bool,
            y0: float = 0.0) -> list[Any]:
        """Place the figure: main mass and swing foot (2,) [m], stance foot x [m]."""
        z = zigzag(np.array([stance_x, y0]), mass, turns=7, width=0.03, end=0.1)
        self.leg.set_data(z[:, 0], z[:, 1])
        if double:  # double stance: both legs are springs on the ground (SLIP)
            zt = zigzag(np.array([swing[0], y0]), mass, turns=7, width=0.03, end=0.1)
            self.trail.set_data(zt[:, 0], zt[:, 1])
            self.swing.set_data([], [])
        else:
            self.trail.set_data([], [])
            self.swing.set_data([mass[0], swing[0]], [mass[1], swing[1]])
        self.mass.set_data([mass[0]], [mass[1]])
        self.foot.set_data([swing[0]], [swing[1]])
        return [self.leg, self.trail, self.swing, self.mass, self.foot]


def draw_terrain(ax: Any, x: np.ndarray, y: np.ndarray, x_range: tuple[float, float] | None = None
                 ) -> None:
    """The ground profile [m], filled below (linear interpolation between the points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x_range is not None:  # the profile cut to the range: its interior points, ends interpolated
        lo, hi = x_range[0] - 0.5, x_range[1] + 0.5
        keep = (x > lo) & (x < hi)
        x, y = (np.concatenate([[lo], x[keep], [hi]]),
                np.concatenate([[np.interp(lo, x, y)], y[keep], [np.interp(hi, x, y)]]))
    bottom = float(np.min(y)) - 0.15
    ax.fill_between(x, y, bottom, color="0.88", zorder=0, lw=0)
    ax.plot(x, y, color="0.35", lw=0.9, zorder=1)


def run_terrain(entry: Entry, x_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """A run's ground profile [m]: its stored ``terrain/x, terrain/y``, else flat ground."""
    if "terrain/x" in entry.arrays:
        x, y = entry.array("terrain/x"), entry.array("terrain/y")
        # the profile holds its end heights beyond its points (linear interpolation, clamped)
        return (np.concatenate([[min(x_range[0] - 1.0, x[0])], x, [max(x_range[1] + 1.0, x[-1])]]),
                np.concatenate([[y[0]], y, [y[-1]]]))
    return np.array([x_range[0] - 1.0, x_range[1] + 1.0]), np.zeros(2)


def _model_of(entry: Entry) -> Any:
    """The 5-link geometry a run was simulated with (only the lengths matter here)."""
    from bipedcli.models.biped import five_link

    robot = entry.spec.get("robot") or {}
    return five_link(preset=str(robot.get("preset", "table_2_3")), actuation="full")


def run_points(entry: Entry) -> np.ndarray | None:
    """World positions of the six named points per sample, (N, 6, 2) [m]; None for templates.

    The stored ``points`` when the run has them, else the model's points of the stored
    pinned state ``x`` shifted to the stored stance-foot position.
    """
    if "points" in entry.arrays:
        names = list(entry.meta.get("point_names", POINTS))
        pts = entry.array("points")
        return pts[:, [names.index(n) for n in POINTS], :]
    if "x" not in entry.arrays or "stance" not in entry.arrays:
        return None
    if entry.unit("x").split(",")[0].strip() != "rad":
        return None  # a template's state
    model = _model_of(entry)
    x = entry.array("x")
    st = entry.array("stance")
    st_x = st[:, 0] if st.ndim == 2 else st
    st_y = st[:, 1] if st.ndim == 2 else np.zeros_like(st_x)
    out = np.empty((len(x), len(POINTS), 2))
    for k in range(len(x)):
        p = model.points(x[k, :model.n_q])
        out[k] = [p[n] for n in POINTS]
    out[:, :, 0] += st_x[:, None]
    out[:, :, 1] += st_y[:, None]
    return out


def has_springs(entry: Entry) -> bool:
    """Whether the run's or gait's model has biarticular springs."""
    if entry.kind == "gait":
        return bool(entry.spec.get("model", {}).get("biarticular"))
    robot = entry.spec.get("robot") or {}
    if robot.get("biarticular") or entry.subkind == "vs-ba" or entry.spec.get("springs"):
        return True
    if "p_model" in entry.arrays and entry.unit("p_model").startswith("Nm"):
        return float(entry.array("p_model")[0]) > 0.0
    return False


def points_dict(row: np.ndarray) -> dict[str, np.ndarray]:
    """(6, 2) array of :data:`POINTS` -> name -> (2,)."""
    return {n: row[i] for i, n in enumerate(POINTS)}
