"""``bipedcli library ...`` through the real CLI with real library folders."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from bipedcli.store import Entry, open_library


@pytest.fixture(autouse=True)
def _no_shipped(monkeypatch):
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")


def make_entry(i: int = 0, **kw) -> Entry:
    t = np.linspace(0.0, 0.4, 11)
    fields = dict(
        kind="gait", subkind="walk", spec={"speed": 1.0 + 0.1 * i},
        metrics={"cot": 0.1 + i, "label": "x"}, solver={"iter_count": 12},
        tags=["family:speed"],
        arrays={"t": (t, "s"), "q": (np.outer(t, [1.0, 2.0]) + i, "rad"),
                "phases/0/x": (np.ones((3, 4)), "rad, rad/s")},
    )
    fields.update(kw)
    return Entry(**fields)


@pytest.fixture
def filled(tmp_library) -> tuple[Path, list[str]]:
    lib = open_library(tmp_library)
    ids = [lib.put(make_entry(0)), lib.put(make_entry(1, status="infeasible")),
           lib.put(make_entry(2, kind="run", subkind="hzd", tags=["push"]))]
    return tmp_library, ids


def snapshot(root: Path) -> dict[str, str]:
    """Content hashes of every file under ``root`` (to prove a command changed nothing)."""
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".index.json"}


def one_line_error(result, code: int, *needles: str) -> None:
    assert result.exit_code == code, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_ls_json_is_valid_and_filters(run_cli, filled):
    root, ids = filled
    res = run_cli("--library", str(root), "--json", "library", "ls")
    assert res.exit_code == 0, res.stderr
    rows = json.loads(res.stdout)
    assert sorted(r["id"] for r in rows) == sorted(ids)
    assert {r["layer"] for r in rows} == {"user"}
    res = run_cli("--library", str(root), "--json", "library", "ls", "--kind", "gait",
                  "--status", "ok")
    assert [r["id"] for r in json.loads(res.stdout)] == [ids[0]]
    res = run_cli("--library", str(root), "--json", "library", "ls", "--subkind", "hzd")
    assert [r["id"] for r in json.loads(res.stdout)] == [ids[2]]
    res = run_cli("--library", str(root), "--json", "library", "ls", "--tag", "push")
    assert [r["id"] for r in json.loads(res.stdout)] == [ids[2]]
    table = run_cli("--library", str(root), "library", "ls")
    assert table.exit_code == 0 and ids[0][:12] in table.stdout and "infeasible" in table.stdout


def test_ls_of_missing_library_is_empty_json(run_cli, tmp_library):
    res = run_cli("--library", str(tmp_library), "--json", "library", "ls")
    assert res.exit_code == 0 and json.loads(res.stdout) == []
    assert not tmp_library.exists()  # reading never creates the library


def test_show_by_prefix_human_and_json(run_cli, filled):
    root, ids = filled
    res = run_cli("--library", str(root), "--json", "library", "show", ids[0][:6])
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["id"] == ids[0] and doc["metrics"]["cot"] == pytest.approx(0.1)
    assert doc["arrays"]["phases/0/x"] == {"unit": "rad, rad/s", "shape": [3, 4], "dtype": "<f8"}
    assert doc["versions"]["h5py"] == h5py.__version__ and doc["schema_version"] == "1.0.0"
    human = run_cli("--library", str(root), "library", "show", ids[0][:6])
    assert human.exit_code == 0 and "phases/0/x" in human.stdout and "rad, rad/s" in human.stdout


def test_export_json_csv_h5(run_cli, filled, tmp_path):
    root, ids = filled
    res = run_cli("--library", str(root), "library", "export", ids[0][:8], "--format", "json")
    doc = json.loads(res.stdout)
    np.testing.assert_allclose(doc["arrays"]["q"]["data"], make_entry(0).arrays["q"][0])
    out = tmp_path / "gait.csv"
    res = run_cli("--library", str(root), "library", "export", ids[0][:8], "-f", "csv",
                  "-o", str(out))
    assert res.exit_code == 0, res.stderr
    rows = list(csv.reader(io.StringIO(out.read_text())))
    assert rows[0] == ["t [s]", "q[0] [rad]", "q[1] [rad]"] and len(rows) == 12
    np.testing.assert_allclose([float(r[2]) for r in rows[1:]], 2 * np.linspace(0, 0.4, 11))
    h5 = tmp_path / "copy.h5"
    res = run_cli("--library", str(root), "library", "export", ids[0][:8], "-f", "h5",
                  "-o", str(h5))
    assert res.exit_code == 0
    assert h5.read_bytes() == (root / "entries" / f"{ids[0]}.h5").read_bytes()
    no_t = open_library(root).put(make_entry(9, arrays={"x": (np.zeros(2), "m")}))
    res = run_cli("--library", str(root), "library", "export", no_t[:8], "-f", "csv")
    one_line_error(res, 2, "no 1-D time dataset 't'")
    res = run_cli("--library", str(root), "library", "export", ids[0][:8], "-f", "xml")
    one_line_error(res, 2, "'xml'", "json, csv, h5")


def test_import_validates_then_adds_to_user_library(run_cli, filled, tmp_path):
    root, ids = filled
    src = root / "entries" / f"{ids[1]}.h5"
    other = tmp_path / "other"
    res = run_cli("--library", str(other), "--json", "library", "import", str(src))
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["added"] is True
    assert [s.id for s in open_library(other).list()] == [ids[1]]
    again = run_cli("--library", str(other), "--json", "library", "import", str(src))
    assert again.exit_code == 0 and json.loads(again.stdout)["added"] is False
    # non-entries are refused and nothing changes
    before = snapshot(other)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    one_line_error(run_cli("--library", str(other), "library", "import", str(junk)), 2,
                   "cannot import", "junk.h5")
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as fh:
        fh["x"] = np.zeros(3)
    one_line_error(run_cli("--library", str(other), "library", "import", str(plain)), 2,
                   "plain.h5", "not a bipedcli entry")
    tampered = tmp_path / "tampered.h5"
    tampered.write_bytes(src.read_bytes())
    with h5py.File(tampered, "r+") as fh:
        fh["arrays/q"][0, 0] = 42.0
    one_line_error(run_cli("--library", str(other), "library", "import", str(tampered)), 2,
                   "checksum mismatch")
    one_line_error(run_cli("--library", str(other), "library", "import",
                           str(tmp_path / "missing.h5")), 2, "missing.h5")
    assert snapshot(other) == before


def test_verify_ok_then_names_corrupt_file_and_ls_still_lists_others(run_cli, filled):
    root, ids = filled
    res = run_cli("--library", str(root), "library", "verify")
    assert res.exit_code == 0 and "3 entries verified" in res.stdout
    bad = root / "entries" / f"{ids[1]}.h5"
    raw = bad.read_bytes()
    bad.write_bytes(raw[: len(raw) // 2])
    ls = run_cli("--library", str(root), "--json", "library", "ls")
    assert ls.exit_code == 0
    assert sorted(r["id"] for r in json.loads(ls.stdout)) == sorted([ids[0], ids[2]])
    assert str(bad) in ls.stderr and "warning" in ls.stderr
    ver = run_cli("--library", str(root), "--json", "library", "verify")
    assert ver.exit_code == 1 and str(bad) in ver.stderr
    data = json.loads(ver.stdout)
    assert data["ok"] is False and data["problems"][0]["path"] == str(bad)


def test_verify_physics_without_registered_checks_says_so(run_cli, filled, monkeypatch):
    from bipedcli.cli import library as library_cli
    from bipedcli.store import verify as store_verify

    monkeypatch.setattr(library_cli, "PHYSICS_CHECK_MODULES", ())
    monkeypatch.setattr(store_verify, "_CHECKS", [])
    root, _ = filled
    res = run_cli("--library", str(root), "library", "verify", "--physics")
    assert res.exit_code == 0 and "no physics checks are registered" in res.stderr


def test_rm_and_gc(run_cli, filled):
    root, ids = filled
    stale = root / "entries" / ".tmp.deadbeef.1.cafe.0123.h5"
    stale.write_bytes(b"partial")
    old = 1_000_000_000
    import os

    os.utime(stale, (old, old))
    res = run_cli("--library", str(root), "--json", "library", "rm", ids[0][:8])
    assert res.exit_code == 0 and json.loads(res.stdout) == {"removed": ids[0]}
    assert not (root / "entries" / f"{ids[0]}.h5").exists()
    res = run_cli("--library", str(root), "--json", "library", "gc")
    assert res.exit_code == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["removed_temp"] == [str(stale)] and data["entries"] == 2 and not stale.exists()


def test_rm_of_shipped_entry_is_refused(run_cli, tmp_path, monkeypatch):
    shipped = tmp_path / "shipped"
    eid = open_library(shipped).put(make_entry(4))
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", str(shipped))
    user = tmp_path / "user"
    ls = run_cli("--library", str(user), "--json", "library", "ls")
    assert [(r["id"], r["layer"]) for r in json.loads(ls.stdout)] == [(eid, "shipped")]
    before = snapshot(shipped)
    one_line_error(run_cli("--library", str(user), "library", "rm", eid[:8]), 2,
                   "read-only shipped library", eid[:12])
    assert snapshot(shipped) == before


def test_bad_inputs_give_one_line_errors_and_change_nothing(run_cli, filled, tmp_path):
    root, ids = filled
    before = snapshot(root)
    lib = ("--library", str(root))
    one_line_error(run_cli(*lib, "library", "show", "ffff0000"), 2, "'ffff0000'")
    one_line_error(run_cli(*lib, "library", "rm", "ab"), 2, "'ab'", "at least 4 hex digits")
    # ambiguous prefix: add a file name sharing 6 digits with an entry
    twin = root / "entries" / f"{ids[0][:6]}{'0' if ids[0][6] != '0' else '1'}{ids[0][7:]}.h5"
    twin.write_bytes(b"x")
    one_line_error(run_cli(*lib, "library", "show", ids[0][:6]), 2, "ambiguous", ids[0][:12])
    one_line_error(run_cli(*lib, "library", "rm", ids[0][:6]), 2, "ambiguous")
    twin.unlink()
    # export into a folder that cannot be written (its parent is a file)
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    target = blocker / "out.json"
    one_line_error(run_cli(*lib, "library", "export", ids[0][:8], "-o", str(target)), 2,
                   str(target))
    one_line_error(run_cli(*lib, "library", "export", ids[0][:8], "-f", "h5", "-o",
                           str(target)), 2, str(target))
    assert snapshot(root) == before
    # unwritable library path
    src = root / "entries" / f"{ids[0]}.h5"
    one_line_error(run_cli("--library", str(blocker / "lib"), "library", "import", str(src)),
                   2, str(blocker / "lib"))
    # a file / a foreign folder given as library
    one_line_error(run_cli("--library", str(blocker), "library", "ls"), 2,
                   "not a bipedcli library", str(blocker))
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.pdf").write_text("x")
    for cmd in (("ls",), ("import", str(src)), ("gc",), ("verify",)):
        one_line_error(run_cli("--library", str(foreign), "library", *cmd), 2,
                       "not a bipedcli library", str(foreign))
    assert sorted(p.name for p in foreign.iterdir()) == ["thesis.pdf"]
    # a library of a newer major schema
    marker = root / "bipedcli-library.json"
    doc = json.loads(marker.read_text())
    doc["schema_version"] = "2.0.0"
    marker.write_text(json.dumps(doc))
    before = snapshot(root)
    for cmd in (("ls",), ("show", ids[0][:8]), ("rm", ids[0][:8]), ("gc",)):
        one_line_error(run_cli(*lib, "library", *cmd), 2, "uses schema 2.0.0",
                       "upgrade bipedcli")
    assert snapshot(root) == before


def test_debug_shows_traceback_for_library_errors(run_cli, filled):
    root, _ = filled
    res = run_cli("--debug", "--library", str(root), "library", "show", "ffff0000")
    assert res.exit_code == 2 and "Traceback" in res.stderr


def test_every_library_command_has_help_with_examples(run_cli):
    for cmd in ("ls", "show", "export", "import", "verify", "rm", "gc"):
        res = run_cli("library", cmd, "--help")
        assert res.exit_code == 0 and "Examples" in res.stdout and "bipedcli" in res.stdout


def test_console_script_ls_json_in_a_real_process(filled):
    root, ids = filled
    exe = Path(sys.executable).with_name("bipedcli")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "bipedcli"]
    proc = subprocess.run([*cmd, "--library", str(root), "--json", "library", "ls"],
                          capture_output=True, text=True, timeout=60,
                          env={**__import__("os").environ, "BIPEDCLI_SHIPPED_LIBRARY": ""})
    assert proc.returncode == 0, proc.stderr
    assert sorted(r["id"] for r in json.loads(proc.stdout)) == sorted(ids)


def test_verify_physics_runs_registered_checks_and_fails_naming_the_file(run_cli, filled):
    from bipedcli.store import register_check
    from bipedcli.store.verify import unregister_check

    root, ids = filled
    register_check("run", lambda e: ["stance foot slipped 2 cm"], name="test-slip")
    try:
        plain = run_cli("--library", str(root), "library", "verify")
        assert plain.exit_code == 0
        res = run_cli("--library", str(root), "library", "verify", "--physics")
        assert res.exit_code == 1
        assert f"{ids[2]}.h5" in res.stderr and "test-slip: stance foot slipped" in res.stderr
    finally:
        unregister_check("run", "test-slip")
