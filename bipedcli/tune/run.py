"""A tune: generations of cached closed-loop runs told to an optimizer; the ``tune`` entry.

Loop (one mechanism for every executor)::

    for generation in range(budget // pop):
        Z = optimizer.ask()                       # pop points of the unit box
        results = executor.map(evaluate, Z)       # in parallel, returned in task order
        optimizer.tell(values in the order asked)

Every evaluation is an ordinary ``run`` entry (same cache key as ``bipedcli simulate GAIT
--controller C --gains G``), stored by default: a killed tune started again with the same
settings asks the same points (same seed), reads the stored runs back and continues where it
stopped; a finished tune is itself a ``tune`` entry, read back whole. The same seed gives
the same history on every executor (tested).

Besides the search, the controller's named gain sets (``ffpd``: ``550-40`` and
``table-4.3``; ``phase``: the default 9700, 220; ``task-fl``: ``table-2.2``) are evaluated
with the same criterion and stored as the entry's baselines, so a tuned set is compared with
the thesis's in the same run settings. They are not given to the optimizer.

The ``tune`` entry (``docs/library-format.md``, "Tune entries"): key = the base run's
canonical spec without the gains, the gain box, criterion, method and its settings, budget,
population and seed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from bipedcli.analysis.executors import ExecutorSpec, executor_spec, open_executor
from bipedcli.errors import InputError, NotFoundError
from bipedcli.store import Entry, Library
from bipedcli.tune.optimizers import make_optimizer, settings
from bipedcli.tune.problem import (
    FALL_PENALTY,
    TASK_METRICS,
    WALKED,
    Criterion,
    GainSpace,
    evaluate,
)

#: Named gain sets evaluated beside a tune, per controller.
BASELINES = {"ffpd": ("550-40", "table-4.3"), "phase": ("default",), "task-fl": ("table-2.2",)}
#: Most evaluations of one tune.
MAX_BUDGET = 10_000
_GAIN_KEYS = {"gains", "kp", "kd", "KP_G", "KD_G", "KP_sw", "KD_sw", "KP_T", "KD_T"}
_VALUE_UNIT = {"sr": "1", "cot": "1", "tracking": "rad", "task-goal": "1", "delta-bar": "m"}
#: Units of the per-task history of a task-fl tune (:data:`TASK_METRICS`).
_TASK_UNITS = {"com_rms": "m", "swing_rms": "m", "trunk_rms": "rad",
               "cop_violation_fraction": "1"}


@dataclass(frozen=True)
class TuneSettings:
    """The search (validated by :func:`make_settings`).

    Attributes
    ----------
    method : str
        ``pso`` or ``cma``.
    budget : int
        Closed-loop evaluations of the search (a multiple of ``pop``).
    pop : int
        Points per generation (swarm size, CMA-ES population).
    seed : int
        Seed of the optimizer's random stream.
    """

    method: str
    budget: int
    pop: int
    seed: int

    @property
    def generations(self) -> int:
        """``budget / pop``."""
        return self.budget // self.pop


def make_settings(method: str, budget: int, pop: int, seed: int) -> TuneSettings:
    """Validate ``--method``, ``--budget``, ``--pop`` and ``--seed``.

    Raises
    ------
    InputError
        An unknown method, ``pop < 2``, a budget not a positive multiple of ``pop`` (or above
        :data:`MAX_BUDGET`), a negative seed.
    """
    from bipedcli.tune.optimizers import METHODS

    if method not in METHODS:
        raise InputError(f"--method {method!r} unknown; allowed: {', '.join(METHODS)}")
    if not (isinstance(pop, int) and pop >= 2):
        raise InputError(f"--pop {pop!r} must be an integer >= 2")
    if not (isinstance(budget, int) and pop <= budget <= MAX_BUDGET and budget % pop == 0):
        raise InputError(f"--budget {budget!r} must be a multiple of --pop {pop} between "
                         f"{pop} and {MAX_BUDGET}")
    if not (isinstance(seed, int) and seed >= 0):
        raise InputError(f"--seed {seed!r} must be an integer >= 0")
    return TuneSettings(method, budget, pop, seed)


@dataclass
class TuneResult:
    """A computed (or read back) tune.

    Attributes
    ----------
    entry : Entry
        The ``tune`` entry.
    cached : bool
        Whether it came from the library.
    """

    entry: Entry
    cached: bool


def tune_key(base: Any, space: GainSpace, crit: Criterion, ts: TuneSettings,
             library: Library) -> dict[str, Any]:
    """Validate the base run against the library and return the tune's canonical spec.

    Parameters
    ----------
    base : RunRequest
        The run every evaluation starts from (its gains are replaced).
    space, crit, ts
        Gain box, criterion, search settings.
    library : Library
        Where the gait is looked up.

    Returns
    -------
    dict
        ``base`` (kind, subkind and the run's spec without its gains), ``controller``,
        ``gains`` (the box), ``criterion``, ``method``, ``method_settings``, ``budget``,
        ``pop``, ``seed``.
    """
    from bipedcli.analysis.pushmap import base_key

    if base.controller != space.controller:
        raise InputError(f"--controller {base.controller!r} does not match the gain space "
                         f"{space.controller!r}")
    probe = space.gains_text(space.to_gains(np.full(space.dim, 0.5)))
    kind, subkind, spec = base_key(replace(base, gains=probe), library)
    spec = dict(spec)
    if isinstance(spec.get("controller"), dict):
        spec["controller"] = {k: v for k, v in spec["controller"].items()
                              if k not in _GAIN_KEYS}
    return {"base": {"kind": kind, "subkind": subkind, "spec": spec},
            "controller": space.controller, "gains": space.describe(),
            "criterion": crit.describe(), "method": ts.method,
            "method_settings": settings(ts.method), "budget": ts.budget, "pop": ts.pop,
            "seed": ts.seed}


def tune(base: Any, space: GainSpace, crit: Criterion, ts: TuneSettings, library: Library, *,
         executor: ExecutorSpec | None = None, force: bool = False, keep_runs: bool = True,
         progress: Callable[[int, int], Any] | None = None) -> TuneResult:
    """Tune a controller's gains on a gait (or read the tune back).

    Parameters
    ----------
    base : RunRequest
        Gait, controller, duration [s] and run settings; ``gains`` is replaced.
    space : GainSpace
        The gain box.
    crit : Criterion
        What is minimized.
    ts : TuneSettings
        Method, budget, population, seed.
    library : Library
        Where the gait is read and the runs and the tune are stored.
    executor : ExecutorSpec, optional
        Where evaluations run (default: this process). Not part of the key.
    force : bool
        Recompute the tune (stored runs are still read back; delete them to re-simulate).
    keep_runs : bool
        Store every evaluation's run (default; about 3 MB per 10 s run): a killed tune
        resumes. Not part of the key.
    progress : callable, optional
        ``progress(done, total)`` after each evaluation (baselines included).

    Returns
    -------
    TuneResult
    """
    executor = executor or executor_spec("serial")
    spec = tune_key(base, space, crit, ts, library)
    root = str(library.path)

    def compute() -> Entry:
        t0, c0 = time.perf_counter(), time.process_time()
        opt = make_optimizer(ts.method, space.dim, ts.pop, ts.seed)
        names = BASELINES[space.controller]
        total = len(names) + ts.budget
        rows: list[dict[str, Any]] = []
        offset = {"done": 0}

        def tick(done: int, _: int) -> None:
            if progress is not None:
                progress(offset["done"] + done, total)

        with open_executor(executor) as ex:
            base_res = ex.map(evaluate, [(root, base, None if n == "default" else n, crit,
                                          keep_runs) for n in names], tick)
            offset["done"] = len(names)
            for g in range(ts.generations):
                Z = opt.ask()
                G = [space.to_gains(z) for z in Z]
                res = ex.map(evaluate, [(root, base, space.gains_text(x), crit, keep_runs)
                                        for x in G], tick)
                opt.tell(np.array([r["value"] for r in res]))
                rows += [{"generation": g, "z": z, "gains": x, **r}
                         for z, x, r in zip(Z, G, res, strict=True)]
                offset["done"] += len(res)
        entry = make_entry(spec, space, crit, rows, dict(zip(names, base_res, strict=True)))
        entry.solver.update(executor.describe())
        entry.solver.update({"wall_time_s": time.perf_counter() - t0,
                             "cpu_time_main_s": time.process_time() - c0,
                             "keep_runs": keep_runs})
        return entry

    entry, cached = library.get_or_compute("tune", ts.method, spec, compute, force=force)
    return TuneResult(entry, cached)


def make_entry(spec: dict[str, Any], space: GainSpace, crit: Criterion,
               rows: list[dict[str, Any]], baselines: dict[str, dict[str, Any]]) -> Entry:
    """The ``tune`` entry (datasets in ``docs/library-format.md``, "Tune entries").

    Parameters
    ----------
    spec : dict
        The canonical spec (:func:`tune_key`).
    space : GainSpace
        The gain box.
    crit : Criterion
        The criterion.
    rows : list of dict
        Every evaluation in the order asked (generation, z, gains, :func:`evaluate` result).
    baselines : dict
        Named gain set -> :func:`evaluate` result.

    Returns
    -------
    Entry
    """
    values = np.array([r["value"] for r in rows], dtype=float)
    outcome = np.array([r["outcome"] for r in rows], dtype=np.int8)
    best = int(np.argmin(values))
    walked = outcome == WALKED
    b = rows[best]
    # task-fl's tracking_rms sums the CoM and swing-foot errors [m] and the trunk's [rad]
    unit = "m+rad" if (crit.name, space.controller) == ("tracking", "task-fl") else \
        _VALUE_UNIT[crit.name]
    gain_units = ",".join(space.units)
    metrics: dict[str, Any] = {
        "criterion": crit.name, "best_value": float(values[best]),
        "best_evaluation": best, "best_generation": int(b["generation"]),
        "best_gains": space.gains_text(b["gains"]), "best_run": b["run"],
        "best_sr": b["sr"] if b["outcome"] == WALKED else None,
        "best_avg_speed": b["avg_speed"] if b["outcome"] == WALKED else None,
        "best_walked": bool(b["outcome"] == WALKED),
        "n_evaluations": len(rows), "n_walked": int(walked.sum()),
        "n_fell": int((outcome == 0).sum()), "n_failed": int((outcome < 0).sum()),
    }
    fall = np.array([np.nan if r["fall_time"] is None else float(r["fall_time"])
                     for r in rows], dtype=float)
    arrays: dict[str, tuple[np.ndarray, str]] = {
        "lower": (np.asarray(space.lower, dtype=float), gain_units),
        "upper": (np.asarray(space.upper, dtype=float), gain_units),
        "best_gains": (np.asarray(b["gains"], dtype=float), gain_units),
        "history/generation": (np.array([r["generation"] for r in rows], dtype=np.int32), "1"),
        "history/z": (np.array([r["z"] for r in rows], dtype=float), "1"),
        "history/gains": (np.array([r["gains"] for r in rows], dtype=float), gain_units),
        "history/value": (values, unit),
        "history/best_value": (np.minimum.accumulate(values), unit),
        "history/outcome": (outcome, "1"),
        "history/fall_time": (fall, "s"),
        "history/sr": (np.array([np.nan if r["sr"] is None or r["outcome"] != WALKED
                                 else float(r["sr"]) for r in rows]), "1"),
    }
    for k in TASK_METRICS:  # task-fl: each task's error, NaN where the run did not walk
        if any(k in r for r in rows):
            arrays[f"history/{k}"] = (np.array([np.nan if r.get(k) is None else float(r[k])
                                                for r in rows]), _TASK_UNITS[k])
    if crit.name == "delta-bar":
        arrays["history/delta_bar"] = (np.array([np.nan if r["delta_bar"] is None
                                                 else r["delta_bar"] for r in rows]), "m")
    solver = {"simulated": int(sum(r["runs"] for r in rows)
                               + sum(r["runs"] for r in baselines.values())),
              "read_back": int(sum(r["cached"] for r in rows)
                               + sum(r["cached"] for r in baselines.values())),
              "cpu_time_evaluations_s": float(sum(r.get("cpu_s", 0.0) for r in rows)
                                              + sum(r.get("cpu_s", 0.0)
                                                    for r in baselines.values()))}
    meta = {
        "gain_names": list(space.names), "gain_units": list(space.units),
        "runs": [r["run"] for r in rows],
        "baselines": {n: {k: r[k] for k in ("value", "outcome", "run", "sr", "avg_speed",
                                            "fall_time", "delta_bar", *TASK_METRICS)
                          if k in r}
                      for n, r in baselines.items()},
        "layout": "history/*[m]: the m-th evaluation in the order asked (generation-major); "
                  "z: the point in the unit box; gains = lower + z (upper - lower), rounded "
                  "to 6 digits; value: the criterion, or for a fall FALL_PENALTY + duration "
                  "- fall_time; outcome 1 walked, 0 fell, -1 failed",
        "fall_penalty": FALL_PENALTY,
        "units": f"value: {unit}; gains: {', '.join(space.units)}; fall_time: s",
    }
    status = "ok" if metrics["best_walked"] else "infeasible"
    return Entry(kind="tune", subkind=str(spec["method"]), spec=spec, status=status,
                 metrics=metrics, solver=solver, meta=meta, arrays=arrays)


def tuned_gains(library: Library, ref: str, controller: str) -> str:
    """The best gains of a tune entry as a ``--gains`` string (``simulate --gains tune:ID``).

    Parameters
    ----------
    library : Library
        Where the tune is.
    ref : str
        ``tune:<id prefix>``.
    controller : str
        The run's controller; must be the tune's.

    Returns
    -------
    str
        The controller's ``--gains`` syntax.

    Raises
    ------
    InputError
        Not a tune entry, another controller, or a tune without a walking point.
    """
    ident = ref.split(":", 1)[1].strip()
    if not ident:
        raise InputError("--gains tune: needs a tune id, e.g. --gains tune:3fa2")
    try:
        entry = library.get(ident)
    except NotFoundError:
        raise NotFoundError(f"--gains {ref!r}: no entry {ident!r} in the library") from None
    if entry.kind != "tune":
        raise InputError(f"--gains {ref!r}: entry {entry.id[:12]} is a {entry.kind}, "
                         "not a tune")
    if entry.spec.get("controller") != controller:
        raise InputError(f"--gains {ref!r} tuned --controller {entry.spec.get('controller')}"
                         f", not {controller}")
    if entry.status != "ok":
        raise InputError(f"--gains {ref!r}: the tune found no walking gains "
                         f"(status {entry.status!r})")
    return str(entry.metrics["best_gains"])


def finite_or_none(v: Any) -> float | None:
    """``v`` as a float, None when missing or not finite (for tables)."""
    return float(v) if v is not None and math.isfinite(float(v)) else None


__all__ = ["BASELINES", "MAX_BUDGET", "TuneResult", "TuneSettings", "finite_or_none",
           "make_entry", "make_settings", "tune", "tune_key", "tuned_gains"]
