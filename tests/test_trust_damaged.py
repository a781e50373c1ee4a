"""A damaged or crafted entry file never takes the library down (issue 15, item 1, 6).

Real ``bipedcli`` processes on real HDF5 files: one entry is damaged (a 0xFF byte in its JSON
metadata) or crafted (100k nested ``[``, a 5000-digit integer); every command still works
for the other entries, warns once naming the bad file, and ``library verify`` exits 1 naming
it. Also: a file under another entry's name does not shadow the real one, and a truncated
shipped file is named when a reference name cannot be resolved.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import h5py
import pytest
from trust_helpers import cli, make_library, small_entry

from bipedcli.store import open_library


def _flip_metadata_byte(path: Path) -> None:
    """Overwrite one digit of the stored ``avg_speed`` with 0xFF, in place."""
    data = bytearray(path.read_bytes())
    at = data.find(b'"avg_speed": ')
    assert at > 0, "metadata string not found in the file"
    data[at + len(b'"avg_speed": 1.1')] = 0xFF
    path.write_bytes(bytes(data))


def _craft_metadata(path: Path, text: str) -> None:
    """Replace the metadata attribute by ``text`` (with a matching checksum)."""
    with h5py.File(path, "r+") as fh:
        fh.attrs["metadata"] = text
        fh.attrs["metadata_sha256"] = hashlib.sha256(text.encode()).hexdigest()


DAMAGES = {
    "0xff-byte": _flip_metadata_byte,
    "nested-brackets": lambda p: _craft_metadata(p, "[" * 100_000),
    "huge-integer": lambda p: _craft_metadata(p, '{"id": ' + "7" * 5000 + "}"),
}


def _damaged_library(root: Path, damage: str) -> tuple[list[str], Path]:
    ids = make_library(root)
    bad = root / "entries" / f"{ids[1]}.h5"
    DAMAGES[damage](bad)
    return ids, bad


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["nested-brackets", "huge-integer"])
def test_crafted_entry_is_skipped_named_and_refused_by_import(tmp_library, damage):
    ids, bad = _damaged_library(tmp_library, damage)
    ls = cli("--json", "library", "ls", library=tmp_library)
    assert ls.returncode == 0, ls.stderr
    assert sorted(r["id"] for r in json.loads(ls.stdout)) == sorted([ids[0], ids[2]])
    assert ls.stderr.count(str(bad)) == 1 and "Traceback" not in ls.stderr
    verify = cli("library", "verify", library=tmp_library)
    assert verify.returncode == 1 and str(bad) in verify.stderr
    imp = cli("library", "import", str(bad), library=tmp_library.parent / "other")
    assert imp.returncode == 2 and str(bad) in imp.stderr and "internal" not in imp.stderr


@pytest.mark.slow
def test_damaged_byte_entry_is_skipped_named_and_verify_fails(tmp_library):
    ids, bad = _damaged_library(tmp_library, "0xff-byte")

    ls = cli("--json", "library", "ls", library=tmp_library)
    assert ls.returncode == 0, ls.stderr
    assert sorted(r["id"] for r in json.loads(ls.stdout)) == sorted([ids[0], ids[2]])
    assert ls.stderr.count("warning: skipped unreadable entry") == 1
    assert ls.stderr.count(str(bad)) == 1 and "Traceback" not in ls.stderr

    show = cli("--json", "library", "show", ids[0][:8], library=tmp_library)
    assert show.returncode == 0 and json.loads(show.stdout)["id"] == ids[0]
    named = cli("library", "show", ids[1][:8], library=tmp_library)
    assert named.returncode == 2 and str(bad) in named.stderr and "internal" not in named.stderr

    verify = cli("library", "verify", library=tmp_library)
    assert verify.returncode == 1 and str(bad) in verify.stderr
    assert "internal error" not in verify.stderr

    gc = cli("--json", "library", "gc", library=tmp_library)
    assert gc.returncode == 0 and json.loads(gc.stdout)["bad_files"] == [str(bad)]
    assert bad.exists()  # reported, never deleted

    imp = cli("library", "import", str(bad), library=tmp_library.parent / "other")
    assert imp.returncode == 2 and str(bad) in imp.stderr and "internal" not in imp.stderr
    assert not (tmp_library.parent / "other" / "entries").exists()


@pytest.mark.slow
def test_simulate_a_good_gait_next_to_a_damaged_entry(tmp_library):
    ids = make_library(tmp_library, n=1)
    bad = tmp_library / "entries" / f"{ids[0]}.h5"
    _flip_metadata_byte(bad)
    res = cli("--json", "simulate", "ch6-ba", "--duration", "0.3", library=tmp_library,
              shipped=True)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["status"] in ("ok", "fell")
    assert res.stderr.count(str(bad)) == 1


def test_misnamed_file_does_not_shadow_the_real_entry(tmp_library, run_cli):
    ids = make_library(tmp_library, n=2)
    entries = tmp_library / "entries"
    fake = entries / f"{'0' * 64}.h5"
    shutil.copyfile(entries / f"{ids[0]}.h5", fake)  # a copy under a wrong name
    lib = open_library(tmp_library)
    assert sorted(s.id for s in lib.list()) == sorted(ids)  # no duplicate row
    assert [p for p, _ in lib.bad_files] == [fake]
    with pytest.raises(Exception, match="file name does not match its id"):
        lib.get("0000")
    assert lib.get(ids[0][:6]).id == ids[0]
    res = run_cli("--json", "--library", str(tmp_library), "library", "ls")
    assert [r["id"] for r in json.loads(res.stdout)].count(ids[0]) == 1


def test_truncated_shipped_file_is_named_not_not_found(tmp_path, monkeypatch):
    shipped = tmp_path / "shipped"
    lib = open_library(shipped)
    entry = small_entry(0)
    entry.tags.append("reference:mygait")
    eid = lib.put(entry)
    path = shipped / "entries" / f"{eid}.h5"
    path.write_bytes(path.read_bytes()[:400])  # truncated on copy
    res = cli("simulate", "mygait", library=tmp_path / "user",
              BIPEDCLI_SHIPPED_LIBRARY=str(shipped))
    assert res.returncode == 2
    assert "could not be read" in res.stderr and str(path) in res.stderr
