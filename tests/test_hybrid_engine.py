"""The generic hybrid engine on toy systems with analytic answers (no biped models here)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bipedcli.errors import InputError
from bipedcli.simulate import Event, HybridSystem, Mode, Push, SimOptions, Simulator, simulate

G = 9.81


# --------------------------------------------------------------------------- toy systems
def ball(e: float, *, with_apex: bool = True, max_dwell: float | None = None) -> HybridSystem:
    """Vertical bouncing ball, x = [y, v], impact y = 0 with restitution e."""

    def rhs(t, x, w):
        return np.array([x[1], -G])

    def reset(t, x):
        return "flight", np.array([0.0, -e * x[1]]), {"v_minus": float(x[1])}

    events = [Event("impact", lambda t, x, w: x[0], "transition", -1.0, reset=reset)]
    if with_apex:
        events.append(Event("apex", lambda t, x, w: x[1], "record", -1.0))
    return HybridSystem([Mode("flight", rhs, events, max_dwell=max_dwell)])


def pendulum_rhs(t, x, w, length=1.0):
    return np.array([x[1], -G / length * math.sin(x[0])])


def pendulum_energy(x, length=1.0):
    """Energy per unit mass [J/kg] of a point pendulum of length 1 m."""
    return 0.5 * (length * x[..., 1]) ** 2 - G * length * np.cos(x[..., 0])


def ball_impacts(h0: float, e: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Analytic impact times and the following apex heights of the bouncing ball."""
    v = math.sqrt(2 * G * h0)
    t = math.sqrt(2 * h0 / G)
    times, apex = [], []
    for _ in range(n):
        times.append(t)
        v *= e
        apex.append(v * v / (2 * G))
        t += 2 * v / G
    return np.array(times), np.array(apex)


# --------------------------------------------------------------------------- tests
@pytest.mark.parametrize("method", ["RK45", "DOP853", "LSODA", "Radau"])
def test_bouncing_ball_impact_times_and_apex_heights(method: str) -> None:
    h0, e = 1.0, 0.8
    dur = 3.0 if method == "RK45" else 2.0
    res = simulate(ball(e), "flight", [h0, 0.0], dur, method=method)
    assert res.outcome == "completed" and res.reason.startswith("duration")
    t_exp, apex_exp = ball_impacts(h0, e, 10)
    t_imp = res.event_times("impact")
    n = t_imp.size
    assert n >= 3
    np.testing.assert_allclose(t_imp, t_exp[:n], atol=1e-6)
    # apexes after each impact (the first record is the release at t = 0, v = 0)
    apex = res.events_named("apex")
    assert apex[0].t == pytest.approx(0.0, abs=1e-12)
    heights = np.array([a.x[0] for a in apex[1:]])
    np.testing.assert_allclose(heights, apex_exp[: heights.size], atol=1e-6)
    tr = res.transitions
    assert all(r.mode == "flight" and r.mode_after == "flight" for r in tr)
    assert tr[0].x_plus[1] == pytest.approx(-e * tr[0].x[1])
    assert tr[0].info["v_minus"] == pytest.approx(-math.sqrt(2 * G * h0), rel=1e-8)
    assert res.stats.n_transitions == n and res.stats.n_segments == n + 1
    # the output grid is 1 kHz, never under the floor, and continuous in y
    assert res.t.size == round(dur * 1000) + 1 and res.t[-1] == dur
    np.testing.assert_allclose(np.diff(res.t), 1e-3, rtol=1e-9)
    assert res.x[:, 0].min() > -1e-9


def test_single_mode_matches_solve_ivp() -> None:
    """No events: the same steps as solve_ivp, so the same trajectory."""
    for method in ("RK45", "DOP853", "LSODA"):
        opts = SimOptions(method=method, n_out=201)
        res = simulate(HybridSystem([Mode("m", pendulum_rhs)]), "m", [1.0, 0.0], 2.0, options=opts)
        ref = solve_ivp(
            lambda t, x: pendulum_rhs(t, x, None),
            (0.0, 2.0),
            [1.0, 0.0],
            method=method,
            rtol=1e-8,
            atol=1e-8,
            max_step=1e-3,
            t_eval=np.linspace(0, 2, 201),
        )
        np.testing.assert_allclose(res.x, ref.y.T, rtol=0, atol=1e-12)
        if method != "DOP853":  # DOP853's dense output costs extra calls, made where needed
            assert res.stats.nfev == ref.nfev


