"""Search for the chapter 7 gait (section 7.3): which VSLIP-SL template gait the claim holds on.

Section 7.3 claims that the Table 7.1 robot under the chapter 7 controller walks, recovers
from a push ``[-100, 0]`` N "at the 10 second mark", and falls under the same push when the
variable stiffness controller is off. The thesis does not say which VSLIP-SL gait it used
(docs/vsba.md), and the outcome depends strongly on it, so this module maps the claim over
template gaits:

* gaits: ``optimize slipsl --avg-speed V --set step_length_max=L`` for every speed ``V``
  [m/s] and step-length bound ``L`` [m] of the grid (ordinary gait entries, read back when
  stored; an infeasible or failed optimization is a grid point without a gait);
* for every gait and push start ``t0`` [s] (the push timing within the step): two ordinary
  ``--controller vs-ba`` runs with the push ``t0:t0+length:fx:fy``, with and without the
  stiffness controller, everything else at the ``--controller vs-ba`` defaults (the thesis's
  controller) unless the base settings say otherwise;
* a point *agrees* with the claim when the run with stiffness control walks the duration and
  the run without it falls after the push starts; ``off falls before the push`` is reported
  apart (the gait is then not one the stiffness controller rescues from the push).

The map is a ``sweep`` entry (subkind ``vsba-gait-search``) whose key is the grid and the base
run settings; the runs are ordinary run entries (stored with ``keep_runs``, the default, so a
search resumes and the shipped gait's runs are read back by ``bipedcli simulate``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.analysis.executors import ExecutorSpec, executor_spec, open_executor
from bipedcli.analysis.pushmap import point_library, point_row, run_request
from bipedcli.errors import InputError, OutOfReachError
from bipedcli.store import Entry, Library, open_library

SUBKIND = "vsba-gait-search"
#: Point codes of the ``outcome`` dataset.
OUT_OF_REACH, NO_GAIT, ON_FELL, BOTH_WALK, OFF_FELL_EARLY, AGREES = -2, -1, 0, 1, 2, 3
CODES = {"out of reach": OUT_OF_REACH, "no gait": NO_GAIT, "on fell": ON_FELL,
         "both walk": BOTH_WALK, "off fell before the push": OFF_FELL_EARLY, "agrees": AGREES}


@dataclass(frozen=True)
class GaitSearchGrid:
    """The grid of the search (SI units).

    Attributes
    ----------
    speeds : tuple of float
        Template average speeds ``--avg-speed`` [m/s].
    step_lengths : tuple of float
        Step-length bounds ``--set step_length_max`` [m].
    push_times : tuple of float
        Push start times [s] (the claim: 10.0).
    force : tuple of float
        Push ``(fx, fy)`` [N] at the hip (the claim: ``(-100, 0)``).
    push_length : float
        Push duration [s] (not stated in chapter 7; 0.1 s as the chapter 3 push).
    duration : float
        Run duration [s] (the claim's runs: 12 s).
    settings : dict
        Base ``RunRequest`` fields of the vs-ba runs (default: none, the controller's
        defaults), e.g. ``{"stiffness_law": "literal"}``.
    """

    speeds: tuple[float, ...]
    step_lengths: tuple[float, ...]
    push_times: tuple[float, ...] = (10.0,)
    force: tuple[float, float] = (-100.0, 0.0)
    push_length: float = 0.1
    duration: float = 12.0
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, vals, lo in (("speeds", self.speeds, 0.0),
                               ("step_lengths", self.step_lengths, 0.0)):
            if not vals or any(not (np.isfinite(v) and v > lo) for v in vals):
                raise InputError(f"{name} {vals!r}: give one or more numbers > {lo:g}")
        if not self.push_times or any(
                not (np.isfinite(t) and t >= 0 and t + self.push_length < self.duration)
                for t in self.push_times):
            raise InputError(f"push times {self.push_times!r} must be >= 0 s and end before "
                             f"the duration {self.duration:g} s")
        if not (np.isfinite(self.push_length) and self.push_length > 0):
            raise InputError(f"push length {self.push_length!r} must be > 0 s")

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(n_speeds, n_step_lengths, n_push_times)``."""
        return len(self.speeds), len(self.step_lengths), len(self.push_times)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (part of the map's key)."""
        return {"speeds": [float(v) for v in self.speeds],
                "step_lengths": [float(v) for v in self.step_lengths],
                "push_times": [float(v) for v in self.push_times],
                "force": [float(v) for v in self.force],
                "push_length": float(self.push_length), "duration": float(self.duration),
                "settings": dict(sorted(self.settings.items()))}


def gait_request(speed: float, step_length: float) -> Any:
    """The SLIP-SL optimization of one grid gait (``--avg-speed V --set step_length_max=L``)."""
    from bipedcli.optimize.slipsl.runner import SlipslRequest

    return SlipslRequest(target="avg_speed", value=float(speed),
                         overrides={"step_length_max": repr(float(step_length))})


def run_requests(gait: str, grid: GaitSearchGrid, t0: float) -> tuple[Any, Any]:
    """The pushed vs-ba runs of one point: with and without stiffness control."""
    from bipedcli.simulate.runs import RunRequest

    push = f"{t0!r}:{t0 + grid.push_length!r}:{grid.force[0]!r}:{grid.force[1]!r}"
    on = RunRequest(gait=gait, controller="vs-ba", duration=grid.duration, pushes=(push,),
                    **grid.settings)
    return on, replace(on, stiffness_control=False)


def _worker(args: tuple[str, Any, bool, bool]) -> dict[str, Any]:
    root, req, force, keep_runs = args
    lib = point_library(open_library(Path(root)), keep_runs)
    try:
        entry, cached = run_request(req, lib, force=force)
    except OutOfReachError as exc:  # the gait, not the run: a point of the map, no entry
        return {"run": None, "outcome": "out of reach", "fall_time": None,
                "fall_reason": str(exc), "t_end": 0.0, "cached": False}
    row = point_row(entry, cached)
    m = entry.metrics
    row.update({k: m.get(k) for k in ("steps", "avg_speed", "stiffness_min", "stiffness_max",
                                      "stance_pull_time", "min_stance_normal_force")})
    return row


def classify(on: dict[str, Any], off: dict[str, Any], t0: float) -> str:
    """The point's outcome (keys of :data:`CODES`) from its two run rows."""
    if "out of reach" in (on["outcome"], off["outcome"]):
        return "out of reach"
    if on["outcome"] != "survived":
        return "on fell"
    if off["outcome"] == "survived":
        return "both walk"
    ft = off.get("fall_time")
    return "off fell before the push" if ft is not None and ft < t0 else "agrees"


@dataclass
class GaitSearchResult:
    """A computed search (or one read back).

    Attributes
    ----------
    entry : Entry
        The ``sweep`` / ``vsba-gait-search`` entry.
    cached : bool
        Whether it came from the library.
    """

    entry: Entry
    cached: bool


def search(grid: GaitSearchGrid, library: Library, *, workers: int = 1, force: bool = False,
           keep_runs: bool = True, executor: ExecutorSpec | None = None,
           progress: Callable[[int, int], Any] | None = None) -> GaitSearchResult:
    """Compute (or read back) the chapter 7 gait search.

    Parameters
    ----------
    grid : GaitSearchGrid
        Gaits, pushes and the base run settings.
    library : Library
        Where gaits and runs are read and stored.
    workers : int
        Local processes for the runs (the gait optimizations run in this process).
    force : bool
        Recompute the map and re-simulate its runs (gaits are read back).
    keep_runs : bool
        Store every run entry (default; resumable). Not part of the key.
    executor : ExecutorSpec, optional
        Default local processes with ``workers``.
    progress : callable, optional
        ``progress(done, total)`` after each run.

    Returns
    -------
    GaitSearchResult
    """
    from bipedcli.optimize.slipsl.runner import optimize_slipsl

    ex = executor or executor_spec("processes", workers)
    spec = {"grid": grid.describe(), "controller": "vs-ba",
            "gaits": "optimize slipsl --avg-speed V --set step_length_max=L"}

    def compute() -> Entry:
        t_start = time.perf_counter()
        nv, nl, nt = grid.shape
        gaits: dict[tuple[int, int], str | None] = {}
        gait_rows = []
        for i, v in enumerate(grid.speeds):
            for j, L in enumerate(grid.step_lengths):
                g, _ = optimize_slipsl(gait_request(v, L), library)
                ok = g.status == "ok"
                gaits[i, j] = g.id if ok else None
                gait_rows.append({"speed": v, "step_length_max": L, "gait": g.id,
                                  "status": g.status,
                                  "step_length": g.metrics.get("step_length"),
                                  "t_ss": g.metrics.get("t_ss"),
                                  "t_ds": g.metrics.get("t_ds")})
        tasks, where = [], []
        # from the middle of the grid outwards (the middle gaits first: an interrupted search
        # has stored the runs most likely to matter; the map is assembled by index)
        ci, cj = (nv - 1) / 2, (nl - 1) / 2
        order = sorted(gaits, key=lambda ij: (abs(ij[0] - ci) + abs(ij[1] - cj), ij))
        for i, j in order:
            gid = gaits[i, j]
            if gid is None:
                continue
            for k, t0 in enumerate(grid.push_times):
                for r in run_requests(gid, grid, t0):
                    tasks.append((str(library.path), r, force, keep_runs))
                    where.append((i, j, k))
        with open_executor(ex) as pool:
            rows = pool.map(_worker, tasks, progress)
        outcome = np.full((nv, nl, nt), NO_GAIT, dtype=np.int8)
        ft_on = np.full((nv, nl, nt), np.nan)
        ft_off = np.full((nv, nl, nt), np.nan)
        points = []
        for n in range(0, len(rows), 2):
            i, j, k = where[n]
            on, off = rows[n], rows[n + 1]
            what = classify(on, off, grid.push_times[k])
            outcome[i, j, k] = CODES[what]
            for arr, row in ((ft_on, on), (ft_off, off)):
                if row["outcome"] == "fell" and row["fall_time"] is not None:
                    arr[i, j, k] = float(row["fall_time"])
            points.append({"speed": grid.speeds[i], "step_length_max": grid.step_lengths[j],
                           "push_t0": grid.push_times[k], "gait": gaits[i, j],
                           "outcome": what, "on": on, "off": off})
        n_ok = int(np.sum(outcome == AGREES))
        metrics = {"n_points": int(outcome.size), "n_agrees": n_ok,
                   "n_no_gait": int(np.sum(outcome == NO_GAIT)),
                   "n_out_of_reach": int(np.sum(outcome == OUT_OF_REACH)),
                   "n_on_fell": int(np.sum(outcome == ON_FELL)),
                   "n_both_walk": int(np.sum(outcome == BOTH_WALK)),
                   "n_off_fell_early": int(np.sum(outcome == OFF_FELL_EARLY))}
        best = _best(points)
        if best is not None:
            metrics["best_gait"] = best["gait"]
        arrays = {"speed": (np.asarray(grid.speeds, float), "m/s"),
                  "step_length_max": (np.asarray(grid.step_lengths, float), "m"),
                  "push_t0": (np.asarray(grid.push_times, float), "s"),
                  "outcome": (outcome, "1"), "fall_time_on": (ft_on, "s"),
                  "fall_time_off": (ft_off, "s")}
        meta = {"points": points, "gaits": gait_rows, "outcome_codes": CODES,
                "best": best,
                "layout": "outcome[i, j, k]: speed[i], step_length_max[j], push_t0[k]; "
                          "fall_time_on/off: NaN where the run walked"}
        entry = Entry(kind="sweep", subkind=SUBKIND, spec=spec, status="ok", metrics=metrics,
                      solver={"wall_time_s": time.perf_counter() - t_start,
                              "simulated": sum(1 for r in rows if not r["cached"]),
                              "keep_runs": keep_runs, **ex.describe()},
                      meta=meta, arrays=arrays)
        return entry

    entry, cached = library.get_or_compute("sweep", SUBKIND, spec, compute, force=force)
    return GaitSearchResult(entry, cached)


def _best(points: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The gait that agrees at the most push times (ties: the later fall without stiffness
    control is worse, so the earliest mean fall time of the off runs wins); None if none."""
    by_gait: dict[str, list[dict[str, Any]]] = {}
    for p in points:
        by_gait.setdefault(p["gait"], []).append(p)
    best, key = None, None
    for gid, pts in by_gait.items():
        n = sum(p["outcome"] == "agrees" for p in pts)
        if n == 0:
            continue
        at10 = any(p["outcome"] == "agrees" and abs(p["push_t0"] - 10.0) < 1e-9 for p in pts)
        k = (at10, n)
        if key is None or k > key:
            best, key = {"gait": gid, "speed": pts[0]["speed"],
                         "step_length_max": pts[0]["step_length_max"], "n_agrees": n,
                         "agrees_at_10s": at10}, k
    return best


def plot_search(entry: Entry, path: Path) -> Path:
    """One panel per push time: speed x step-length bound.

    The colour is how long the run with stiffness control walked (the duration: it walked);
    each cell names the outcome (:data:`CODES`) and the fall times of the runs with (``on``)
    and without (``off``) stiffness control, s, or ``walks``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v, L, t0 = entry.array("speed"), entry.array("step_length_max"), entry.array("push_t0")
    out, fon, foff = entry.array("outcome"), entry.array("fall_time_on"), entry.array(
        "fall_time_off")
    g = entry.spec["grid"]
    dur = float(g["duration"])
    walked_on = np.where(np.isnan(fon), dur, fon)
    walked_on = np.where(out < 0, np.nan, walked_on)  # no gait, out of reach
    label = {c: {"on fell": "falls with SC", "both walk": "both walk",
                 "off fell before the push": "off falls before push"}.get(n, n)
             for n, c in CODES.items()}
    nt = len(t0)
    fig, axes = plt.subplots(1, nt, figsize=(2.2 + 2.3 * len(L) * nt, 2.6 + 0.8 * len(v)),
                             squeeze=False, sharey=True, layout="constrained")
    im = None
    for k, ax in enumerate(axes[0]):
        im = ax.imshow(walked_on[:, :, k], cmap="RdYlGn", vmin=0.0, vmax=dur, origin="lower",
                       aspect="auto")
        ax.axvline(-0.5, color="k", lw=0.5)
        for i in range(len(v)):
            for j in range(len(L)):
                if out[i, j, k] < 0:
                    txt = label[int(out[i, j, k])]
                else:
                    a = "walks" if np.isnan(fon[i, j, k]) else f"{fon[i, j, k]:.2f}"
                    b = "walks" if np.isnan(foff[i, j, k]) else f"{foff[i, j, k]:.2f}"
                    txt = f"{label[int(out[i, j, k])]}\non {a}\noff {b}"
                ax.text(j, i, txt, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(L)), [f"{x:g}" for x in L])
        ax.set_xlabel("step length bound L [m]")
        if k == 0:
            ax.set_yticks(range(len(v)), [f"{x:g}" for x in v])
            ax.set_ylabel("template speed V [m/s]")
        ax.set_title(f"push at {t0[k]:g} s")
    fig.suptitle(f"Chapter 7 gait search: push {g['force']} N for {g['push_length']:g} s, "
                 f"{g['duration']:g} s runs;\non / off: fall time with / without stiffness "
                 "control [s]", fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), label="walked with stiffness control [s]",
                 shrink=0.9)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["AGREES", "BOTH_WALK", "CODES", "NO_GAIT", "OFF_FELL_EARLY", "ON_FELL",
           "OUT_OF_REACH", "SUBKIND",
           "GaitSearchGrid", "GaitSearchResult", "classify", "gait_request", "plot_search",
           "run_requests", "search"]
