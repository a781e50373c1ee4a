"""Gait-tracking controllers (thesis chapters 4 and 6), one module each.

``base``       the common interface (:class:`Controller`), reference segments and tables;
``reference``  reference tables from stored gaits (in time or in alpha);
``ffpd``       feed-forward + PD on the joint errors, time-based (section 4.3, eqs. 4.25-4.27);
``phase``      feedback linearization with references in alpha, eq. 6.14 remapping and the
               stepping-down switch (section 6.3, eqs. 6.14-6.17);
``task_fl``    task-space feedback linearization tracking a SLIP-SL template (section 2.3,
               eqs. 2.29-2.41; closed loop in :mod:`bipedcli.simulate.tracking`).
"""

from bipedcli.control.base import Controller, ReferenceTable, Segment, StepPlan
from bipedcli.control.ffpd import FFPD, GAIN_SETS
from bipedcli.control.phase import PhaseController

CONTROLLERS = ("ffpd", "phase")

__all__ = [
    "CONTROLLERS",
    "FFPD",
    "GAIN_SETS",
    "Controller",
    "PhaseController",
    "ReferenceTable",
    "Segment",
    "StepPlan",
]