def test_event_times_match_solve_ivp() -> None:
    def g(t, x, w=None):
        return x[0]

    g.direction = 1.0  # type: ignore[attr-defined]
    ref = solve_ivp(
        lambda t, x: pendulum_rhs(t, x, None),
        (0, 3),
        [1.0, 0.0],
        rtol=1e-8,
        atol=1e-8,
        max_step=1e-3,
        events=g,
    )
    mode = Mode("m", pendulum_rhs, [Event("up", g, "record", 1.0)])
    res = simulate(HybridSystem([mode]), "m", [1.0, 0.0], 3.0)
    np.testing.assert_allclose(res.event_times("up"), ref.t_events[0], rtol=0, atol=1e-12)


def test_pendulum_conserves_energy_for_10s() -> None:
    res = simulate(HybridSystem([Mode("swing", pendulum_rhs)]), "swing", [2.5, 0.0], 10.0)
    e = pendulum_energy(res.x)
    assert res.t[-1] == pytest.approx(10.0)
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-6
    assert np.ptp(res.x[:, 0]) > 4.9  # it really swings


def test_section_event_recorded_at_correct_times() -> None:
    """Harmonic oscillator x'' = -w^2 x from (A, 0): upward zero crossings at 3pi/2w + 2pik/w."""
    om, amp = 3.0, 0.4

    def rhs(t, x, w):
        return np.array([x[1], -om * om * x[0]])

    mode = Mode(
        "osc", rhs, [Event("section", 0, "record", +1.0)], guards=lambda t, x, w: np.array([x[0]])
    )
    res = simulate(HybridSystem([mode]), "osc", [amp, 0.0], 5.0)
    t_sec = res.event_times("section")
    k = np.arange(t_sec.size)
    np.testing.assert_allclose(t_sec, 1.5 * math.pi / om + 2 * math.pi * k / om, atol=1e-7)
    assert t_sec.size == math.floor((5.0 - 1.5 * math.pi / om) * om / (2 * math.pi)) + 1
    xs = np.array([r.x for r in res.events_named("section")])
    np.testing.assert_allclose(xs[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(xs[:, 1], amp * om, rtol=1e-6)
    assert res.outcome == "completed" and res.stats.n_transitions == 0


def _free_mass(m: float = 2.0) -> HybridSystem:
    """A point mass in the plane, x = [px, py, vx, vy], pushed by w [N]."""

    def rhs(t, x, w):
        return np.array([x[2], x[3], w[0] / m, w[1] / m - G])

    return HybridSystem([Mode("fly", rhs)])


def test_push_changes_the_trajectory_only_from_its_window_on() -> None:
    m, push = 2.0, Push(0.4, 0.6, 30.0, 10.0)
    x0 = [0.0, 5.0, 1.0, 0.0]
    dur = 1.0
    base = simulate(_free_mass(m), "fly", x0, dur)
    same_splits = simulate(_free_mass(m), "fly", x0, dur, breakpoints=[0.4, 0.6])
    pushed = simulate(_free_mass(m), "fly", x0, dur, pushes=[push])
    before = pushed.t <= push.t0
    # before the window: the same trajectory (bitwise with the same integration splits)
    np.testing.assert_array_equal(pushed.x[before], same_splits.x[before])
    np.testing.assert_allclose(pushed.x[before], base.x[before], atol=1e-9)
    # inside: the analytic extra displacement 0.5 F/m (t - t0)^2; after: the impulse F dt / m
    d = pushed.x - base.x
    inside = (pushed.t > push.t0) & (pushed.t <= push.t1)
    s = pushed.t[inside] - push.t0
    np.testing.assert_allclose(d[inside, 0], 0.5 * push.fx / m * s**2, atol=1e-9)
    after = pushed.t >= push.t1
    dv = np.array([push.fx, push.fy]) / m * (push.t1 - push.t0)
    np.testing.assert_allclose(d[after][:, 2:], np.tile(dv, (after.sum(), 1)), atol=1e-9)
    assert np.all(np.abs(d[after, 0]) > 0.1)
    kinds = [(e.kind, e.t) for e in pushed.events]
    assert kinds == [("push_start", 0.4), ("push_end", 0.6)]
    assert pushed.events[0].info == {"fx": 30.0, "fy": 10.0, "t1": 0.6}


def test_fall_stop_event_reported_with_reason() -> None:
    def rhs(t, x, w):
        return np.array([x[1], -G])

    mode = Mode(
        "stance",
        rhs,
        [Event("hip_low", lambda t, x, w: x[0] - 0.5, "stop", -1.0, reason="hip below 0.5 m")],
    )
    res = simulate(HybridSystem([mode]), "stance", [1.0, 0.0], 2.0)
    t_fall = math.sqrt(2 * 0.5 / G)
    assert res.outcome == "stopped" and res.reason == "hip below 0.5 m"
    assert res.t_end == pytest.approx(t_fall, abs=1e-9)
    assert res.x_end[0] == pytest.approx(0.5, abs=1e-9)
    assert res.t[-1] <= res.t_end and res.t.size == math.floor(t_fall * 1000) + 1
    assert res.events[-1].kind == "stop" and res.events[-1].name == "hip_low"
    assert not res.ok


def test_mode_that_never_ends_stops_the_run() -> None:
    # the bounce period from 1 m is 0.9 s: dwell 1.0 s is fine, 0.3 s is not
    ok = simulate(ball(0.9, with_apex=False, max_dwell=1.0), "flight", [1.0, 0.0], 2.0)
    assert ok.outcome == "completed"
    bad = simulate(ball(0.9, with_apex=False, max_dwell=0.3), "flight", [1.0, 0.0], 2.0)
    assert bad.outcome == "stopped" and "never ended" in bad.reason
    assert bad.t_end == pytest.approx(0.3)


def test_zeno_protection_fails_clearly() -> None:
    h0, e = 1.0, 0.5
    t1 = math.sqrt(2 * h0 / G)
    t_inf = t1 + 2 * e * math.sqrt(2 * G * h0) / G / (1 - e)  # accumulation point
    res = simulate(ball(e, with_apex=False), "flight", [h0, 0.0], 5.0, min_dwell=1e-3)
    assert res.outcome == "failed" and res.reason.startswith("zeno:")
    assert "min_dwell=0.001" in res.reason
    assert res.t_end < t_inf
    gaps = np.diff(res.event_times("impact"))
    assert gaps[-1] < 1e-3 <= gaps[:-1].min()


def test_max_transitions_and_listener() -> None:
    seen: list[str] = []

    sys_ = ball(0.8, with_apex=False)
    sys_.on_event = lambda rec: seen.append(rec.name) or None
    res = simulate(sys_, "flight", [1.0, 0.0], 10.0, max_transitions=3)
    assert res.outcome == "completed" and res.reason == "reached max_transitions=3"
    assert seen == ["impact"] * 3 and res.x_end[1] > 0  # ends after the reset

    capped = simulate(ball(0.8), "flight", [1.0, 0.0], 10.0, max_events=4)
    assert capped.outcome == "completed" and capped.reason == "reached max_events=4"
    assert [e.name for e in capped.events] == ["apex", "impact", "apex", "impact"]

    def stop_on_second(rec):
        return "controller: phase out of range" if len(seen) >= 4 else seen.append(rec.name)

    sys_.on_event = stop_on_second
    res2 = simulate(sys_, "flight", [1.0, 0.0], 10.0)
    assert res2.outcome == "stopped" and res2.reason == "controller: phase out of range"
    assert res2.t_end == pytest.approx(ball_impacts(1.0, 0.8, 2)[0][1], abs=1e-6)


def test_arm_after_ignores_early_crossings() -> None:
    """Start on the floor moving down (a scuffing foot): y = -0.01 t + t^2."""

    def rhs(t, x, w):
        return np.array([x[1], 2.0])

    def reset(t, x):
        return "m", x

    def run(arm: float):
        ev = Event("td", lambda t, x, w: x[0], "transition", -1.0, reset=reset, arm_after=arm)
        return simulate(HybridSystem([Mode("m", rhs, [ev])]), "m", [0.0, -0.01], 0.2)

    # armed at once: the crossing at t = 0 retriggers after its own reset -> Zeno, clearly
    res = run(0.0)
    assert res.outcome == "failed" and res.reason.startswith("zeno:")
    assert res.transitions[0].t == 0.0
    # armed after 50 ms: the dip (until t = 0.01 s) is ignored, no later downward crossing
    res = run(0.05)
    assert res.outcome == "completed" and not res.transitions
    with pytest.raises(ValueError, match="arm_after"):
        Event("td", 0, "record", arm_after=-1.0)


def test_listener_can_stop_at_a_record_event() -> None:
    sys_ = ball(0.8)
    sys_.on_event = lambda rec: "seen an apex" if rec.name == "apex" and rec.t > 0 else None
    res = simulate(sys_, "flight", [1.0, 0.0], 5.0)
    t_imp, _ = ball_impacts(1.0, 0.8, 1)
    t_apex = t_imp[0] + 0.8 * math.sqrt(2 * G) / G
    assert res.outcome == "stopped" and res.reason == "seen an apex"
    assert res.t_end == pytest.approx(t_apex, abs=1e-6) and res.t[-1] <= res.t_end
    assert [e.name for e in res.events] == ["apex", "impact", "apex"]


def test_two_modes_labels_and_vector_guards() -> None:
    """Triangle wave: mode up (x' = 1) until x = 1, mode down (x' = -1) until x = 0."""

    def up(t, x, w):
        return np.array([1.0])

    def down(t, x, w):
        return np.array([-1.0])

    sys_ = HybridSystem(
        [
            Mode(
                "up",
                up,
                [Event("top", 0, "transition", 1.0, reset=lambda t, x: ("down", x))],
                guards=lambda t, x, w: np.array([x[0] - 1.0]),
            ),
            Mode(
                "down",
                down,
                [Event("bottom", 0, "transition", -1.0, reset=lambda t, x: ("up", x))],
                guards=lambda t, x, w: np.array([x[0]]),
            ),
        ]
    )
    sim = Simulator(sys_, SimOptions(output_dt=0.01))
    res = sim.run("up", [0.0], 3.5)
    tri = np.where(res.t % 2 <= 1, res.t % 2, 2 - res.t % 2)
    np.testing.assert_allclose(res.x[:, 0], tri, atol=1e-9)
    names = np.array(res.mode_at_samples())
    phase = res.t % 2
    assert np.all(names[(phase > 1e-6) & (phase < 1 - 1e-6)] == "up")
    assert np.all(names[(phase > 1 + 1e-6) & (phase < 2 - 1e-6)] == "down")
    np.testing.assert_allclose(res.event_times("top"), [1.0, 3.0], atol=1e-9)
    assert res.mode_end == "down"
    # the simulator is reusable
    again = sim.run("up", [0.0], 3.5)
    np.testing.assert_array_equal(again.x, res.x)
    assert res.summary()["event_counts"] == {"top": 2, "bottom": 1}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "Euler"}, "method 'Euler' is unknown; allowed: RK45"),
        ({"rtol": 0.0}, "rtol=0.0"),
        ({"atol": -1.0}, "atol=-1.0"),
        ({"max_step": 0.0}, "max_step"),
        ({"output_dt": -1e-3}, "output_dt"),
        ({"n_out": 1}, "n_out"),
        ({"max_transitions": 0}, "max_transitions"),
        ({"max_events": 2.5}, "max_events"),
        ({"min_dwell": -1.0}, "min_dwell"),
        ({"rtol": "x"}, "rtol"),
    ],
)
def test_bad_options_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        SimOptions(**kwargs)


