"""Benchmark of the generic hybrid engine (``bipedcli.simulate.hybrid``) on toy systems.

Run: ``.venv/bin/python bench/bench_hybrid.py [--repeat 3] [--duration 10] [--json]``

Reports, per integrator, simulated seconds per wall second for a bouncing ball (an impact
transition every ~0.9 s and an apex record event) and a pendulum (no events), at the thesis
settings (rtol = atol = 1e-8, max_step = 1 ms, 1 kHz output) and without the step limit;
and the cost of the engine per right-hand-side call for a trivial right-hand side, next to
plain ``scipy.integrate.solve_ivp`` on the same problem. Best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from bipedcli.simulate import Event, HybridSystem, Mode, SimOptions, Simulator

G = 9.81


def _ball() -> HybridSystem:
    e = 0.95  # accumulation time ~17.6 s from 1 m: no Zeno within 10 s

    def rhs(t, x, w):
        return np.array([x[1], -G])

    def reset(t, x):
        return "flight", np.array([0.0, -e * x[1]])

    return HybridSystem(
        [
            Mode(
                "flight",
                rhs,
                [
                    Event("impact", 0, "transition", -1.0, reset=reset),
                    Event("apex", 1, "record", -1.0),
                ],
                guards=lambda t, x, w: x,
            )
        ]
    )


def _pendulum() -> HybridSystem:
    def rhs(t, x, w):
        return np.array([x[1], -G * math.sin(x[0])])

    return HybridSystem([Mode("swing", rhs)])


def _best(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_systems(duration: float, repeat: int) -> list[dict]:
    """Simulated seconds per wall second for each system, method and step limit."""
    rows = []
    for name, system in (("ball", _ball()), ("pendulum", _pendulum())):
        for method in ("RK45", "DOP853", "LSODA", "Radau"):
            for max_step in (1e-3, math.inf):
                sim = Simulator(system, SimOptions(method=method, max_step=max_step))
                wall, res = _best(
                    lambda sim=sim, m0=system.modes[0].name: sim.run(m0, [1.0, 0.0], duration),
                    repeat,
                )
                st = res.stats  # type: ignore[attr-defined]
                rows.append(
                    {
                        "system": name,
                        "method": method,
                        "max_step": "1 ms" if max_step == 1e-3 else "none",
                        "outcome": res.outcome,  # type: ignore[attr-defined]
                        "sim_s_per_wall_s": duration / wall,
                        "wall_s": wall,
                        "n_steps": st.n_steps,
                        "nfev": st.nfev,
                        "us_per_step": wall / max(st.n_steps, 1) * 1e6,
                        "us_per_fev": wall / max(st.nfev, 1) * 1e6,
                    }
                )
    return rows


def bench_overhead(duration: float, repeat: int) -> list[dict]:
    """Wall time per RHS call with a trivial RHS: engine vs plain solve_ivp."""
    const = np.array([0.0, 0.0])

    def rhs3(t, x, w):
        return const

    def rhs2(t, x):
        return const

    n = 200_000
    t0 = time.perf_counter()
    for _ in range(n):
        rhs3(0.0, const, const)
    call = (time.perf_counter() - t0) / n
    rows = []
    for method in ("RK45", "LSODA"):
        sim = Simulator(HybridSystem([Mode("m", rhs3)]), SimOptions(method=method))
        wall_e, res = _best(lambda sim=sim: sim.run("m", [1.0, 0.0], duration), repeat)
        t_eval = np.arange(round(duration * 1000) + 1) * 1e-3
        wall_s, ref = _best(
            lambda method=method, t_eval=t_eval: solve_ivp(
                rhs2,
                (0.0, duration),
                [1.0, 0.0],
                method=method,
                rtol=1e-8,
                atol=1e-8,
                max_step=1e-3,
                t_eval=t_eval,
            ),
            repeat,
        )
        nfev = res.stats.nfev  # type: ignore[attr-defined]
        rows.append(
            {
                "method": method,
                "nfev": nfev,
                "engine_us_per_fev": wall_e / nfev * 1e6,
                "solve_ivp_us_per_fev": wall_s / ref.nfev * 1e6,  # type: ignore[attr-defined]
                "python_rhs_call_us": call * 1e6,
                "engine_us_per_step": wall_e / res.stats.n_steps * 1e6,  # type: ignore[attr-defined]
            }
        )
    return rows


def _table(rows: list[dict], cols: list[str]) -> str:
    def fmt(v: object) -> str:
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
        return str(v)

    cells = [[fmt(r[c]) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(row, widths, strict=True)) for row in cells]
    return "\n".join(lines)


def main() -> None:
    """Run the benchmarks and print two tables (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs")
    ap.add_argument("--json", action="store_true", help="print JSON instead of tables")
    a = ap.parse_args()
    sys_rows = bench_systems(a.duration, a.repeat)
    ovh_rows = bench_overhead(min(a.duration, 5.0), a.repeat)
    if a.json:
        print(json.dumps({"systems": sys_rows, "overhead": ovh_rows}, indent=2))
        return
    print(
        f"Hybrid engine, {a.duration:g} s simulated, rtol = atol = 1e-8, 1 kHz output, "
        f"best of {a.repeat}"
    )
    print(
        _table(
            sys_rows,
            [
                "system",
                "method",
                "max_step",
                "outcome",
                "sim_s_per_wall_s",
                "n_steps",
                "nfev",
                "us_per_step",
                "us_per_fev",
            ],
        )
    )
    print("\nPer-RHS-call cost, trivial RHS, max_step = 1 ms (engine vs plain solve_ivp)")
    print(
        _table(
            ovh_rows,
            [
                "method",
                "nfev",
                "engine_us_per_fev",
                "solve_ivp_us_per_fev",
                "python_rhs_call_us",
                "engine_us_per_step",
            ],
        )
    )


if __name__ == "__main__":
    main()
