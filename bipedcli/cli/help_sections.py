"""``--help`` option lists grouped into sections, one per run type (and the shared ones).

``simulate`` serves five run types (the 5-link walker under ffpd/phase, the SLIP-SL / VSLIP-SL
templates, task-fl, the robot on VSLIP-SL, vs-ba); its options are listed under the run type
that reads them instead of one flat list. The grouping is data (:data:`SIMULATE_SECTIONS`);
an option that no section names is listed under "Other options", so none is ever hidden, and a
test keeps every option of ``simulate`` in a section.
"""

from __future__ import annotations

from typing import Any, ClassVar

from typer.core import TyperCommand

#: Section title -> parameter names, in the order shown by ``bipedcli simulate --help``.
SIMULATE_SECTIONS: dict[str, tuple[str, ...]] = {
    "Run": ("controller", "model", "gains", "duration", "steps", "push", "torque_limit",
            "fail_on_fall", "force", "name"),
    "Terrain and ground": ("terrain", "delta", "seed", "step_edges", "step_heights",
                           "slope_deg", "terrain_file", "ground", "k", "d", "soft_damping",
                           "soft_touchdown"),
    "Integrator": ("method", "rtol", "atol", "max_step"),
    "5-link walker (--controller ffpd | phase)": (
        "interpolation", "stepdown", "springs", "controller_springs", "velocity_ref",
        "phase_outputs",
        "fall_rules", "fall_limit"),
    "Task-space tracking of SLIP-SL (--controller task-fl)": (
        "weights", "feedforward", "ds_allocation", "weighting", "ds_ankle", "friction",
        "ss_allocation", "task_weights"),
    "Robot on VSLIP-SL (--controller vslipsl) and vs-ba": (
        "template_response", "bilateral_feet", "switch_blend", "torso_acc", "landing_speed",
        "liftoff"),
    "Variable-stiffness springs (--controller vs-ba)": (
        "stiffness_control", "stiffness_law", "ds_control", "contact_limits",
        "stiffness_max", "decoder_tolerance", "gravity_fade"),
    "Disturbance maps (--push-grid)": ("push_grid", "push_window", "workers", "keep_runs"),
    "Spec files and help": ("spec", "print_spec", "help"),
}


def section_of(name: str, sections: dict[str, tuple[str, ...]]) -> str:
    """The section title listing parameter ``name`` ("Other options" if none does)."""
    return next((title for title, names in sections.items() if name in names), "Other options")


class SectionedCommand(TyperCommand):
    """A command whose options are listed in the sections of :attr:`sections`."""

    sections: ClassVar[dict[str, tuple[str, ...]]] = {}

    def format_options(self, ctx: Any, formatter: Any) -> None:
        """Write the arguments, then each non-empty section of options, then the rest."""
        args, groups = [], {title: [] for title in (*self.sections, "Other options")}
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if param.param_type_name == "argument":
                args.append(record)
            else:
                groups[section_of(param.name or "", self.sections)].append(record)
        if args:
            with formatter.section("Arguments"):
                formatter.write_dl(args)
        for title, records in groups.items():
            if records:
                with formatter.section(title):
                    formatter.write_dl(records)


class SimulateCommand(SectionedCommand):
    """``bipedcli simulate``: options grouped by run type."""

    sections = SIMULATE_SECTIONS
