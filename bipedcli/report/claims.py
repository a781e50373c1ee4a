"""The thesis's closed-loop claims beside ours (``bipedcli report claims``).

A :class:`Claim` is one thing the thesis reports about a closed-loop run — an outcome (walks,
falls, survives a push) or a number (CoT, speed, ZMP range, solver time) — with the thesis's
value read from ``bipedcli/data/thesis_results.toml``, the runs of this package that test it
(ordinary run entries, simulated on first use and then read from the library cache:
:func:`bipedcli.simulate.run_types.simulate_request`, whatever the run type;
a delta-bar sweep entry, :func:`bipedcli.analysis.sweep.delta_bar_sweep`; or a template
Poincaré entry, :func:`bipedcli.analysis.template_poincare.analyse_template`) and how our
result reads. A claim with an outcome (walks, falls, recovers) gets a verdict on
that outcome (``agrees`` True or False) — not on the numbers beside it; a claim that is only a
number (a ZMP range, a solver time) gets none (``agrees`` None). Both sides' numbers are
shown, and ``docs/`` says why they differ. Nothing here is tuned: every run uses
the package defaults unless the claim names a setting.

Not covered here (their own commands, each with its entries): the chapter 2 and 4–6 gait
tables (``bipedcli report table``), the full delta-bar grids of section 6.4.3 (``bipedcli
sweep delta-bar``; here only the default and the best springs), the disturbance maps of
Fig. 3.11 (``simulate --push-grid``) and the Poincaré analyses of the 5-link loops
(``bipedcli poincare``; here only trajectory A's template orbit).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bipedcli.analysis.executors import executor_spec, open_executor
from bipedcli.analysis.sweep import DeltaBarGrid, delta_bar_sweep
from bipedcli.analysis.template_poincare import TemplatePoincareRequest, analyse_template
from bipedcli.control.phase import PHASE_OUTPUTS
from bipedcli.errors import InputError, NotStoredError
from bipedcli.readings import DEFAULT_FALL_RULES, DEFAULT_PHASE_OUTPUTS
from bipedcli.report.reference import thesis_results
from bipedcli.simulate.run_types import simulate_request
from bipedcli.simulate.runs import RunRequest
from bipedcli.simulate.template import TemplateRequest
from bipedcli.simulate.walker import FALL_RULES, FallLimits
from bipedcli.store import Library, open_library

#: Chapters with claims (``--chapter``).
CHAPTERS = (2, 3, 4, 6, 7)

Metrics = dict[str, Any]


@dataclass(frozen=True)
class SweepAsk:
    """A delta-bar sweep a claim reads (:func:`bipedcli.analysis.sweep.delta_bar_sweep`).

    Attributes
    ----------
    base : RunRequest
        The phase-controller run every point starts from.
    grid : DeltaBarGrid
        Springs, seeds and search.
    """

    base: Any
    grid: Any


@dataclass(frozen=True)
class Claim:
    """One closed-loop claim of the thesis and the runs that test it.

    Attributes
    ----------
    key : str
        Stable identifier (``ch7-push``).
    chapter : int
        Thesis chapter.
    claim : str
        What the thesis claims, in words (the run it is about).
    runs : tuple of (str, object)
        ``(label, request)``: a :class:`~bipedcli.simulate.runs.RunRequest`, a
        :class:`~bipedcli.simulate.template.TemplateRequest`, a :class:`SweepAsk` (its
        "metrics": ``delta_bar`` [m] per (r, kappa_bar, seed), ``r``, ``kappa_bar``,
        ``seeds``) or a :class:`~bipedcli.analysis.template_poincare.TemplatePoincareRequest`
        (the analysis's metrics).
    thesis : str
        The thesis's value, as text (numbers from ``thesis_results.toml``).
    ours : callable
        ``ours(metrics_by_label) -> (text, agrees)``: ``agrees`` whether the outcome is the
        thesis's, None for a claim that is only a number.
    """

    key: str
    chapter: int
    claim: str
    runs: tuple[tuple[str, Any], ...]
    thesis: str
    ours: Callable[[dict[str, Metrics]], tuple[str, bool | None]]


# ---------------------------------------------------------------------- wording
def _outcome(m: Metrics, reason: bool = True) -> str:
    """``walks 10 s`` or ``falls at 4.28 s: reason`` (without ``: reason`` if not ``reason``)."""
    if m.get("outcome") == "walked":
        return f"walks {m['t_end']:g} s"
    why = m.get("fall_reason") if reason else None
    return f"falls at {m['fall_time']:.2f} s" + (f": {why}" if why else "")


def _walked(m: Metrics) -> bool:
    return m.get("outcome") == "walked"


def _rate(m: Metrics) -> str:
    """SR and positive-work CoT at the speed (the thesis's CoT definition is not given)."""
    return (f"SR {m['sr']:.3f} (absolute work), CoT {m['cot']:.3f} (positive work) at "
            f"{m['avg_speed']:.3f} m/s")


def _range(lo: float, hi: float, unit: str = "m") -> str:
    return f"{lo:+.3f} … {hi:+.3f} {unit}"


def _push(t0: float, t1: float, force: Sequence[float]) -> str:
    """A ``--push`` window ``t0:t1:fx:fy`` [s, s, N, N]."""
    return f"{t0}:{t1}:{force[0]}:{force[1]}"


# ---------------------------------------------------------------------- the claims
def _ch2(t: dict[str, Any]) -> list[Claim]:
    tr = t["ch2"]["fivelink_tracking"]
    run = (("A", RunRequest("slipsl-A", "task-fl", duration=10.0)),)

    def tracks(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        a = m["A"]
        return (f"{_outcome(a)}; {_rate(a)} (template CoT {a['reference_cot']:.3f} at "
                f"{a['reference_avg_speed']:.3f} m/s)", _walked(a))

    def cop(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        a = m["A"]
        return (f"single stance {_range(a['cop_ss_min'], a['cop_ss_max'])}, double stance "
                f"{_range(a['cop_ds_min'], a['cop_ds_max'])}; outside the foot in "
                f"{100 * a['cop_violation_fraction']:.1f} % of the samples",
                not a["cop_violation"])

    def vlo(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        a = m["A"]
        converged = a["vlo_change_last"] < 1e-3 * a["vlo_change_first"]
        return (f"{a['vlo_sections']} VLO section points; step-to-step change "
                f"{a['vlo_change_first']:.2g} at the first step, {a['vlo_change_last']:.2g} at "
                f"the last (theta_P [rad], y_CoM [m], E/(m g) [m]; converged: the last below "
                f"1e-3 of the first)", converged)

    return [
        Claim("ch2-task-fl", 2, "task-space FL (Table 2.2 gains) tracks SLIP-SL trajectory A on "
              "the Table 2.3 robot, 10 s", run,
              f"walks; CoT {tr['tracked_cot']} at {tr['tracked_avg_speed']} m/s (template "
              f"{tr['reference_cot']} at {tr['reference_avg_speed']} m/s)", tracks),
        Claim("ch2-cop", 2, "its CoP stays inside the foot", run,
              f"inside the {tr['cop_within_foot']:g} m foot", cop),
        Claim("ch2-poincare", 2, "its Poincaré section at vertical leg orientation (Fig. 2.12)",
              run, tr["poincare"], vlo),
    ]


#: Readings of which gait the Table 3.2 robot runs in section 3.3.2 (docs/vslipsl.md, "Which
#: gait section 3.3.2 runs"): ``thesis-speed`` (the default: its reported reference speed
#: 0.3061 m/s and CoT 0.1907, our 0.31 m/s optimum) or ``trajectory-a`` (chapter 2's
#: trajectory A, 0.71 m/s, which section 2.2 names the reference of section 2.4).
CH3_ROBOT_GAITS = {"thesis-speed": "slipsl-ch3", "trajectory-a": "slipsl-A"}
#: Torque limit [Nm] of the trajectory-A row: the round figure above the ~440 Nm that A's
#: natural trajectory needs by inverse dynamics (not a thesis value).
CH3_TRAJECTORY_A_LIMIT = 500.0


def _ch3(t: dict[str, Any]) -> list[Claim]:
    c = t["ch3"]
    sp, fp = c["slipsl_push"], c["fivelink_push"]
    push = _push(sp["t0"], sp["t1"], sp["force"])
    walk = RunRequest(CH3_ROBOT_GAITS["thesis-speed"], "vslipsl", duration=12.0)
    pushed = RunRequest(CH3_ROBOT_GAITS["thesis-speed"], "vslipsl", duration=12.0,
                    pushes=(_push(fp["t0"], fp["t1"], fp["force"]),))
    # Which gait section 3.3.2 runs is a reading (CH3_ROBOT_GAITS, docs/vslipsl.md): the same
    # pushed run on trajectory A within the thesis's limit and above what A needs.
    gait_a = CH3_ROBOT_GAITS["trajectory-a"]
    on_a = tuple((f"{lim:g} Nm", dataclasses.replace(pushed, gait=gait_a, torque_limit=lim))
                 for lim in (c["torque_limit"], CH3_TRAJECTORY_A_LIMIT))

    def template(m: dict[str, Metrics], want_walk: bool) -> tuple[str, bool | None]:
        a = m["A"]
        return _outcome(a), _walked(a) == want_walk

    def zmp(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        return (f"single stance {_range(m['walk']['zmp_ss_min'], m['walk']['zmp_ss_max'])}; "
                f"with the push {_range(m['push']['zmp_ss_min'], m['push']['zmp_ss_max'])}",
                None)

    def timing(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        w = m["walk"]
        return (f"encode {w['encode_mean_s']:.1e} / {w['encode_max_s']:.1e} s, decode "
                f"{w['decode_mean_s']:.1e} / {w['decode_max_s']:.1e} s (this machine; where "
                "a control period runs as one compiled call, each figure is that whole "
                "period: encoder, controller, decoder and RK4 steps)",
                None)

    def orbits(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        s, v = m["slipsl"], m["vslipsl"]

        def reads(a: Metrics) -> str:
            if "verdict" not in a:
                return "no fixed point (falls)"
            return f"{a['verdict']} (largest multiplier modulus {a['max_modulus']:.3f})"

        return (f"SLIP-SL {reads(s)}, VSLIP-SL {reads(v)}: Floquet multipliers of the "
                "template's lift-off map", s.get("verdict") != "stable"
                and v.get("verdict") == "stable")

    def trajectory_a(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        within, above = (m[label] for label, _ in on_a)
        text = (f"±{c['torque_limit']:g} Nm: {_outcome(within)}; ±{CH3_TRAJECTORY_A_LIMIT:g} "
                f"Nm: {_outcome(above)}, peak {above['max_abs_u_raw']:.0f} Nm, single "
                f"stance ZMP {_range(above['zmp_ss_min'], above['zmp_ss_max'])}")
        return text, _walked(within)

    enc, dec = c["encode_time_s"], c["decode_time_s"]
    zr = c["zmp_range"]
    return [
        Claim("ch3-slipsl-push", 3, f"constant-stiffness SLIP-SL on trajectory A, push "
              f"{sp['force']} N over {sp['t0']}-{sp['t1']} s, 10 s",
              (("A", TemplateRequest("slipsl-A", "slipsl", pushes=(push,), duration=10.0)),),
              sp["slipsl"], lambda m: template(m, False)),
        Claim("ch3-vslipsl-push", 3, "VSLIP-SL (section 3.2.1) under the same push",
              (("A", TemplateRequest("slipsl-A", "vslipsl", pushes=(push,), duration=10.0)),),
              sp["vslipsl"], lambda m: template(m, True)),
        Claim("ch3-template-stability", 3, "trajectory A's periodic orbit without and with "
              "the stiffness controller (the reason for the two outcomes above)",
              tuple((m, TemplatePoincareRequest(gait="slipsl-A", model=m))
                    for m in ("slipsl", "vslipsl")),
              f"{sp['slipsl']} / {sp['vslipsl']} after a push (no multipliers given)", orbits),
        Claim("ch3-robot-push", 3, f"Table 3.2 robot on VSLIP-SL (slipsl-ch3), push "
              f"{fp['force']} N at the hip over {fp['t0']}-{fp['t1']} s, 12 s",
              (("push", pushed),), fp["result"],
              lambda m: (_outcome(m["push"]), _walked(m["push"]))),
        Claim("ch3-robot-push-trajectory-a", 3, "the same pushed run on trajectory A "
              "(slipsl-A, the reading 'trajectory-a' of which gait section 3.3.2 runs), within "
              f"±{c['torque_limit']:g} Nm and ±{CH3_TRAJECTORY_A_LIMIT:g} Nm",
              on_a, f"{fp['result']} (its gait: {c['reference_avg_speed']} m/s, ZMP "
              f"{_range(zr[0], zr[1])})", trajectory_a),
        Claim("ch3-robot-cot", 3, "its CoT and speed (no push)", (("walk", walk),),
              f"CoT {c['fivelink_cot']} at {c['fivelink_avg_speed']} m/s (reference "
              f"{c['reference_cot']} at {c['reference_avg_speed']} m/s)",
              lambda m: (f"{_rate(m['walk'])} (reference CoT {m['walk']['reference_cot']:.3f} "
                         f"at {m['walk']['reference_avg_speed']:.3f} m/s)", None)),
        Claim("ch3-zmp", 3, "its ZMP range", (("walk", walk), ("push", pushed)),
              _range(zr[0], zr[1]), zmp),
        Claim("ch3-encdec-time", 3, "time per encoding and decoding (mean / max)",
              (("walk", walk),),
              f"encode {enc['mean']:.1e} / {enc['max']:.1e} s, decode {dec['mean']:.1e} / "
              f"{dec['max']:.1e} s (MATLAB)", timing),
    ]


def _ch4(t: dict[str, Any]) -> list[Claim]:
    two, pso = t["ch4"]["controller_two_gain"], t["ch4"]["controller_pso"]

    def ffpd(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        a = m["run"]
        return f"{_outcome(a)}; SR {a['sr']:.3f} at {a['avg_speed']:.3f} m/s", _walked(a)

    return [
        Claim("ch4-ffpd-550-40", 4, "FF+PD (Kp 550, Kd 40) on the BA min-SR gait, 10 s",
              (("run", RunRequest("ch4-min-sr-ba", "ffpd", gains="550-40")),),
              f"walks; SR {two['sr']} at {two['avg_speed']} m/s", ffpd),
        Claim("ch4-ffpd-pso", 4, "FF+PD with the Table 4.3 (PSO) gains, 10 s",
              (("run", RunRequest("ch4-min-sr-ba", "ffpd", gains="table-4.3")),),
              f"walks; SR {pso['sr']} at {pso['avg_speed']} m/s", ffpd),
    ]


def _ch6(t: dict[str, Any]) -> list[Claim]:
    c = t["ch6"]
    opt = c["optimized_ba"]
    best = c["delta_bar_best"]
    springs = {"default": (1.0, 0.0), "optimized": (opt["r"], opt["kappa_bar"]),
               "robust": (best["r"], best["kappa_bar"])}
    seeds = (0, 1, 2, 3)

    def flat(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        a = m["flat"]
        return f"{_outcome(a)}; {a['avg_speed']:.3f} m/s, SR {a['sr']:.3f}", _walked(a)

    def sr(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        return " / ".join(f"{m[k]['sr']:.3f}" if _walked(m[k]) else "falls"
                          for k in springs), None

    def rough(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        runs = [m[f"seed {s}"] for s in seeds]
        n = sum(_walked(r) for r in runs)
        fell = [r["steps"] for r in runs if not _walked(r)]
        text = f"walks on {n} of {len(runs)} terrains (seeds {seeds[0]}-{seeds[-1]})"
        if len(fell) == 1:
            text += f"; the other falls after {fell[0]} steps"
        elif fell:
            text += f"; the others fall after {min(fell)}-{max(fell)} steps"
        # the thesis walks the one terrain it shows (section 6.4.2), not every terrain: the
        # claim holds when at least half of the drawn terrains are walked (issue #14)
        return text, 2 * n >= len(runs)

    def soft(m: dict[str, Metrics], want_walk: bool) -> tuple[str, bool | None]:
        return _outcome(m["soft"]), _walked(m["soft"]) == want_walk

    works, fails = c["soft_ground"]["works"], c["soft_ground"]["fails"]
    n_terrains = c["grid"]["terrains"]
    # delta_bar on the thesis's 10 terrains on its 1 mm grid, by bisection and by the thesis's
    # stepping search (up from 0 by 1 mm to the first fall: whether the two disagree, i.e.
    # non-monotone outcomes), under every fall-rule set (bipedcli.simulate.walker.FALL_RULES)
    # and both readings of eq. 6.17's outputs (bipedcli.control.phase.PHASE_OUTPUTS); the
    # defaults first (bipedcli.readings). Stepping costs about 10 times the runs of bisection.
    springs_axis = dict(r=(best["r"],), kappa_bar=(0.0, best["kappa_bar"]),
                        resolution=c["grid"]["delta_step"])
    all_seeds = tuple(range(n_terrains))

    def searches(req: RunRequest) -> tuple[tuple[str, SweepAsk], ...]:
        """Bisection (``sweep``) and the thesis's stepping search (``step``) of ``req``."""
        return tuple((label, SweepAsk(req, DeltaBarGrid(**springs_axis, seeds=all_seeds,
                                                        search=search)))
                     for label, search in (("sweep", "bisect"), ("step", "step")))

    readings = sorted(((o, rules) for o in PHASE_OUTPUTS for rules in FALL_RULES),
                      key=lambda k: (k[0] != DEFAULT_PHASE_OUTPUTS, k[1] != DEFAULT_FALL_RULES))
    # the problem's other local optimum, the solve from the default guess alone (reference
    # ch6-ba-default-start; docs/chapter6.md "Which local optimum"), under the defaults
    other_sweeps = searches(RunRequest("ch6-ba-default-start", "phase"))

    def delta_bar(m: dict[str, Metrics], rules: str) -> tuple[str, bool | None]:
        def means(d: Any) -> str:  # d: (kappa_bar, seed) at r = best r [m]
            none, springs = (float(row.mean()) for row in d)
            gain = springs / none - 1 if none > 0 else float("inf")
            return f"{100 * none:.2f} / {100 * springs:.2f} cm ({100 * gain:+.1f} %)"

        # the thesis's search first (section 6.4.3), bisection beside it on the same seeds
        st, bis = m["step"]["delta_bar"][0], m["sweep"]["delta_bar"][0]
        differ = int((abs(bis - st) > 1e-9).sum())
        text = (f"stepping search (the thesis's) {means(st)}; bisection {means(bis)}, differs "
                f"on {differ} of {st.size} searches; seeds 0-{n_terrains - 1}, 1 mm grid, fall "
                f"rules {rules!r}")
        return text, None  # a number beside the thesis's (+44 %), no verdict

    thesis_db = (f"{100 * c['delta_bar_default']:.2f} cm / {100 * best['value']:.2f} cm "
                 f"(+{best['increase_pct']:.0f} %)")
    db_claim = (f"mean largest rough-terrain amplitude walked 10 s over {n_terrains} terrains "
                f"(delta_bar): no springs / r {best['r']}, {best['kappa_bar']} Nm")
    return [
        Claim("ch6-flat", 6, "phase controller (eq. 6.15) on the BA gait (ch6-ba), flat, 10 s",
              (("flat", RunRequest("ch6-ba", "phase")),),
              f"walks at {c['flat_avg_speed']} m/s", flat),
        Claim("ch6-sr-flat", 6, "flat-ground SR of the gait with the springs replaced: none / "
              f"optimized (r {opt['r']}, {opt['kappa_bar']} Nm) / robust (r {best['r']}, "
              f"{best['kappa_bar']} Nm)",
              tuple((k, RunRequest("ch6-ba", "phase", springs=v)) for k, v in springs.items()),
              " / ".join(str(c["sr_flat"][k]) for k in ("default", "optimized_ba",
                                                       "robust_ba")), sr),
        Claim("ch6-rough", 6, f"terrain-blind walking on rough ground, delta = "
              f"{c['rough_delta']} m, 10 s",
              tuple((f"seed {s}", RunRequest("ch6-ba", "phase", terrain="rough",
                                         delta=c["rough_delta"], seed=s)) for s in seeds),
              f"walks at {c['rough_avg_speed']} m/s", rough),
        *(Claim("ch6-delta-bar" + ("" if outputs == DEFAULT_PHASE_OUTPUTS else f"-{outputs}")
                + ("" if rules == DEFAULT_FALL_RULES
                   else "-thesis-rules" if rules == "thesis" else f"-{rules}"), 6,
                db_claim + f" (fall rules {rules!r}, outputs {outputs!r}"
                + (": the defaults)" if (outputs, rules) == readings[0] else ")"),
                searches(RunRequest("ch6-ba", "phase", limits=FALL_RULES[rules],
                                    phase_outputs=outputs)), thesis_db,
                lambda m, rules=rules: delta_bar(m, rules))
          for outputs, rules in readings),
        Claim("ch6-delta-bar-default-start", 6, db_claim + " (the defaults) on the other "
              "reading of 'the' optimized BA gait: ch6-ba-default-start, the same problem "
              "solved from the default guess only, as a single-start solver returns it (a "
              "higher-effort local optimum with stiffer springs than the thesis's; the "
              "reference ch6-ba is the best of two starts)", other_sweeps, thesis_db,
              lambda m: delta_bar(m, DEFAULT_FALL_RULES)),
        Claim("ch6-soft-works", 6, f"soft ground k = {works['k']:g} N/m, d = {works['d']:g} "
              "N s/m, 10 s",
              (("soft", RunRequest("ch6-ba", "phase", ground="soft", k=works["k"],
                               d=works["d"])),), "walks", lambda m: soft(m, True)),
        Claim("ch6-soft-fails", 6, f"soft ground k = {fails['k']:g} N/m, 10 s",
              (("soft", RunRequest("ch6-ba", "phase", ground="soft", k=fails["k"],
                               d=works["d"])),), "falls", lambda m: soft(m, False)),
    ]


#: Length [s] of the chapter 7 runs that look past the thesis's 12 s window.
CH7_LONGER_RUN = 20.0


def _ch7(t: dict[str, Any]) -> list[Claim]:
    p = t["ch7"]["push"]
    # "an impulse at the 10 second mark": 0.1 s long, as the section 3.3.2 push (issue #7)
    kw = {"duration": 12.0, "pushes": (_push(p["t0"], p["t0"] + 0.1, p["force"]),)}

    def feet(m: Metrics) -> str:
        """The pinned stance foot's force (section 7.1.2), reported apart from the outcome."""
        f = m.get("min_stance_normal_force")
        if f is None:
            return ""
        if m.get("stance_pull_time") is None:
            return f"; stance foot loaded (>= {f:.0f} N)"
        return (f"; pinned stance foot pulled from {m['stance_pull_time']:.2f} s "
                f"(down to {f:.0f} N, {100 * m.get('stance_pull_fraction', 0):.1f} % of samples)")

    def stiff(m: Metrics) -> str:
        lo, hi = m.get("stiffness_min"), m.get("stiffness_max")
        return "" if lo is None else f"; stiffness {lo / 1e3:.0f} … {hi / 1e3:.0f} N/mm"

    def early(m: Metrics) -> str:
        ft = m.get("fall_time")
        return f" (before the push at {p['t0']} s)" if ft is not None and ft < p["t0"] else ""

    def walks(label: str, want_walk: bool) -> Callable[[dict[str, Metrics]],
                                                       tuple[str, bool | None]]:
        return lambda m: (_outcome(m[label]) + early(m[label]) + stiff(m[label])
                          + feet(m[label]), _walked(m[label]) == want_walk)

    laws = ("vs-ba defaults = the thesis's controller (eq. 7.18 single stance, eq. 7.21 PD "
            "double stance, Kp 1000, Kd 75, C 0.5, stance foot pinned)")
    # the thesis's runs end at 12 s; the same runs, and unpushed ones, over a longer window
    # say whether "recovers" means walking on or a later fall (docs/vsba.md)
    longer = {**kw, "duration": CH7_LONGER_RUN}
    unpushed = {**longer, "pushes": ()}
    longer_runs = (("on, push", RunRequest("slipsl-vsba", "vs-ba", **longer)),
                   ("on, no push", RunRequest("slipsl-vsba", "vs-ba", **unpushed)),
                   ("off, push", RunRequest("slipsl-vsba", "vs-ba", stiffness_control=False,
                                            **longer)),
                   ("off, no push", RunRequest("slipsl-vsba", "vs-ba",
                                               stiffness_control=False, **unpushed)))

    def over_longer(m: dict[str, Metrics]) -> tuple[str, bool | None]:
        return "; ".join(f"{label}: {_outcome(m[label], reason=False)}"
                         for label, _ in longer_runs), None
    return [
        Claim("ch7-push", 7, f"Table 7.1 robot, {laws}, on slipsl-vsba, push {p['force']} N "
              f"at {p['t0']} s, 12 s", (("on", RunRequest("slipsl-vsba", "vs-ba", **kw)),),
              p["with_vs_controller"], walks("on", True)),
        Claim("ch7-no-stiffness", 7, "the same without the stiffness controller",
              (("off", RunRequest("slipsl-vsba", "vs-ba", stiffness_control=False, **kw)),),
              p["without"], walks("off", False)),
        Claim("ch7-longer", 7, f"the same runs over {CH7_LONGER_RUN:g} s, with and without "
              "the push (stiffness control on / off)", longer_runs,
              "not reported (its runs end at 12 s)", over_longer),
    ]


@functools.cache
def claims() -> tuple[Claim, ...]:
    """Every claim, in chapter order (thesis values from ``thesis_results.toml``)."""
    t = thesis_results()
    return tuple(c for make in (_ch2, _ch3, _ch4, _ch6, _ch7) for c in make(t))


def select(chapter: int | None = None) -> list[Claim]:
    """The claims of one chapter (all for None).

    Raises
    ------
    InputError
        An unknown chapter.
    """
    if chapter is not None and chapter not in CHAPTERS:
        raise InputError(f"--chapter {chapter!r} has no closed-loop claims; allowed: "
                         f"{', '.join(map(str, CHAPTERS))}")
    return [c for c in claims() if chapter is None or c.chapter == chapter]


# ---------------------------------------------------------------------- evaluation
def _get(request: Any, library: Library, force: bool = False) -> tuple[str, Metrics, bool]:
    """One run or template Poincaré analysis: ``(entry id, metrics, cached)``."""
    if isinstance(request, TemplatePoincareRequest):
        entry, cached = analyse_template(request, library, force=force)
    else:
        entry, cached = simulate_request(request, library, force=force)
    return entry.id, dict(entry.metrics), cached


def _run_task(args: tuple[str, Any, bool]) -> tuple[str, Metrics, bool]:
    """One run (an executor task): ``(entry id, metrics, cached)``."""
    root, request, force = args
    return _get(request, open_library(Path(root)), force)


def _sweep(ask: SweepAsk, library: Library, executor: Any, force: bool
           ) -> tuple[str, Metrics, bool]:
    """A delta-bar sweep (its own executor map): ``(entry id, arrays, cached)``."""
    res = delta_bar_sweep(ask.base, ask.grid, library, executor=executor, force=force)
    e = res.entry
    return e.id, {"delta_bar": e.array("delta_bar"), "r": ask.grid.r,
                  "kappa_bar": ask.grid.kappa_bar, "seeds": ask.grid.seeds}, res.cached


def _stored(request: Any, library: Library) -> tuple[str, Metrics, bool] | str:
    """A request read from a cached-only library, or why it cannot be (not stored, its gait
    missing)."""
    try:
        if isinstance(request, SweepAsk):
            return _sweep(request, library, executor_spec("serial"), False)
        return _get(request, library)
    except NotStoredError:
        return "not in the library"
    except InputError as exc:  # e.g. the gait itself is not in this library
        return str(exc)


def _changed(request: Any, skip: tuple[str, ...]) -> list[str]:
    """``name value`` of a request's fields that differ from their defaults (fall rules by
    the name of their set)."""
    out = []
    for f in dataclasses.fields(request):
        value = getattr(request, f.name)
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING \
            else f.default
        if f.name in skip or value == default:
            continue
        if isinstance(value, FallLimits):
            out.append(f"fall rules {value.rule_set!r}")
            continue
        if isinstance(value, tuple):
            value = " ".join(map(str, value))
        out.append(f"{f.name} {value}")
    return out


def describe_request(request: Any) -> str:
    """A claim's run, sweep or analysis in words: what it is and the settings that differ
    from the defaults (``ch6-ba under phase: terrain rough, delta 0.05, seed 2``)."""
    if isinstance(request, SweepAsk):
        return (f"delta-bar sweep of {describe_request(request.base)}; "
                f"{', '.join(_changed(request.grid, ())) or 'default grid'}")
    if isinstance(request, TemplatePoincareRequest):
        what = f"Poincaré analysis of {request.gait} ({request.model})"
    elif isinstance(request, TemplateRequest):
        what = f"{request.gait} template {request.model}"
    else:
        what = f"{request.gait} under {request.controller}"
    rest = _changed(request, ("gait", "model", "controller"))
    return what + (f": {', '.join(rest)}" if rest else "")


def compute_command(claim: Claim) -> str:
    """The command that computes (and stores) a claim's runs."""
    return f"bipedcli report claims --chapter {claim.chapter}"


def evaluate(selected: Sequence[Claim], library_root: Path, executor: Any = None,
             force: bool = False, progress: Callable[[int, int], Any] | None = None,
             cached_only: bool = False) -> list[dict[str, Any]]:
    """Our side of each claim: its runs (cached or simulated) and how they read.

    Parameters
    ----------
    selected : sequence of Claim
        The claims.
    library_root : Path
        User library folder (the shipped library is visible too); runs are stored there.
    executor : ExecutorSpec, optional
        How the runs are spread (:mod:`bipedcli.analysis.executors`; default serial), then
        each sweep's runs. Each distinct run or sweep is computed once, whatever the number
        of claims that read it.
    force : bool
        Re-run even when stored.
    progress : callable, optional
        ``progress(done, total)`` per finished run (not the sweeps' runs).
    cached_only : bool
        Compute nothing (:meth:`~bipedcli.store.Library.cached_only`): a claim with a run
        that is not stored gets ``ours`` and ``agrees`` None, ``missing`` (label to why),
        ``requests`` (label to :func:`describe_request`) and ``command``
        (what computes them).

    Returns
    -------
    list of dict
        Per claim: ``key, chapter, claim, thesis, ours, agrees``, ``runs`` (label to entry
        id), ``metrics`` (label to the run's metrics; a sweep's ``delta_bar`` [m] and axes)
        and ``cached`` (every run came from the library).
    """
    distinct: list[Any] = []
    for c in selected:
        for _, req in c.runs:
            if req not in distinct:
                distinct.append(req)
    results: list[Any]
    if cached_only:
        lib = open_library(library_root).cached_only()
        results = [_stored(req, lib) for req in distinct]
    else:
        results = _compute(distinct, library_root, executor or executor_spec("serial"), force,
                           progress)
    rows = []
    for c in selected:
        got = {label: results[distinct.index(req)] for label, req in c.runs}
        row = {"key": c.key, "chapter": c.chapter, "claim": c.claim, "thesis": c.thesis,
               "ours": None, "agrees": None,
               "runs": {label: r[0] for label, r in got.items() if not isinstance(r, str)},
               "metrics": {label: r[1] for label, r in got.items() if not isinstance(r, str)},
               "cached": all(not isinstance(r, str) and r[2] for r in got.values())}
        missing = {label: r for label, r in got.items() if isinstance(r, str)}
        if missing:
            row.update(missing=missing, command=compute_command(c),
                   requests={label: describe_request(req) for label, req in c.runs
                             if label in missing})
        else:
            row["ours"], row["agrees"] = c.ours(row["metrics"])
        rows.append(row)
    return rows


def _compute(distinct: list[Any], library_root: Path, executor: Any, force: bool,
             progress: Callable[[int, int], Any] | None) -> list[tuple[str, Metrics, bool]]:
    """Every distinct request, cached or computed, on one executor.

    The runs and the template Poincaré analyses are one map (the analyses, each many
    template runs, first); each delta-bar sweep maps its own tasks on the same workers from
    a thread of this process, so its runs fill the workers the slow runs leave idle. A serial
    executor does the same one after the other. Results do not depend on the order.
    """
    results: list[Any] = [None] * len(distinct)
    sweeps = [i for i, r in enumerate(distinct) if isinstance(r, SweepAsk)]
    tasks = sorted((i for i, r in enumerate(distinct) if not isinstance(r, SweepAsk)),
                   key=lambda i: not isinstance(distinct[i], TemplatePoincareRequest))
    lib = open_library(library_root)
    with open_executor(executor) as ex:
        def runs() -> list[Any]:
            return ex.map(_run_task, [(str(library_root), distinct[i], force) for i in tasks],
                          progress)

        if ex.spec.kind == "serial":
            done = runs()
            swept = [_sweep(distinct[i], lib, ex, force) for i in sweeps]
        else:
            with ThreadPoolExecutor(max_workers=1 + len(sweeps)) as threads:
                f_runs = threads.submit(runs)
                f_sweeps = [threads.submit(_sweep, distinct[i], open_library(library_root),
                                           ex, force) for i in sweeps]
                try:
                    done = f_runs.result()
                    swept = [f.result() for f in f_sweeps]
                except BaseException:  # an error or Ctrl-C: stop every map's workers
                    ex.close()
                    raise
    for i, result in zip(tasks, done, strict=True):
        results[i] = result
    for i, result in zip(sweeps, swept, strict=True):
        results[i] = result
    return results


def verdict(agrees: bool | None) -> str:
    """``yes``, ``no`` or ``-`` (a number: no verdict)."""
    return "-" if agrees is None else ("yes" if agrees else "no")


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as the Markdown table of docs/claims.md."""
    lines = ["| ch. | claim | thesis | ours | agrees |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['chapter']} | {r['claim']} | {r['thesis']} | {r['ours']} | "
                     f"{verdict(r['agrees'])} |")
    return "\n".join(lines)
