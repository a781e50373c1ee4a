"""Disturbance maps (thesis Fig. 3.11): which pushes ``(fx, fy)`` a closed-loop gait survives.

One mechanism for every simulation ``bipedcli simulate`` has. A push map takes a *base
request* -- a :class:`bipedcli.simulate.runs.RunRequest` (5-link ``phase``/``ffpd`` runs and
``task-fl`` runs, any controller :func:`bipedcli.simulate.runs.simulate_run` dispatches) or a
:class:`bipedcli.simulate.template.TemplateRequest` (SLIP-SL / VSLIP-SL template runs) -- and a
grid of forces. Each grid point is the base request with one more push
``t0:t1:fx:fy`` (the push window, hip / main-mass push as in ``--push``), simulated by the
ordinary run function, so

* every grid point is computed by the ordinary run function with the cache key a single
  ``bipedcli simulate ... --push t0:t1:fx:fy`` has (its id is the point's ``run`` id in the
  map); already stored runs are read back. By default the points' runs are *not* stored
  (a 15 s 5-link run is about 4.5 MB, a 13 x 13 map would add 0.8 GB); with
  ``keep_runs`` (``--keep-runs``) each is stored as a ``run`` entry, so a map that was
  interrupted resumes where it stopped, a finer grid re-uses the points of a coarser one,
  and the single run asked afterwards is read back;
* the map itself is a ``sweep`` entry (subkind ``push-map``) whose canonical spec is the base
  run's canonical spec (kind, subkind, spec) plus the grid and the window; asking the same map
  again reads it back without simulating.

Outcome of a point: ``survived`` (run status ``ok``: walked to the end of the run), ``fell``
(status ``fell``; fall time [s] and reason recorded) or ``failed`` (the integrator could not go
on; the map's status is then ``partial``).

Points can be simulated in parallel on local processes (``workers > 1``) or a Dask cluster,
through :mod:`bipedcli.analysis.executors`; each worker opens the same library folder and
stores its runs there (library writes are atomic and locked per key), and the results are
assembled by grid index, so they are identical to a serial map.
"""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.analysis.executors import ExecutorSpec, executor_spec, open_executor
from bipedcli.errors import InputError, LibraryError
from bipedcli.ranges import grid_value
from bipedcli.simulate.pushes import Push
from bipedcli.store import Entry, Library, open_library

#: Most grid points a map may have.
MAX_POINTS = 2000
#: Default push window of 5-link runs (thesis section 3.3.2: 10.0-10.1 s) [s].
WINDOW_5LINK = (10.0, 10.1)
#: Default push window of template runs (thesis section 3.3.1: 2.0-2.1 s) [s].
WINDOW_TEMPLATE = (2.0, 2.1)
#: Time a map's runs go on after the push window when ``--duration`` is not given [s].
RECOVERY_TIME = 5.0
#: Outcome codes of the ``outcome`` dataset.
SURVIVED, FELL, FAILED = 1, 0, -1
_AXIS_RE = re.compile(r"^\s*(fx|fy)\s*=\s*(.+?)\s*$")


@dataclass(frozen=True)
class Axis:
    """One axis of a push grid: ``start:stop:step`` [N], both ends included.

    Attributes
    ----------
    name : str
        ``fx`` (horizontal, positive forward) or ``fy`` (vertical, positive up).
    start, stop, step : float
        First value, last value (included when on the grid) and spacing, N.
    """

    name: str
    start: float
    stop: float
    step: float

    @property
    def count(self) -> int:
        """Number of values (computed without building them)."""
        if self.step == 0.0:
            return 1
        return math.floor((self.stop - self.start) / self.step + 1e-9) + 1

    @property
    def values(self) -> tuple[float, ...]:
        """The grid values, N (ascending)."""
        if self.step == 0.0:
            return (self.start,)
        return tuple(grid_value(self.start + i * self.step) for i in range(self.count))

    def describe(self) -> dict[str, float]:
        """Canonical JSON-able form."""
        return {"start": self.start, "stop": self.stop, "step": self.step}


