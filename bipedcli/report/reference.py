"""The shipped reference gaits and their comparison with the thesis's headline numbers.

:data:`REFERENCE_GAITS` lists every walking gait shipped in ``library/`` (thesis Table 4.1:
three criteria x nominal/BA; Table 5.3: six wobbling-mass/BA models; chapter 6: the optimized
BA gait, the default model and the "robust" springs, each with its stepping-down gait).
``python -m bipedcli.report.reference build --library library`` (``make gaits``) regenerates
them; ``... table`` prints our numbers beside the thesis's (``bipedcli/data/thesis_results.toml``).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from bipedcli.optimize.gaits.runner import WalkRequest


@dataclass(frozen=True)
class Reference:
    """One reference gait: a name, the request, the thesis numbers and a stepdown flag."""

    name: str
    request: WalkRequest
    thesis: dict[str, Any]
    stepdown: bool = False


def thesis_results() -> dict[str, Any]:
    """The thesis's headline numbers (copied from ``shared/reference``)."""
    text = resources.files("bipedcli.data").joinpath("thesis_results.toml").read_text()
    return tomllib.loads(text)


def reference_gaits() -> list[Reference]:
    """All shipped reference gaits with their thesis counterparts."""
    th = thesis_results()
    refs: list[Reference] = []
    ch4 = th["ch4"]
    for crit, key in (("min-sr", "min_sr"), ("max-speed", "max_speed"),
                      ("min-torque", "min_torque")):
        for model, ba in (("nominal", False), ("ba", True)):
            refs.append(Reference(f"ch4-{crit}-{model}",
                                  WalkRequest(chapter=4, criterion=crit, biarticular=ba),
                                  dict(ch4[key][model])))
    for m in th["ch5"]["models"]:
        wm = None if m["wm"] == "no" else m["wm"]
        refs.append(Reference(f"ch5-model{m['id']}",
                              WalkRequest(chapter=5, biarticular=m["ba"], wobbling_mass=wm),
                              {k: v for k, v in m.items() if k not in ("id", "wm", "ba")}))
    ch6 = th["ch6"]
    refs += [
        Reference("ch6-ba", WalkRequest(chapter=6, biarticular=True),
                  {**ch6["optimized_ba"], "sr": ch6["sr_flat"]["optimized_ba"]}, stepdown=True),
        Reference("ch6-default", WalkRequest(chapter=6),
                  {"sr": ch6["sr_flat"]["default"]}, stepdown=True),
        Reference("ch6-robust", WalkRequest(chapter=6, biarticular=True, kappa_bar=105.0, r=2.2),
                  {"sr": ch6["sr_flat"]["robust_ba"]}, stepdown=True),
    ]
    return refs


def build(library: Path, names: list[str] | None = None, force: bool = False) -> int:
    """Solve (or find) every reference gait in ``library``; returns the number of failures."""
    from bipedcli.optimize.gaits.runner import optimize_stepdown, optimize_walk
    from bipedcli.store import open_library

    lib = open_library(library)
    failures = 0
    for ref in reference_gaits():
        if names and ref.name not in names:
            continue
        entry, hit = optimize_walk(ref.request, lib, force=force, tags=[f"reference:{ref.name}"])
        print(f"{ref.name:22s} {entry.id[:12]} {entry.status:10s} "
              f"{'cached' if hit else 'solved'} {entry.solver.get('iterations')} it", flush=True)
        failures += entry.status != "ok"
        if ref.stepdown and entry.status == "ok":
            sd, hit = optimize_stepdown(entry.id, lib, force=force)
            print(f"{ref.name + '-stepdown':22s} {sd.id[:12]} {sd.status:10s} "
                  f"{'cached' if hit else 'solved'} {sd.solver.get('iterations')} it", flush=True)
            failures += sd.status != "ok"
    return failures


_COLUMNS = (("avg_speed", "speed [m/s]"), ("sr", "SR"), ("max_abs_u", "max |u| [Nm]"),
            ("torque_limit", "torque bound [Nm]"), ("kappa_bar", "kappa_bar [Nm]"), ("r", "r"))
_THESIS_KEYS = {"max_abs_u": "max_torque", "torque_limit": "torque_bound"}


def table(library: Path) -> str:
    """Markdown table: our metrics beside the thesis's, for every reference gait found."""
    from bipedcli.optimize.gaits.runner import resolve
    from bipedcli.store import open_library

    lib = open_library(library)
    lines = ["| gait | status | " + " | ".join(f"{h} ours / thesis" for _, h in _COLUMNS)
             + " |", "|---|---|" + "---|" * len(_COLUMNS)]
    for ref in reference_gaits():
        spec, _ = resolve(ref.request)
        entry = lib.find("gait", "walk", spec)
        if entry is None:
            lines.append(f"| {ref.name} | not built | " + " | ".join("-" for _ in _COLUMNS)
                         + " |")
            continue
        cells = []
        for key, _ in _COLUMNS:
            ours = entry.metrics.get(key)
            theirs = ref.thesis.get(_THESIS_KEYS.get(key, key))
            if key == "torque_limit" and ref.request.criterion != "min-torque":
                ours = None
            cells.append(f"{_fmt(ours)} / {_fmt(theirs)}")
        lines.append(f"| {ref.name} | {entry.status} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    """``python -m bipedcli.report.reference build|table --library PATH``."""
    parser = argparse.ArgumentParser(prog="python -m bipedcli.report.reference")
    parser.add_argument("action", choices=("build", "table", "list"))
    parser.add_argument("--library", type=Path, default=Path("library"))
    parser.add_argument("--only", nargs="*", help="reference names to build")
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args(argv)
    if args.action == "list":
        for ref in reference_gaits():
            print(ref.name)
        return 0
    if args.action == "build":
        return 1 if build(args.library, args.only, args.force) else 0
    print(table(args.library))
    return 0


if __name__ == "__main__":
    sys.exit(main())
