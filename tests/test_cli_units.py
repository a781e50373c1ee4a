"""Units in the table headers a person reads; delta-bar in cm for people, m in JSON."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from bipedcli.report.reference import COLUMNS, SLIPSL_COLUMNS
from bipedcli.store import Entry, open_library

UNIT = re.compile(r"\[[^\]]+\]$")


@pytest.fixture(autouse=True)
def _wide(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "400")  # no header or cell wrapped


def _header_cells(text: str) -> list[str]:
    """The cells of the first header row of a rich table (between the first ┃ ... ┃)."""
    line = next(row for row in text.splitlines() if row.startswith("┃"))
    return [c.strip() for c in line.strip("┃").split("┃")]


def test_report_table_columns_carry_units(shipped_library, run_cli) -> None:
    assert all(UNIT.search(h) for _, h in COLUMNS + SLIPSL_COLUMNS)
    for chapter, columns in (("6", COLUMNS), ("2", SLIPSL_COLUMNS)):
        res = run_cli("report", "table", "--chapter", chapter)
        assert res.exit_code == 0, res.output
        assert _header_cells(res.stdout)[2:] == [h for _, h in columns]
        md = run_cli("report", "table", "--chapter", chapter, "--markdown").stdout
        assert all(f"| {h} ours / thesis" in md for _, h in columns)
    assert "SR [-]" in dict(COLUMNS).values() and ("k0_ss", "k0_ss [N/m]") in SLIPSL_COLUMNS


def test_library_ls_shows_delta_bar_in_cm_and_json_in_m(run_cli, tmp_library) -> None:
    open_library(tmp_library).put(Entry(
        kind="sweep", subkind="delta-bar", spec={"x": 1}, status="ok",
        metrics={"best_delta_bar_mean": 0.021, "best_kappa_bar": 105.0, "best_r": 2.2},
        arrays={"delta_bar_mean": (np.array([[0.021]]), "m")}))
    res = run_cli("--library", str(tmp_library), "library", "ls")
    assert "best_delta_bar_mean=2.1 cm best_kappa_bar=105 Nm best_r=2.2" in res.stdout
    rows = json.loads(run_cli("--library", str(tmp_library), "--json", "library", "ls").stdout)
    assert rows[0]["metrics"]["best_delta_bar_mean"] == pytest.approx(0.021)  # SI


def test_sweep_tune_and_poincare_headers(shipped_library, run_cli, tmp_library) -> None:
    lib = ("--library", str(tmp_library))
    sweep = ("sweep", "delta-bar", "ch6-ba", "--r", "2.2", "--kappa-bar", "105", "--seeds",
             "0", "--delta-max", "0.01", "--resolution", "0.01", "--duration", "0.5",
             "--sr-delta", "0")
    res = run_cli(*lib, *sweep)
    assert res.exit_code == 0, res.output
    assert _header_cells(res.stdout)[0] == "r [-] \\ kappa_bar [Nm]"
    assert "mean delta_bar [cm]" in res.stdout and "delta 0..1 cm by 1 cm" in res.stderr
    data = json.loads(run_cli(*lib, "--json", *sweep).stdout)
    assert data["units"]["delta_bar"] == "m" and data["delta_bar"] == [[[0.01]]]
    tune = run_cli(*lib, "tune", "ch6-ba", "--controller", "phase", "--duration", "0.5",
                   "--budget", "2", "--pop", "2", "--executor", "serial")
    assert tune.exit_code == 0, tune.output
    assert "sr [-]" in tune.stdout and "Kp [1/s^2]" in tune.stdout
    pc = run_cli(*lib, "poincare", "slipsl-A", "--model", "slipsl")
    assert pc.exit_code == 0, pc.output
    assert _header_cells(pc.stdout) == ["step", "x_M [m]", "y_M [m]", "theta [rad]",
                                        "relative distance to last [-]"]
    assert "max_modulus [-]" in pc.stdout
