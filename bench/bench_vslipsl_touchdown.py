"""Touch-down diagnostics of the Table 3.2 robot on VSLIP-SL (docs/vslipsl.md, "Why it fell").

Runs a SLIP-SL gait with held feet up to just after the first touch-down, once with the thesis
as written (``switch_blend=0, torso_acc="min-norm", liftoff="template", landing_speed=0``)
and once with the package defaults, and prints at the switch: the CoM (m, from the rear
foot) and its velocity (m/s) before and after the impact, the double-stance reference
velocity, the joint-velocity errors ``qdot - qdot*`` (rad/s), the unclipped torques (Nm) and
the front-foot force (N) with the new phase's raw references (before any ``switch_blend``,
which cancels the errors at the switch) and with the velocity error removed.

Usage (a slow gait in a scratch library, about 3 s to optimize)::

    bipedcli --library /tmp/lib --json optimize slipsl --avg-speed 0.31 --set y_com_max=0.99
    .venv/bin/python bench/bench_vslipsl_touchdown.py /tmp/lib <gait id>
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

AS_WRITTEN = {"switch_blend": 0.0, "torso_acc": "min-norm", "liftoff": "template",
              "landing_speed": 0.0}


def first_switch(lib: str, gait: str, settings: dict[str, Any]) -> None:
    """Print the touch-down diagnostics of one setting (module docstring)."""
    from bipedcli.control import joint_fl
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.simulate.vslipsl_robot import DS, RobotLoop, RobotSettings
    from bipedcli.store import open_library

    ref = NaturalReference(result_from_entry(find_gait(open_library(lib), gait)))
    loop = RobotLoop(ref, RobotSettings(unilateral=False, **settings))
    calls: list[tuple[int, np.ndarray, np.ndarray]] = []
    orig = loop.references

    def spy(mode: int, x: np.ndarray) -> np.ndarray:
        r = orig(mode, x)
        calls.append((mode, x.copy(), r.copy()))
        return r

    loop.references = spy  # type: ignore[method-assign]
    loop.run(ref.T_ss + 0.05)
    k = next(i for i in range(1, len(calls)) if calls[i][0] == DS)
    (_, x0, r0), (_, x1, r1) = calls[k - 1], calls[k]
    m = loop.model
    f = joint_fl.build_joint_fl(m)
    np.set_printoptions(precision=4, suppress=True, linewidth=150)
    print(f"--- {settings or 'defaults'}")
    print("CoM at touch-down [m]:", np.ravel(m.com(x1[:5])),
          " natural double stance starts at x_CoM =", round(ref.ds_path.lo, 4))
    print("CoM velocity before / after impact [m/s]:", np.ravel(m.com_velocity(x0[:5], x0[5:])),
          np.ravel(m.com_velocity(x1[:5], x1[5:])))
    print("reference CoM velocity before / after [m/s]:",
          np.ravel(m.com_velocity(r0[:5], r0[5:10])), np.ravel(m.com_velocity(r1[:5], r1[5:10])))
    print("q - q* before [rad]:", x0[:5] - r0[:5], " qddot*_5 before:", round(r0[14], 3))
    print("impact change of qdot:", x1[5:] - x0[5:], " reference jump:", r1[5:10] - r0[5:10])
    print("qdot - qdot* after [rad/s]:", x1[5:] - r1[5:10])
    for label, rr in (("commanded", r1), ("no velocity error", np.r_[r1[:5], x1[5:], r1[10:]])):
        P = joint_fl.pack_p(u_max=1e9)
        P[0:15] = rr
        out = [np.asarray(o).ravel() for o in f["ds"](x1, P)]
        print(f"  {label:18s} u_raw [Nm] = {out[2]}  front-foot force [N] = {out[4]}")


def main(argv: list[str]) -> None:
    """``bench_vslipsl_touchdown.py LIBRARY GAIT``."""
    lib, gait = argv[1], argv[2]
    first_switch(lib, gait, AS_WRITTEN)
    first_switch(lib, gait, {})


if __name__ == "__main__":
    main(sys.argv)
