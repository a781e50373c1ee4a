"""``bipedcli report plot`` / ``animate`` on small entries: every kind renders, with the
entry's ``meta`` names, units and limits in the figure's text (SVG text is kept as text)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from bipedcli.store import Entry, open_library

PNG = b"\x89PNG\r\n\x1a\n"


def _svg_text(path) -> str:
    """The text of an SVG figure (``svg.fonttype = none``: labels are <text> elements)."""
    import html

    return html.unescape(" ".join(re.findall(r">([^<>]+)</text>", path.read_text())))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two short 5-link runs (one pushed, one under custom fall rules) and one short
    template run, in a fresh library."""
    from typer.testing import CliRunner

    from bipedcli.cli.app import app

    lib = tmp_path_factory.mktemp("figruns") / "lib"
    cli = CliRunner()
    out = {}
    for key, args in (("ffpd", ["ch4-min-sr-ba", "--controller", "ffpd", "--duration", "1.0",
                                "--push", "0.5:0.6:-50:0"]),
                      ("custom", ["ch4-min-sr-ba", "--controller", "ffpd", "--duration", "0.3",
                                  "--fall-rules", "thesis", "--fall-limit", "knee_min=-0.2"]),
                      ("template", ["slipsl-A", "--model", "vslipsl", "--duration", "0.8"])):
        res = cli.invoke(app, ["--library", str(lib), "--json", "--quiet", "simulate", *args],
                         catch_exceptions=False)
        assert res.exit_code == 0, res.output
        out[key] = json.loads(res.stdout)["id"]
    return {"lib": lib, **out}


def test_gait_figure_names_links_and_limits(shipped_library, run_cli, tmp_path):
    out = tmp_path / "g.svg"
    res = run_cli("report", "plot", "ch6-ba-stepdown", "-o", str(out), "--snapshots", "3")
    assert res.exit_code == 0, res.output
    text = _svg_text(out)
    from bipedcli.store import open_library

    drop = -open_library(tmp_path / "user").get("ch6-ba-stepdown").metrics["landing_height"]
    for label in ("theta1 (stance shank)", "theta5 (torso)", "u_knee_st", "knee_st flexion",
                  "torso bounds", "stance leg", "swing leg", "ch6-ba-stepdown",
                  f"step down {drop * 100:.0f} cm", "joint torque [Nm]", "time [s]"):
        assert label in text, label
    assert "u_wm" not in text  # no wobbling mass on this model
    png = tmp_path / "g.png"
    res = run_cli("report", "plot", "ch6-ba", "-o", str(png), "--channels", "theta1,u",
                  "--dpi", "60", "--style", "paper")
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:8] == PNG


def test_slipsl_gait_as_figure_2_7(shipped_library, run_cli, tmp_path):
    out = tmp_path / "s.svg"
    res = run_cli("report", "plot", "slipsl-A", "-o", str(out))
    assert res.exit_code == 0, res.output
    text = _svg_text(out)
    assert "y_CoM [m]" in text and "CoT = " in text and "step length = 0.25" in text
    assert "double stance" in text and "slipsl-A" in text


def test_run_figure_channels_references_limits_events(shipped_library, runs, run_cli,
                                                      tmp_path):
    lib = str(runs["lib"])
    out = tmp_path / "r.svg"
    res = run_cli("--library", lib, "report", "plot", runs["ffpd"][:10], "-o", str(out))
    assert res.exit_code == 0, res.output
    text = _svg_text(out)
    for label in ("theta1 (stance shank)", "u_ankle", "torque limit ±200 Nm", "reference",
                  "ch4-min-sr-ba under ffpd", "push [-50, 0] N", "orange: pushes",
                  "stance leg", "world x [m]"):
        assert label in text, label
    assert "x[0]" not in text and "u[0]" not in text
    # the fall rules the run used and the gait's joint bounds, on the panels they bound
    for label in ("knee_st flexion", "knee flexions", "torso bounds (gait)",
                  "knee_st bounds (gait)", "knee_sw bounds (gait)",
                  "fall rule (knee-stop): |theta5| ≤ 1 rad",
                  "knee stop (10000 Nm/rad) at 0 rad"):
        assert label in text, label
    # --channels keeps what it names; the snapshot panel only on request
    res = run_cli("--library", lib, "report", "plot", runs["ffpd"][:10], "-o", str(out),
                  "--channels", "u_ankle,theta2")
    assert res.exit_code == 0, res.output
    text = _svg_text(out)
    assert "u_ankle" in text and "theta2 (stance thigh)" in text
    assert "u_hip_st" not in text and "theta1 (stance shank)" not in text
    assert "world x [m]" not in text


