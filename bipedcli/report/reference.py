"""The shipped reference gaits and their comparison with the thesis's headline numbers.

:data:`REFERENCE_GAITS` lists every walking gait shipped in ``library/`` (thesis Table 4.1:
three criteria x nominal/BA, under the default readings and, suffix ``-knee5-rel``, the
previous ones; Table 5.3: six wobbling-mass/BA models; chapter 6: the optimized
BA gait, the default model and the "robust" springs, each with its stepping-down gait, and
``ch6-ba-default-start``, the optimized BA problem's other local optimum).
``python -m bipedcli.report.reference build --library library`` (``make gaits``) regenerates
them; ``... table`` prints our numbers beside the thesis's (``bipedcli/data/thesis_results.toml``).
The SLIP-SL trajectories A-D of Figure 2.7 (:data:`SLIPSL_REFERENCES`) have their own actions,
``slipsl-build`` and ``slipsl-table``.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from bipedcli.optimize.gaits.runner import WalkRequest, resolve
from bipedcli.optimize.gaits.settings import CH4_PREVIOUS_READINGS
from bipedcli.store import Entry, Library, canonical_json, open_library


@dataclass(frozen=True)
class Reference:
    """One reference gait.

    Attributes
    ----------
    name : str
        Reference name (also the entry tag ``reference:<name>``).
    request : WalkRequest
        The optimization problem.
    thesis : dict
        The thesis's numbers for it.
    stepdown : bool
        Also build the stepping-down gait from it (chapter 6).
    nominal : str or None
        For a problem with optimized biarticular springs, the reference of the problem it
        contains (the same one without springs, kappa_bar = 0). The plain command solves it
        from the default guess and from that problem's optimum and keeps the better one
        (:data:`~bipedcli.optimize.gaits.runner.STARTS`).
    """

    name: str
    request: WalkRequest
    thesis: dict[str, Any]
    stepdown: bool = False
    nominal: str | None = None

    @property
    def tag(self) -> str:
        """The library tag marking the chosen entry."""
        return f"reference:{self.name}"


#: Chapter 4's reference problems under each reading of eqs. 4.15 and 4.17: (name suffix,
#: ``--set`` overrides). ``""``: the defaults (stance knee to 0 deg, eq. 4.17 on the absolute
#: link rates); ``"-knee5-rel"``: the previous readings
#: (:data:`~bipedcli.optimize.gaits.settings.CH4_PREVIOUS_READINGS`: knee 5 deg, relative
#: joint rates), shown beside them in ``report table``.
CH4_READING_REFERENCES: tuple[tuple[str, dict[str, str]], ...] = (
    ("", {}), ("-knee5-rel", dict(CH4_PREVIOUS_READINGS)))


def thesis_results() -> dict[str, Any]:
    """The thesis's headline numbers (copied from ``shared/reference``)."""
    text = resources.files("bipedcli.data").joinpath("thesis_results.toml").read_text()
    return tomllib.loads(text)


