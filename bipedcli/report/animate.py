"""Animations of stored runs (``bipedcli report animate RUN -o walk.gif``).

Each frame is one stored sample of the run (the 1 kHz series, no re-simulation and no
interpolation): frame k shows the sample nearest ``t0 + k * speed / fps``, so the animation
plays in real time at ``speed = 1``. Drawn: the terrain profile, the robot (stance leg and
swing leg in two colours, biarticular springs as zig-zags; a template: its leg springs and
main mass), a time stamp, and each push as an arrow at the hip while it acts. The view
follows the hip. GIF through Pillow (matplotlib's dependency); MP4 only where ``ffmpeg`` is
on the PATH.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError, LibraryError
from bipedcli.report.plots import pyplot
from bipedcli.store import Entry

#: Animation formats: GIF always, MP4 with ffmpeg.
ANIMATION_FORMATS = (".gif", ".mp4")


def check_animation_output(path: Path) -> None:
    """Refuse an unknown format, a missing folder, or MP4 without ffmpeg (exit 2)."""
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise InputError(f"animation file {str(path)!r}: unknown format {suffix or '(none)'!r};"
                         f" allowed: {', '.join(ANIMATION_FORMATS)}")
    if not path.parent.exists():
        raise InputError(f"animation file {str(path)!r}: folder {str(path.parent)!r} does not "
                         "exist")
    if suffix == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise InputError(f"animation file {str(path)!r}: .mp4 needs ffmpeg on the PATH "
                             "(not found); write a .gif instead")


def frame_indices(t: np.ndarray, t0: float, t1: float, speed: float, fps: float
                  ) -> np.ndarray:
    """Stored-sample index of each frame: the sample nearest ``t0 + k speed / fps`` [s]."""
    n = int(np.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    times = t0 + np.arange(n) * speed / fps
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    closer = np.abs(t[prev] - times) < np.abs(t[idx] - times)
    return np.where(closer, prev, idx)


def animate_run(entry: Entry, path: Path, speed: float = 1.0, fps: float = 25.0,
                window: str | None = None, dpi: int = 90, style: str = "default",
                progress: Callable[[int, int], Any] | None = None) -> dict[str, Any]:
    """Write an animation of a run entry.

    Parameters
    ----------
    entry : Entry
        A ``run`` entry (5-link or template).
    path : Path
        ``.gif`` or ``.mp4`` (with ffmpeg).
    speed : float
        Playback speed, 1 = real time (0.05-20).
    fps : float
        Frames per second of the file (1-60).
    window : str, optional
        ``t0:t1`` [s]: only this part.
    dpi : int
        Resolution [dots per inch] of the 5.6 x 4.0 in frame.
    style : str
        ``--style`` (see :func:`bipedcli.report.plots.style_params`).
    progress : callable, optional
        ``progress(frame, n_frames)`` per frame written.

    Returns
    -------
    dict
        ``file``, ``frames``, ``fps``, ``speed``, ``t0``, ``t1`` [s], ``duration`` [s] of the
        animation.
    """
    from matplotlib import animation

    from bipedcli.report.run_plots import _TEMPLATES, parse_window, run_title
    from bipedcli.report.stick import (
        SlipArtist,
        WalkerArtist,
        draw_terrain,
        has_springs,
        points_dict,
        run_points,
        run_terrain,
    )

    if entry.kind != "run":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}/{entry.subkind}; "
                         "animations are of runs")
    if not 0.05 <= speed <= 20.0:
        raise InputError(f"--speed {speed!r} out of range; allowed 0.05-20 (1 = real time)")
    if not 1.0 <= fps <= 60.0:
        raise InputError(f"--fps {fps!r} out of range; allowed 1-60")
    if not 30 <= dpi <= 300:
        raise InputError(f"--dpi {dpi!r} out of range; allowed 30-300")
    path = Path(path)
    check_animation_output(path)
    t = entry.array("t")
    t0, t1 = parse_window(window, float(t[-1]))
    template = entry.subkind in _TEMPLATES and "main_mass" in entry.arrays
    pts = None if template else run_points(entry)
    if pts is None and not template:
        raise InputError(f"run {entry.id[:12]} ({entry.subkind}) stores no positions to "
                         "animate")
    idx = frame_indices(t, t0, t1, speed, fps)
    plt = pyplot(style)
    fig, ax = plt.subplots(figsize=(5.6, 4.0))
    if template:
        mass, sw = entry.array("main_mass"), entry.array("swing_foot")
        st, ph = entry.array("stance"), entry.array("phase")
        hip_x, top = mass[:, 0], float(np.nanmax(mass[:, 1]))
        art: Any = SlipArtist(ax)
        xs = np.concatenate([mass[:, 0], sw[:, 0]])
    else:
        hip_x, top = pts[:, 2, 0], float(pts[:, :, 1].max())
        art = WalkerArtist(ax, springs=has_springs(entry))
        xs = pts[:, :, 0].ravel()
    lo, hi = float(np.nanmin(xs)) - 1.5, float(np.nanmax(xs)) + 1.5
    tx, ty = run_terrain(entry, (lo, hi))
    draw_terrain(ax, tx, ty, (lo, hi))
    span = 1.4
    ax.set_aspect("equal")
    ax.set_ylim(min(float(np.min(ty)), 0.0) - 0.15, top + 0.2)
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("y [m]")
    import textwrap

    ax.set_title("\n".join(textwrap.wrap(run_title(entry), 80)), fontsize=7)
    stamp = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top", fontsize=8,
                    family="monospace")
    arrow = ax.annotate("", xy=(0, 0), xytext=(0, 0), visible=False,
                        arrowprops={"arrowstyle": "->", "color": "C3", "lw": 2})
    pushes = entry.spec.get("pushes", [])
    fig.tight_layout()

    def draw(k: int) -> list[Any]:
        i = int(idx[k])
        if template:
            changed = art.set(mass[i], float(st[i]), sw[i], bool(ph[i] > 0.5))
            hip = mass[i]
        else:
            changed = art.set(points_dict(pts[i]))
            hip = pts[i, 2]
        ax.set_xlim(float(hip_x[i]) - span, float(hip_x[i]) + span)
        stamp.set_text(f"t = {t[i]:6.3f} s  (x{speed:g})")
        active = [p for p in pushes if p["t0"] <= t[i] <= p["t1"]]
        if active:
            f = np.array([sum(p["fx"] for p in active), sum(p["fy"] for p in active)], float)
            d = 0.35 * f / max(np.hypot(*f), 1e-9)
            arrow.xy, arrow.xyann = tuple(hip), tuple(hip - d)
            arrow.set_visible(True)
        else:
            arrow.set_visible(False)
        return [*changed, stamp, arrow]

    anim = animation.FuncAnimation(fig, draw, frames=len(idx), blit=False)
    if path.suffix.lower() == ".gif":
        writer: Any = animation.PillowWriter(fps=fps)
    else:
        writer = animation.FFMpegWriter(fps=fps)
    try:
        anim.save(str(path), writer=writer, dpi=dpi,
                  progress_callback=(lambda i, n: progress(i + 1, n)) if progress else None)
    except OSError as exc:
        raise LibraryError(f"cannot write animation {str(path)!r}: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return {"file": str(path), "frames": len(idx), "fps": fps, "speed": speed, "t0": t0,
            "t1": t1, "duration": len(idx) / fps}


__all__ = ["ANIMATION_FORMATS", "animate_run", "check_animation_output", "frame_indices"]
