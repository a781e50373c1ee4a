"""Reference tables from stored gaits: in time (``ffpd``) or in alpha (``phase``).

The gait entries store the states at every collocation point and element boundary
(``phases/0/t``, ``phases/0/x``), the Lagrange node values of every element (``x_coeff``,
``tau``) and one input per element (``u``). From them:

* :func:`time_table` - the reference as a function of the time since the last impact:
  ``"linear"`` interpolation between the stored points (thesis section 4.3) or the
  element's ``"collocation"`` polynomial; the feed-forward input is the optimizer's own
  element-wise constant input (eq. 4.25);
* :func:`alpha_table` - the reference as a function of the virtual stance-leg angle alpha
  (section 6.3), linear between the stored points, the stepping-down gait appended after
  the walking gait's last point (the switch of section 6.3).

Past either end the reference holds its end value.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bipedcli.control.base import BIG, ReferenceTable, Segment, hold_segment
from bipedcli.errors import InputError
from bipedcli.models.biped import FiveLinkModel
from bipedcli.store import Entry

INTERPOLATIONS = ("linear", "collocation")


def _phase(entry: Entry) -> dict[str, NDArray[np.float64]]:
    names = set(entry.arrays)
    if "phases/0/x" not in names:
        raise InputError(f"entry {entry.id[:12]} ({entry.kind}) holds no gait trajectory")
    leaves = ("t", "x", "u", "t_grid", "x_coeff", "T", "t0")
    out = {leaf: np.asarray(entry.array(f"phases/0/{leaf}"), dtype=float) for leaf in leaves}
    out["tau"] = np.asarray(entry.array("tau"), dtype=float)
    return out


def time_table(entry: Entry, interpolation: str = "linear") -> ReferenceTable:
    """Reference ``[q; qdot](t - t_impact)`` with feed-forward inputs (eqs. 4.25, 4.26).

    Parameters
    ----------
    entry : Entry
        A walking-gait entry.
    interpolation : {"linear", "collocation"}
        Linear between stored collocation points (the thesis) or the collocation polynomial.

    Returns
    -------
    ReferenceTable
        Segments in the time since the last impact [s].
    """
    if interpolation not in INTERPOLATIONS:
        raise InputError(f"interpolation {interpolation!r} unknown; allowed: "
                         f"{', '.join(INTERPOLATIONS)}")
    ph = _phase(entry)
    t = ph["t"] - ph["t0"]
    x, u = ph["x"], ph["u"]
    n_el = u.shape[0]
    h = float(ph["T"]) / n_el
    K = 2 if interpolation == "linear" else ph["tau"].size
    segs = [hold_segment(-BIG, 0.0, x[0], u[0], K, "walk")]
    if interpolation == "linear":
        for i in range(t.size - 1):
            el = min(int((0.5 * (t[i] + t[i + 1])) // h), n_el - 1)
            segs.append(Segment(t[i], t[i + 1], t[i:i + 2].copy(), x[i:i + 2].copy(),
                                u[el].copy(), "walk"))
    else:
        tg = ph["t_grid"] - ph["t0"]
        for k in range(n_el):
            s = tg[k] + ph["tau"] * h
            segs.append(Segment(tg[k], tg[k + 1], s, ph["x_coeff"][k].copy(), u[k].copy(),
                                "walk"))
    T = float(t[-1])
    segs.append(hold_segment(T, BIG, x[-1], u[-1], K, "walk"))
    return ReferenceTable(segs, (0.0, T))


def _alpha_points(model: FiveLinkModel, p_model: NDArray[np.float64], x: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Alpha at the stored points, keeping only a strictly increasing subsequence."""
    alpha = np.asarray(model.alpha(x[:, : model.n_q], p=p_model), dtype=float).reshape(-1)
    keep = [0]
    for i in range(1, alpha.size):
        if alpha[i] > alpha[keep[-1]] + 1e-9:
            keep.append(i)
    return alpha[keep], x[keep]


#: Recently built alpha tables by (walk id, stepping-down id, model, parameters): the runs
#: of a sweep's search share one gait and one spring setting.
_TABLES: OrderedDict[tuple[Any, ...], ReferenceTable] = OrderedDict()
_TABLES_SIZE = 8


def alpha_table(model: FiveLinkModel, p_model: NDArray[np.float64], walk: Entry,
                stepdown: Entry | None = None) -> ReferenceTable:
    """Reference ``[q; qdot](alpha)``, linear between the stored points (section 6.3).

    Tables of stored gaits (entries with an id: their content is fixed) are kept for the
    next run of the same gait, stepping-down gait, model and parameters.

    Parameters
    ----------
    model : FiveLinkModel
        The robot (to evaluate alpha).
    p_model : ndarray
        Model parameters of the gait.
    walk : Entry
        The walking gait (alpha must increase along it; chapter 6 constrains alpha_dot > 0.3).
    stepdown : Entry, optional
        Stepping-down gait continuing ``walk`` (section 6.2.2), used past alpha*(T).

    Returns
    -------
    ReferenceTable
        Segments in alpha [rad]; ``range`` is the walking gait's ``[alpha*(0), alpha*(T)]``.
    """
    key = None
    if walk.id and (stepdown is None or stepdown.id):
        key = (walk.id, stepdown.id if stepdown is not None else None, repr(model),
               np.asarray(p_model, dtype=float).tobytes())
        if key in _TABLES:
            _TABLES.move_to_end(key)
            return _TABLES[key]
    table = _build_alpha_table(model, p_model, walk, stepdown)
    if key is not None:
        _TABLES[key] = table
        while len(_TABLES) > _TABLES_SIZE:
            _TABLES.popitem(last=False)
    return table


def _build_alpha_table(model: FiveLinkModel, p_model: NDArray[np.float64], walk: Entry,
                       stepdown: Entry | None) -> ReferenceTable:
    a_w, x_w = _alpha_points(model, p_model, _phase(walk)["x"])
    if a_w.size < 2:
        raise InputError(f"gait {walk.id[:12]}: alpha does not increase along the gait")
    zero_u = np.zeros(model.n_u)
    segs = [hold_segment(-BIG, a_w[0], x_w[0], zero_u, 2, "walk")]
    for i in range(a_w.size - 1):
        segs.append(Segment(a_w[i], a_w[i + 1], a_w[i:i + 2].copy(), x_w[i:i + 2].copy(),
                            zero_u, "walk"))
    end_a, end_x, end_label = a_w[-1], x_w[-1], "walk"
    if stepdown is not None:
        a_s, x_s = _alpha_points(model, p_model, _phase(stepdown)["x"])
        keep = a_s > end_a + 1e-9
        a_s = np.concatenate([[end_a], a_s[keep]])
        x_s = np.vstack([end_x[None, :], x_s[keep]])
        for i in range(a_s.size - 1):
            segs.append(Segment(a_s[i], a_s[i + 1], a_s[i:i + 2].copy(),
                                x_s[i:i + 2].copy(), zero_u, "stepdown"))
        end_a, end_x, end_label = a_s[-1], x_s[-1], "stepdown"
    segs.append(hold_segment(end_a, BIG, end_x, zero_u, 2, end_label))
    return ReferenceTable(segs, (float(a_w[0]), float(a_w[-1])))


def merge_alpha(walk_alpha_nodes: NDArray[np.float64]) -> float:
    """Alpha of the middle grid point of the walking gait (alpha_merge of eq. 6.14)."""
    return float(walk_alpha_nodes[walk_alpha_nodes.size // 2])