def reference_gaits() -> list[Reference]:
    """All shipped reference gaits with their thesis counterparts (nominal before BA)."""
    th = thesis_results()
    refs: list[Reference] = []
    ch4 = th["ch4"]
    for crit, key in (("min-sr", "min_sr"), ("max-speed", "max_speed"),
                      ("min-torque", "min_torque")):
        for model, ba in (("nominal", False), ("ba", True)):
            # the defaults (the thesis's readings), then the previous readings beside them
            for suffix, overrides in CH4_READING_REFERENCES:
                refs.append(Reference(f"ch4-{crit}-{model}{suffix}",
                                      WalkRequest(chapter=4, criterion=crit, biarticular=ba,
                                                  overrides=dict(overrides)),
                                      dict(ch4[key][model]),
                                      nominal=f"ch4-{crit}-nominal{suffix}" if ba else None))
    models = th["ch5"]["models"]
    for m in models:
        wm = None if m["wm"] == "no" else m["wm"]
        twin = next((n for n in models if n["wm"] == m["wm"] and not n["ba"]), None)
        refs.append(Reference(f"ch5-model{m['id']}",
                              WalkRequest(chapter=5, biarticular=m["ba"], wobbling_mass=wm),
                              {k: v for k, v in m.items() if k not in ("id", "wm", "ba")},
                              nominal=f"ch5-model{twin['id']}" if m["ba"] and twin else None))
    ch6 = th["ch6"]
    refs += [
        Reference("ch6-default", WalkRequest(chapter=6),
                  {"sr": ch6["sr_flat"]["default"]}, stepdown=True),
        Reference("ch6-ba", WalkRequest(chapter=6, biarticular=True),
                  {**ch6["optimized_ba"], "sr": ch6["sr_flat"]["optimized_ba"]}, stepdown=True,
                  nominal="ch6-default"),
        # the same problem solved from the default guess only, as a single-start solver
        # returns it: the other local optimum (kappa_bar 79.3 Nm, r 2.03, effort 685.5
        # against ch6-ba's 657.9), the gait on which section 6.4.3's gain of the springs
        # reproduces under the strict fall rules (docs/chapter6.md, "Which local optimum")
        Reference("ch6-ba-default-start",
                  WalkRequest(chapter=6, biarticular=True, starts=("default",)),
                  {**ch6["optimized_ba"], "sr": ch6["sr_flat"]["optimized_ba"]}, stepdown=True,
                  nominal="ch6-default"),
        Reference("ch6-robust", WalkRequest(chapter=6, biarticular=True, kappa_bar=105.0, r=2.2),
                  {"sr": ch6["sr_flat"]["robust_ba"]}, stepdown=True),
    ]
    # the same problems with the step time free (the other reading of section 6.2, see
    # bipedcli.optimize.gaits.settings.CH6_STEP_TIME_READINGS): the optimum of eq. 6.12 is a
    # slow gait (T about 0.77 s); these are the chapter 6 references shipped before 2026-12-21
    free = {"step_time": "none"}
    refs += [
        Reference("ch6-default-free-t", WalkRequest(chapter=6, overrides=free),
                  {"sr": ch6["sr_flat"]["default"]}, stepdown=True),
        Reference("ch6-ba-free-t", WalkRequest(chapter=6, biarticular=True, overrides=free),
                  {**ch6["optimized_ba"], "sr": ch6["sr_flat"]["optimized_ba"]}, stepdown=True,
                  nominal="ch6-default-free-t"),
        Reference("ch6-robust-free-t", WalkRequest(chapter=6, biarticular=True, kappa_bar=105.0,
                                                   r=2.2, overrides=free),
                  {"sr": ch6["sr_flat"]["robust_ba"]}, stepdown=True),
    ]
    return refs


def thesis_for_spec(spec: dict[str, Any]) -> dict[str, Any] | None:
    """The thesis's numbers for the reference problem a gait spec solves (any start).

    Returns ``{"reference": name, **numbers}`` or ``None`` when the spec is not one of the
    reference problems (another grid, other settings...). The reference with the spec's own
    starts is named if there is one (``ch6-ba-default-start`` for the default guess only),
    else the first with the same problem.
    """
    def key(s: dict[str, Any], skip: tuple[str, ...]) -> str:
        return canonical_json({k: v for k, v in s.items() if k not in skip})

    specs = [(ref, resolve(ref.request)[0]) for ref in reference_gaits()]
    for skip in (("warm_start",), ("warm_start", "starts")):
        want = key(spec, skip)
        for ref, ref_spec in specs:
            if key(ref_spec, skip) == want:
                return {"reference": ref.name, **ref.thesis}
    return None


def select(ref: Reference, lib: Library) -> Entry | None:
    """The reference entry: the stored solve of the reference problem, exactly what the
    plain command (``optimize walk`` with the reference's options) returns. A problem with
    optimized springs is solved from every start its family defines (default guess and the
    nominal optimum, :func:`~bipedcli.optimize.gaits.runner.solve_starts`), so the best of
    them is that one entry."""
    return lib.find("gait", "walk", resolve(ref.request)[0])


