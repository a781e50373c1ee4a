"""Robustness sweep of thesis section 6.4.3 (Figs. 6.10-6.12): delta-bar over spring parameters.

For every biarticular spring combination ``(r, kappa_bar)`` of a grid [-, Nm] and every
rough-terrain seed, the largest terrain amplitude ``delta_bar`` [m] (section 6.1.3) on which the
chapter 6 ``phase`` controller walks the whole run (thesis: 10 s) without falling, searched on
the grid ``delta = k * resolution``, ``k = 0..n``, ``n = floor(delta_max / resolution)``.

Reading (the thesis says "for each combination ... run the walking simulation"): the *same*
stored gait (reference trajectory, alpha table, stepping-down gait), simulated with its springs
replaced (:mod:`bipedcli.simulate.springs`); the feedback linearization of eq. 6.15 then sees
the new spring torques. ``kappa_bar = 0`` is the default model (``tau = 0`` in eq. 6.1).

Search
------
``delta = 0`` is the flat-ground run ("we start with delta = 0 (flat terrain)"); it is
simulated once per grid point, is shared by all seeds and gives the flat-ground specific
resistance SR (eq. 6.18, the run's ``sr``) and speed. A grid point that falls on flat ground
gets ``delta_bar = 0`` and ``walks_flat = False`` for every seed (the thesis's "can't even walk
on even terrain" region).

``step`` (the thesis): ``k = 1, 2, ...`` until the first fall; ``delta_bar = (k_fall - 1) *
resolution`` (``delta_max`` if it never falls). About ``delta_bar / resolution + 1`` runs.

``bisect`` (default): with ``lo = 0`` (walked) and a virtual fall at ``hi = n + 1``, halve
``[lo, hi]`` until ``hi = lo + 1``; ``delta_bar = lo * resolution``. ``ceil(log2(n + 1))`` runs
(7 instead of up to 101 for the thesis's 1 mm on [0, 0.1] m).

Bisection assumes that the outcome is monotone in delta for a seed (the terrain's shape is
fixed by the seed and scaled by delta, section 6.1.3, but walking over it is not guaranteed to
get harder at every millimetre). When it is monotone both searches give the same ``delta_bar``.
When it is not, bisection returns *some* delta that walked while the next grid value fell (its
tested walks all lie below its tested falls), which is never below the stepping result (the
first fall) and may be above it: a delta above an isolated fall. Use ``--search step`` to get
the thesis's definition exactly; the per-search trace (every delta simulated and its outcome)
is stored so either can be checked.

Points and seeds run through :mod:`bipedcli.analysis.executors` (serial, local processes,
Dask); results are assembled by grid index and are identical for every executor. Each run has
the cache key of the single ``bipedcli simulate GAIT --springs R,KAPPA --terrain rough --delta
D --seed S`` run; runs are stored only with ``keep_runs`` (a 10 s run is about 3 MB), stored
runs are read back either way. The sweep is a ``sweep`` entry (subkind ``delta-bar``) whose key
is the base run's canonical spec (without terrain and springs), the axes, ``delta_max``,
``resolution`` and ``search``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.analysis.executors import Executor, ExecutorSpec, executor_spec, using
from bipedcli.analysis.pushmap import base_key, point_library
from bipedcli.errors import InputError
from bipedcli.ranges import grid_value, parse_values
from bipedcli.simulate.springs import KAPPA_BAR_BOUNDS, R_BOUNDS
from bipedcli.simulate.terrain import DELTA_MAX
from bipedcli.store import Entry, Library, open_library

SEARCHES = ("bisect", "step")
#: Most (r, kappa_bar) points of a sweep (the thesis grid has 21 x 41 = 861).
MAX_POINTS = 2000
#: Terrain amplitude of the thesis's Fig. 6.12 (1/SR at delta = 2.5 cm) [m].
SR_DELTA = 0.025
#: Run outcome codes in ``trace/outcome``.
WALKED, FELL, FAILED = 1, 0, -1


@dataclass(frozen=True)
class DeltaBarGrid:
    """The axes and the search of a delta-bar sweep (validated by :func:`make_grid`).

    Attributes
    ----------
    r : tuple of float
        Lever-arm ratios ``r = r_h / r_k`` [-].
    kappa_bar : tuple of float
        Spring constants ``kappa_bar = kappa r_k^2`` [Nm].
    seeds : tuple of int
        Rough-terrain seeds.
    delta_max : float
        Largest amplitude searched [m] (<= 0.1).
    resolution : float
        Spacing of the delta grid [m].
    search : str
        ``bisect`` or ``step``.
    sr_delta : float or None
        Terrain amplitude [m] of the rough-terrain SR of Fig. 6.12 (thesis: 0.025 m), one run
        per (point, seed), read from the search when it simulated that amplitude; None: not
        measured.
    """

    r: tuple[float, ...]
    kappa_bar: tuple[float, ...]
    seeds: tuple[int, ...]
    delta_max: float = DELTA_MAX
    resolution: float = 0.001
    search: str = "bisect"
    sr_delta: float | None = SR_DELTA

    @property
    def n(self) -> int:
        """Largest delta index: ``delta = k * resolution``, ``k = 0..n``."""
        return math.floor(self.delta_max / self.resolution + 1e-9)

    @property
    def shape(self) -> tuple[int, int]:
        """``(len(r), len(kappa_bar))``."""
        return len(self.r), len(self.kappa_bar)

    def delta(self, k: int) -> float:
        """Amplitude of grid index ``k`` [m]."""
        return grid_value(k * self.resolution)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able form (part of the sweep's key)."""
        return {"r": list(self.r), "kappa_bar": list(self.kappa_bar),
                "seeds": list(self.seeds), "delta_max": self.delta_max,
                "resolution": self.resolution, "search": self.search,
                "sr_delta": self.sr_delta}


