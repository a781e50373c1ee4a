"""Time per call of the encoder and decoder of section 3.2.3 beside the thesis.

The Table 3.2 robot decodes gait A's natural trajectory (single stance and double stance)
sampled at 1 kHz, as a 1 kHz controller would call it, warm-started from the previous call;
each decoded robot state is encoded back. The thesis (MATLAB fsolve, Levenberg-Marquardt)
reports 3.3e-5 s mean / 1.9e-4 s max per encoding and 4.6e-4 / 2.1e-3 s per decoding.

Run as a script::

    .venv/bin/python bench/bench_encdec.py [gait] [steps]
"""

from __future__ import annotations

import os
import sys

import numpy as np


def run(gait: str = "slipsl-A", steps: int = 3) -> dict[str, dict[str, float]]:
    """Decode + encode ``steps`` steps of a gait at 1 kHz; returns :meth:`timing`."""
    from bipedcli.control.encdec import EncoderDecoder
    from bipedcli.control.vslipsl import NaturalReference
    from bipedcli.optimize.slipsl.trajectory import result_from_entry
    from bipedcli.store import open_library

    os.environ.pop("BIPEDCLI_SHIPPED_LIBRARY", None)
    ref = NaturalReference(result_from_entry(open_library().get(gait)))
    ed = EncoderDecoder(p_template=ref.p)
    ed.decode(*np.split(ref.x0_ss, 2))  # first call: builds nothing, but warms caches
    ed.encode(*ed.decode(*np.split(ref.x0_ss, 2))[:2])
    ed.reset()
    ss, ds = ref.ss_path, ref.ds_path
    for _ in range(steps):
        n_ss = max(2, round(ref.T_ss / 1e-3))
        for x in np.linspace(ss.lo, ss.hi, n_ss):
            st = ss.state(*ss.locate(x))[0]
            q, qd, _ = ed.decode(st[:4], st[4:])
            ed.encode(q, qd)
        foot = ed.robot.swing_foot(q, p=ed.p_r)
        n_ds = max(2, round(ref.T_ds / 1e-3))
        for x in np.linspace(ds.lo, ds.hi, n_ds):
            z = ds.state(*ds.locate(x))[0]
            # template frame: trailing foot at 0 -> robot frame: stance (trailing) foot at 0
            ed.decode_ds(z[:2], z[2:], [ref.L, 0.0], foot)
        ed._q_prev = None  # next step starts from the guess again (legs swap roles)
        ed._qbar_prev = None
    return ed.timing()


def main() -> None:
    gait = sys.argv[1] if len(sys.argv) > 1 else "slipsl-A"
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    t = run(gait, steps)
    thesis = {"encode": (3.3e-5, 1.9e-4), "decode": (4.6e-4, 2.1e-3)}
    print(f"{'':8s} {'calls':>6s} {'mean [s]':>10s} {'max [s]':>10s} {'thesis mean':>12s} "
          f"{'thesis max':>11s}")
    for k in ("encode", "decode"):
        s = t[k]
        print(f"{k:8s} {s['calls']:6d} {s['mean_s']:10.2e} {s['max_s']:10.2e} "
              f"{thesis[k][0]:12.1e} {thesis[k][1]:11.1e}")


if __name__ == "__main__":
    main()
