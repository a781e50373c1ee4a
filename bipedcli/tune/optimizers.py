"""Ask/tell adapters over maintained optimizer libraries (no optimizer is written here).

Both work on the unit box ``[0, 1]^dim`` (the gains are scaled by
:meth:`bipedcli.tune.problem.GainSpace.to_gains`), ask a whole generation of ``pop`` points
at once and are told the values in the order they were asked, so a seed fixes the whole
history whatever executor evaluated the points.

``pso``
    Particle swarm optimization (Kennedy & Eberhart 1995, the thesis's [12]) from pymoo
    (``pymoo.algorithms.soo.nonconvex.pso.PSO``): the first generation a Latin hypercube
    sample, then ``v = w v + c1 r1 (p_best - x) + c2 r2 (g_best - x)`` with velocities
    clamped to ``vmax`` of the box. The thesis calls its PSO "simple": we read it as the
    constant-coefficient swarm (``adaptive = False``, no perturbation of the best particle;
    pymoo's defaults w = 0.9, c1 = c2 = 2, vmax = 0.2 of the box). pymoo's random stream
    is its own ``numpy.random.Generator`` seeded by ``seed``.
``cma``
    CMA-ES (Hansen) from the reference implementation ``cma``: start at the centre of the
    box, step size ``sigma0 = 0.25`` of the box, box constraints by ``cma``'s bound
    transform, population ``pop``. ``cma`` draws from NumPy's global random state (seeded by
    its ``seed`` option): the adapter keeps that state to itself between asks, so an
    evaluation in this process (``--executor serial``) cannot change the next generation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bipedcli.errors import InputError

METHODS = ("pso", "cma")
#: pymoo's PSO coefficients used (the "simple" constant-coefficient reading).
PSO_SETTINGS = {"w": 0.9, "c1": 2.0, "c2": 2.0, "max_velocity_rate": 0.2, "adaptive": False,
                "pertube_best": False, "initial_velocity": "random", "sampling": "lhs"}
#: CMA-ES settings used (box units).
CMA_SETTINGS = {"x0": "centre", "sigma0": 0.25, "bounds": "cma BoundTransform"}


class Optimizer:
    """``ask() -> (pop, dim)`` points of the unit box; ``tell(values)`` in the same order."""

    name = ""

    def ask(self) -> np.ndarray:
        """The next generation, shape ``(pop, dim)``, in ``[0, 1]``."""
        raise NotImplementedError

    def tell(self, values: np.ndarray) -> None:
        """The criterion of each point of the last :meth:`ask`, in its order."""
        raise NotImplementedError


def _import(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"bipedcli tune needs {module.split('.')[0]}: pip install "
                         "'bipedcli[tune]'") from None


class PSOAdapter(Optimizer):
    """pymoo's PSO with constant coefficients (see the module docstring)."""

    name = "pso"

    def __init__(self, dim: int, pop: int, seed: int) -> None:
        problem_mod = _import("pymoo.core.problem")
        pso_mod = _import("pymoo.algorithms.soo.nonconvex.pso")
        from pymoo.core.termination import NoTermination

        self._problem = problem_mod.Problem(n_var=dim, n_obj=1, xl=np.zeros(dim),
                                            xu=np.ones(dim))
        s = PSO_SETTINGS
        self._algo = pso_mod.PSO(pop_size=pop, w=s["w"], c1=s["c1"], c2=s["c2"],
                                 adaptive=s["adaptive"], pertube_best=s["pertube_best"],
                                 initial_velocity=s["initial_velocity"],
                                 max_velocity_rate=s["max_velocity_rate"])
        self._algo.setup(self._problem, termination=NoTermination(), seed=int(seed),
                         verbose=False)
        self._pop: Any = None

    def ask(self) -> np.ndarray:
        """See :meth:`Optimizer.ask`."""
        self._pop = self._algo.ask()
        return np.clip(np.asarray(self._pop.get("X"), dtype=float), 0.0, 1.0)

    def tell(self, values: np.ndarray) -> None:
        """See :meth:`Optimizer.tell`."""
        from pymoo.core.evaluator import Evaluator
        from pymoo.problems.static import StaticProblem

        F = np.asarray(values, dtype=float).reshape(-1, 1)
        Evaluator().eval(StaticProblem(self._problem, F=F), self._pop)
        self._algo.tell(infills=self._pop)


class CMAAdapter(Optimizer):
    """``cma.CMAEvolutionStrategy`` on the unit box (see the module docstring)."""

    name = "cma"

    def __init__(self, dim: int, pop: int, seed: int) -> None:
        cma = _import("cma")
        outer = np.random.get_state()
        try:
            # cma's seed 0 means "a random seed": shift by one so every --seed is fixed
            self._es = cma.CMAEvolutionStrategy(
                np.full(dim, 0.5), CMA_SETTINGS["sigma0"],
                {"seed": int(seed) + 1, "bounds": [0.0, 1.0], "popsize": int(pop),
                 "verbose": -9, "verb_log": 0, "verb_disp": 0})
            self._state = np.random.get_state()
        finally:
            np.random.set_state(outer)
        self._x: list[np.ndarray] = []

    def _own_rng(self, fn: Any) -> Any:
        outer = np.random.get_state()
        np.random.set_state(self._state)
        try:
            return fn()
        finally:
            self._state = np.random.get_state()
            np.random.set_state(outer)

    def ask(self) -> np.ndarray:
        """See :meth:`Optimizer.ask`."""
        self._x = self._own_rng(self._es.ask)
        return np.clip(np.asarray(self._x, dtype=float), 0.0, 1.0)

    def tell(self, values: np.ndarray) -> None:
        """See :meth:`Optimizer.tell`."""
        vals = [float(v) for v in values]
        self._own_rng(lambda: self._es.tell(self._x, vals))


def make_optimizer(method: str, dim: int, pop: int, seed: int) -> Optimizer:
    """The adapter of ``--method`` (``pso`` or ``cma``).

    Raises
    ------
    InputError
        An unknown method, or the library is not installed.
    """
    if method == "pso":
        return PSOAdapter(dim, pop, seed)
    if method == "cma":
        return CMAAdapter(dim, pop, seed)
    raise InputError(f"--method {method!r} unknown; allowed: {', '.join(METHODS)}")


def settings(method: str) -> dict[str, Any]:
    """The method's settings with the library version (stored in the tune entry's key)."""
    import importlib.metadata as md

    lib = "pymoo" if method == "pso" else "cma"
    try:
        version = md.version(lib)
    except md.PackageNotFoundError:
        raise InputError(f"bipedcli tune --method {method} needs {lib}: pip install "
                         "'bipedcli[tune]'") from None
    return {"library": lib, "library_version": version,
            **(PSO_SETTINGS if method == "pso" else CMA_SETTINGS)}


__all__ = ["CMA_SETTINGS", "METHODS", "PSO_SETTINGS", "CMAAdapter", "Optimizer", "PSOAdapter",
           "make_optimizer", "settings"]