def make_grid(r: str, kappa: str, seeds: str, delta_max: float = DELTA_MAX,
              resolution: float = 0.001, search: str = "bisect",
              sr_delta: float | None = SR_DELTA) -> DeltaBarGrid:
    """Parse and validate the axes (``START:STOP:STEP`` or ``v1,v2,...``, see ``ranges``).

    Parameters
    ----------
    r : str
        ``--r``, lever-arm ratios [-], each in 0.01..5 (e.g. ``1:5:0.2``).
    kappa : str
        ``--kappa``, kappa_bar [Nm], each in 0..2000 (e.g. ``0:200:5``).
    seeds : str
        ``--seeds``, integers >= 0 (``0:9`` is ``0:9:1``).
    delta_max : float
        [m], 0 < delta_max <= 0.1.
    resolution : float
        [m], 0 < resolution <= delta_max.
    search : str
        ``bisect`` or ``step``.
    sr_delta : float or None
        [m], 0 < sr_delta <= 0.1, or None (no rough-terrain SR).

    Returns
    -------
    DeltaBarGrid

    Raises
    ------
    InputError
        Malformed ranges, values out of range, too many points, a bad search or resolution.
    """
    rv = parse_values(str(r), "--r", str(r))
    kv = parse_values(str(kappa), "--kappa-bar", str(kappa))
    sv = parse_values(str(seeds), "--seeds", str(seeds), default_step=1.0)
    for option, vals, (lo, hi), unit in (("--r", rv, R_BOUNDS, ""),
                                         ("--kappa-bar", kv, KAPPA_BAR_BOUNDS, " Nm")):
        for v in vals:
            if not lo <= v <= hi:
                raise InputError(f"{option} value {v:g}{unit} is out of range; allowed: "
                                 f"{lo:g} to {hi:g}{unit}")
        if len(set(vals)) != len(vals):
            raise InputError(f"{option} has repeated values: {', '.join(f'{v:g}' for v in vals)}")
    for v in sv:
        if not (v >= 0 and v == int(v)):
            raise InputError(f"--seeds value {v:g} is not allowed; seeds are integers >= 0")
    if len(set(sv)) != len(sv):
        raise InputError(f"--seeds has repeated values: {', '.join(f'{v:g}' for v in sv)}")
    if len(rv) * len(kv) > MAX_POINTS:
        raise InputError(f"--r x --kappa has {len(rv) * len(kv)} points ({len(rv)} x "
                         f"{len(kv)}); at most {MAX_POINTS}")
    if search not in SEARCHES:
        raise InputError(f"--search {search!r} unknown; allowed: {', '.join(SEARCHES)}")
    if not (math.isfinite(delta_max) and 0.0 < delta_max <= DELTA_MAX):
        raise InputError(f"--delta-max {delta_max!r} m is out of range; allowed: "
                         f"0 < delta-max <= {DELTA_MAX} m")
    if not (math.isfinite(resolution) and 0.0 < resolution <= delta_max):
        raise InputError(f"--resolution {resolution!r} m is out of range; allowed: "
                         f"0 < resolution <= --delta-max ({delta_max:g} m)")
    if sr_delta is not None and not (math.isfinite(sr_delta) and 0.0 < sr_delta <= DELTA_MAX):
        raise InputError(f"--sr-delta {sr_delta!r} m is out of range; allowed: 0 < sr-delta "
                         f"<= {DELTA_MAX} m (0: not measured)")
    grid = DeltaBarGrid(tuple(grid_value(v) for v in rv), tuple(grid_value(v) for v in kv),
                        tuple(int(v) for v in sv), grid_value(delta_max),
                        grid_value(resolution), search,
                        None if sr_delta is None else grid_value(sr_delta))
    if grid.n > 100_000:
        raise InputError(f"--resolution {resolution:g} m gives {grid.n} delta steps; "
                         "at most 100000")
    return grid


