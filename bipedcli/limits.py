"""Allowed ranges of every number a user can give: CLI options, ``--set`` settings, pushes.

One table, one check. A number outside its range is refused before any work starts with one
line naming it and its range (exit 2): ``--duration 1e308`` used to raise OverflowError,
``1e12`` MemoryError (the 1 kHz output is reserved up front), ``--max-step 1e-12`` never
finished, ``--nodes 100000000000`` ran out of memory and ``--set step_length=1e308`` made
CasADi print pages of warnings.

The ranges are not physics claims: they bound what the code can compute in reasonable time
and memory, and are wide around every value the thesis uses. A numeric CLI option missing
from :data:`OPTION_LIMITS` still gets :data:`DEFAULT_LIMIT` (finite, ``|x| <= 1e9``), so an
option added later cannot reintroduce an overflow; ``tests/test_trust_limits.py`` feeds
``1e308`` to every numeric option of every command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from bipedcli.errors import InputError


@dataclass(frozen=True)
class Limit:
    """A closed (or left-open) interval ``lo <= x <= hi`` in the unit ``unit``."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    #: Whether ``+inf`` is also allowed (an option whose ``inf`` means "unbounded").
    inf_ok: bool = False

    def describe(self) -> str:
        """``0 < x <= 1000 s`` style text."""
        op = "<" if self.lo_open else "<="
        unit = f" {self.unit}" if self.unit else ""
        inf = " or inf" if self.inf_ok else ""
        return f"{self.lo:g} {op} x <= {self.hi:g}{unit}{inf}"

    def allows(self, value: float) -> bool:
        """Whether ``value`` is finite and inside the interval."""
        v = float(value)
        if self.inf_ok and v == math.inf:
            return True
        if not math.isfinite(v) or v > self.hi:
            return False
        return v > self.lo if self.lo_open else v >= self.lo

    def check(self, label: str, value: float) -> None:
        """Raise :class:`InputError` naming ``label`` unless :meth:`allows` ``value``."""
        try:
            ok = self.allows(value)
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            unit = f" {self.unit}" if self.unit else ""
            raise InputError(f"{label} {value!r}{unit} is out of range; allowed: "
                             f"{self.describe()}")


#: For a numeric option not in the table: finite and of a sane magnitude.
DEFAULT_LIMIT = Limit(-1e9, 1e9)
_SEED = Limit(0, 2**32 - 1)
_WORKERS = Limit(1, 256)
_DURATION = Limit(0, 1000, "s", lo_open=True)  # 1 kHz output reserved up front: ~100 MB

#: Ranges of the numeric CLI options: ``"COMMAND PATH --flag"`` first, then ``"--flag"``.
OPTION_LIMITS: dict[str, Limit] = {
    "--duration": _DURATION,
    "--steps": Limit(1, 10_000),
    "poincare --steps": Limit(1, 1000),
    "--delta": Limit(0, 0.1, "m"),
    "--seed": _SEED,
    "--slope-deg": Limit(-45, 45, "deg"),
    "--rtol": Limit(1e-12, 0.1),
    "--atol": Limit(1e-14, 1.0),
    "--max-step": Limit(1e-4, 10, "s"),  # below 0.1 ms a 10 s run takes hours
    "--torque-limit": Limit(0, 1e4, "Nm", lo_open=True),
    "--k": Limit(0, 1e9, "N/m", lo_open=True),
    "--d": Limit(0, 1e7, "N s/m"),
    "--friction": Limit(0, 10, lo_open=True),
    "--switch-blend": Limit(0, 10, "s"),
    "--landing-speed": Limit(0, 10, "m/s"),
    "--workers": _WORKERS,
    "poincare --transient": Limit(0, 1000),
    "poincare --h": Limit(0, 0.1, lo_open=True),
    "poincare --tol": Limit(1e-14, 1e-2),
    "poincare --perturb": Limit(0, 10_000),
    "poincare --scale": Limit(0, 1, lo_open=True),
    "optimize walk --chapter": Limit(4, 6),
    "--chapter": Limit(2, 7),
    "--kappa-bar": Limit(0, 2000, "Nm"),
    "--r": Limit(0.01, 5),
    "--nodes": Limit(2, 400),
    "--degree": Limit(1, 9),
    "--drop": Limit(0, 0.5, "m", lo_open=True),
    "--avg-speed": Limit(0.1, 3, "m/s"),
    "--step-length": Limit(0.05, 1, "m"),
    "--snapshots": Limit(1, 100),
    "--delta-max": Limit(0, 0.1, "m", lo_open=True),
    "--resolution": Limit(1e-4, 0.1, "m"),
    "--sr-delta": Limit(0, 0.1, "m"),
    "poincare --probe-seed": _SEED,
    "report plot --dpi": Limit(50, 1200, "dpi"),
    "report html --dpi": Limit(50, 300, "dpi"),
    "report animate --dpi": Limit(30, 300, "dpi"),
    "report animate --fps": Limit(1, 60, "frames/s"),
    "report animate --speed": Limit(0.05, 20),
    "tune --pop": Limit(2, 1000),
    "tune --budget": Limit(2, 10_000),  # bipedcli.tune.run.MAX_BUDGET; a multiple of --pop
    "simulate --stiffness-max": Limit(0, 1e9, "N/m", inf_ok=True),
    "simulate --decoder-tolerance": Limit(0, 1, "m"),
}

