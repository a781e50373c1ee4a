"""``bipedcli poincare <slipsl-gait> --model slipsl|vslipsl``: the template's lift-off map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bipedcli.store import open_library


@pytest.fixture(scope="module")
def step_maps():
    """The lift-off maps of the shipped trajectory A under both templates."""
    from bipedcli.analysis.template_poincare import TemplateStepMap
    from bipedcli.simulate.gaits import find_gait
    from bipedcli.store import open_library as _open

    root = Path(__file__).resolve().parents[1] / "library"
    gait = find_gait(_open(root), "slipsl-A")
    return {m: TemplateStepMap(gait, m) for m in ("slipsl", "vslipsl")}


@pytest.mark.parametrize("model", ["slipsl", "vslipsl"])
def test_the_stored_gait_is_a_fixed_point_of_its_map(step_maps, model: str) -> None:
    """Periodicity through the template engine: one step from the gait's lift-off state
    returns to it (the optimizer's periodicity constraint; VSLIP-SL's inputs vanish on its
    natural trajectory), and the stance foot moved one step forward."""
    P = step_maps[model]
    z0 = P.z0
    z1 = P(z0)
    assert z1 is not None and z1.shape == (8,)
    np.testing.assert_allclose(z1, z0, atol=1e-6)


def test_a_perturbed_start_diverges_without_and_converges_with_stiffness_control(step_maps
                                                                                 ) -> None:
    """A 1 % kick in forward speed: constant stiffness drifts away step after step, VSLIP-SL
    comes back towards the natural lift-off state."""
    dist: dict[str, list[float]] = {}
    for model, P in step_maps.items():
        z = P.z0.copy()
        z[4] *= 1.01
        d = []
        for _ in range(3):
            z = P(z)
            if z is None:
                break
            d.append(float(np.abs(z - P.z0).max()))
        dist[model] = d
    v = dist["vslipsl"]
    assert len(v) == 3 and v[-1] < 0.5 * v[0]
    s = dist["slipsl"]
    assert len(s) < 3 or s[-1] > s[0]


def test_cli_verdicts_for_trajectory_a(shipped_library: Path, tmp_library: Path,
                                       run_cli) -> None:
    base = ("--library", str(tmp_library), "--json", "poincare", "slipsl-A")
    out = {}
    for model in ("slipsl", "vslipsl"):
        res = run_cli(*base, "--model", model)
        assert res.exit_code == 0, res.output
        out[model] = json.loads(res.stdout)
    s, v = out["slipsl"], out["vslipsl"]
    assert s["status"] == v["status"] == "ok" and s["section"] == "template-liftoff"
    assert s["model"] == "slipsl" and v["model"] == "vslipsl" and s["gait"] == v["gait"]
    assert s["verdict"] == "unstable" and s["metrics"]["max_modulus"] > 1.0
    assert v["verdict"] == "stable" and v["metrics"]["max_modulus"] < 1.0
    for d in (s, v):
        assert len(d["multipliers"]) == 8 and len(d["fixed_point"]) == 8
        # the fixed point is the stored gait's lift-off state
        assert d["metrics"]["fixed_point_offset"] < 1e-5
        assert d["metrics"]["fixed_point_residual"] < 1e-8
    entry = open_library(tmp_library).get(v["id"])
    assert (entry.kind, entry.subkind) == ("poincare", "template-liftoff")
    assert entry.spec["model"] == "vslipsl" and entry.unit("fixed_point").startswith("m,m,rad")
    again = json.loads(run_cli(*base, "--model", "vslipsl").stdout)
    assert again["cached"] is True and again["id"] == v["id"]


@pytest.mark.parametrize(("args", "message"), [
    (("slipsl-A", "--model", "bogus"), "--model 'bogus' unknown"),
    (("ch6-ba", "--model", "slipsl"), "--model applies to SLIP-SL gaits"),
    (("slipsl-A", "--section", "touchdown"), "--section: not for a SLIP-SL gait"),
    (("slipsl-A", "--perturb", "5"), "--perturb: not for a SLIP-SL gait"),
])
def test_cli_template_input_errors(shipped_library: Path, tmp_library: Path, run_cli,
                                   args: tuple[str, ...], message: str) -> None:
    res = run_cli("--library", str(tmp_library), "poincare", *args)
    assert res.exit_code == 2, res.output
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_library / "entries").exists() or not any((tmp_library / "entries").iterdir())