# ------------------------------------------------------------------ the searches
def bisect_search(walks: Callable[[int], bool], n: int) -> int:
    """Largest ``k`` in ``0..n`` that walks, by bisection; ``walks(0)`` is taken as True.

    Parameters
    ----------
    walks : callable
        ``walks(k)``: whether the robot walks on ``delta = k * resolution``.
    n : int
        Largest index.

    Returns
    -------
    int
        ``lo`` with ``walks(lo)`` (or ``lo = 0``) and ``not walks(lo + 1)`` (or ``lo = n``).
    """
    lo, hi = 0, n + 1  # walks(0) known, a fall assumed past n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if walks(mid):
            lo = mid
        else:
            hi = mid
    return lo


def step_search(walks: Callable[[int], bool], n: int) -> int:
    """The thesis's search: ``k = 1, 2, ...`` until the first fall; returns the last ``k`` walked.

    Parameters
    ----------
    walks : callable
        ``walks(k)``.
    n : int
        Largest index.

    Returns
    -------
    int
        ``k_fall - 1`` (``n`` if it never falls); ``walks(0)`` is taken as True.
    """
    k = 1
    while k <= n and walks(k):
        k += 1
    return k - 1


# ------------------------------------------------------------------ tasks (run anywhere)
def _outcome(entry: Entry) -> int:
    return {"ok": WALKED, "fell": FELL}.get(entry.status, FAILED)


def _flat_task(args: tuple[str, Any, tuple[float, float], bool, bool]) -> dict[str, Any]:
    """The flat-ground (delta = 0) run of one grid point: outcome, SR and speed."""
    root, base, springs, force, keep_runs = args
    from bipedcli.simulate.runs import simulate_run

    lib = point_library(open_library(Path(root)), keep_runs)
    entry, cached = simulate_run(replace(base, terrain="flat", springs=springs), lib,
                                 force=force)
    m = entry.metrics
    walked = _outcome(entry) == WALKED
    return {"run": entry.id, "outcome": _outcome(entry), "cached": cached,
            "sr": m.get("sr") if walked else None,
            "avg_speed": m.get("avg_speed") if walked else None,
            "max_abs_u": m.get("max_abs_u"), "saturated_fraction": m.get("saturated_fraction"),
            "fall_time": m.get("fall_time"), "fall_reason": m.get("fall_reason")}


def _search_task(args: tuple[str, Any, tuple[float, float], int, DeltaBarGrid, bool, bool]
                 ) -> dict[str, Any]:
    """One (grid point, seed) search over rough terrains (delta = 0 walked: the flat run)."""
    root, base, springs, seed, grid, force, keep_runs = args
    from bipedcli.simulate.runs import pin_gaits, simulate_run

    lib = point_library(open_library(Path(root)), keep_runs)
    base = pin_gaits(base, lib)  # one gait lookup per search, not per run
    trace: list[tuple[int, int, float | None]] = []
    cached_runs = 0
    sr_at: dict[float, float | None] = {}  # SR [1] of the runs at each amplitude (None: fell)

    def run(delta: float) -> tuple[int, float | None]:
        nonlocal cached_runs
        req = replace(base, terrain="rough", delta=delta, seed=seed, springs=springs)
        entry, cached = simulate_run(req, lib, force=force)
        cached_runs += int(cached)
        code = _outcome(entry)
        sr_at[delta] = entry.metrics.get("sr") if code == WALKED else None
        return code, entry.metrics.get("fall_time")

    def walks(k: int) -> bool:
        code, t_fall = run(grid.delta(k))
        trace.append((k, code, t_fall))
        return code == WALKED

    search = bisect_search if grid.search == "bisect" else step_search
    k_bar = search(walks, grid.n)
    extra = 0
    if grid.sr_delta is not None and grid.sr_delta not in sr_at:
        run(grid.sr_delta)  # Fig. 6.12's amplitude, if the search did not simulate it
        extra = 1
    return {"k_bar": k_bar, "trace": trace, "cached": cached_runs, "extra_runs": extra,
            "sr_rough": None if grid.sr_delta is None else sr_at[grid.sr_delta]}