def _retag(tag: str, lib: Library, chosen: Entry) -> None:
    """Make ``chosen`` the only entry of ``lib`` carrying ``tag``."""
    for s in lib.list(kind="gait"):
        e = lib.get(s.id) if s.id != chosen.id else chosen
        want = e.id == chosen.id
        if (tag in e.tags) != want:
            e.tags = [t for t in e.tags if t != tag] + ([tag] if want else [])
            lib.put(e, overwrite=True)


def build(library: Path, names: list[str] | None = None, force: bool = False) -> int:
    """Solve (or find) every reference gait in ``library``; returns the number of failures."""
    from bipedcli.optimize.gaits.runner import optimize_stepdown, optimize_walk, quality

    lib = open_library(library)
    failures = 0
    for ref in reference_gaits():
        if names and ref.name not in names:
            continue
        chosen, hit = optimize_walk(ref.request, lib, force=force)
        starts = ", ".join(f"{s['start']} {s['status']} {fmt_value(s['quality'])}"
                           for s in chosen.solver.get("starts", []))
        print(f"{ref.name:22s} {chosen.id[:12]} {chosen.status:10s} "
              f"{'cached' if hit else 'solved'} {chosen.solver.get('iterations'):>5} it "
              f"quality {quality(chosen, ref.request.criterion or ''):.4g}"
              + (f" (starts: {starts})" if starts else ""), flush=True)
        _retag(ref.tag, lib, chosen)
        failures += chosen.status != "ok"
        if ref.stepdown and chosen.status == "ok":
            sd, hit = optimize_stepdown(chosen.id, lib, force=force, tags=[ref.tag + "-stepdown"])
            _retag(ref.tag + "-stepdown", lib, sd)
            print(f"{ref.name + '-stepdown':22s} {sd.id[:12]} {sd.status:10s} "
                  f"{'cached' if hit else 'solved'} {sd.solver.get('iterations'):>5} it",
                  flush=True)
            failures += sd.status != "ok"
    return failures


#: Compared quantities: (metric key, column header).
COLUMNS = (("avg_speed", "speed [m/s]"), ("sr", "SR [-]"), ("max_abs_u", "max abs(u) [Nm]"),
           ("torque_limit", "torque bound [Nm]"), ("kappa_bar", "kappa_bar [Nm]"),
           ("r", "r [-]"),
           ("max_abs_link_rate", "max link rate [rad/s]"), ("zmp_max", "max ZMP [m]"))
#: Chapter 4's bounds shown in the thesis column of the quantities it bounds and does not
#: report (eq. 4.17 on the absolute link rates, eq. 4.18; ours: over dense samples).
_CH4_BOUNDS = {"max_abs_link_rate": "<= 10", "zmp_max": "<= 0.25"}
_THESIS_KEYS = {"max_abs_u": "max_torque", "torque_limit": "torque_bound"}


def comparison_rows(lib: Library, chapter: int | None = None) -> list[dict[str, Any]]:
    """One row per reference gait: name, status, entry id, our and the thesis's numbers.

    Parameters
    ----------
    lib : Library
        Where to look (the best stored solve of each reference problem is used).
    chapter : int, optional
        Only this chapter's references.

    Returns
    -------
    list of dict
        ``{"name", "chapter", "status", "id", "ours": {key: value}, "thesis": {key: value}}``
        with the keys of :data:`COLUMNS` (``None`` where a number does not exist).
    """
    rows = []
    for ref in reference_gaits():
        if chapter is not None and ref.request.chapter != chapter:
            continue
        entry = select(ref, lib)
        ours: dict[str, Any] = {}
        theirs: dict[str, Any] = {}
        for key, _ in COLUMNS:
            theirs[key] = ref.thesis.get(_THESIS_KEYS.get(key, key))
            if ref.request.chapter == 4 and key in _CH4_BOUNDS:
                theirs[key] = _CH4_BOUNDS[key]
            value = None if entry is None else entry.metrics.get(key)
            if key == "torque_limit" and ref.request.criterion != "min-torque":
                value = None
            ours[key] = value
        rows.append({"name": ref.name, "chapter": ref.request.chapter,
                     "status": "not built" if entry is None else entry.status,
                     "id": None if entry is None else entry.id, "ours": ours,
                     "thesis": theirs})
    return rows


