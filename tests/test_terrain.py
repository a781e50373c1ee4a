"""Terrain generators (thesis 6.1.3), CSV profiles, pushes and the soft-ground law (eq. 6.10)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bipedcli.errors import InputError, NotFoundError
from bipedcli.simulate import pushes as pushes_mod
from bipedcli.simulate import terrain as tr
from bipedcli.simulate.pushes import Push


def test_rough_reproducible_by_seed_and_seeds_differ() -> None:
    a = tr.rough(0.05, seed=3)
    b = tr.rough(0.05, seed=3)
    c = tr.rough(0.05, seed=4)
    x = np.linspace(-1.0, 25.0, 5001)
    np.testing.assert_array_equal(a.height(x), b.height(x))
    assert a.describe() == b.describe()
    assert np.max(np.abs(a.height(x) - c.height(x))) > 0.01
    assert a.describe() != c.describe()


def test_rough_matches_definition_at_knots_and_is_linear_between() -> None:
    delta, seed, spacing = 0.07, 11, 0.1
    ter = tr.rough(delta, seed=seed, length=5.0, spacing=spacing)
    u = np.random.default_rng(seed).random(50)
    knots = spacing * np.arange(1, 51)
    # definition: knot i (i >= 1) at i * spacing has height delta * u_i
    np.testing.assert_allclose(ter.height(knots), delta * u, rtol=0, atol=1e-15)
    assert ter.height(0.0) == 0.0
    # linear in between: midpoints are the knot average, slope is the secant
    mid = 0.5 * (knots[:-1] + knots[1:])
    np.testing.assert_allclose(ter.height(mid), 0.5 * delta * (u[:-1] + u[1:]), atol=1e-15)
    np.testing.assert_allclose(ter.slope(mid), delta * np.diff(u) / spacing, rtol=1e-9)
    # the samples are the knots: interpolating them reproduces the terrain
    xs, ys = ter.samples()
    xq = np.random.default_rng(0).uniform(-1, 6, 1000)
    np.testing.assert_allclose(np.interp(xq, xs, ys), ter.height(xq), atol=1e-15)


def test_rough_heights_within_zero_delta_flat_run_in_and_end() -> None:
    delta = 0.1
    ter = tr.rough(delta, seed=1, length=3.0, start=1.0)
    x = np.linspace(-2.0, 10.0, 20001)
    h = ter.height(x)
    assert h.min() >= 0.0 and h.max() <= delta
    assert h.max() > 0.8 * delta  # uses the range
    assert np.all(h[x <= 1.0] == 0.0)  # flat run-in before start
    assert np.all(h[x >= 4.0] == h[-1])  # last height held after the track
    assert isinstance(ter.height(0.3), float)


def test_rough_scales_with_delta_for_a_seed() -> None:
    x = np.linspace(0, 10, 777)
    h1 = tr.rough(0.01, seed=5).height(x)
    h5 = tr.rough(0.05, seed=5).height(x)
    np.testing.assert_allclose(h5, 5 * h1, rtol=1e-12, atol=1e-15)
    assert np.all(tr.rough(0.0, seed=5).height(x) == 0.0)


@pytest.mark.parametrize("delta", [-0.001, 0.1001, 1.0, math.nan, "a"])
def test_rough_rejects_delta_out_of_range(delta: object) -> None:
    with pytest.raises(InputError, match=r"delta.*\[0, 0\.1\]|delta.*number|delta.*finite"):
        tr.rough(delta, seed=0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"spacing": 0.0}, "spacing"),
        ({"length": -2.0}, "length"),
    ],
)
def test_rough_rejects_bad_parameters(kwargs: dict, match: str) -> None:
    args = {"delta": 0.05, "seed": 0, **kwargs}
    with pytest.raises(InputError, match=match):
        tr.rough(**args)


def test_flat_sloped_steps() -> None:
    f = tr.flat(0.2)
    assert f.height(3.0) == 0.2 and f.slope(3.0) == 0.0
    np.testing.assert_array_equal(f.height(np.zeros(3)), [0.2] * 3)
    s = tr.sloped(math.radians(5))
    assert s.height(2.0) == pytest.approx(2.0 * math.tan(math.radians(5)))
    assert s.slope(-1.0) == pytest.approx(math.tan(math.radians(5)))
    with pytest.raises(InputError, match="angle"):
        tr.sloped(2.0)
    st = tr.steps([1.0, 2.0], [0.05, -0.02])
    np.testing.assert_array_equal(
        st.height([0.5, 1.0, 1.5, 2.0, 9.0]), [0.0, 0.05, 0.05, -0.02, -0.02]
    )
    with pytest.raises(InputError, match="increasing"):
        tr.steps([2.0, 1.0], [0.1, 0.2])
    with pytest.raises(InputError, match="as many heights"):
        tr.steps([1.0, 2.0], [0.1])


def test_canonical_level_ground_is_flat() -> None:
    assert tr.canonical(tr.rough(0.0, 3)).describe() == tr.flat().describe()
    assert tr.canonical(tr.sloped(0.0)).describe() == tr.flat().describe()
    assert tr.canonical(tr.steps([1.0, 2.0], [0.0, 0.0])).describe() == tr.flat().describe()
    for t in (tr.rough(0.01, 3), tr.sloped(0.01), tr.steps([1.0], [0.02]), tr.flat(0.1)):
        assert tr.canonical(t) is t


def test_specs_are_json_and_rebuild() -> None:
    for ter in (
        tr.flat(0.0),
        tr.sloped(0.05),
        tr.rough(0.03, seed=9, start=0.5),
        tr.steps([1.0], [0.04]),
    ):
        spec = json.loads(json.dumps(ter.describe()))
        again = tr.from_spec(spec)
        x = np.linspace(-1, 15, 301)
        np.testing.assert_array_equal(again.height(x), ter.height(x))
        assert isinstance(ter, tr.Terrain)
    with pytest.raises(InputError, match="kind"):
        tr.from_spec({"kind": "lava"})


def test_csv_round_trip(tmp_path: Path) -> None:
    ter = tr.rough(0.06, seed=2, length=4.0)
    path = tmp_path / "ground.csv"
    tr.to_csv(ter, path)
    back = tr.from_csv(path)
    x = np.linspace(-1, 6, 3001)
    np.testing.assert_array_equal(back.height(x), ter.height(x))
    assert back.describe()["kind"] == "profile"
    # the spec depends on the content only
    other = tmp_path / "copy.csv"
    other.write_text("# a comment\n\n" + path.read_text())
    assert tr.from_csv(other).describe() == back.describe()


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("x,y\n0,0\n1,0.1,3\n", 3),
        ("0,0\n1,abc\n", 2),
        ("0,abc\n1,0\n2,0\n", 1),
        ("0,0\n1,0\n0.5,0\n", 3),
        ("x,y\n0,0\n0,nan\n", 3),
    ],
)
def test_csv_malformed_names_file_and_line(tmp_path: Path, text: str, line: int) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=rf"bad\.csv:{line}:"):
        tr.from_csv(path)


def test_csv_missing_or_too_short(tmp_path: Path) -> None:
    with pytest.raises(NotFoundError, match="does not exist"):
        tr.from_csv(tmp_path / "nope.csv")
    short = tmp_path / "short.csv"
    short.write_text("x,y\n0,0\n")
    with pytest.raises(InputError, match="at least 2"):
        tr.from_csv(short)


def test_soft_ground_force_eq_6_10() -> None:
    k, d = 90e3, 10.0
    f = tr.soft_ground_force
    for law in tr.SOFT_GROUND_LAWS:
        # 1 mm penetration at rest: k * 1e-3; sinking (ydot < 0) adds upward damping force
        assert f(0.0, -1e-3, 0.0, k, d, law=law) == pytest.approx(90.0)
        assert f(0.0, -1e-3, -0.1, k, d, law=law) == pytest.approx(91.0)
        assert f(0.0, -1e-3, 0.1, k, d, law=law) == pytest.approx(89.0)
        assert f(0.05, 0.05 - 2e-3, 0.0, k, d, law=law) == pytest.approx(180.0)  # ground height
    # in the air: literal eq. 6.10 still damps (and may pull), the others are exactly 0
    assert f(0.0, 0.01, 0.5, k, d, law="literal") == pytest.approx(-5.0)
    assert f(0.0, 0.01, 0.5, k, d) == 0.0
    assert f(0.0, 0.01, 0.5, k, d, law="clipped") == 0.0
    # leaving the ground fast: gated may pull slightly (as eq. 6.10), clipped never
    assert f(0.0, -1e-5, 1.0, k, d) == pytest.approx(0.9 - 10.0)
    assert f(0.0, -1e-5, 1.0, k, d, law="clipped") == 0.0
    v = f(np.zeros(3), np.array([-1e-3, 0.0, 1e-3]), np.zeros(3), k, d)
    np.testing.assert_allclose(v, [90.0, 0.0, 0.0])
    with pytest.raises(InputError, match="law 'stiff' is unknown"):
        f(0.0, 0.0, 0.0, k, d, law="stiff")


def test_push_parse_window_and_validation() -> None:
    p = Push.parse("10.0:10.1:-100:0")
    assert (p.t0, p.t1, p.fx, p.fy) == (10.0, 10.1, -100.0, 0.0)
    np.testing.assert_array_equal(p.force_at(10.05), [-100.0, 0.0])
    np.testing.assert_array_equal(p.force_at(10.1), [0.0, 0.0])  # half-open window
    np.testing.assert_array_equal(p.force_at(9.99), [0.0, 0.0])
    assert Push.parse(str(p)) == p
    both = pushes_mod.parse_pushes(["2:3:1:0", "1:2.5:0:5"])
    np.testing.assert_array_equal(pushes_mod.total_force(both, 2.2), [1.0, 5.0])
    assert pushes_mod.breakpoints(both) == [1.0, 2.0, 2.5, 3.0]
    for bad, match in [
        ("1:1:0:0", "greater than t0"),
        ("-1:2:0:0", "t0 -1.0 s is out of range; allowed: 0 <= x"),
        ("1:2:3", "t0:t1:fx:fy"),
        ("1:2:a:0", "four numbers"),
        ("1:inf:0:0", "t1 inf s is out of range"),
    ]:
        with pytest.raises(InputError, match=match):
            Push.parse(bad)
