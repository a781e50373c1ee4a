"""SLIP-SL template gaits (thesis chapter 2, section 2.2): two-phase simultaneous parameter
and trajectory optimization on the collocation engine of :mod:`bipedcli.optimize`.

Modules: :mod:`~.settings` (eq. 2.17-2.28 values), :mod:`~.builder` (the problem, eq. 2.16),
:mod:`~.guess`, :mod:`~.runner` (library caching, trajectories A-D, families),
:mod:`~.metrics`, :mod:`~.trajectory` (natural trajectories of x_CoM, section 3.2.1),
:mod:`~.reintegrate` (``library verify --physics`` check).
"""