@dataclass(frozen=True)
class PushGrid:
    """A grid of push forces ``fx x fy`` [N].

    Attributes
    ----------
    fx, fy : Axis
        The axes (an axis not given on the command line is the single value 0 N).
    """

    fx: Axis
    fy: Axis

    @property
    def shape(self) -> tuple[int, int]:
        """``(len(fy), len(fx))``: rows are fy, columns fx."""
        return self.fy.count, self.fx.count

    @property
    def size(self) -> int:
        """Number of grid points."""
        return self.shape[0] * self.shape[1]

    def points(self) -> list[tuple[int, int, float, float]]:
        """``(i_fy, j_fx, fx, fy)`` of every point, row-major (fy outer) [-, -, N, N]."""
        return [(i, j, fx, fy) for i, fy in enumerate(self.fy.values)
                for j, fx in enumerate(self.fx.values)]

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form."""
        return {"fx": self.fx.describe(), "fy": self.fy.describe()}


def _number(text: str, what: str, grid: str, option: str = "--push-grid") -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{option} {grid!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{option} {grid!r}: {what} {text!r} must be finite")
    return v


def parse_push_grid(text: str, max_points: int = MAX_POINTS,
                    option: str = "--push-grid") -> PushGrid:
    """Parse ``fx=A:B:S,fy=C:D:S`` [N].

    Each axis is ``start:stop:step`` (step > 0, stop >= start, stop included when on the grid)
    or a single value ``fx=V``; an axis left out is the single value 0 N.

    Parameters
    ----------
    text : str
        The ``--push-grid`` value, e.g. ``"fx=-150:150:25,fy=-150:150:25"``.
    max_points : int
        Largest number of grid points allowed.
    option : str
        The option named in error messages (``--push-grid``, ``--grid``).

    Returns
    -------
    PushGrid

    Raises
    ------
    InputError
        Malformed text, a step of 0 or below, an empty axis, more than ``max_points`` points.
    """
    form = "use fx=START:STOP:STEP,fy=START:STOP:STEP [N]"
    parts = [p for p in str(text).split(",")]
    if not str(text).strip() or any(not p.strip() for p in parts):
        raise InputError(f"{option} {text!r} is malformed; {form}")
    axes: dict[str, Axis] = {}
    for part in parts:
        m = _AXIS_RE.match(part)
        if m is None:
            raise InputError(f"{option} {text!r}: {part.strip()!r} is not fx=... or fy=...; "
                             f"{form}")
        name, rng = m.group(1), m.group(2)
        if name in axes:
            raise InputError(f"{option} {text!r}: {name} is given twice")
        bits = rng.split(":")
        if len(bits) == 1:
            v = _number(bits[0], name, text, option)
            axes[name] = Axis(name, v, v, 0.0)
            continue
        if len(bits) != 3:
            raise InputError(f"{option} {text!r}: {name}={rng} must be START:STOP:STEP; "
                             f"{form}")
        a, b, s = (_number(x, name, text, option) for x in bits)
        if not s > 0:
            raise InputError(f"{option} {text!r}: {name} step {bits[2]} must be > 0 N")
        if b < a:
            raise InputError(f"{option} {text!r}: {name}={rng} is empty (stop < start)")
        axes[name] = Axis(name, a, b, s)
    grid = PushGrid(axes.get("fx", Axis("fx", 0.0, 0.0, 0.0)),
                    axes.get("fy", Axis("fy", 0.0, 0.0, 0.0)))
    if grid.size > max_points:
        raise InputError(f"{option} {text!r} has {grid.size} points "
                         f"({grid.shape[1]} fx x {grid.shape[0]} fy); at most {max_points}")
    return grid


def parse_push_window(text: str, option: str = "--push-window") -> tuple[float, float]:
    """Parse ``--push-window t0:t1`` [s] (0 <= t0 < t1).

    Parameters
    ----------
    text : str
        E.g. ``"10.0:10.1"``.
    option : str
        The option named in error messages (``--push-window``, ``--window``).

    Returns
    -------
    tuple of float
        ``(t0, t1)``, s.
    """
    bits = str(text).split(":")
    try:
        if len(bits) != 2:
            raise ValueError
        t0, t1 = float(bits[0]), float(bits[1])
    except ValueError:
        raise InputError(f"{option} {text!r} must be t0:t1 (two numbers, s)") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
        raise InputError(f"{option} {text!r} must satisfy 0 <= t0 < t1 (s)")
    return t0, t1


# ------------------------------------------------------------------ request adapters
def is_template(req: Any) -> bool:
    """Whether a base request is a template (SLIP-SL / VSLIP-SL) run."""
    from bipedcli.simulate.template import TemplateRequest

    return isinstance(req, TemplateRequest)


def default_window(req: Any) -> tuple[float, float]:
    """The thesis's push window for a request: 2.0-2.1 s for template runs, else 10.0-10.1 s."""
    return WINDOW_TEMPLATE if is_template(req) else WINDOW_5LINK