# ------------------------------------------------------------------ the cost estimate
#: delta_bar [m] the stepping-search estimate assumes per search (ours: 2.1-3.5 cm on ch6-ba).
ASSUMED_DELTA_BAR = 0.03
#: A sweep estimated to take longer than this prints the estimate before it starts [s].
NOTICE_SECONDS = 120.0


@dataclass(frozen=True)
class SweepEstimate:
    """What a delta-bar sweep will cost, from one measured run (:func:`estimate_sweep`).

    Attributes
    ----------
    points, searches : int
        Grid points (flat runs) and (point, seed) searches: every seed of each point that
        walked on flat ground or whose flat run is not recorded yet.
    runs : int
        ``points + searches x runs_per_search``.
    runs_per_search : float
        ``ceil(log2(n + 1))`` for bisection; ``delta_bar / resolution + 1`` (capped at ``n``)
        for stepping, with the mean delta_bar of the stored sweeps of the same gait and
        settings (:func:`measured_delta_bar`), else ``ASSUMED_DELTA_BAR``.
    runs_per_search_basis : str or None
        Stepping: where its delta_bar came from (measured by which sweeps, or assumed).
    recorded : int
        Runs of the sweep already in the library (flat runs checked one by one; the
        searches' runs are read back when met, not counted here).
    seconds_per_run : float
        Wall time of one run, measured on this machine now (or recorded when it ran) [s].
    cpu_per_run : float or None
        CPU time of that run [s] (what it costs on an idle core).
    workers : int
        Parallel workers assumed (linear scaling; measured efficiency is 0.7-0.9 on 2 cores).
    cached : bool
        The sweep itself is stored (nothing to compute).
    """

    points: int
    searches: int
    runs: int
    runs_per_search: float
    recorded: int
    seconds_per_run: float
    workers: int
    cached: bool = False
    cpu_per_run: float | None = None
    runs_per_search_basis: str | None = None

    @property
    def seconds(self) -> float:
        """Estimated wall time [s] (0 for a stored sweep)."""
        if self.cached:
            return 0.0
        return max(self.runs - self.recorded, 0) * self.seconds_per_run / self.workers

    def describe(self) -> dict[str, Any]:
        """JSON form (``--dry-run --json``)."""
        return {"points": self.points, "searches": self.searches, "runs": self.runs,
                "runs_per_search": self.runs_per_search, "recorded_runs": self.recorded,
                "seconds_per_run": self.seconds_per_run, "cpu_per_run": self.cpu_per_run,
                "runs_per_search_basis": self.runs_per_search_basis,
                "workers": self.workers,
                "cached": self.cached, "estimated_seconds": self.seconds}


def runs_per_search(grid: DeltaBarGrid, delta_bar: float = ASSUMED_DELTA_BAR) -> float:
    """Expected runs of one (point, seed) search (see :class:`SweepEstimate`); for stepping
    ``delta_bar`` [m] is the expected result (measured or :data:`ASSUMED_DELTA_BAR`)."""
    n = grid.n
    if grid.search == "bisect":
        k = math.ceil(math.log2(n + 1)) if n > 0 else 0
        on_path = grid.sr_delta is None or _on_bisect_path(grid, grid.sr_delta)
        return float(k + (0 if on_path else 1))
    k = min(n, math.floor(delta_bar / grid.resolution + 1e-9) + 1)
    extra = 0 if grid.sr_delta is None or grid.sr_delta <= delta_bar else 1
    return float(k + extra)


def measured_delta_bar(spec: dict[str, Any], library: Library) -> tuple[float, str] | None:
    """The mean delta_bar [m] of the stored delta-bar sweeps with the same base run (same gait,
    controller, fall rules, duration...: ``spec["base"]``), any grid or search, over their
    searches of points that walked on flat ground, and the sweeps' short ids; None if none."""
    values: list[float] = []
    ids: list[str] = []
    for summary in library.list(kind="sweep", subkind="delta-bar"):
        if summary.spec.get("base") != spec["base"] or summary.status != "ok":
            continue  # from the summaries index: only matching sweeps are opened
        entry = library.get(summary.id)
        d = np.asarray(entry.array("delta_bar"), dtype=float)  # (r, kappa_bar, seed)
        walks = np.asarray(entry.array("walks_flat"), dtype=bool)
        sel = d[walks]
        if sel.size:
            values.extend(sel.ravel().tolist())
            ids.append(entry.id[:12])
    if not values:
        return None
    return float(np.mean(values)), ", ".join(ids)


