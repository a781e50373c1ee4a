"""Run types: one object per kind of closed-loop run, and the one dispatch through them.

``bipedcli simulate`` serves six run types: the 5-link walker under its two controllers
(``ffpd``, chapter 4; ``phase``, chapter 6), the robot tracking SLIP-SL in task space
(``task-fl``, section 2.3), the robot on VSLIP-SL's responses (``vslipsl``, sections
3.2.2-3.2.3), the robot with variable-stiffness biarticular springs (``vs-ba``, chapter 7) and
the SLIP-SL / VSLIP-SL templates themselves (``template``, section 3.3.1). Each is a
:class:`RunType` here: which request selects it, which :class:`~bipedcli.simulate.runs.RunRequest`
fields it reads, and its simulate function (each one builds the canonical spec and the entry
of its kind). Everything that runs a simulation -- the CLI, the claims, the sweeps, the push
maps, the tunes and the Poincaré analysis -- goes through :func:`simulate_request`, and
:func:`check_reads` refuses, before any work, an option the chosen run type does not read
(one line naming the option, the run types that read it and the chosen one).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any

from bipedcli.errors import InputError
from bipedcli.simulate.walker import TORQUE_LIMIT
from bipedcli.store import Entry, Library

#: ``progress(t, duration)`` [s, s] at every touch-down.
Progress = Callable[[float, float], Any]

#: Request fields every run type reads (or that select the run type).
COMMON = frozenset({"gait", "model", "duration"})
#: Where a field applies when it is not "with the run types that read it" (the controller
#: selects the robot's run types; the template has none).
WHERE = {"controller": "--model 5link"}

_INTEGRATOR = frozenset({"method", "rtol", "atol", "max_step"})
_TERRAIN = frozenset({"terrain", "delta", "seed", "step_edges", "step_heights", "slope_deg",
                      "terrain_file", "ground", "k", "d", "soft_damping", "soft_touchdown"})
_WALKER = _INTEGRATOR | _TERRAIN | {"controller", "gains", "steps", "pushes", "torque_limit",
                                    "limits", "springs"}
_ON_TEMPLATE = frozenset({"controller", "pushes", "torque_limit", "bilateral_feet", "liftoff",
                          "switch_blend"})


@dataclass(frozen=True)
class RunType:
    """One kind of closed-loop run.

    Attributes
    ----------
    name : str
        The name users select it by (the ``--controller`` value; ``template`` for
        ``--model slipsl|vslipsl``).
    title : str
        What it is, with the thesis section (for messages and ``--help``).
    reads : frozenset of str
        :class:`~bipedcli.simulate.runs.RunRequest` fields it reads besides :data:`COMMON`.
    simulate : str
        ``module:function`` of its ``simulate(request, library, force, progress)``
        (imported when first used: each run type's model code is only loaded when it runs).
    default_torque_limit : float, optional
        Actuator limit [Nm] when the request gives none; ``None``: the run type finds its own
        (the walker: the limit its gait was optimized with).
    """

    name: str
    title: str
    reads: frozenset[str]
    simulate: str
    default_torque_limit: float | None = None

    @property
    def selector(self) -> str:
        """The option that selects the run type (``--controller ffpd``)."""
        return "--model slipsl|vslipsl" if self.name == "template" else \
            f"--controller {self.name}"

    def run(self, request: Any, library: Library, force: bool = False,
            progress: Progress | None = None) -> tuple[Entry, bool]:
        """Simulate ``request`` (or read it back from ``library``); ``(entry, cached)``."""
        module, func = self.simulate.split(":")
        return getattr(importlib.import_module(module), func)(request, library, force=force,
                                                              progress=progress)


#: The run types, in the order of the thesis's chapters that use them.
RUN_TYPES: dict[str, RunType] = {rt.name: rt for rt in (
    RunType("ffpd", "5-link walker, feed-forward + PD on the joint reference (chapter 4)",
            _WALKER | {"interpolation"}, "bipedcli.simulate.runs:simulate_walker"),
    RunType("phase", "5-link walker, phase-based output tracking (chapter 6, eq. 6.15)",
            _WALKER | {"stepdown", "velocity_ref", "controller_springs",
                                    "phase_outputs"},
            "bipedcli.simulate.runs:simulate_walker"),
    RunType("task-fl", "robot tracking SLIP-SL in task space (section 2.3)",
            _INTEGRATOR | {"controller", "gains", "torque_limit", "weights", "feedforward",
                           "ds_allocation",
                           "weighting", "ds_ankle", "friction", "ss_allocation",
                           "task_weights"},
            "bipedcli.simulate.tracking:simulate_taskfl", TORQUE_LIMIT),
    RunType("vslipsl", "robot on VSLIP-SL's responses (sections 3.2.2-3.2.3)",
            _ON_TEMPLATE | {"weights", "template_response", "torso_acc", "landing_speed"},
            "bipedcli.simulate.vslipsl_robot:simulate_vslipsl_robot", TORQUE_LIMIT),
    RunType("vs-ba", "robot with variable-stiffness biarticular springs (chapter 7)",
            _ON_TEMPLATE | {"stiffness_control", "stiffness_law", "ds_control", "gravity_fade",
                            "contact_limits", "stiffness_max", "decoder_tolerance"},
            "bipedcli.simulate.vsba_robot:simulate_vsba", TORQUE_LIMIT),
    RunType("template", "the SLIP-SL / VSLIP-SL template itself (section 3.3.1)",
            _INTEGRATOR | {"steps", "pushes"}, "bipedcli.simulate.template:simulate_template"),
)}

#: Request fields whose CLI flag is not ``--`` + the field name with dashes.
FLAGS = {
    "pushes": "--push", "limits": "--fall-rules/--fall-limit",
    "template_response": "--no-template-response",
    "bilateral_feet": "--bilateral-feet/--unilateral-feet",
    "stiffness_control": "--no-stiffness-control", "gravity_fade": "--gravity-fade",
}


def flag_of(field_name: str) -> str:
    """The CLI flag of a request field (``max_step`` -> ``--max-step``)."""
    return FLAGS.get(field_name, "--" + field_name.replace("_", "-"))


def run_type_of(request: Any) -> RunType:
    """The run type a request selects.

    Parameters
    ----------
    request : RunRequest or TemplateRequest
        A closed-loop run request.

    Raises
    ------
    InputError
        An unknown ``--controller`` (one line listing the run types).
    """
    from bipedcli.simulate.template import TemplateRequest

    if isinstance(request, TemplateRequest) or getattr(request, "model", "5link") != "5link":
        return RUN_TYPES["template"]
    rt = RUN_TYPES.get(request.controller)
    if rt is None or rt.name == "template":
        allowed = ", ".join(n for n in RUN_TYPES if n != "template")
        raise InputError(f"--controller {request.controller!r} unknown; allowed: {allowed}")
    return rt


def readers_of(field_name: str) -> list[RunType]:
    """The run types that read a request field, in :data:`RUN_TYPES` order."""
    return [rt for rt in RUN_TYPES.values() if field_name in rt.reads]


def _describe_readers(readers: list[RunType]) -> str:
    controllers = [rt.name for rt in readers if rt.name != "template"]
    parts = [f"--controller {' or '.join(controllers)}"] if controllers else []
    if any(rt.name == "template" for rt in readers):
        parts.append("--model slipsl|vslipsl")
    return " or ".join(parts)


def check_reads(request: Any) -> RunType:
    """Refuse a request that sets a field its run type does not read; return the run type.

    A field counts as set when it differs from the request class's default.

    Raises
    ------
    InputError
        ``--friction: only with --controller task-fl; run type 'phase' (...) does not read
        it`` -- one line, the first such option.
    """
    rt = run_type_of(request)
    defaults = type(request)(gait="")
    for f in fields(request):
        if f.name in COMMON or f.name in rt.reads:
            continue
        if getattr(request, f.name) != getattr(defaults, f.name):
            where = WHERE.get(f.name) or _describe_readers(readers_of(f.name))
            raise InputError(f"{flag_of(f.name)}: only with {where}; run type "
                             f"{rt.name!r} ({rt.title}) does not read it")
    return rt


def template_request(request: Any) -> Any:
    """A :class:`~bipedcli.simulate.template.TemplateRequest` from a ``RunRequest`` whose
    ``model`` is a template (the fields a template run reads; others were refused)."""
    from bipedcli.simulate.template import TemplateRequest

    if isinstance(request, TemplateRequest):
        return request
    return TemplateRequest(gait=request.gait, model=request.model, pushes=request.pushes,
                           duration=request.duration, steps=request.steps,
                           method=request.method, rtol=request.rtol, atol=request.atol,
                           max_step=request.max_step)


def simulate_request(request: Any, library: Library, force: bool = False,
                     progress: Progress | None = None) -> tuple[Entry, bool]:
    """Simulate any run request (or read it back): the one dispatch over the run types.

    Parameters
    ----------
    request : RunRequest or TemplateRequest
        What to simulate.
    library : Library
        Where the gait is read and the run stored.
    force : bool
        Re-run even when stored.
    progress : callable, optional
        ``progress(t, duration)`` [s, s] at every touch-down.

    Returns
    -------
    tuple of (Entry, bool)
        The run entry and whether it came from the cache.
    """
    from bipedcli.simulate.template import TemplateRequest

    rt = run_type_of(request)
    if not isinstance(request, TemplateRequest):
        check_reads(request)
        if rt.name == "template":
            request = template_request(request)
        elif request.torque_limit is None and rt.default_torque_limit is not None:
            request = replace(request, torque_limit=rt.default_torque_limit)
    return rt.run(request, library, force=force, progress=progress)


__all__ = ["COMMON", "RUN_TYPES", "RunType", "check_reads", "flag_of", "readers_of",
           "run_type_of", "simulate_request", "template_request"]
