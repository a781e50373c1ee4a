"""Ground profiles y = h(x) for closed-loop simulation, and the soft-ground force (thesis 6.1).

Every terrain is a function of the horizontal position only (planar walking): ``height(x)``
[m] and ``slope(x) = dh/dx`` [-] accept a float (and return a float) or an array (and return
an array). ``describe()`` is the canonical, JSON-able spec used in cache keys and
``samples()`` the ``(x, y)`` points stored with a run entry; for the piecewise-linear terrains
linear interpolation of the samples reproduces ``height`` exactly.

Conventions
-----------
* The robot starts with its stance foot at x = 0 on the ground height h(0) = 0 and walks
  towards +x.
* ``rough`` (thesis section 6.1.3): knots every ``spacing`` = 0.1 m, knot heights
  ``delta * u`` with ``u`` uniform on [0, 1] from ``numpy.random.default_rng(seed)``, linear
  interpolation between knots. Choice of this implementation (the thesis does not say): the
  ground is flat at height 0 for ``x <= start`` (default ``start = 0``, so the initial stance
  foot stands on level ground) and the first knot, at ``x = start``, is anchored at 0 so the
  profile is continuous; the random knots are at ``start + i * spacing``, i = 1..n with
  ``n = ceil(length / spacing)``; past the last knot the last height is held (flat). The same
  seed gives the same ``u`` for every ``delta``, so increasing ``delta`` scales the same
  terrain (the thesis's "monotonically increase the difficulty of a certain terrain seed").
* Outside their data, ``steps`` and CSV ``profile`` terrains hold the nearest end height
  (``steps`` is 0 before its first position).
* NumPy documents no cross-version stream guarantee for ``Generator``; the run entry should
  store ``samples()`` so a run can be reproduced from its file whatever NumPy computes later.
"""

from __future__ import annotations

import csv
import hashlib
import math
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bipedcli.errors import InputError, NotFoundError

#: Thesis grid for the rough-terrain amplitude, delta in [0 : 0.001 : 0.1] m (section 6.1.3).
DELTA_MAX = 0.1

FloatOrArray = float | NDArray[np.float64]


@runtime_checkable
class Terrain(Protocol):
    """What the simulator needs from a ground profile."""

    def height(self, x: ArrayLike) -> FloatOrArray:
        """Ground height h(x) at horizontal position(s) x.

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Height [m], a float for scalar ``x``.
        """
        ...

    def slope(self, x: ArrayLike) -> FloatOrArray:
        """Ground slope dh/dx at x (right derivative at kinks).

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Slope [-], a float for scalar ``x``.
        """
        ...

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able spec (for cache keys and provenance)."""
        ...

    def samples(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points ``(x, y)`` [m] describing the profile, for storage and plots."""
        ...


def _out(x: ArrayLike, value: NDArray[np.float64]) -> FloatOrArray:
    """Return a float for scalar input, an array otherwise."""
    return float(value) if np.ndim(x) == 0 else value


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"terrain {name}={value!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"terrain {name}={value!r} must be finite")
    return v