def test_run_figure_draws_the_fall_rules_it_used(shipped_library, runs, run_cli, tmp_path):
    out = tmp_path / "c.svg"
    res = run_cli("--library", str(runs["lib"]), "report", "plot", runs["custom"][:10], "-o",
                  str(out), "--channels", "x,knees")
    assert res.exit_code == 0, res.output
    text = _svg_text(out)
    # the thesis set without a torso limit, its knee limit overridden: a custom set
    assert "fall rule (custom): knee flexion ≥ -0.2 rad" in text
    assert "|theta5| ≤" not in text and "(strict)" not in text
    assert "knee_sw bounds (gait)" in text


def test_template_run_figure_splits_units_and_clips_spikes(shipped_library, runs, run_cli,
                                                            tmp_path):
    out = tmp_path / "t.svg"
    res = run_cli("--library", str(runs["lib"]), "report", "plot", runs["template"][:10], "-o",
                  str(out))
    assert res.exit_code == 0, res.output
    text = _svg_text(out)
    for label in ("k_st_ss", "k_swLeg", "h1 (ss)", "h5 (ds)", "[N/m]", "[N*m/rad]",
                  "slipsl-A under vslipsl", "fall rule: CoM y ≥ 0.5 m"):
        assert label in text, label
    assert "orange: pushes" not in text  # no push in this run


def test_robust_limits_only_for_spikes():
    from bipedcli.report.plots import robust_limits

    smooth = np.sin(np.linspace(0, 6, 500)) * 1000 + 15000
    assert robust_limits(smooth) is None
    spiky = smooth.copy()
    spiky[100:102] = 2e6
    lo, hi = robust_limits(spiky)
    assert hi < 2e5 and lo > 1e4


def _put(lib_path, entry: Entry) -> str:
    return open_library(lib_path).put(entry)


def _delta_bar_entry(sr_delta: float | None) -> Entry:
    r, kb = np.array([1.8, 2.2]), np.array([0.0, 50.0, 100.0])
    mean = np.array([[0.040, 0.050, 0.050], [0.040, 0.050, 0.050]])  # r = 1.8 under 2.2
    arrays = {"r": (r, "1"), "kappa_bar": (kb, "Nm"), "seeds": (np.array([0, 1]), "1"),
              "delta_bar_mean": (mean, "m"), "walks_flat": (np.ones((2, 3), bool), "1"),
              "sr_flat": (np.array([[0.27, 0.2, 0.3], [0.27, 0.25, np.nan]]), "1")}
    metrics = {}
    if sr_delta is not None:  # the rough SR measured, but every run fell there
        arrays["sr_rough_mean"] = (np.full((2, 3), np.nan), "1")
        metrics["sr_delta"] = sr_delta
    return Entry(kind="sweep", subkind="delta-bar", spec={"search": "bisect", "delta_max": 0.1,
                 "resolution": 0.001, "base": {"spec": {"gait": "0" * 64}},
                 "sr_delta": sr_delta}, metrics=metrics, arrays=arrays)


def test_delta_bar_figure_every_line_visible_and_empty_sr_explained(run_cli, tmp_library,
                                                                     tmp_path):
    for sr_delta in (None, 0.06):
        eid = _put(tmp_library, _delta_bar_entry(sr_delta))
        out = tmp_path / f"d{sr_delta}.svg"
        res = run_cli("--library", str(tmp_library), "report", "plot", eid[:12], "-o",
                      str(out))
        assert res.exit_code == 0, res.output
        text = _svg_text(out)
        assert "r = 1.8" in text and "r = 2.2" in text and "Fig. 6.10" in text
        if sr_delta is None:
            assert "no SR (the flat run fell) at: r 2.2, κ̄ 100" in text
        else:
            assert "no point walked at δ = 6 cm: no SR to draw" in text
        # r = 1.8 and r = 2.2 coincide: they differ in marker and dash, so both show
        svg = out.read_text()
        assert svg.count('id="line2d_') >= 4


def _push_map(out: np.ndarray, controller: dict | None = None) -> Entry:
    """A push-map entry over fx -100, 0, 100 N and fy 0, 50 N with these outcomes."""
    fx, fy = np.array([-100.0, 0.0, 100.0]), np.array([0.0, 50.0])
    return Entry(kind="sweep", subkind="push-map", spec={
        "base": {"kind": "run", "subkind": "vslipsl", "spec": {
            "gait": "1" * 64, "pushes": [], **({"controller": controller} if controller
                                              else {})}},
        "grid": {}, "window": {"t0": 2.0, "t1": 2.1}},
        metrics={"n_points": out.size, "n_survived": int((out == 1).sum()),
                 "survived_area": 15000.0},
        arrays={"fx": (fx, "N"), "fy": (fy, "N"), "outcome": (out, "1"),
                "fall_time": (np.where(out == 0, 3.0, np.nan), "s")})