def with_push(req: Any, push: str) -> Any:
    """The request with one more push ``t0:t1:fx:fy`` (frozen dataclasses: a copy)."""
    return replace(req, pushes=(*req.pushes, push))


class _KeyCaptured(BaseException):
    """Raised by :class:`_KeyProbe` to stop a run function at its cache lookup."""

    def __init__(self, kind: str, subkind: str, spec: dict[str, Any]) -> None:
        super().__init__(kind, subkind)
        self.key = (kind, subkind, spec)


class _KeyProbe:
    """A library stand-in that records the key of ``get_or_compute`` and stops there.

    Every other attribute is the wrapped library's, so a run function validates its request
    and resolves its gait exactly as in a real run, then stops before simulating or writing.
    """

    def __init__(self, library: Library) -> None:
        self._library = library

    def __getattr__(self, name: str) -> Any:
        return getattr(self._library, name)

    def get_or_compute(self, kind: str, subkind: str, spec: Any, compute: Any,
                       force: bool = False, **_: Any) -> tuple[Entry, bool]:
        raise _KeyCaptured(kind, subkind, dict(spec))


class _NoStore:
    """A library stand-in that reads back stored runs but does not store new ones.

    ``get_or_compute`` returns a stored entry of the key if there is one (unless ``force``),
    else the run's outcome record (:mod:`bipedcli.analysis.outcomes`: status, metrics, no
    time series) if an earlier grid finished it, else computes the entry, records its
    outcome (so an interrupted grid resumes) and returns it (with its id) without storing
    the entry.
    """

    def __init__(self, library: Library) -> None:
        self._library = library

    def __getattr__(self, name: str) -> Any:
        return getattr(self._library, name)

    def get_or_compute(self, kind: str, subkind: str, spec: Any, compute: Callable[[], Entry],
                       force: bool = False, **_: Any) -> tuple[Entry, bool]:
        from bipedcli.analysis.outcomes import read_outcome, write_outcome
        from bipedcli.store import entry_id

        root = self._library.path
        eid = entry_id(kind, subkind, spec)
        if not force:
            found = self._library.find(kind, subkind, spec)
            if found is not None:
                return found, True
            recorded = read_outcome(root, eid)
            if recorded is not None:
                return recorded, True
        t0, c0 = time.perf_counter(), time.process_time()
        entry = compute()
        entry.id = entry.compute_id()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        with contextlib.suppress(LibraryError):  # a read-only library: nothing recorded
            self._library.user.ensure()
            write_outcome(root, entry, wall, cpu)
        return entry, False


def point_library(library: Library, keep_runs: bool) -> Any:
    """The library the grid points' runs use: the real one (``keep_runs``) or a no-store view."""
    return library if keep_runs else _NoStore(library)


def base_key(req: Any, library: Library) -> tuple[str, str, dict[str, Any]]:
    """Validate a base request and return the cache key of the run it would produce.

    Generic over every simulation: the ordinary run function (:func:`run_request`) is called
    with a library stand-in that stops it at its ``get_or_compute`` call, so whatever the
    run function puts in its canonical spec (resolved gait ids, controller settings, a CSV
    terrain's digest, ...) is the map's base spec. Nothing is simulated or written.

    Parameters
    ----------
    req : RunRequest or TemplateRequest
        The base request (without the grid push).
    library : Library
        Where the gait is looked up.

    Returns
    -------
    tuple of (str, str, dict)
        ``(kind, subkind, spec)`` of the run entry the base request would produce.

    Raises
    ------
    InputError, NotFoundError
        What the run itself would raise (bad options, unknown gait).
    """
    try:
        run_request(req, _KeyProbe(library))  # type: ignore[arg-type]
    except _KeyCaptured as cap:
        return cap.key
    raise RuntimeError("the run function returned without a library lookup")


