"""Run a list of independent tasks serially, on local processes or on a Dask cluster.

One mechanism for every grid of simulations (push maps, delta-bar sweeps): a task is a
picklable argument of a module-level function (each task opens the library by its path, so it
runs the same way in this process, in a spawned process or on a Dask worker), and
:meth:`Executor.map` returns the results **in task order**, whatever order they finished in.
Since every task is a deterministic computation, the assembled result is identical for every
executor and worker count (tested), and neither belongs in a cache key.

Executors
---------
``serial``
    In this process, one task after the other.
``processes``
    ``workers`` local processes (:class:`concurrent.futures.ProcessPoolExecutor`, ``spawn``
    start method: no fork of a process holding HDF5 or CasADi state); ``workers = 1`` runs in
    this process (``serial``). The pool is kept for every ``map`` of one ``with`` block, so a
    multi-stage sweep starts its workers once; ``map`` may be called from several threads at
    once (``report claims`` runs its sweeps beside its runs on one pool).
``dask``
    Dask distributed (optional extra ``bipedcli[distributed]``): a scheduler at ``scheduler``
    (``tcp://host:8786``; its workers must see the same library folder and the same
    ``BIPEDCLI_*`` environment, e.g. on a shared file system), or without an address a
    ``LocalCluster`` of ``workers`` single-threaded worker processes started for the block.

An error in a task stops the map: the tasks not started are cancelled and the error is raised
in the caller (a Dask task's exception is re-raised as itself).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from types import TracebackType
from typing import Any, TypeVar

from bipedcli.errors import InputError

#: Executor names (``--executor``).
EXECUTORS = ("serial", "processes", "dask")
#: Seconds to wait for a Dask scheduler given by address.
DASK_CONNECT_TIMEOUT = 10.0

T = TypeVar("T")
R = TypeVar("R")
Progress = Callable[[int, int], Any]


@dataclass(frozen=True)
class ExecutorSpec:
    """Where a grid's tasks run (validated by :func:`executor_spec`).

    Attributes
    ----------
    kind : str
        ``serial``, ``processes`` or ``dask``.
    workers : int
        Local processes (``processes``) or LocalCluster workers (``dask`` without address).
    scheduler : str or None
        Dask scheduler address; None starts a LocalCluster.
    """

    kind: str = "processes"
    workers: int = 1
    scheduler: str | None = None

    def describe(self) -> dict[str, Any]:
        """JSON-able form for an entry's ``solver`` statistics (never a cache key)."""
        return {"executor": self.kind, "workers": self.workers, "scheduler": self.scheduler}


def executor_spec(kind: str = "processes", workers: int = 1,
                  scheduler: str | None = None) -> ExecutorSpec:
    """Validate ``--executor``, ``--workers`` and ``--scheduler``.

    Parameters
    ----------
    kind : str
        One of :data:`EXECUTORS`.
    workers : int
        >= 1.
    scheduler : str, optional
        Only with ``dask``.

    Returns
    -------
    ExecutorSpec

    Raises
    ------
    InputError
        An unknown executor, ``workers < 1``, ``--scheduler`` without ``dask``, or ``dask``
        when the ``distributed`` package is not installed.
    """
    if kind not in EXECUTORS:
        raise InputError(f"--executor {kind!r} unknown; allowed: {', '.join(EXECUTORS)}")
    if not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
        raise InputError(f"--workers {workers!r} must be an integer >= 1")
    if scheduler is not None and kind != "dask":
        raise InputError(f"--scheduler {scheduler!r} applies to --executor dask only")
    if scheduler is not None and not str(scheduler).strip():
        raise InputError("--scheduler '' is empty; give an address such as tcp://host:8786")
    if kind == "dask":
        _import_distributed()
    return ExecutorSpec(kind, workers, scheduler)


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise InputError("--executor dask needs Dask distributed: pip install "
                         "'bipedcli[distributed]' (or use --executor processes)") from None
    return distributed


