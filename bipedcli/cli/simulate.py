"""``bipedcli simulate``: a stored gait walking in closed loop (thesis chapters 4 and 6)."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from bipedcli.cli.naming import NameOption, naming_library
from bipedcli.cli.output import emit, info, table
from bipedcli.cli.progress import SimProgress
from bipedcli.cli.run_report import finish_run
from bipedcli.cli.state import STATE
from bipedcli.cli.units import metric_header
from bipedcli.errors import InputError
from bipedcli.readings import DEFAULT_FALL_RULES, DEFAULT_PHASE_OUTPUTS
from bipedcli.store import Entry, open_library

_SUMMARY_KEYS = ("outcome", "fall_reason", "fall_rule", "fall_rules", "fall_time", "t_end",
                 "steps", "distance",
                 "avg_speed", "sr", "cot", "max_abs_u", "zmp_min", "zmp_max", "tracking_rms",
                 "mean_step_time", "mean_step_length", "reference_switches", "remaps",
                 "saturated_fraction", "max_penetration", "min_ground_force",
                 "real_time_factor")
#: Extra rows of a task-fl run (section 2.4: CoP of the 0.30 m foot, template's CoT/speed).
_TASKFL_KEYS = ("liftoffs", "cop_min", "cop_max", "cop_violation", "cop_violation_fraction",
                "cop_ss_violation_fraction", "cop_ds_violation_fraction",
                "template_cop_ss_min", "template_cop_ss_max", "ds_allocation_relaxed_fraction",
                "ss_cop_at_limit_fraction", "ss_allocation_relaxed_fraction", "max_abs_u_raw",
                "com_rms", "swing_rms", "trunk_rms", "phase_order_ok",
                "reference_cot", "reference_avg_speed")
#: Extra rows of a --controller vslipsl run (section 3.3.2: ZMP range, encoder/decoder times).
_VSLIPSL_KEYS = ("max_abs_u_raw", "zmp_ss_min", "zmp_ss_max", "min_stance_normal_force",
                 "min_front_normal_force", "foot_pulled", "max_abs_u_template_ss",
                 "max_abs_u_template_ds",
                 "encode_calls", "encode_mean_s", "encode_max_s", "decode_calls",
                 "decode_mean_s", "decode_max_s", "reference_cot", "reference_avg_speed")
#: Extra rows of a --controller vs-ba run (chapter 7: stiffness inputs, energy ratios).
_VSBA_KEYS = ("max_abs_u_raw", "u_ba_st_min", "u_ba_st_max", "u_ba_sw_min", "u_ba_sw_max",
              "p_st_min", "p_st_max", "p_sw_min", "p_sw_max", "max_abs_spring_torque",
              "stiffness_min", "stiffness_max", "min_stance_normal_force",
              "stance_pull_time", "stance_pull_fraction", "decoder_inexact",
              "decoder_residual_max", "double_stances", "double_stance_fraction",
              "ds_time_mean", "ds_support_min", "encode_mean_s", "encode_max_s",
              "decode_mean_s", "decode_max_s", "reference_cot", "reference_avg_speed")


def _floats(text: str | None, what: str) -> tuple[float, ...]:
    if not text:
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} {text!r} must be comma-separated numbers") from None


def _summary(entry: Entry, cached: bool) -> dict[str, Any]:
    return {"id": entry.id, "kind": entry.kind, "subkind": entry.subkind,
            "status": entry.status, "cached": cached,
            "outcome": entry.metrics.get("outcome"), "metrics": entry.metrics,
            "spec": entry.spec}


def _render(entry: Entry, cached: bool) -> None:
    s = entry.solver
    sp = entry.spec
    c = sp.get("controller", {})
    ig = sp.get("integrator", {})
    rows: list[tuple[str, Any]] = [
        ("run id", entry.id),
        ("gait", sp.get("gait", "")[:12]),
        ("controller", f"{c.get('name')} (gains {c.get('gains')}, {c.get('interpolation')})"),
        ("terrain", ", ".join(f"{k}={v}" for k, v in sp.get("terrain", {}).items())),
        ("pushes", len(sp.get("pushes", []))),
        ("ground", ", ".join(f"{k_}={v}" for k_, v in sp.get("ground", {}).items())),
        ("torque limit [Nm]", sp.get("torque_limit")),
        ("integrator", f"{ig['method']} rtol={ig['rtol']:g} atol={ig['atol']:g} "
                       f"max_step={ig['max_step']}"),
        ("status", f"{entry.status} ({'cached' if cached else 'simulated'})"),
        ("wall time [s]", f"{s.get('sim_wall_time_s', 0.0):.3f} simulation, "
                          f"{s.get('t_total_s', 0.0):.3f} total"),
    ]
    if "springs" in sp:  # --springs: the gait's biarticular springs replaced
        rows.insert(6, ("springs", f"r = {sp['springs']['r']:g}, kappa_bar = "
                                   f"{sp['springs']['kappa_bar']:g} Nm (replaced)"))
    keys = _SUMMARY_KEYS + (_TASKFL_KEYS if entry.subkind == "task-fl" else ())
    if entry.subkind == "vslipsl-robot":
        keys = _SUMMARY_KEYS + _VSLIPSL_KEYS
        rs = sp.get("settings", {})
        rows[2] = ("controller", f"vslipsl (gains {c.get('gains')}, template response "
                                 f"{c.get('template_response')}, W diag {c.get('W_diag')}, "
                                 f"blend {rs.get('switch_blend')} s, torso {rs.get('torso_acc')}, "
                                 f"lift-off {rs.get('liftoff')}, landing "
                                 f"{rs.get('landing_speed')} m/s, feet {sp.get('feet')})")
    if entry.subkind == "vs-ba":
        keys = _SUMMARY_KEYS + _VSBA_KEYS
        rows[2] = ("controller", f"vs-ba (gains {c.get('gains')}, stiffness control "
                                 f"{c.get('stiffness_control')}, law {c.get('stiffness_law')}, "
                                 f"C {c.get('C')}, lift-off {c.get('liftoff')}, feet "
                                 f"{sp.get('feet')}, double stance {c.get('ds_control')}, "
                                 f"contact limits {c.get('contact_limits', False)})")
    if entry.subkind == "task-fl":
        ts = sp.get("settings", {})
        rows[2] = ("controller", f"task-fl (gains {c.get('gains')}, W diag {c.get('W_diag')}, "
                                 f"feedforward {c.get('feedforward')}, double stance "
                                 f"{ts.get('ds_allocation')}/{ts.get('weighting')}, ankle "
                                 f"{ts.get('ds_ankle')}, friction {ts.get('friction')}, "
                                 f"single stance {ts.get('ss_allocation', 'fl')})")
    rows += [(metric_header(k), entry.metrics.get(k)) for k in keys if k in entry.metrics]
    emit(_summary(entry, cached), table(None, ["quantity", "value"], rows))


def simulate(
    gait: Annotated[str, typer.Argument(help="Gait id (prefix) or reference name, e.g. ch6-ba.")],
    controller: Annotated[str, typer.Option(
        help="ffpd (section 4.3) | phase (section 6.3) | task-fl (section 2.3, SLIP-SL gaits) "
             "| vslipsl (section 3.2.2, the Table 3.2 robot on VSLIP-SL, SLIP-SL gaits) "
             "| vs-ba (chapter 7, the Table 7.1 point-foot robot with variable-stiffness "
             "biarticular springs on VSLIP-SL, SLIP-SL gaits)."
    )] = "phase",
    gains: Annotated[str | None, typer.Option(
        help="ffpd: 550-40 | table-4.3 | Kp,Kd; phase: Kp,Kd (default 9700,220); "
             "task-fl: table-2.2 | six numbers; any: tune:ID (a tune's best gains).")] = None,
    interpolation: Annotated[str, typer.Option(
        help="ffpd reference between collocation points: linear | collocation.")] = "linear",
    stepdown: Annotated[str, typer.Option(
        help="phase: stepping-down gait: auto | none | gait id.")] = "auto",
    terrain: Annotated[str, typer.Option(help="flat | rough | steps | slope | csv.")] = "flat",
    delta: Annotated[float, typer.Option(help="Rough terrain amplitude [m], 0..0.1.")] = 0.0,
    seed: Annotated[int, typer.Option(help="Rough terrain seed.")] = 0,
    step_edges: Annotated[str | None, typer.Option(
        help="steps terrain: edge positions [m], e.g. 1.0,2.0.")] = None,
    step_heights: Annotated[str | None, typer.Option(
        help="steps terrain: heights after each edge [m], e.g. 0.02,0.0.")] = None,
    slope_deg: Annotated[float, typer.Option(help="slope terrain angle [deg].")] = 0.0,
    terrain_file: Annotated[str | None, typer.Option(
        help="csv terrain: two columns x,y [m].")] = None,
    duration: Annotated[float, typer.Option(help="Simulated time [s].")] = 10.0,
    steps: Annotated[int | None, typer.Option(help="Stop after this many steps.")] = None,
    push: Annotated[list[str] | None, typer.Option(
        help="Push at the hip t0:t1:fx:fy [s, s, N, N]; repeatable.")] = None,
    method: Annotated[str | None, typer.Option(
        help="Integrator: RK45C (default: RK45's steps, one compiled call per step, 2x "
             "faster) | RK45 (SciPy's) | DOP853 | LSODA | ... .")] = None,
    rtol: Annotated[float | None, typer.Option(help="Relative tolerance (default 1e-5).")] = None,
    atol: Annotated[float | None, typer.Option(help="Absolute tolerance (default 1e-5).")] = None,
    max_step: Annotated[float | None, typer.Option(
        help="Largest integrator step [s] (default: none).")] = None,
    torque_limit: Annotated[float | None, typer.Option(
        help="Actuator saturation [Nm] (default: the limit the gait was optimized with, "
             "200 Nm for the reference gaits; recorded in the run).")] = None,
    springs: Annotated[str | None, typer.Option(
        help="phase, ffpd: replace the gait's biarticular springs by R,KAPPA_BAR (lever-arm "
             "ratio r in 0.01..5, kappa_bar in 0..2000 Nm; same reference trajectory; "
             "docs/sweep.md).")] = None,
    ground: Annotated[str, typer.Option(
        help="rigid | soft (floating base on a spring-damper ground, eq. 6.10).")] = "rigid",
    k: Annotated[float, typer.Option("--k", help="Soft-ground stiffness [N/m].")] = 90e3,
    d: Annotated[float, typer.Option("--d", help="Soft-ground damping [N s/m].")] = 10.0,
    soft_damping: Annotated[str, typer.Option(
        help="--ground soft: eq. 6.10's damping, contact (only while the foot penetrates) | "
             "always (also in the air, as printed; docs/chapter6.md).")] = "contact",
    soft_touchdown: Annotated[str, typer.Option(
        help="--ground soft: the new stance foot at touch-down, stop (default: stopped in x "
             "and y) | stop-x (horizontal impulse only; the default before 2026-12-21) | "
             "keep (no impulse).")] = "stop",
    fail_on_fall: Annotated[bool, typer.Option(
        help="Exit with code 1 when the robot falls.")] = False,
    velocity_ref: Annotated[str, typer.Option(
        help="phase: velocity reference of eq. 6.16, stored (the gait's theta_dot*(alpha)) "
             "| consistent ((d theta*/d alpha) alpha_dot; docs/chapter6.md).")] = "stored",
    controller_springs: Annotated[str, typer.Option(
        help="phase with --springs: the springs eq. 6.15 compensates, plant (the robot's "
             "actual springs, cancelled exactly) | gait (the ones the gait was optimized "
             "with: a controller that does not know they were swapped; docs/sweep.md).")
                                  ] = "plant",
    phase_outputs: Annotated[str, typer.Option(
        help="phase: the outputs y of eq. 6.17, joints (the four actuated joint angles) | "
             "torso (the absolute torso angle and three joint flexions; the default before "
             "2026-12-22; docs/chapter6.md).")] = DEFAULT_PHASE_OUTPUTS,
    fall_rules: Annotated[str, typer.Option(
        help="5-link: fall-rule set, knee-stop (every rule, the knees on a mechanical stop "
             "instead of the knee rule) | strict (every rule; the default before 2026-12-22) "
             "| thesis (alpha at lift-off above alpha*(T), and hip, torso top or a knee on "
             "the ground; docs/chapter6.md).")] = DEFAULT_FALL_RULES,
    fall_limit: Annotated[list[str] | None, typer.Option(
        help="5-link: override one limit of the set, NAME=VALUE or NAME=off, e.g. "
             "knee_min=-0.2 (rad), torso_max=off; repeatable.")] = None,
    weights: Annotated[str | None, typer.Option(
        help="task-fl: diagonal of W in eq. 2.41, five numbers > 0 (default identity).")
                       ] = None,
    feedforward: Annotated[bool, typer.Option(
        help="task-fl: add the template's acceleration to eqs. 2.32/2.40 (not in the thesis)."
    )] = False,
    ds_allocation: Annotated[str | None, typer.Option(
        help="task-fl double stance: contact (default: eq. 2.41's W-cost with both feet "
             "loaded, the CoP in the foot, |u| within the limit) | pinv (eq. 2.41 as printed)."
    )] = None,
    weighting: Annotated[str | None, typer.Option(
        help="task-fl: what W weights, generalized (S u, eq. 2.41 as printed; default) | "
             "joint (the joint torques).")] = None,
    ds_ankle: Annotated[str | None, typer.Option(
        help="task-fl: the foot that keeps the ankle motor in double stance, rear (default) "
             "| front (legs relabelled at impact, section 2.1.3).")] = None,
    friction: Annotated[float | None, typer.Option(
        help="task-fl with --ds-allocation contact: keep both ground forces in this "
             "friction cone (default none).")] = None,
    ss_allocation: Annotated[str | None, typer.Option(
        help="task-fl single stance: cop (default: eq. 2.31 whenever it keeps the CoP in the "
             "foot and |u| within the limit, else the closest task accelerations that do) | "
             "fl (eq. 2.31 as printed).")] = None,
    task_weights: Annotated[str | None, typer.Option(
        help="task-fl with --ss-allocation cop: weights of the CoM x, CoM y, swing x, "
             "swing y, trunk acceleration errors, five numbers > 0 (default 1,1,1,1,1).")
                            ] = None,
    template_response: Annotated[bool, typer.Option(
        "--template-response/--no-template-response",
        help="vslipsl: --no-template-response sets qddot* = 0 (eq. 3.35).")] = True,
    bilateral_feet: Annotated[bool | None, typer.Option(
        "--bilateral-feet/--unilateral-feet",
        help="vslipsl, vs-ba: hold the stance foot bilaterally (vs-ba default: pinned, "
             "section 7.1.2, its force reported; vslipsl default: unilateral, a diagnostic "
             "there) or make a pulled stance foot a fall.")] = None,
    stiffness_control: Annotated[bool, typer.Option(
        "--stiffness-control/--no-stiffness-control",
        help="vs-ba: --no-stiffness-control sets the biarticular stiffness inputs to 0 "
             "(springs at kappa; the comparison of section 7.3).")] = True,
    stiffness_law: Annotated[str, typer.Option(
        help="vs-ba: reading of eq. 7.36: deviation (u = C (p - 1) kappa) | literal "
             "(u = C p kappa).")] = "deviation",
    liftoff: Annotated[str | None, typer.Option(
        help="Lift-off rule. vslipsl: first (default: the CoM reaches L0_ds from the rear "
             "foot or the rear foot unloads, whichever comes first) | template (L0_ds only, "
             "as written) | force (unloading only). vs-ba: template (default: controller to "
             "single stance when the encoded template lifts off) | force (double stance "
             "control until the rear foot's force reaches 0).")] = None,
    ds_control: Annotated[str | None, typer.Option(
        help="vs-ba double stance: pd (default: eq. 7.21, u = v) | fl (eq. 7.18 with the "
             "constrained dynamics) | pd-gravity (pd plus the torques holding the robot "
             "against gravity); only pd is in the thesis (docs/vsba.md).")] = None,
    contact_limits: Annotated[bool | None, typer.Option(
        "--contact-limits/--no-contact-limits",
        help="vs-ba: in each phase the law's torques wherever they keep the feet loaded "
             "(>= 10 N) and within the torque limit, else the closest torques that do (a QP "
             "per evaluation; not in the thesis; default off).")] = None,
    stiffness_max: Annotated[float | None, typer.Option(
        help="vs-ba: largest biarticular spring stiffness kappa + u_ba [N/m] a variable-"
             "stiffness actuator gives (default 150000 = 2 kappa; inf: unbounded; the "
             "stiffness never goes below 0).")] = None,
    decoder_tolerance: Annotated[float | None, typer.Option(
        help="vs-ba: largest decoder residual [m] still used (a template slightly out of "
             "reach; default 0.01; 0: the decoder must converge).")] = None,
    gravity_fade: Annotated[bool | None, typer.Option(
        "--gravity-fade/--no-gravity-fade",
        help="vs-ba with --ds-control pd-gravity (or fl with --no-contact-limits): fade the "
             "compensation in over the reference blend (default off; refused where it has "
             "no effect).")] = None,
    switch_blend: Annotated[float | None, typer.Option(
        help="vslipsl, vs-ba: blend the references into the robot's state over this time "
             "after every touch-down and lift-off [s] (vslipsl default 0.1, vs-ba default 0; "
             "0: they jump, as written).")
                            ] = None,
    torso_acc: Annotated[str | None, typer.Option(
        help="vslipsl: consistent (default: qddot* with thetaddot5* = 0, as eqs. 3.31-3.32 "
             "fix the torso) | min-norm (eq. 3.33's minimum-norm qddot*).")] = None,
    landing_speed: Annotated[float | None, typer.Option(
        help="vslipsl: descent speed of a swing foot still in the air after the template's "
             "touch-down [m/s] (default 0.05; 0: the natural trajectory only).")] = None,
    force: Annotated[bool, typer.Option(help="Re-run even if the run is stored.")] = False,
    model: Annotated[str, typer.Option(
        help="5link | slipsl | vslipsl: simulate a SLIP-SL gait's template itself (section "
             "3.3.1; vslipsl: stiffness control of section 3.2.1).")] = "5link",
    push_grid: Annotated[str | None, typer.Option(
        help="Disturbance map (Fig. 3.11): one run per push fx=A:B:S,fy=C:D:S [N] in "
             "--push-window; stored as a sweep entry, printed as a table (o survived, x fell).")
                         ] = None,
    push_window: Annotated[str | None, typer.Option(
        help="--push-grid window t0:t1 [s] (default 10.0:10.1 5-link, 2.0:2.1 template).")
                           ] = None,
    workers: Annotated[int, typer.Option(
        help="--push-grid: local worker processes (results identical to 1).")] = 1,
    keep_runs: Annotated[bool, typer.Option(
        help="--push-grid: also store every point's run entry (resumable; ~1-5 MB each).")
                         ] = False,
    name: NameOption = None,
) -> None:
    """Simulate a stored gait in closed loop and store the run in the library.

    A run already in the library (same gait, controller, terrain, pushes, settings)
    is read back instead of simulated again (--force re-runs).
    A fall is a result, not an error (exit 0) unless --fail-on-fall is given.

    Examples:

    \b
      bipedcli simulate ch6-ba --controller phase --terrain rough --delta 0.05 --seed 3
      bipedcli simulate ch4-min-sr-ba --controller ffpd --gains table-4.3
      bipedcli simulate ch4-min-sr-ba --controller ffpd --push 5.0:5.1:-100:0
      bipedcli --json simulate 3fa2 --controller phase --duration 20 --fail-on-fall
      bipedcli simulate ch6-ba --ground soft --k 90e3 --d 10 --json
      bipedcli simulate ch6-ba --ground soft --k 60e3 --d 10 --soft-touchdown stop
      bipedcli simulate slipsl-A --controller task-fl --gains table-2.2 --duration 10
      bipedcli simulate slipsl-A --controller task-fl --ds-allocation pinv --duration 10
      bipedcli simulate slipsl-A --controller task-fl --ss-allocation fl  # eq. 2.31 as printed
      bipedcli simulate slipsl-A --model vslipsl --push 2.0:2.1:50:50 --duration 10
      bipedcli simulate slipsl-ch3 --controller vslipsl --push 10.0:10.1:-100:0 --duration 12
      bipedcli simulate slipsl-ch3 --controller vslipsl --switch-blend 0 --liftoff template
      bipedcli simulate slipsl-A --model vslipsl --push-grid fx=-150:150:50,fy=-150:150:50
      bipedcli simulate slipsl-vsba --controller vs-ba --push 10.0:10.1:-100:0 --duration 12
      bipedcli simulate slipsl-vsba --controller vs-ba --no-stiffness-control --duration 12
      bipedcli simulate slipsl-vsba --controller vs-ba --ds-control fl --contact-limits
      bipedcli simulate ch6-ba --push-grid fx=-300:300:100,fy=-300:300:100 --workers 2
      bipedcli simulate ch6-ba --springs 2.2,105 --terrain rough --delta 0.05 --seed 3
      bipedcli simulate ch6-ba --springs 2.2,105 --controller-springs gait
      bipedcli simulate ch6-ba --fall-rules thesis --terrain rough --delta 0.05 --seed 3
      bipedcli simulate ch6-ba --fall-limit knee_min=-0.2 --terrain rough --delta 0.05
      bipedcli simulate ch6-ba --phase-outputs torso --fall-rules strict --terrain rough
      bipedcli simulate ch6-ba --terrain rough --delta 0.02 --seed 3 --name rough-2cm
    """
    from bipedcli.cli.simulate_template import check_model
    from bipedcli.cli.simulate_template import render as render_template
    from bipedcli.simulate.run_types import check_reads, simulate_request, template_request
    from bipedcli.simulate.runs import RunRequest
    from bipedcli.simulate.springs import parse_springs
    from bipedcli.simulate.walker import fall_limits

    if push is not None and len(push) == 0:
        push = None
    from bipedcli.cli.pushmap_render import parse_options

    push_map = parse_options(push_grid, push_window, workers,  # None without --push-grid
                             fail_on_fall=fail_on_fall, keep_runs=keep_runs)
    check_model(model)
    if gains is not None and gains.startswith("tune:"):  # the best gains of a tune entry
        from bipedcli.tune.run import tuned_gains

        gains = tuned_gains(open_library(STATE.library), gains, controller)
    req = RunRequest(
        gait=gait, controller=controller, gains=gains, interpolation=interpolation,
        stepdown=stepdown, terrain=terrain, delta=delta, seed=seed,
        step_edges=_floats(step_edges, "--step-edges"),
        step_heights=_floats(step_heights, "--step-heights"), slope_deg=slope_deg,
        terrain_file=terrain_file, duration=duration, steps=steps, pushes=tuple(push or ()),
        method=method, rtol=rtol, atol=atol, max_step=max_step, torque_limit=torque_limit,
        ground=ground, k=k, d=d, weights=weights, feedforward=feedforward,
        template_response=template_response, bilateral_feet=bilateral_feet,
        stiffness_control=stiffness_control, stiffness_law=stiffness_law, liftoff=liftoff,
        ds_allocation=ds_allocation, weighting=weighting, ds_ankle=ds_ankle, friction=friction,
        ss_allocation=ss_allocation, task_weights=task_weights,
        switch_blend=switch_blend, torso_acc=torso_acc, landing_speed=landing_speed,
        ds_control=ds_control, gravity_fade=gravity_fade, contact_limits=contact_limits,
        springs=parse_springs(springs), limits=fall_limits(fall_rules, fall_limit or ()),
        velocity_ref=velocity_ref, controller_springs=controller_springs,
        phase_outputs=phase_outputs, soft_damping=soft_damping, soft_touchdown=soft_touchdown,
        stiffness_max=stiffness_max, decoder_tolerance=decoder_tolerance, model=model,
    )
    run_type = check_reads(req)  # before any work: options this run type does not read
    if run_type.name == "template":
        req = template_request(req)
    if push_map is not None:  # disturbance map over pushes (bipedcli.analysis.pushmap)
        from bipedcli.cli.pushmap_render import run_push_map

        run_push_map(req, push_map, force, name=name)
        return
    lib = naming_library(open_library(STATE.library), name, "run")
    where = "" if run_type.name != "template" else f" ({model})"
    with SimProgress(f"simulate {gait}{where}") as progress:
        entry, cached = simulate_request(req, lib, force=force, progress=progress)
    if run_type.name == "template":
        finish_run(entry, cached, render_template, fail_on_fall, model)
        return
    ctrl = entry.spec.get("controller", {})
    if stepdown == "auto" and ctrl.get("name") == "phase" and ctrl.get("stepdown") is None:
        info(f"--stepdown auto: no stored stepping-down gait continues gait "
             f"{entry.spec['gait'][:12]}; walked without one ('bipedcli optimize stepdown "
             f"--from {entry.spec['gait'][:12]}' makes one)")
    finish_run(entry, cached, _render, fail_on_fall, "robot")