def run_request(req: Any, library: Library, force: bool = False) -> tuple[Entry, bool]:
    """Simulate (or read back) one run through its run type
    (:func:`bipedcli.simulate.run_types.simulate_request`)."""
    from bipedcli.simulate.run_types import simulate_request

    return simulate_request(req, library, force=force)


def point_row(entry: Entry, cached: bool) -> dict[str, Any]:
    """The result row of a grid point from its run entry."""
    outcome = {"ok": "survived", "fell": "fell"}.get(entry.status, "failed")
    m = entry.metrics
    return {"run": entry.id, "outcome": outcome, "fall_time": m.get("fall_time"),
            "fall_reason": m.get("fall_reason") if outcome == "fell"
            else (entry.solver.get("reason") if outcome == "failed" else None),
            "t_end": m.get("t_end"), "cached": cached}


def _worker(args: tuple[str, Any, bool, bool]) -> dict[str, Any]:
    """One grid point in a worker process: open the library, run, return its row."""
    root, req, force, keep_runs = args
    lib = point_library(open_library(Path(root)), keep_runs)
    entry, cached = run_request(req, lib, force=force)
    return point_row(entry, cached)


# ------------------------------------------------------------------ the map
@dataclass
class PushMapResult:
    """A computed push map (also what a stored ``push-map`` entry is read back as).

    Attributes
    ----------
    entry : Entry
        The ``sweep`` entry.
    cached : bool
        Whether the map came from the library.
    simulated : int
        Grid points simulated by this call (0 for a cached map).
    """

    entry: Entry
    cached: bool
    simulated: int = 0


def push_map(base: Any, grid: PushGrid, window: tuple[float, float], library: Library, *,
             workers: int = 1, force: bool = False, keep_runs: bool = False,
             progress: Callable[[int, int], Any] | None = None,
             executor: ExecutorSpec | None = None) -> PushMapResult:
    """Compute (or read back) the push map of a base request.

    Parameters
    ----------
    base : RunRequest or TemplateRequest
        The run every grid point starts from (its own ``pushes`` act in every point).
    grid : PushGrid
        Push forces, N.
    window : tuple of float
        Push window ``(t0, t1)``, s; must end before the run's duration.
    library : Library
        Where gaits are read and the runs and the map stored.
    workers : int
        Local processes (1: in this process); ignored when ``executor`` is given.
    force : bool
        Re-simulate every point and recompute the map.
    keep_runs : bool
        Store every point's run as a ``run`` entry (resumable, inspectable; a 15 s 5-link
        run is about 4.5 MB). Without it only the map is stored; stored runs of the same
        points are read back either way. Not part of the map's key.
    progress : callable, optional
        ``progress(done, total)`` after each grid point.
    executor : ExecutorSpec, optional
        Where the points run (:mod:`bipedcli.analysis.executors`); default local processes
        with ``workers``. Not part of the map's key (results are identical).

    Returns
    -------
    PushMapResult

    Raises
    ------
    InputError
        Bad base request, a window not ending before the duration, ``workers < 1``.
    """
    if executor is None:
        executor = executor_spec("processes", workers)
    t0, t1 = window
    Push(t0, t1, 0.0, 0.0)  # validates the window
    if not float(base.duration) > t1:
        raise InputError(f"--duration {base.duration:g} s must be longer than the push window "
                         f"end {t1:g} s (e.g. --duration {t1 + RECOVERY_TIME:g})")
    run_kind, run_subkind, run_spec = base_key(base, library)
    # a point request too: a run type without pushes refuses here, before anything is run
    base_key(with_push(base, f"{t0!r}:{t1!r}:0.0:0.0"), library)
    spec = {
        "base": {"kind": run_kind, "subkind": run_subkind, "spec": run_spec},
        "grid": grid.describe(),
        "window": {"t0": float(t0), "t1": float(t1)},
        "push_point": "as --push (5-link: hip; template: main mass / CoM)",
    }
    counter = {"simulated": 0}

    def compute() -> Entry:
        t_start = time.perf_counter()
        pts = grid.points()
        reqs = [with_push(base, f"{t0!r}:{t1!r}:{fx!r}:{fy!r}") for _, _, fx, fy in pts]
        root = str(library.path)
        with open_executor(executor) as ex:
            full = ex.map(_worker, [(root, r, force, keep_runs) for r in reqs], progress)
        counter["simulated"] = sum(1 for r in full if not r["cached"])
        entry = make_entry(spec, grid, pts, full, time.perf_counter() - t_start,
                           executor.workers)
        entry.solver["keep_runs"] = keep_runs
        entry.solver.update(executor.describe())
        return entry

    entry, cached = library.get_or_compute("sweep", "push-map", spec, compute, force=force)
    return PushMapResult(entry, cached, counter["simulated"])