_ANGLE = Limit(-2 * math.pi, 2 * math.pi, "rad")
_SPEED = Limit(-100, 100, "m/s or rad/s")
#: Ranges of the gait settings (``--set NAME=VALUE``, spec files), SI units; tuple-valued
#: settings are checked element by element.
SETTING_LIMITS: dict[str, Limit] = {
    "nodes": Limit(2, 400), "degree": Limit(1, 9),
    "step_length": Limit(0, 2, "m", lo_open=True),
    "knee_st": _ANGLE, "knee_sw": _ANGLE, "torso": _ANGLE,
    "joint_speed": Limit(0, 1000, "rad/s", lo_open=True),
    "torque_limit": Limit(0, 1e4, "Nm", lo_open=True),
    "obstacle": Limit(-10, 10, "m"), "zmp": Limit(-1, 1, "m"),
    "grf_y_min": Limit(-1e5, 1e5, "N"),
    "alpha_dot_min": _SPEED, "com_xdot_min": _SPEED, "swing_xdot_min": _SPEED,
    "end_ydot_max": _SPEED, "end_xdot_max": _SPEED,
    "step_time": Limit(0, 10, "s", lo_open=True), "t_bounds": Limit(0, 10, "s"),
    "kappa_bar": Limit(0, 1e5, "Nm"), "r": Limit(0, 100),
    "max_iter": Limit(1, 100_000),
}

#: Ranges of a push ``t0:t1:fx:fy``.
PUSH_LIMITS: dict[str, Limit] = {
    "t0": Limit(0, 1e4, "s"), "t1": Limit(0, 1e4, "s"),
    "fx": Limit(-1e5, 1e5, "N"), "fy": Limit(-1e5, 1e5, "N"),
}


def option_limit(command: str, flag: str) -> Limit:
    """The range of option ``flag`` of ``command`` (``"optimize walk"``)."""
    return OPTION_LIMITS.get(f"{command} {flag}".strip(), OPTION_LIMITS.get(flag, DEFAULT_LIMIT))


def check_setting(name: str, value: object) -> None:
    """Check a numeric gait setting (or each element of a tuple-valued one).

    Raises
    ------
    InputError
        ``setting step_length 1e+308 is out of range; allowed: 0 < x <= 2 m``.
    """
    limit = SETTING_LIMITS.get(name, DEFAULT_LIMIT)
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            limit.check(f"setting {name}", v)


#: Largest text file read as an option value (spec files, terrain profiles), bytes.
MAX_TEXT_FILE = 1 << 20


def read_text_file(path: Path, what: str, max_bytes: int = MAX_TEXT_FILE) -> str:
    """Read a small UTF-8 text file given on the command line.

    Refuses, with one line naming ``what`` and the path, a missing file, a directory, a
    device or pipe (``/dev/zero`` would be read forever), a file over ``max_bytes`` and
    one that is not UTF-8.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} {str(p)!r} does not exist")
    if not p.is_file():
        kind = "a directory" if p.is_dir() else "not a regular file"
        raise InputError(f"{what} {str(p)!r} is {kind}; give a text file")
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} {str(p)!r}: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise InputError(f"{what} {str(p)!r} is larger than {max_bytes // 1024} KiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{what} {str(p)!r} is not UTF-8 text") from None