def _on_bisect_path(grid: DeltaBarGrid, delta: float) -> bool:
    """Whether bisection always simulates ``delta`` (it does when it is a first midpoint)."""
    lo, hi = 0, grid.n + 1
    mid = (lo + hi) // 2
    return any(grid.delta(m) == delta for m in (mid, mid // 2))


def estimate_sweep(base: Any, grid: DeltaBarGrid, library: Library,
                   executor: ExecutorSpec | None = None, force: bool = False
                   ) -> SweepEstimate:
    """Estimate a sweep's cost from one measured flat run (simulated now unless recorded).

    The flat run of the first grid point is a run the sweep needs anyway: it is run twice
    (the first run of a process also builds the compiled functions; the second, warm one
    is timed), recorded (:mod:`bipedcli.analysis.outcomes`) and read back by the sweep, so
    the estimate costs one run. A recorded run's time is reused.

    Parameters
    ----------
    base : RunRequest
        As for :func:`delta_bar_sweep`.
    grid : DeltaBarGrid
        Axes and search.
    library : Library
        Where the gait, the sweep and the recorded runs are looked up.
    executor : ExecutorSpec, optional
        Its worker count divides the estimate.
    force : bool
        The sweep will recompute everything: nothing counts as recorded.

    Returns
    -------
    SweepEstimate
    """
    from bipedcli.analysis.outcomes import read_outcome
    from bipedcli.store import entry_id

    executor = executor or executor_spec("serial")
    spec = sweep_key(base, grid, library)
    n_pts = len(grid.r) * len(grid.kappa_bar)
    per, basis = runs_per_search(grid), None
    workers = executor.workers if executor.kind != "serial" else 1
    if not force and library.find("sweep", "delta-bar", spec) is not None:
        n_search = n_pts * len(grid.seeds)
        return SweepEstimate(n_pts, n_search, n_pts + round(n_search * per), per, 0, 0.0,
                             workers, cached=True)
    if grid.search == "step":
        measured = measured_delta_bar(spec, library)
        if measured is not None:
            per = runs_per_search(grid, measured[0])
            basis = (f"delta_bar {100 * measured[0]:.2f} cm measured on this gait and "
                     f"settings by sweep(s) {measured[1]}")
        else:
            basis = (f"delta_bar {100 * ASSUMED_DELTA_BAR:g} cm assumed (no sweep of this "
                     "gait and settings stored)")
    first = replace(base, terrain="flat", springs=(grid.r[0], grid.kappa_bar[0]))
    kind, subkind, rspec = base_key(first, library)
    known = ([None] * n_pts if force
             else _flat_runs_known(base, grid, library, (kind, subkind, rspec)))
    rec = read_outcome(library.path, entry_id(kind, subkind, rspec))
    seconds = rec.meta.get("wall_s") if rec is not None else None
    cpu = rec.meta.get("cpu_s") if rec is not None else None
    if not seconds:  # time one run now (force: a stored run would come back at once)
        task = (str(library.path), base, first.springs, True, False)
        _flat_task(task)  # the first run of a process also builds the compiled functions
        t0, c0 = time.perf_counter(), time.process_time()
        _flat_task(task)  # warm: what each run of the sweep costs (its record is kept)
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        rec = read_outcome(library.path, entry_id(kind, subkind, rspec))
        if rec is not None and rec.meta.get("wall_s"):  # the record's figure, as on reuse
            seconds, cpu = rec.meta["wall_s"], rec.meta.get("cpu_s")
        if rec is not None and not force:
            known[0] = rec.status == "ok"
    recorded = sum(k is not None for k in known)
    # a point whose recorded flat run fell has no searches
    n_search = sum(k is not False for k in known) * len(grid.seeds)
    runs = n_pts + round(n_search * per)
    return SweepEstimate(n_pts, n_search, runs, per, recorded, float(seconds), workers,
                         cpu_per_run=None if cpu is None else float(cpu),
                         runs_per_search_basis=basis)


def _flat_runs_known(base: Any, grid: DeltaBarGrid, library: Library,
                     key0: tuple[str, str, dict[str, Any]]) -> list[bool | None]:
    """Whether the flat run of each point walked (True), fell (False) or is neither stored
    nor recorded yet (None), row-major points.

    The flat runs' keys differ only in ``springs``; building each by the run function costs
    about 0.07 s (861 points: a minute), so the first point's key is reused with its
    ``springs`` replaced, after checking that this gives the run function's key for the
    last point (else every key is built).
    """
    from bipedcli.analysis.outcomes import OUTCOMES_DIR, read_outcome
    from bipedcli.store import entry_id

    kind, subkind, spec0 = key0
    pts = [(r, kb) for r in grid.r for kb in grid.kappa_bar]
    if not (library.path / OUTCOMES_DIR).is_dir() and not library.list(kind="run"):
        return [None] * len(pts)  # nothing recorded or stored: a fresh sweep

    def substituted(r: float, kb: float) -> dict[str, Any]:
        return {**spec0, "springs": {"r": r, "kappa_bar": kb}}

    last = base_key(replace(base, terrain="flat", springs=pts[-1]), library)[2]
    exact = entry_id(kind, subkind, last) == entry_id(kind, subkind, substituted(*pts[-1]))
    out: list[bool | None] = []
    for r, kb in pts:
        spec = substituted(r, kb) if exact else base_key(
            replace(base, terrain="flat", springs=(r, kb)), library)[2]
        got = (library.find(kind, subkind, spec)
               or read_outcome(library.path, entry_id(kind, subkind, spec)))
        out.append(None if got is None else got.status == "ok")
    return out


# ------------------------------------------------------------------ the sweep
@dataclass
class SweepResult:
    """A computed (or read back) delta-bar sweep.

    Attributes
    ----------
    entry : Entry
        The ``sweep`` / ``delta-bar`` entry.
    cached : bool
        Whether it came from the library.
    simulated : int
        Runs simulated by this call (0 for a cached sweep).
    """

    entry: Entry
    cached: bool
    simulated: int = 0


def sweep_key(base: Any, grid: DeltaBarGrid, library: Library) -> dict[str, Any]:
    """Validate the base request against the library and return the sweep's canonical spec.

    Parameters
    ----------
    base : RunRequest
        The run every point starts from (``phase`` controller; its terrain, delta, seed and
        springs are replaced per run).
    grid : DeltaBarGrid
        Axes and search.
    library : Library
        Where the gait is looked up.

    Returns
    -------
    dict
        ``base`` (kind, subkind, spec of the flat run without ``terrain`` and ``springs``),
        the grid, ``terrain``.
    """
    if base.controller != "phase":
        raise InputError(f"--controller {base.controller!r}: the delta-bar sweep uses the "
                         "chapter 6 phase controller")
    springs = (grid.r[0], grid.kappa_bar[0])
    kind, subkind, spec = base_key(replace(base, terrain="flat", springs=springs), library)
    # a rough point too: validates delta and seed before anything is simulated
    base_key(replace(base, terrain="rough", delta=grid.delta(grid.n), seed=grid.seeds[0],
                     springs=springs), library)
    shared = {k: v for k, v in spec.items() if k not in ("terrain", "springs")}
    return {"base": {"kind": kind, "subkind": subkind, "spec": shared},
            **grid.describe(),
            "terrain": "rough (section 6.1.3), delta = k * resolution; delta = 0: flat"}


def delta_bar_sweep(base: Any, grid: DeltaBarGrid, library: Library, *,
                    executor: ExecutorSpec | Executor | None = None, force: bool = False,
                    keep_runs: bool = False,
                    progress: Callable[[int, int], Any] | None = None) -> SweepResult:
    """Compute (or read back) the delta-bar sweep of a gait (thesis Figs. 6.10-6.12).

    Parameters
    ----------
    base : RunRequest
        The base run (gait, ``phase`` controller, duration [s], integrator, torque limit).
    grid : DeltaBarGrid
        Axes (r [-], kappa_bar [Nm], seeds), delta_max [m], resolution [m], search.
    library : Library
        Where the gait is read and the sweep (and with ``keep_runs`` the runs) stored.
    executor : ExecutorSpec or Executor, optional
        Where the runs go (default: this process): a spec (workers started for this sweep)
        or an open executor shared with other work. Not part of the key.
    force : bool
        Re-simulate every run and recompute the sweep.
    keep_runs : bool
        Store every run as a ``run`` entry (about 3 MB per 10 s run). Not part of the key.
    progress : callable, optional
        ``progress(done, total)`` after each flat run and each (point, seed) search; the
        total is ``points x (1 + seeds)`` until the flat runs are known, then shrinks by the
        seeds of the points that fell on flat ground.

    Returns
    -------
    SweepResult
    """
    executor = executor or executor_spec("serial")
    spec = sweep_key(base, grid, library)
    counter = {"simulated": 0}

    def compute() -> Entry:
        t_start = time.perf_counter()
        root = str(library.path)
        pts = [(i, j, r, kb) for i, r in enumerate(grid.r) for j, kb in enumerate(grid.kappa_bar)]
        bound = len(pts) * (1 + len(grid.seeds))  # total if every point walks on flat ground

        def stage1(done: int, _: int) -> None:
            if progress is not None:
                progress(done, bound)

        with using(executor) as ex:
            flat = ex.map(_flat_task, [(root, base, (r, kb), force, keep_runs)
                                       for _, _, r, kb in pts], stage1)
            walking = [p for p, f in zip(pts, flat, strict=True) if f["outcome"] == WALKED]
            tasks = [(root, base, (r, kb), s, grid, force, keep_runs)
                     for _, _, r, kb in walking for s in grid.seeds]
            n_flat = len(pts)
            total = n_flat + len(tasks)

            def stage2(done: int, _: int) -> None:
                if progress is not None:
                    progress(n_flat + done, total)

            found = ex.map(_search_task, tasks, stage2)
        searches = {}
        for k, (i, j, _, _) in enumerate(walking):
            for s_idx in range(len(grid.seeds)):
                searches[(i, j, s_idx)] = found[k * len(grid.seeds) + s_idx]
        entry = make_entry(spec, grid, pts, flat, searches, time.perf_counter() - t_start)
        entry.solver.update(ex.spec.describe())
        entry.solver["keep_runs"] = keep_runs
        counter["simulated"] = int(entry.solver["simulated"])
        return entry

    entry, cached = library.get_or_compute("sweep", "delta-bar", spec, compute, force=force)
    return SweepResult(entry, cached, counter["simulated"])


def make_entry(spec: dict[str, Any], grid: DeltaBarGrid,
               pts: list[tuple[int, int, float, float]], flat: list[dict[str, Any]],
               searches: dict[tuple[int, int, int], dict[str, Any]], wall: float) -> Entry:
    """The ``sweep`` / ``delta-bar`` entry (datasets in ``docs/library-format.md``).

    Parameters
    ----------
    spec : dict
        The canonical spec (:func:`sweep_key`).
    grid : DeltaBarGrid
        Axes and search.
    pts : list of tuple
        ``(i_r, j_kappa, r, kappa_bar)`` of every grid point, row-major.
    flat : list of dict
        The flat run of every point (same order).
    searches : dict
        ``(i_r, j_kappa, i_seed) -> search result`` for the points that walked on flat ground.
    wall : float
        Wall time of the computation [s].

    Returns
    -------
    Entry
    """
    nr, nk = grid.shape
    ns = len(grid.seeds)
    delta_bar = np.zeros((nr, nk, ns))
    capped = np.zeros((nr, nk, ns), dtype=bool)
    n_runs = np.zeros((nr, nk, ns), dtype=np.int32)
    walks_flat = np.zeros((nr, nk), dtype=bool)
    sr = np.full((nr, nk), np.nan)
    sr_rough = np.full((nr, nk, ns), np.nan)  # SR at grid.sr_delta (NaN: fell or not run)
    extra_runs = 0
    speed = np.full((nr, nk), np.nan)
    max_u = np.full((nr, nk), np.nan)
    tr_point: list[tuple[int, int, int]] = []
    tr_delta: list[float] = []
    tr_out: list[int] = []
    tr_fall: list[float] = []
    flat_rows = []
    n_failed = 0
    cached = 0
    for (i, j, r, kb), f in zip(pts, flat, strict=True):
        walks_flat[i, j] = f["outcome"] == WALKED
        n_failed += int(f["outcome"] == FAILED)
        cached += int(f["cached"])
        if walks_flat[i, j]:
            sr[i, j] = float(f["sr"]) if f["sr"] is not None else np.nan
            speed[i, j] = float(f["avg_speed"]) if f["avg_speed"] is not None else np.nan
        max_u[i, j] = float(f["max_abs_u"]) if f["max_abs_u"] is not None else np.nan
        flat_rows.append({"r": r, "kappa_bar": kb, "run": f["run"],
                          "outcome": {WALKED: "walked", FELL: "fell"}.get(f["outcome"],
                                                                          "failed"),
                          "fall_time": f["fall_time"], "fall_reason": f["fall_reason"]})
        for s_idx in range(ns):
            res = searches.get((i, j, s_idx))
            if res is None:
                continue
            delta_bar[i, j, s_idx] = grid.delta(res["k_bar"])
            capped[i, j, s_idx] = res["k_bar"] == grid.n
            n_runs[i, j, s_idx] = len(res["trace"])
            cached += int(res["cached"])
            extra_runs += int(res.get("extra_runs", 0))
            if res.get("sr_rough") is not None:
                sr_rough[i, j, s_idx] = float(res["sr_rough"])
            for k, code, t_fall in res["trace"]:
                tr_point.append((i, j, s_idx))
                tr_delta.append(grid.delta(k))
                tr_out.append(code)
                tr_fall.append(np.nan if t_fall is None else float(t_fall))
                n_failed += int(code == FAILED)
    mean = delta_bar.mean(axis=2)
    n_sim = len(pts) + int(n_runs.sum()) + extra_runs
    walked_sr = np.isfinite(sr_rough)
    sr_rough_mean = np.full((nr, nk), np.nan)  # over the seeds that walked at sr_delta
    np.divide(np.where(walked_sr, sr_rough, 0.0).sum(axis=2), walked_sr.sum(axis=2),
              out=sr_rough_mean, where=walked_sr.sum(axis=2) > 0)
    best = np.unravel_index(int(np.argmax(mean)), mean.shape)
    metrics: dict[str, Any] = {
        "n_points": len(pts), "n_r": nr, "n_kappa": nk, "n_seeds": ns,
        "n_runs": n_sim, "n_failed_runs": n_failed,
        "walks_flat_fraction": float(walks_flat.mean()),
        "best_r": grid.r[best[0]], "best_kappa_bar": grid.kappa_bar[best[1]],
        "best_delta_bar_mean": float(mean[best]),
        "best_sr_flat": None if np.isnan(sr[best]) else float(sr[best]),
        "n_capped": int(capped.sum()),
        "sr_delta": grid.sr_delta,
    }
    if 0.0 in grid.kappa_bar:  # the default model (kappa_bar = 0: no springs, any r)
        j0 = grid.kappa_bar.index(0.0)
        metrics["default_delta_bar_mean"] = float(mean[0, j0])
        metrics["default_sr_flat"] = None if np.isnan(sr[0, j0]) else float(sr[0, j0])
        metrics["default_speed_flat"] = None if np.isnan(speed[0, j0]) else float(speed[0, j0])
    solver = {"wall_time_s": wall, "simulated": n_sim - cached, "read_back": cached,
              "runs_per_search_max": int(n_runs.max()) if n_runs.size else 0}
    arrays: dict[str, tuple[np.ndarray, str]] = {
        "r": (np.asarray(grid.r, dtype=float), "1"),
        "kappa_bar": (np.asarray(grid.kappa_bar, dtype=float), "Nm"),
        "seeds": (np.asarray(grid.seeds, dtype=np.int64), "1"),
        "delta_bar": (delta_bar, "m"),
        "delta_bar_mean": (mean, "m"),
        "capped": (capped, "1"),
        "walks_flat": (walks_flat, "1"),
        "sr_flat": (sr, "1"),
        "speed_flat": (speed, "m/s"),
        "max_abs_u_flat": (max_u, "Nm"),
        "sr_rough": (sr_rough, "1"),
        "sr_rough_mean": (sr_rough_mean, "1"),
        "runs_per_search": (n_runs, "1"),
        "trace/point": (np.asarray(tr_point, dtype=np.int32).reshape(-1, 3), "1"),
        "trace/delta": (np.asarray(tr_delta, dtype=float), "m"),
        "trace/outcome": (np.asarray(tr_out, dtype=np.int8), "1"),
        "trace/fall_time": (np.asarray(tr_fall, dtype=float), "s"),
    }
    meta = {
        "layout": "delta_bar[i, j, s]: r[i], kappa_bar[j], seeds[s]; *_flat[i, j]: the "
                  "flat-ground (delta = 0) run of r[i], kappa_bar[j]; sr_rough[i, j, s]: SR "
                  "at delta = sr_delta (Fig. 6.12; NaN: fell, or the point fell on flat "
                  "ground), sr_rough_mean[i, j] over the seeds that walked; trace/*[m]: the "
                  "m-th rough run of the searches, point = (i, j, s), in search order",
        "outcome_codes": {"walked": WALKED, "fell": FELL, "failed": FAILED},
        "units": "r: 1; kappa_bar: Nm; delta_bar, trace/delta: m; sr_flat, sr_rough: 1 "
                 "(eq. 6.18); "
                 "speed_flat: m/s; max_abs_u_flat: Nm; trace/fall_time: s",
        "flat_runs": flat_rows,
        "reading": "same gait (reference trajectory), springs replaced (--springs r,kappa_bar)"
                   "; delta_bar = 0 where the point falls on flat ground (walks_flat False); "
                   "capped: walked at delta_max (delta_bar is a lower bound)",
    }
    return Entry(kind="sweep", subkind="delta-bar", spec=spec,
                 status="partial" if n_failed else "ok", metrics=metrics, solver=solver,
                 meta=meta, arrays=arrays)


__all__ = ["ASSUMED_DELTA_BAR", "FAILED", "FELL", "MAX_POINTS", "NOTICE_SECONDS", "SEARCHES",
           "SR_DELTA", "WALKED", "DeltaBarGrid", "SweepEstimate", "SweepResult",
           "bisect_search", "delta_bar_sweep", "estimate_sweep", "make_entry", "make_grid",
           "runs_per_search", "step_search", "sweep_key"]