def make_entry(spec: dict[str, Any], grid: PushGrid, pts: list[tuple[int, int, float, float]],
               rows: list[dict[str, Any]], wall: float, workers: int) -> Entry:
    """The ``sweep`` / ``push-map`` entry of computed grid rows.

    Datasets: ``fx`` (n_fx,) N, ``fy`` (n_fy,) N, ``outcome`` (n_fy, n_fx) codes 1 survived,
    0 fell, -1 failed; ``fall_time`` (n_fy, n_fx) s, NaN where the run did not fall.
    """
    shape = grid.shape
    outcome = np.full(shape, FAILED, dtype=np.int8)
    fall_time = np.full(shape, np.nan)
    code = {"survived": SURVIVED, "fell": FELL, "failed": FAILED}
    points = []
    for (i, j, fx, fy), row in zip(pts, rows, strict=True):
        outcome[i, j] = code[row["outcome"]]
        if row["outcome"] == "fell" and row["fall_time"] is not None:
            fall_time[i, j] = float(row["fall_time"])
        points.append({"fx": fx, "fy": fy, "outcome": row["outcome"], "run": row["run"],
                       "fall_time": row["fall_time"], "fall_reason": row["fall_reason"]})
    n_ok = int(np.sum(outcome == SURVIVED))
    n_failed = int(np.sum(outcome == FAILED))
    area = n_ok * (grid.fx.step or 1.0) * (grid.fy.step or 1.0)
    metrics = {"n_points": grid.size, "n_fx": shape[1], "n_fy": shape[0],
               "n_survived": n_ok, "n_fell": int(np.sum(outcome == FELL)),
               "n_failed": n_failed, "survived_fraction": n_ok / grid.size,
               "survived_area": float(area)}
    solver = {"wall_time_s": wall, "workers": workers,
              "simulated": sum(1 for r in rows if not r["cached"])}
    arrays = {"fx": (np.asarray(grid.fx.values, dtype=float), "N"),
              "fy": (np.asarray(grid.fy.values, dtype=float), "N"),
              "outcome": (outcome, "1"),
              "fall_time": (fall_time, "s")}
    meta = {"points": points, "outcome_codes": {"survived": SURVIVED, "fell": FELL,
                                                "failed": FAILED},
            "layout": "outcome[i, j] and fall_time[i, j]: fy[i], fx[j]",
            "units": "fx, fy: N; fall_time: s; survived_area: N^2 (survived points x step "
                     "area)"}
    return Entry(kind="sweep", subkind="push-map", spec=spec,
                 status="partial" if n_failed else "ok", metrics=metrics, solver=solver,
                 meta=meta, arrays=arrays)


__all__ = ["FAILED", "FELL", "MAX_POINTS", "RECOVERY_TIME", "SURVIVED", "WINDOW_5LINK",
           "WINDOW_TEMPLATE", "Axis", "PushGrid", "PushMapResult", "base_key",
           "default_window", "is_template", "make_entry", "parse_push_grid",
           "parse_push_window", "point_row", "push_map", "run_request", "with_push"]
