"""CPU time of a 10 s task-fl walk (section 2.3) for each torque allocation.

The Table 2.3 robot tracks a shipped SLIP-SL gait for 10 s at the default integrator settings
(RK45, rtol 1e-6, atol 1e-8, 2 ms step limit). The allocations differ in what runs in Python
per right-hand-side evaluation: ``fl``/``pinv`` are one compiled call; ``contact`` (double
stance) and ``cop`` (single stance) add a small QP (:func:`bipedcli.control.task_fl.qp_small`).
Prints simulated time per CPU second (best of ``repeat``) and the number of right-hand-side
evaluations.

Run as a script::

    .venv/bin/python bench/bench_taskfl.py [gait] [repeat]
"""

from __future__ import annotations

import os
import sys
import time

#: (single-stance, double-stance) allocations measured.
VARIANTS = (("cop", "contact"), ("fl", "contact"), ("fl", "pinv"))


def run(gait: str = "slipsl-A", repeat: int = 2, duration: float = 10.0
        ) -> list[dict[str, float | str]]:
    """Simulate each variant ``repeat`` times; rows with the best CPU time [s]."""
    from bipedcli.models import five_link
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.simulate.tracking import SlipslReference, TrackingLoop, TrackingSettings
    from bipedcli.store import open_library

    os.environ.pop("BIPEDCLI_SHIPPED_LIBRARY", None)
    ref = SlipslReference(find_gait(open_library(), gait))
    model = five_link("table_2_3")
    rows = []
    for ss, ds in VARIANTS:
        settings = TrackingSettings(ss_allocation=ss, ds_allocation=ds)
        best, nfev, outcome = float("inf"), 0, ""
        for _ in range(repeat):
            loop = TrackingLoop(model, ref, settings)
            t0 = time.process_time()
            tr = loop.run(duration)
            best = min(best, time.process_time() - t0)
            nfev = int(tr.sim.stats.nfev)
            outcome = "walked" if tr.walked else f"fell ({tr.fall})"
        rows.append({"ss": ss, "ds": ds, "cpu_s": best, "x_real_time": duration / best,
                     "nfev": nfev, "outcome": outcome})
    return rows


def main(argv: list[str]) -> None:
    gait = argv[1] if len(argv) > 1 else "slipsl-A"
    repeat = int(argv[2]) if len(argv) > 2 else 2
    print(f"task-fl, {gait}, 10 s walk, best of {repeat}")
    for r in run(gait, repeat):
        print(f"  single stance {r['ss']:<4} double stance {r['ds']:<8} "
              f"CPU {r['cpu_s']:.2f} s  ({r['x_real_time']:.1f}x real time)  "
              f"nfev {r['nfev']}  {r['outcome']}")


if __name__ == "__main__":
    main(sys.argv)