def markdown_table(rows: list[dict[str, Any]],
                   columns: tuple[tuple[str, str], ...] = COLUMNS, first: str = "gait") -> str:
    """Rows of :func:`comparison_rows` (or :func:`slipsl_rows`) as a Markdown table (ours /
    thesis per cell)."""
    lines = [f"| {first} | status | " + " | ".join(f"{h} ours / thesis" for _, h in columns)
             + " |", "|---|---|" + "---|" * len(columns)]
    for row in rows:
        cells = [f"{fmt_value(row['ours'][k])} / {fmt_value(row['thesis'][k])}"
                 for k, _ in columns]
        lines.append(f"| {row['name']} | {row['status']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table(library: Path) -> str:
    """Markdown table: our metrics beside the thesis's, for every reference gait."""
    return markdown_table(comparison_rows(open_library(library)))


def fmt_value(v: Any) -> str:
    """A table cell: ``-`` for missing, 3 significant digits for floats."""
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


# ----------------------------------------------------------------------------- SLIP-SL
#: The SLIP-SL trajectories of Figure 2.7 (thesis section 2.2), tagged ``reference:slipsl-X``.
SLIPSL_REFERENCES = ("A", "B", "C", "D")

#: Further SLIP-SL gaits shipped for the robots that walk on templates (the thesis names no
#: gait for them): name -> (target, value, ``--set`` overrides, what it is for). Tagged
#: ``reference:slipsl-<name>``.
SLIPSL_EXTRA: dict[str, tuple[str, float, dict[str, str], str]] = {
    "A-slow": ("step_length", 0.25, {"t_ss": "0.25:1.5"},
               "trajectory A's better optimum (CoT 0.338; the t_ss bound is inactive), "
               "task-fl"),
    "ch3": ("avg_speed", 0.31, {"y_com_max": "0.99"},
            "slow gait the Table 3.2 robot walks on (--controller vslipsl)"),
    # the gait of the chapter 7 gait search (`sweep vsba-gaits --duration 20`, docs/vsba.md)
    # on which the thesis's controller reproduces section 7.3 past the thesis's 12 s window:
    # walks on after the push with stiffness control, falls after it without (and walks
    # unpushed without it)
    "vsba": ("avg_speed", 0.32, {"step_length_max": "0.34"},
             "chapter 7 gait (--controller vs-ba): found by the 20 s gait search"),
    "vsba-12s": ("avg_speed", 0.30, {"step_length_max": "0.34"},
                 "the gait of the 12 s gait search (agrees within 12 s, falls at 12.05 s)"),
    "vsba-first": ("avg_speed", 0.33, {"step_length_max": "0.3"},
                   "the first chapter 7 gait (before the gait search; both variants fall)"),
    **{f"{n}-speed-only": ("avg_speed", v, {},
                           f"trajectory {n} under section 2.4's literal reading (speed only, "
                           "no step cap): a long-step optimum")
       for n, v in (("B", 1.0), ("C", 1.25), ("D", 1.5))},
}


def slipsl_request(name: str) -> Any:
    """The optimization request of a shipped SLIP-SL reference (``A``-``D`` or an extra)."""
    from bipedcli.optimize.slipsl.runner import SlipslRequest, trajectory_request

    if name in SLIPSL_EXTRA:
        target, value, overrides, _ = SLIPSL_EXTRA[name]
        return SlipslRequest(target=target, value=value, overrides=dict(overrides))
    return trajectory_request(name)


def slipsl_thesis(name: str) -> dict[str, Any]:
    """Figure 2.7's numbers of trajectory ``name`` (``thesis_results.toml [ch2.slipsl]``)."""
    for tr in thesis_results()["ch2"]["slipsl"]["trajectories"]:
        if tr["name"] == name:
            return dict(tr)
    return {}


def build_slipsl(library: Path, names: list[str] | None = None, force: bool = False) -> int:
    """Solve (or find) the SLIP-SL trajectories A-D in ``library``; returns the failures."""
    from bipedcli.optimize.slipsl.runner import optimize_slipsl

    lib = open_library(library)
    failures = 0
    for name in (*SLIPSL_REFERENCES, *SLIPSL_EXTRA):
        if names and name not in names:
            continue
        tag = f"reference:slipsl-{name}"
        tags = [tag, f"trajectory:{name}"] if name in SLIPSL_REFERENCES else [tag]
        entry, hit = optimize_slipsl(slipsl_request(name), lib, force=force, tags=tags)
        for s in lib.list(kind="gait", subkind="slipsl"):  # the tags on this entry only
            e = entry if s.id == entry.id else lib.get(s.id)
            want = set(tags) if e.id == entry.id else set()
            have = {t for t in e.tags if t in tags}
            if have != want:
                e.tags = [t for t in e.tags if t not in tags] + sorted(want)
                lib.put(e, overwrite=True)
        print(f"slipsl-{name:16s} {entry.id[:12]} {entry.status:10s} "
              f"{'cached' if hit else 'solved'} {entry.solver.get('iterations'):>5} it",
              flush=True)
        failures += entry.status != "ok"
    return failures


#: Columns of the SLIP-SL table (Figure 2.7's quantities): metric key and header.
SLIPSL_COLUMNS = tuple((k, f"{k} [{u}]") for k, u in (
    ("cot", "-"), ("avg_speed", "m/s"), ("step_length", "m"), ("k0_ss", "N/m"),
    ("k0_ds", "N/m"), ("k_swLeg", "Nm/rad"), ("k_swFoot", "N/m"), ("L0_ss", "m"),
    ("L0_ds", "m"), ("r0", "m"), ("theta0", "rad")))


def slipsl_rows(lib: Library) -> list[dict[str, Any]]:
    """One row per shipped SLIP-SL reference (A-D beside Figure 2.7, then the extras).

    Returns
    -------
    list of dict
        The shape of :func:`comparison_rows` (``chapter`` 2) with the keys of
        :data:`SLIPSL_COLUMNS`.
    """
    from bipedcli.optimize.slipsl.runner import resolve as resolve_slipsl

    rows = []
    for name in (*SLIPSL_REFERENCES, *SLIPSL_EXTRA):
        entry = lib.find("gait", "slipsl", resolve_slipsl(slipsl_request(name))[0])
        th = slipsl_thesis(name.removesuffix("-speed-only"))
        theirs = {**th, **th.get("params", {})}
        rows.append({
            "name": f"slipsl-{name}", "chapter": 2,
            "status": "not built" if entry is None else entry.status,
            "id": None if entry is None else entry.id,
            "ours": {k: None if entry is None else entry.metrics.get(k)
                     for k, _ in SLIPSL_COLUMNS},
            "thesis": {k: theirs.get(k) for k, _ in SLIPSL_COLUMNS}})
    return rows


def slipsl_table(library: Path) -> str:
    """Markdown table of the SLIP-SL trajectories A-D beside Figure 2.7, then the extras."""
    rows = slipsl_rows(open_library(library))
    for row in rows:
        row["name"] = row["name"].removeprefix("slipsl-")
    return markdown_table(rows, SLIPSL_COLUMNS, first="trajectory")


def main(argv: list[str] | None = None) -> int:
    """``python -m bipedcli.report.reference build|table --library PATH``."""
    parser = argparse.ArgumentParser(prog="python -m bipedcli.report.reference")
    parser.add_argument("action", choices=("build", "table", "list", "slipsl-build",
                                           "slipsl-table"))
    parser.add_argument("--library", type=Path, default=Path("library"))
    parser.add_argument("--only", nargs="*", help="reference names to build")
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args(argv)
    if args.action == "list":
        for ref in reference_gaits():
            print(ref.name)
        for name in (*SLIPSL_REFERENCES, *SLIPSL_EXTRA):
            print(f"slipsl-{name}")
        return 0
    if args.action == "build":
        return 1 if build(args.library, args.only, args.force) else 0
    if args.action == "slipsl-build":
        return 1 if build_slipsl(args.library, args.only, args.force) else 0
    if args.action == "slipsl-table":
        print(slipsl_table(args.library))
        return 0
    print(table(args.library))
    return 0


if __name__ == "__main__":
    sys.exit(main())
