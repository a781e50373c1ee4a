"""The limits a run's figure draws besides the torque limit: the fall rules the run used and
the joint bounds of its gait, each on the panel of the channel it bounds.

Fall rules: a 5-link run (``phase``, ``ffpd``) stores its :class:`~bipedcli.simulate.walker.
FallLimits` in ``spec.limits`` and the name of the set (``strict``, ``thesis``, ``custom``) in
``metrics.fall_rules``; ``torso_max`` bounds ``|theta5|`` (link-angle panel) and ``knee_min``
the knee flexions (knee panel). The SLIP-SL robots (``task-fl``, ``vslipsl-robot``, ``vs-ba``)
keep ``torso_max`` in ``spec.settings``; the templates (``slipsl``, ``vslipsl``) their CoM
height limit ``com_min`` in ``spec.limits`` (template CoM panel). Limits that bound no plotted
channel (hip and torso-top heights, phase margin, step time) are not drawn.

Joint bounds: the gait problem's ``settings.torso`` (theta5) and ``settings.knee_st`` /
``settings.knee_sw`` (knee flexions) [rad], where the run's gait is a 5-link gait.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bipedcli.report.plots import draw_limit
from bipedcli.store import Entry

#: Knee flexions from the absolute link angles (``docs/conventions.md``, as the walker's
#: fall guards): ``knee_st = theta1 - theta2``, ``knee_sw = theta4 - theta3``.
KNEES = ("knee_st", "knee_sw")


@dataclass(frozen=True)
class Limit:
    """Horizontal limit lines on one panel: values (None: no line), legend label, colour."""

    values: tuple[float | None, ...]
    label: str
    color: str = "0.35"


def knee_flexions(theta: np.ndarray) -> np.ndarray:
    """``(knee_st, knee_sw)`` flexions [rad] from the (N, 5) absolute link angles [rad]."""
    return np.stack([theta[:, 0] - theta[:, 1], theta[:, 3] - theta[:, 2]], axis=1)


def _rule_set(entry: Entry) -> str:
    """The name of the fall-rule set a 5-link run used (``strict``, ``thesis``, ``custom``)."""
    name = entry.metrics.get("fall_rules")
    if name:
        return str(name)
    from bipedcli.simulate.walker import limits_from_spec

    return limits_from_spec(entry.spec.get("limits")).rule_set


def fall_limits(entry: Entry) -> dict[str, list[Limit]]:
    """The run's fall limits by panel key (``x``: link angles, ``knees``, ``com``)."""
    out: dict[str, list[Limit]] = {}
    limits = entry.spec.get("limits") or {}
    if entry.subkind in ("slipsl", "vslipsl"):
        if limits.get("com_min") is not None:
            out["com"] = [Limit((float(limits["com_min"]),),
                                f"fall rule: CoM y ≥ {float(limits['com_min']):g} m")]
        return out
    if "torso_max" in limits or "knee_min" in limits:  # the 5-link walker's FallLimits
        rules = f"fall rule ({_rule_set(entry)})"
        torso, knee = limits.get("torso_max"), limits.get("knee_min")
    else:  # the SLIP-SL robots' settings
        rules = "fall rule"
        torso, knee = (entry.spec.get("settings") or {}).get("torso_max"), None
    if torso is not None:
        out["x"] = [Limit((-float(torso), float(torso)),
                          f"{rules}: |theta5| ≤ {float(torso):g} rad")]
    if knee is not None and limits.get("knee_stop") is not None:  # a mechanical stop
        out["knees"] = [Limit((float(knee),), f"knee stop ({float(limits['knee_stop']):g} "
                              f"Nm/rad) at {float(knee):g} rad")]
    elif knee is not None:
        out["knees"] = [Limit((float(knee),), f"{rules}: knee flexion ≥ {float(knee):g} rad")]
    return out


def gait_bounds(gait: Entry | None) -> dict[str, list[Limit]]:
    """The joint bounds of the run's gait problem by panel key (``x``, ``knees``)."""
    if gait is None or gait.kind != "gait" or gait.subkind not in ("walk", "stepdown"):
        return {}
    st = gait.spec.get("settings") or {}
    out: dict[str, list[Limit]] = {}
    if st.get("torso"):
        out["x"] = [Limit(tuple(float(v) for v in st["torso"]), "torso bounds (gait)", "C4")]
    knees = [Limit(tuple(float(v) for v in st[name]), f"{name} bounds (gait)", f"C{k}")
             for k, name in enumerate(KNEES) if st.get(name)]
    if knees:
        out["knees"] = knees
    return out


def draw_limits(ax: Any, values: np.ndarray, limits: list[Limit]) -> None:
    """Each limit's lines on ``ax``, except a value far outside the data (more than the
    data's span beyond it: the line would flatten the curves); a limit with no line left is
    named in an "off scale" note instead."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (-np.inf, np.inf)
    span = max(hi - lo, 1e-9)
    far = []
    for lim in limits:
        near = tuple(x for x in lim.values if x is not None and lo - span <= x <= hi + span)
        if near:
            draw_limit(ax, near, lim.label, lim.color)
        elif any(x is not None for x in lim.values):
            far.append(lim.label)
    if far:
        ax.text(0.01, 0.97, "off scale: " + "; ".join(far), transform=ax.transAxes,
                va="top", fontsize=6, color="0.3",
                bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1})


__all__ = ["KNEES", "Limit", "draw_limits", "fall_limits", "gait_bounds", "knee_flexions"]