class FlatTerrain:
    """Level ground at a constant height.

    Parameters
    ----------
    height0 : float
        Ground height [m].
    """

    def __init__(self, height0: float = 0.0) -> None:
        self.height0 = _finite("height", height0)

    def height(self, x: ArrayLike) -> FloatOrArray:
        """Ground height (constant).

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Height [m], a float for scalar ``x``.
        """
        return _out(x, np.full(np.shape(x), self.height0))

    def slope(self, x: ArrayLike) -> FloatOrArray:
        """Ground slope (zero).

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Slope [-], a float for scalar ``x``.
        """
        return _out(x, np.zeros(np.shape(x)))

    def describe(self) -> dict[str, Any]:
        """Canonical spec ``{"kind": "flat", "height": h}``."""
        return {"kind": "flat", "height": self.height0}

    def samples(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Two points spanning [-1, 20] m."""
        x = np.array([-1.0, 20.0])
        return x, np.full(2, self.height0)


class SlopedTerrain:
    """A plane through the origin, h(x) = tan(angle) x.

    Parameters
    ----------
    angle : float
        Inclination [rad], positive uphill in +x; |angle| < pi/2.
    """

    def __init__(self, angle: float) -> None:
        self.angle = _finite("angle", angle)
        if not abs(self.angle) < math.pi / 2:
            raise InputError(f"slope angle {angle!r} rad is outside the allowed (-pi/2, pi/2)")
        self._tan = math.tan(self.angle)

    def height(self, x: ArrayLike) -> FloatOrArray:
        """Ground height.

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Height [m], a float for scalar ``x``.
        """
        return _out(x, self._tan * np.asarray(x, dtype=float))

    def slope(self, x: ArrayLike) -> FloatOrArray:
        """Ground slope tan(angle).

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Slope [-], a float for scalar ``x``.
        """
        return _out(x, np.full(np.shape(x), self._tan))

    def describe(self) -> dict[str, Any]:
        """Canonical spec ``{"kind": "slope", "angle": a}`` (angle in rad)."""
        return {"kind": "slope", "angle": self.angle}

    def samples(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Two points spanning [-1, 20] m."""
        x = np.array([-1.0, 20.0])
        return x, self._tan * x


class PiecewiseLinearTerrain:
    """Linear interpolation between knots, end heights held outside them.

    Parameters
    ----------
    x, y : array_like
        Knot positions [m] (strictly increasing, at least 2) and heights [m].
    spec : dict
        The canonical spec returned by :meth:`describe`.
    """

    def __init__(self, x: ArrayLike, y: ArrayLike, spec: dict[str, Any]) -> None:
        self._x = np.asarray(x, dtype=float)
        self._y = np.asarray(y, dtype=float)
        if self._x.ndim != 1 or self._x.shape != self._y.shape or self._x.size < 2:
            raise InputError("terrain profile needs two equally long columns of >= 2 points")
        if not (np.all(np.isfinite(self._x)) and np.all(np.isfinite(self._y))):
            raise InputError("terrain profile has non-finite values")
        if np.any(np.diff(self._x) <= 0):
            raise InputError("terrain profile x values must be strictly increasing")
        self._dy = np.diff(self._y) / np.diff(self._x)
        self._spec = spec

    def height(self, x: ArrayLike) -> FloatOrArray:
        """Ground height by linear interpolation, end values held.

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Height [m], a float for scalar ``x``.
        """
        return _out(x, np.interp(x, self._x, self._y))

    def slope(self, x: ArrayLike) -> FloatOrArray:
        """Slope of the segment right of x (0 outside the knots).

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Slope [-], a float for scalar ``x``.
        """
        xa = np.asarray(x, dtype=float)
        i = np.searchsorted(self._x, xa, side="right") - 1
        inside = (i >= 0) & (i < self._dy.size)
        s = np.where(inside, self._dy[np.clip(i, 0, self._dy.size - 1)], 0.0)
        return _out(x, s)

    def describe(self) -> dict[str, Any]:
        """Canonical spec (kind-specific)."""
        return dict(self._spec)

    def samples(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The knots themselves (interpolating them reproduces the terrain)."""
        return self._x.copy(), self._y.copy()


class StepTerrain:
    """Piecewise-constant ground: height ``heights[i]`` on ``[positions[i], positions[i+1])``.

    Parameters
    ----------
    positions : array_like
        Step edges [m], strictly increasing.
    heights : array_like
        Ground height [m] right of each edge; the ground is 0 left of the first edge.

    Notes
    -----
    The height jumps at the edges (a vertical riser); a touch-down guard that compares the
    foot height with ``height`` therefore also fires when the foot runs into a riser.
    """

    def __init__(self, positions: ArrayLike, heights: ArrayLike) -> None:
        p = np.atleast_1d(np.asarray(positions, dtype=float))
        h = np.atleast_1d(np.asarray(heights, dtype=float))
        if p.ndim != 1 or p.shape != h.shape or p.size == 0:
            raise InputError(
                f"steps need as many heights as positions (got {p.size} positions, "
                f"{h.size} heights)"
            )
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(h))):
            raise InputError("step positions and heights must be finite")
        if np.any(np.diff(p) <= 0):
            raise InputError(f"step positions {p.tolist()} must be strictly increasing")
        self._p = p
        self._h = np.concatenate([[0.0], h])

    def height(self, x: ArrayLike) -> FloatOrArray:
        """Ground height.

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Height [m], a float for scalar ``x``.
        """
        i = np.searchsorted(self._p, np.asarray(x, dtype=float), side="right")
        return _out(x, self._h[i])

    def slope(self, x: ArrayLike) -> FloatOrArray:
        """Slope: zero (the risers are vertical, not represented).

        Parameters
        ----------
        x : float or array_like
            Horizontal position(s) [m].

        Returns
        -------
        float or ndarray
            Slope [-], a float for scalar ``x``.
        """
        return _out(x, np.zeros(np.shape(x)))

    def describe(self) -> dict[str, Any]:
        """Canonical spec ``{"kind": "steps", "positions": [...], "heights": [...]}``."""
        return {"kind": "steps", "positions": self._p.tolist(), "heights": self._h[1:].tolist()}

    def samples(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Corner points of the staircase (each edge appears twice)."""
        xs = [-1.0]
        ys = [0.0]
        for i, p in enumerate(self._p):
            xs += [p, p]
            ys += [self._h[i], self._h[i + 1]]
        xs.append(max(20.0, self._p[-1] + 1.0))
        ys.append(self._h[-1])
        return np.array(xs), np.array(ys)


def canonical(terrain: Terrain) -> Terrain:
    """The same ground in its simplest form: level ground at zero height as :func:`flat`.

    A rough terrain of zero amplitude, a 0 degree slope, steps of zero height or a profile of
    zeros is the flat ground, so that it gets the flat ground's spec (and run key).

    Parameters
    ----------
    terrain : Terrain
        Any terrain.

    Returns
    -------
    Terrain
        ``flat()`` if every sample of ``terrain`` is at height 0 m, else ``terrain``.
    """
    if isinstance(terrain, FlatTerrain):
        return terrain
    _, y = terrain.samples()
    return flat() if np.all(y == 0.0) else terrain


def flat(height: float = 0.0) -> FlatTerrain:
    """Level ground.

    Parameters
    ----------
    height : float
        Ground height [m].

    Returns
    -------
    FlatTerrain
        The terrain.
    """
    return FlatTerrain(height)


def sloped(angle_rad: float) -> SlopedTerrain:
    """Plane through the origin.

    Parameters
    ----------
    angle_rad : float
        Inclination [rad], positive uphill in +x, |angle| < pi/2.

    Returns
    -------
    SlopedTerrain
        The terrain.
    """
    return SlopedTerrain(angle_rad)


def rough(
    delta: float,
    seed: int,
    length: float = 20.0,
    spacing: float = 0.1,
    start: float = 0.0,
) -> PiecewiseLinearTerrain:
    """Random rough terrain of thesis section 6.1.3.

    Parameters
    ----------
    delta : float
        Maximum height [m], 0 <= delta <= 0.1 (the thesis's range; delta = 0 is flat).
    seed : int
        Seed (>= 0) of ``numpy.random.default_rng``.
    length : float
        Length of the random track beyond ``start`` [m] (> 0); flat past its end.
    spacing : float
        Distance between random knots [m] (> 0), 0.1 in the thesis.
    start : float
        End of the flat run-in [m]: h = 0 for x <= start, the random knots begin at
        ``start + spacing``.

    Returns
    -------
    PiecewiseLinearTerrain
        Knot heights ``delta * u_i``, ``u_i ~ U[0, 1]``, linearly interpolated.
    """
    d = _finite("delta", delta)
    if not 0.0 <= d <= DELTA_MAX:
        raise InputError(
            f"rough terrain delta={delta!r} m is outside the allowed [0, {DELTA_MAX}] m"
        )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"rough terrain seed={seed!r} must be an integer >= 0")
    length_ = _finite("length", length)
    spacing_ = _finite("spacing", spacing)
    start_ = _finite("start", start)
    if length_ <= 0:
        raise InputError(f"rough terrain length={length!r} m must be > 0")
    if spacing_ <= 0:
        raise InputError(f"rough terrain spacing={spacing!r} m must be > 0")
    n = max(1, math.ceil(length_ / spacing_ - 1e-9))
    u = np.random.default_rng(int(seed)).random(n)  # uniform on [0, 1)
    x = start_ + spacing_ * np.arange(n + 1)
    y = np.concatenate([[0.0], d * u])
    spec = {
        "kind": "rough",
        "delta": d,
        "seed": int(seed),
        "length": length_,
        "spacing": spacing_,
        "start": start_,
    }
    return PiecewiseLinearTerrain(x, y, spec)


def steps(positions: ArrayLike, heights: ArrayLike) -> StepTerrain:
    """Staircase terrain.

    Parameters
    ----------
    positions : array_like
        Step edges [m], strictly increasing.
    heights : array_like
        Ground height [m] from each edge on (the ground is 0 before the first edge).

    Returns
    -------
    StepTerrain
        The terrain.
    """
    return StepTerrain(positions, heights)


def profile(x: ArrayLike, y: ArrayLike) -> PiecewiseLinearTerrain:
    """Terrain from given points, linearly interpolated, end heights held outside.

    Parameters
    ----------
    x, y : array_like
        Positions [m] (strictly increasing, >= 2) and heights [m].

    Returns
    -------
    PiecewiseLinearTerrain
        Its spec holds the number of points and a SHA-256 of their float64 bytes, so cache
        keys depend on the content, not on where it came from.
    """
    xa = np.ascontiguousarray(x, dtype=np.float64)
    ya = np.ascontiguousarray(y, dtype=np.float64)
    digest = hashlib.sha256(xa.tobytes() + ya.tobytes()).hexdigest()
    return PiecewiseLinearTerrain(xa, ya, {"kind": "profile", "n": int(xa.size), "sha256": digest})


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def from_csv(path: str | Path) -> PiecewiseLinearTerrain:
    """Read a terrain profile from a CSV file.

    Parameters
    ----------
    path : str or Path
        Two comma-separated columns x [m], y [m] with strictly increasing x. Blank lines and
        lines starting with ``#`` are skipped; a first row without any number is a header.

    Returns
    -------
    PiecewiseLinearTerrain
        See :func:`profile`.

    Raises
    ------
    NotFoundError
        The file does not exist.
    InputError
        A row is malformed or x is not increasing (the message names file and line).
    """
    p = Path(path)
    if not p.is_file():
        raise NotFoundError(f"terrain CSV {str(p)!r} does not exist")
    xs: list[float] = []
    ys: list[float] = []
    last_line = 0
    try:
        with p.open(newline="") as fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                cells = [c.strip() for c in row]
                if not any(cells) or cells[0].startswith("#"):
                    continue
                if len(cells) != 2:
                    raise InputError(
                        f"{p}:{lineno}: expected 2 columns x,y [m], got {len(cells)}: {row!r}"
                    )
                try:
                    xv, yv = float(cells[0]), float(cells[1])
                except ValueError:
                    if not xs and last_line == 0 and not any(map(_is_number, cells)):
                        last_line = lineno  # header row: no numeric cell
                        continue
                    raise InputError(f"{p}:{lineno}: not two numbers: {row!r}") from None
                if not (math.isfinite(xv) and math.isfinite(yv)):
                    raise InputError(f"{p}:{lineno}: non-finite value in {row!r}")
                if xs and xv <= xs[-1]:
                    raise InputError(
                        f"{p}:{lineno}: x={xv!r} is not greater than the previous x={xs[-1]!r}"
                        " (x must be strictly increasing)"
                    )
                xs.append(xv)
                ys.append(yv)
                last_line = lineno
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text CSV file") from None
    if len(xs) < 2:
        raise InputError(f"{p}: needs at least 2 data rows x,y, found {len(xs)}")
    return profile(xs, ys)


def to_csv(terrain: Terrain, path: str | Path) -> None:
    """Write a terrain's samples as a CSV profile readable by :func:`from_csv`.

    Parameters
    ----------
    terrain : Terrain
        The terrain; its ``samples()`` are written with a header ``x_m,y_m``.
    path : str or Path
        Output file.
    """
    x, y = terrain.samples()
    with Path(path).open("w", newline="") as fh:
        fh.write("x_m,y_m\n")
        for xv, yv in zip(x, y, strict=True):
            fh.write(f"{float(xv)!r},{float(yv)!r}\n")


def from_spec(spec: dict[str, Any]) -> Terrain:
    """Rebuild a terrain from its :meth:`Terrain.describe` spec.

    Parameters
    ----------
    spec : dict
        A spec of kind ``flat``, ``slope``, ``rough`` or ``steps``. ``profile`` specs carry
        only a digest; rebuild those with :func:`profile` from stored samples instead.

    Returns
    -------
    Terrain
        The terrain.
    """
    kind = spec.get("kind")
    if kind == "flat":
        return flat(spec.get("height", 0.0))
    if kind == "slope":
        return sloped(spec["angle"])
    if kind == "rough":
        return rough(
            spec["delta"], spec["seed"], spec["length"], spec["spacing"], spec.get("start", 0.0)
        )
    if kind == "steps":
        return steps(spec["positions"], spec["heights"])
    raise InputError(
        f"terrain kind {kind!r} cannot be rebuilt from a spec; allowed: flat, slope, rough, steps"
    )


#: Readings of the soft ground of section 6.1.2 in the closed loop (``simulate --ground
#: soft``). Damping (eq. 6.10 puts ``- d ydot`` outside the ``max``): ``contact`` (default)
#: the whole spring-damper acts only while the foot penetrates; ``always`` the damping term
#: also acts with the stance foot in the air, as printed.
SOFT_DAMPING = ("contact", "always")
#: What the touch-down does to the new stance foot's velocity ("for the soft ground model,
#: impact is modeled as elastic", section 6.1.2): ``stop`` (default since 2026-12-21) an
#: impulse stops it in both directions (the foot comes to rest on the ground, which then
#: deforms elastically: no impact of the whole robot as in eq. 6.6); ``stop-x`` (the default
#: before) a horizontal impulse only (eq. 6.9's no-slip constraint as an impact), the
#: vertical velocity is kept and the ground spring takes it; ``keep`` no impulse. Only
#: ``stop`` gives the thesis's "90 N/mm walks, 60 N/mm falls" (docs/chapter6.md).
SOFT_TOUCHDOWN = ("stop-x", "stop", "keep")


#: Variants of the soft-ground law accepted by :func:`soft_ground_force`.
SOFT_GROUND_LAWS = ("gated", "literal", "clipped")


def soft_ground_force(
    y_ground: ArrayLike,
    y_foot: ArrayLike,
    ydot_foot: ArrayLike,
    k: float,
    d: float,
    *,
    law: str = "gated",
) -> FloatOrArray:
    """Vertical soft-ground force on the stance foot, thesis eq. 6.10.

    ``lambda_y = max(k (y_ground - y_foot), 0) - d ydot_foot``

    Parameters
    ----------
    y_ground : float or array_like
        Ground height under the foot [m].
    y_foot : float or array_like
        Foot height [m]; penetration is ``y_ground - y_foot``.
    ydot_foot : float or array_like
        Foot vertical velocity [m/s].
    k : float
        Ground stiffness [N/m] (the thesis uses 90e3 = 90 N/mm and 60e3).
    d : float
        Ground damping [N s/m].
    law : {"gated", "literal", "clipped"}
        ``"gated"`` (default, the same law as ``bipedcli.models.floating_base.ground_force_y``):
        ``k pen - d ydot`` while the foot penetrates (pen > 0), exactly 0 otherwise; it may be
        slightly negative while the foot leaves the ground fast, as in eq. 6.10.
        ``"literal"``: eq. 6.10 as printed. ``"clipped"``: gated and never negative (a ground
        that cannot pull).

    Returns
    -------
    float or ndarray
        Vertical force on the foot [N], positive upwards.

    Notes
    -----
    The damping sign is that of a Kelvin-Voigt element on a static ground: the penetration
    rate is ``-ydot_foot``, so ``-d ydot_foot`` resists motion. What is odd in eq. 6.10 is
    that the damping term sits outside the ``max``: taken literally it acts even when the foot
    is in the air (a force at a distance) and it can make the total negative (the ground
    pulling the foot down while it rises). The default gates the whole spring-damper by
    contact and does not clip; ``"clipped"`` also forbids pulling.
    """
    if law not in SOFT_GROUND_LAWS:
        raise InputError(f"soft-ground law {law!r} is unknown; allowed: {SOFT_GROUND_LAWS}")
    pen = np.asarray(y_ground, dtype=float) - np.asarray(y_foot, dtype=float)
    yd = np.asarray(ydot_foot, dtype=float)
    if law == "literal":
        f = np.maximum(k * pen, 0.0) - d * yd
    else:
        f = np.where(pen > 0.0, k * pen - d * yd, 0.0)
        if law == "clipped":
            f = np.maximum(f, 0.0)
    if f.ndim == 0:
        return float(f)
    return f