class Executor:
    """Base class: a context manager with an order-preserving :meth:`map`."""

    spec: ExecutorSpec

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Release workers (nothing for the serial executor)."""

    def map(self, fn: Callable[[T], R], tasks: Sequence[T],
            progress: Progress | None = None) -> list[R]:
        """``[fn(t) for t in tasks]``, computed by this executor, in task order.

        Parameters
        ----------
        fn : callable
            A module-level (picklable) function of one argument.
        tasks : sequence
            Picklable arguments.
        progress : callable, optional
            ``progress(done, len(tasks))`` after each finished task (in this process).

        Returns
        -------
        list
            The results, ``results[k] = fn(tasks[k])``.
        """
        raise NotImplementedError


class SerialExecutor(Executor):
    """Every task in this process, in order."""

    def __init__(self, spec: ExecutorSpec) -> None:
        self.spec = spec

    def map(self, fn: Callable[[T], R], tasks: Sequence[T],
            progress: Progress | None = None) -> list[R]:
        """See :meth:`Executor.map`."""
        out: list[R] = []
        for t in tasks:
            out.append(fn(t))
            if progress is not None:
                progress(len(out), len(tasks))
        return out


#: How often a pool worker checks that the process that started it is alive [s].
PARENT_CHECK_S = 1.0


def die_with_parent() -> None:
    """Make this pool worker exit when the process that started it is gone.

    A worker is spawned by the sweep's (or claims') process; if that process is killed
    (``kill``, SIGKILL, a batch system's time limit) the worker would otherwise finish the
    searches it holds: minutes of unowned CPU. A daemon thread compares the parent's pid
    every :data:`PARENT_CHECK_S` seconds and ends the process when it changes (an orphan is
    re-parented). Finished runs are recorded atomically, so nothing is lost. (Not Linux's
    ``PR_SET_PDEATHSIG``: it fires when the *thread* that spawned the worker ends, and
    ``report claims`` maps from threads.)
    """
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="bipedcli-parent-watch", daemon=True).start()


class ProcessExecutor(Executor):
    """``spec.workers`` spawned local processes, started on the first :meth:`map`."""

    def __init__(self, spec: ExecutorSpec) -> None:
        self.spec = spec
        self._pool: ProcessPoolExecutor | None = None
        self._start = threading.Lock()  # one pool, whichever thread maps first

    def close(self) -> None:
        """Shut the pool down (waits for running tasks)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def map(self, fn: Callable[[T], R], tasks: Sequence[T],
            progress: Progress | None = None) -> list[R]:
        """See :meth:`Executor.map`."""
        if not tasks:
            return []
        with self._start:
            if self._pool is None:
                ctx = multiprocessing.get_context("spawn")
                self._pool = ProcessPoolExecutor(max_workers=self.spec.workers, mp_context=ctx,
                                                 initializer=die_with_parent)
            pool = self._pool
        futs: dict[Future[R], int] = {pool.submit(fn, t): k for k, t in enumerate(tasks)}
        out: list[Any] = [None] * len(tasks)
        pending = set(futs)
        done = 0
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    out[futs[f]] = f.result()
                    done += 1
                    if progress is not None:
                        progress(done, len(tasks))
        except BaseException:  # an error or Ctrl-C: do not run the remaining tasks
            for f in pending:
                f.cancel()
            self.close()
            raise
        return out


class DaskExecutor(Executor):
    """Tasks on a Dask distributed cluster (an address, or a LocalCluster for the block)."""

    def __init__(self, spec: ExecutorSpec) -> None:
        self.spec = spec
        distributed = _import_distributed()
        self._cluster: Any = None
        if spec.scheduler is not None:
            try:
                self._client = distributed.Client(spec.scheduler,
                                                  timeout=DASK_CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--scheduler {spec.scheduler!r}: cannot connect to a Dask "
                                 f"scheduler ({type(exc).__name__}: {exc})") from None
        else:
            self._cluster = distributed.LocalCluster(
                n_workers=spec.workers, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.ERROR)
            self._client = distributed.Client(self._cluster)

    def close(self) -> None:
        """Close the client (and the LocalCluster this executor started)."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def map(self, fn: Callable[[T], R], tasks: Sequence[T],
            progress: Progress | None = None) -> list[R]:
        """See :meth:`Executor.map`."""
        from distributed import as_completed

        if not tasks:
            return []
        futs = [self._client.submit(fn, t, pure=False) for t in tasks]
        index = {f.key: k for k, f in enumerate(futs)}
        out: list[Any] = [None] * len(tasks)
        done = 0
        try:
            for f in as_completed(futs):
                out[index[f.key]] = f.result()
                done += 1
                if progress is not None:
                    progress(done, len(tasks))
        except BaseException:
            self._client.cancel(futs)
            raise
        return out


def open_executor(spec: ExecutorSpec) -> Executor:
    """The executor of a validated spec (use as a context manager).

    Parameters
    ----------
    spec : ExecutorSpec
        From :func:`executor_spec`.

    Returns
    -------
    Executor
        ``processes`` with one worker is the :class:`SerialExecutor`.
    """
    if spec.kind == "dask":
        return DaskExecutor(spec)
    if spec.kind == "processes" and spec.workers > 1:
        return ProcessExecutor(spec)
    return SerialExecutor(spec)


def using(executor: ExecutorSpec | Executor) -> contextlib.AbstractContextManager[Executor]:
    """A context manager giving an executor: a new one for a spec (closed at the end of the
    block), or an already open one as it is (its owner closes it)."""
    if isinstance(executor, Executor):
        return contextlib.nullcontext(executor)
    return open_executor(executor)


__all__ = ["DASK_CONNECT_TIMEOUT", "EXECUTORS", "DaskExecutor", "Executor", "ExecutorSpec",
           "ProcessExecutor", "SerialExecutor", "executor_spec", "open_executor", "using"]
