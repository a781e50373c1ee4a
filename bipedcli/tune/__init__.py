"""Controller gains by particle swarm (thesis sections 2.4 and 4.4) and CMA-ES: ``bipedcli tune``.

:mod:`~bipedcli.tune.problem` (gain boxes, criteria, fall penalty, one evaluation),
:mod:`~bipedcli.tune.optimizers` (ask/tell adapters over pymoo's PSO and ``cma``),
:mod:`~bipedcli.tune.run` (the generation loop on the shared executors, the ``tune`` entry).
"""