def test_bad_run_arguments_rejected() -> None:
    sim = Simulator(ball(0.8))
    with pytest.raises(InputError, match="duration"):
        sim.run("flight", [1.0, 0.0], -1.0)
    with pytest.raises(InputError, match="initial mode 'walk' is unknown"):
        sim.run("walk", [1.0, 0.0], 1.0)
    with pytest.raises(InputError, match="finite"):
        sim.run("flight", [math.nan, 0.0], 1.0)
    with pytest.raises(InputError, match="unknown simulation option"):
        simulate(ball(0.8), "flight", [1.0, 0.0], 1.0, tolerance=3)
    with pytest.raises(ValueError, match="needs a reset"):
        Event("td", 0, "transition")
    assert SimOptions().describe()["max_step"] == 1e-3
    assert SimOptions(max_step=math.inf).describe()["max_step"] is None


def test_rimless_wheel_walks_down_a_slope_to_its_analytic_fixed_point() -> None:
    """A rimless wheel (point mass, spokes 2*alpha apart, leg l = 1 m) on a sloped terrain.

    State [phi, phidot, x_foot, y_foot], phi the stance spoke's angle from vertical (positive:
    hip ahead of the foot). Touch-down when the next spoke's tip reaches the terrain; the reset
    swaps spokes, keeps angular momentum about the new foot: phidot+ = cos(2 alpha) phidot-.
    Post-impact speeds follow w_{n+1}^2 = cos^2(2a) (w_n^2 + 4 g/l sin(a) sin(gamma)) with the
    fixed point w* = cot(2a) sqrt(4 g/l sin(a) sin(gamma)) (Tedrake, Underactuated, ch. 4).
    """
    from bipedcli.simulate.terrain import sloped

    a, gam, length = math.pi / 8, 0.08, 1.0
    ground = sloped(-gam)  # downhill in +x

    def hip(x):
        return x[2] + length * math.sin(x[0]), x[3] + length * math.cos(x[0])

    def next_foot(x):
        hx, hy = hip(x)
        return hx - length * math.sin(x[0] - 2 * a), hy - length * math.cos(x[0] - 2 * a)

    def rhs(t, x, w):
        return np.array([x[1], G / length * math.sin(x[0]), 0.0, 0.0])

    def touchdown(t, x, w):
        fx, fy = next_foot(x)
        return fy - ground.height(fx) if x[0] > 0 else 1.0  # only the spoke ahead

    def reset(t, x):
        fx, fy = next_foot(x)
        return "stance", np.array([x[0] - 2 * a, math.cos(2 * a) * x[1], fx, fy])

    fall = Event(
        "hip_low",
        lambda t, x, w: hip(x)[1] - ground.height(hip(x)[0]) - 0.5,
        "stop",
        -1.0,
        reason="hip below 0.5 m",
    )
    system = HybridSystem(
        [
            Mode(
                "stance",
                rhs,
                [Event("touchdown", touchdown, "transition", -1.0, reset=reset), fall],
                max_dwell=2.0,
            )
        ]
    )
    x0 = [gam - a, 1.3, 0.0, 0.0]
    res = simulate(system, "stance", x0, 30.0, max_transitions=20)
    assert res.outcome == "completed", res.reason
    c = 4 * G / length * math.sin(a) * math.sin(gam)
    w_plus = np.array([x0[1]] + [e.x_plus[1] for e in res.transitions])
    np.testing.assert_allclose(
        w_plus[1:] ** 2, math.cos(2 * a) ** 2 * (w_plus[:-1] ** 2 + c), rtol=1e-7
    )
    w_star = math.sqrt(c) / math.tan(2 * a)
    assert w_plus[-1] == pytest.approx(w_star, rel=1e-4)
    for e in res.transitions:  # impacts at phi = gamma + alpha, new foot on the ground
        assert e.x[0] == pytest.approx(gam + a, abs=1e-8)
        assert e.x_plus[3] == pytest.approx(ground.height(e.x_plus[2]), abs=1e-9)
    steps_ = np.diff([0.0] + [e.x_plus[2] for e in res.transitions])
    np.testing.assert_allclose(steps_, 2 * length * math.sin(a) * math.cos(gam), rtol=1e-8)