def test_push_maps_side_by_side_as_fig_3_11(run_cli, tmp_library, tmp_path):
    """Two maps, comma-separated: one panel each (without and with the template's
    responses), each titled with its own count and setting."""
    off = _put(tmp_library, _push_map(np.array([[0, 0, 0], [0, 1, 0]]),
                                      {"template_response": False}))
    on = _put(tmp_library, _push_map(np.array([[1, 1, 1], [0, 1, 1]]),
                                     {"template_response": True}))
    path = tmp_path / "p.svg"
    res = run_cli("--library", str(tmp_library), "report", "plot", f"{off[:12]},{on[:12]}",
                  "-o", str(path))
    assert res.exit_code == 0, res.output
    text = _svg_text(path)
    assert "1/6 survived" in text and "5/6 survived" in text
    assert text.count("no template response (eq. 3.35)") == 1
    assert text.count("F_x push force [N]") == 2


def test_push_map_figure(run_cli, tmp_library, tmp_path):
    e = _push_map(np.array([[0, 1, 1], [0, 0, 1]]))
    eid = _put(tmp_library, e)
    path = tmp_path / "p.svg"
    res = run_cli("--library", str(tmp_library), "report", "plot", eid[:12], "-o", str(path))
    assert res.exit_code == 0, res.output
    text = _svg_text(path)
    assert "survived" in text and "fell" in text and "F_x push force [N]" in text
    assert "3/6 survived" in text


def test_poincare_figure_round_off_and_moduli(run_cli, tmp_library, tmp_path):
    pts = np.column_stack([1.0 + 1e-12 * np.arange(6), 0.9 + 0.01 * 0.5 ** np.arange(6)])
    e = Entry(kind="poincare", subkind="vlo", spec={"gait": "2" * 64, "model": "vslipsl"},
              solver={"verdict": "stable"}, meta={"section_names": ["x_M", "y_M"]},
              arrays={"section_points": (pts, "m,m"),
                      "distance_to_last": (0.5 ** np.arange(6), "1"),
                      "multipliers": (np.array([[0.5, 0.1], [0.5, -0.1], [0.0, 0.0]]), "1"),
                      "moduli": (np.array([0.5099, 0.5099, 0.0]), "1")})
    eid = _put(tmp_library, e)
    path = tmp_path / "pc.svg"
    res = run_cli("--library", str(tmp_library), "report", "plot", eid[:12], "-o", str(path))
    assert res.exit_code == 0, res.output
    text = _svg_text(path)
    assert "constant to round-off" in text  # x_M: 1e-12 noise is not drawn
    assert "Δy_M [m]" in text and "|λ1| = 0.5099" in text and "unit circle" in text
    assert "stable" in text


def test_an_entry_without_a_figure_names_the_plottable_kinds(run_cli, tmp_library, tmp_path):
    from bipedcli.report.figures import PLOTTERS, plottable

    eid = _put(tmp_library, Entry(kind="sweep", subkind="vsba-gait-search", spec={"n": 1}))
    out = tmp_path / "v.png"
    res = run_cli("--library", str(tmp_library), "report", "plot", eid[:12], "-o", str(out))
    assert res.exit_code == 2 and not out.exists()
    assert "sweep/vsba-gait-search: no figure for it; plottable: gait/walk" in res.stderr
    assert "sweep/push-map" in res.stderr and "poincare" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert len(plottable()) == len(PLOTTERS)


@pytest.mark.parametrize(("args", "message"), [
    (["--channels", "nope"], "--channels nope: not in"),
    (["--dpi", "5"], "--dpi 5 dpi is out of range; allowed: 50 <= x <= 1200 dpi"),
    (["--style", "no-such-style"], "--style 'no-such-style' unknown"),
])
def test_bad_plot_options_are_one_line(shipped_library, run_cli, tmp_path, args, message):
    out = tmp_path / "x.png"
    res = run_cli("report", "plot", "ch6-ba", "-o", str(out), *args)
    assert res.exit_code == 2 and message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not out.exists()


def test_animation_frames_from_the_stored_series(shipped_library, runs, run_cli, tmp_path):
    from PIL import Image

    from bipedcli.report.animate import frame_indices

    t = np.arange(0, 1.0005, 0.001)
    idx = frame_indices(t, 0.2, 0.6, 1.0, 25.0)
    assert len(idx) == 11 and np.allclose(t[idx], 0.2 + 0.04 * np.arange(11))
    assert len(frame_indices(t, 0.0, 1.0, 2.0, 10.0)) == 6  # --speed 2: half the frames
    out = tmp_path / "walk.gif"
    res = run_cli("--library", str(runs["lib"]), "--json", "report", "animate",
                  runs["ffpd"][:10], "-o", str(out), "--time-window", "0.4:0.64", "--fps", "25",
                  "--dpi", "40")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["frames"] == 7
    with Image.open(out) as im:
        assert im.n_frames == 7 and im.info["duration"] == 40  # ms per frame: real time
    bad = run_cli("--library", str(runs["lib"]), "report", "animate", runs["ffpd"][:10], "-o",
                  str(tmp_path / "x.avi"))
    assert bad.exit_code == 2 and "allowed: .gif, .mp4" in bad.stderr
