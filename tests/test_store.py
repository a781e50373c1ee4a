"""Gait library API: ids, round trips, layers, schema, migrations, corruption (real HDF5 files)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from bipedcli import ALGORITHM_VERSION
from bipedcli.errors import InputError, LibraryError, NotFoundError
from bipedcli.store import (
    SCHEMA_VERSION,
    Entry,
    Migration,
    canonical_json,
    check_file,
    entry_id,
    open_library,
    register_check,
)
from bipedcli.store import migrations as migrations_mod
from bipedcli.store.schema import validate
from bipedcli.store.verify import unregister_check


@pytest.fixture(autouse=True)
def _no_shipped(monkeypatch):
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")


def make_entry(i: int = 0, n: int = 21, **kw) -> Entry:
    t = np.linspace(0.0, 0.4, n)
    q = np.outer(np.sin(t), np.arange(1, 6)) + i
    fields = dict(
        kind="gait", subkind="walk", spec={"speed": 1.0 + 0.1 * i, "N": 24, "model": "five_link"},
        status="ok", metrics={"cot": 0.05 * (i + 1), "step_length": 0.5},
        solver={"iter_count": 10 + i, "return_status": "Solve_Succeeded"},
        tags=["family:speed"], meta={"note": "test"},
        arrays={"t": (t, "s"), "q": (q, "rad"), "phases/0/x": (np.hstack([q, q]), "rad, rad/s")},
    )
    fields.update(kw)
    return Entry(**fields)


# -- canonical JSON and ids ----------------------------------------------------------------
def test_canonical_json_normalises_order_floats_and_types():
    a = {"b": 1.0, "a": [np.float64(0.1 + 0.2), (1, 2)], "c": -0.0, "d": np.int64(3)}
    b = {"d": 3, "c": 0.0, "a": [0.3, [1, 2]], "b": 1.0}
    assert canonical_json(a) == canonical_json(b) == '{"a":[0.3,[1,2]],"b":1.0,"c":0.0,"d":3}'
    assert canonical_json({"x": np.array([1.5, 2.5])}) == '{"x":[1.5,2.5]}'
    assert canonical_json({"x": True}) != canonical_json({"x": 1})


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), {1: 2}, object()])
def test_canonical_json_refuses_unhashable_values(bad):
    with pytest.raises(InputError):
        canonical_json({"x": bad})


def test_entry_id_depends_on_every_key_part():
    base = entry_id("gait", "walk", {"speed": 1.0})
    assert len(base) == 64 and all(c in "0123456789abcdef" for c in base)
    assert entry_id("gait", "walk", {"speed": 1.0 + 1e-15}) == base
    assert entry_id("gait", "walk", {"speed": 1.001}) != base
    assert entry_id("gait", "stepdown", {"speed": 1.0}) != base
    assert entry_id("run", "walk", {"speed": 1.0}) != base
    assert entry_id("gait", "walk", {"speed": 1.0}, ALGORITHM_VERSION + 1) != base


# -- put / get / find ----------------------------------------------------------------------
def test_put_get_round_trip_preserves_arrays_units_and_metadata(tmp_library):
    lib = open_library(tmp_library)
    e = make_entry(versions={"ipopt": "3.14.19"})
    eid = lib.put(e)
    assert eid == e.compute_id() == e.id
    assert (tmp_library / "entries" / f"{eid}.h5").is_file()
    got = lib.get(eid[:6])
    for name, (arr, unit) in e.arrays.items():
        np.testing.assert_array_equal(got.array(name), arr)
        assert got.unit(name) == unit
    assert got.spec == {"speed": 1.0, "N": 24, "model": "five_link"}
    assert got.metrics == e.metrics and got.solver == e.solver and got.tags == e.tags
    assert got.meta.pop("command_line")  # provenance added on write
    assert got.meta == {"note": "test"} and got.schema_version == SCHEMA_VERSION
    assert got.versions["ipopt"] == "3.14.19" and got.versions["h5py"] == h5py.__version__
    assert got.created.endswith("Z") and got.host
    with pytest.raises(NotFoundError, match="no dataset 'nope'"):
        got.array("nope")
    # plain h5py users see groups, units and checksums
    with h5py.File(got.path, "r") as fh:
        assert fh["arrays/phases/0/x"].attrs["unit"] == "rad, rad/s"
        assert len(fh["arrays/t"].attrs["sha256"]) == 64
        assert fh.attrs["kind"] == "gait" and json.loads(fh.attrs["spec"])["N"] == 24


def test_same_spec_twice_gives_one_entry_and_no_error(tmp_library):
    lib = open_library(tmp_library)
    a = lib.put(make_entry(0))
    b = lib.put(make_entry(0, metrics={"cot": 9.0}))
    assert a == b
    assert len(list((tmp_library / "entries").iterdir())) == 1
    assert lib.get(a).metrics["cot"] == pytest.approx(0.05)  # first one kept
    lib.put(make_entry(0, metrics={"cot": 9.0}), overwrite=True)
    assert lib.get(a).metrics["cot"] == 9.0


def test_find_and_get_or_compute(tmp_library):
    lib = open_library(tmp_library)
    spec = make_entry(3).spec
    assert lib.find("gait", "walk", spec) is None
    calls = []

    def compute():
        calls.append(1)
        return make_entry(3)

    e1, hit1 = lib.get_or_compute("gait", "walk", spec, compute)
    e2, hit2 = lib.get_or_compute("gait", "walk", dict(reversed(list(spec.items()))), compute)
    assert (hit1, hit2, len(calls)) == (False, True, 1)
    assert e2.id == e1.id and lib.find("gait", "walk", spec).id == e1.id
    _, hit3 = lib.get_or_compute("gait", "walk", spec, compute, force=True)
    assert hit3 is False and len(calls) == 2
    with pytest.raises(ValueError, match="differ"):
        lib.get_or_compute("gait", "walk", {"other": 1}, compute)


def test_list_filters_and_where(tmp_library):
    lib = open_library(tmp_library)
    lib.put(make_entry(0))
    lib.put(make_entry(1, status="infeasible", tags=["x"]))
    lib.put(make_entry(2, subkind="stepdown"))
    lib.put(make_entry(3, kind="run", subkind="hzd"))
    assert len(lib.list()) == 4
    assert {s.subkind for s in lib.list(kind="gait")} == {"walk", "stepdown"}
    assert [s.status for s in lib.list(status="infeasible")] == ["infeasible"]
    assert len(lib.list(tag="x")) == 1 and len(lib.list(tag="family:speed")) == 3
    assert len(lib.list(subkind="walk", status="ok")) == 1
    assert [s.spec["speed"] for s in lib.list(where={"spec.speed": 1.2})] == [1.2]
    assert len(lib.list(where=lambda s: s.metrics["cot"] > 0.12)) == 2
    assert lib.list(where={"spec.missing": 1}) == []


def test_id_prefixes_like_git(tmp_library):
    lib = open_library(tmp_library)
    ids = [lib.put(make_entry(i)) for i in range(5)]
    eid = ids[0]
    assert lib.get(eid[:10]).id == eid and lib.get(eid.upper()[:8]).id == eid
    with pytest.raises(InputError, match="at least 4 hex digits"):
        lib.get(eid[:3])
    with pytest.raises(InputError, match="neither an id"):
        lib.get("zzzzzz")
    with pytest.raises(NotFoundError, match="no entry with id"):
        lib.get("0000000000000000000000")


def test_ambiguous_prefix_lists_candidates(tmp_library):
    lib = open_library(tmp_library)
    eid = lib.put(make_entry(0))
    # a second file whose name shares the first 6 digits (content irrelevant for resolution)
    twin = eid[:6] + ("0" if eid[6] != "0" else "1") + eid[7:]
    (tmp_library / "entries" / f"{twin}.h5").write_bytes(b"x")
    with pytest.raises(InputError, match="ambiguous") as info:
        lib.get(eid[:6])
    assert eid[:12] in str(info.value) and twin[:12] in str(info.value)
    assert lib.get(eid[:7]).id == eid


@pytest.mark.parametrize(
    "change, match",
    [
        ({"kind": "walk"}, "entry kind"),
        ({"subkind": "Walk!"}, "subkind"),
        ({"status": "OK "}, "status"),
        ({"tags": ["a b"]}, "tag"),
        ({"arrays": {"t": (np.zeros(3), "")}}, "non-empty unit"),
        ({"arrays": {"t": np.zeros(3)}}, r"\(ndarray, unit\)"),
        ({"arrays": {"t": (np.array(["a"]), "s")}}, "dtype"),
        ({"arrays": {"a": (np.zeros(1), "1"), "a/b": (np.zeros(1), "1")}}, "both"),
        ({"arrays": {"../x": (np.zeros(1), "1")}}, "array name"),
        ({"spec": {"x": float("nan")}}, "not finite"),
    ],
)
def test_invalid_entries_are_refused_and_nothing_is_written(tmp_library, change, match):
    lib = open_library(tmp_library)
    with pytest.raises(InputError, match=match):
        lib.put(make_entry(0, **change))
    assert lib.list() == []
    assert not (tmp_library / "entries").exists() or not list(
        (tmp_library / "entries").iterdir()
    )


def test_default_user_library_is_under_xdg_data_home(tmp_path, monkeypatch):
    from bipedcli.cli.state import STATE

    monkeypatch.setattr(STATE, "library", None)
    expected = Path(os.environ["XDG_DATA_HOME"]) / "bipedcli" / "library"
    assert open_library().path == expected
    monkeypatch.setenv("BIPEDCLI_LIBRARY", str(tmp_path / "envlib"))
    assert open_library().path == tmp_path / "envlib"
    assert open_library(tmp_path / "explicit").path == tmp_path / "explicit"


# -- layers --------------------------------------------------------------------------------
def test_shipped_layer_is_read_only_and_merged(tmp_path, monkeypatch):
    shipped = tmp_path / "shipped"
    ref = open_library(shipped)
    ship_id = ref.put(make_entry(7))
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", str(shipped))
    lib = open_library(tmp_path / "user")
    user_id = lib.put(make_entry(1))
    rows = {s.id: s.layer for s in lib.list()}
    assert rows == {ship_id: "shipped", user_id: "user"}
    assert lib.get(ship_id[:8]).layer == "shipped"
    with pytest.raises(LibraryError, match="read-only shipped library"):
        lib.rm(ship_id)
    assert (shipped / "entries" / f"{ship_id}.h5").exists()
    # same spec as a shipped entry: found there, not duplicated on get_or_compute
    _, hit = lib.get_or_compute("gait", "walk", make_entry(7).spec, lambda: make_entry(7))
    assert hit
    assert lib.rm(user_id[:8]) == user_id and lib.list() == lib.list(kind="gait")
    # the shipped folder as explicit user library: writable, listed once
    same = open_library(shipped)
    assert same.shipped is None and [s.id for s in same.list()] == [ship_id]


def test_folders_that_are_not_libraries_are_refused(tmp_path):
    a_file = tmp_path / "notes.txt"
    a_file.write_text("hello")
    with pytest.raises(LibraryError, match=r"not a bipedcli library: .*notes.txt"):
        open_library(a_file)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "data.csv").write_text("1,2")
    with pytest.raises(LibraryError, match="not a bipedcli library"):
        open_library(busy)
    empty = tmp_path / "empty"
    (empty / ".hidden").mkdir(parents=True)
    assert open_library(tmp_path / "missing").list() == []  # a missing folder is empty
    open_library(empty).put(make_entry(0))  # empty folder (dot-files aside) becomes a library
    assert (empty / "bipedcli-library.json").is_file()


def test_unwritable_library_path_gives_library_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    lib = open_library(blocker / "lib")
    with pytest.raises(LibraryError, match=r"cannot read library .*file/lib: Not a directory"):
        lib.list()
    with pytest.raises(LibraryError, match=r"cannot write library .*file/lib"):
        lib.put(make_entry(0))


def test_newer_major_library_and_entry_are_refused(tmp_library):
    lib = open_library(tmp_library)
    eid = lib.put(make_entry(0))
    other = lib.put(make_entry(1))
    with h5py.File(tmp_library / "entries" / f"{other}.h5", "r+") as fh:
        fh.attrs["schema_version"] = "2.0.0"
    with pytest.raises(LibraryError, match=r"uses schema 2\.0\.0; this bipedcli reads up to 1\.x"):
        lib.get(other)
    assert [s.id for s in lib.list()] == [eid]
    assert "2.0.0" in lib.bad_files[0][1]
    root = tmp_library / "bipedcli-library.json"
    doc = json.loads(root.read_text())
    doc["schema_version"] = "2.1.0"
    root.write_text(json.dumps(doc))
    with pytest.raises(LibraryError, match=r"library .* uses schema 2\.1\.0.*upgrade bipedcli"):
        open_library(tmp_library)


# -- schema and migrations -----------------------------------------------------------------
def test_subset_validator_keywords():
    schema = {
        "type": "object", "required": ["a"], "additionalProperties": False,
        "properties": {
            "a": {"type": "string", "pattern": "^x", "enum": ["xa", "xb"]},
            "n": {"type": ["integer", "null"], "minimum": 0},
            "l": {"type": "array", "items": {"type": "number"}},
            "m": {"type": "object", "propertyNames": {"pattern": "^[a-z]+$"},
                  "additionalProperties": {"type": "boolean"}},
        },
    }
    assert validate({"a": "xa", "n": None, "l": [1, 2.5], "m": {"ok": True}}, schema) == []
    errs = validate({"a": "ya", "n": -1, "l": [True], "m": {"B": 1}, "zz": 0}, schema)
    text = "\n".join(errs)
    for piece in ("does not match", "not one of", "below the minimum", "$.l[0]: expected",
                  "property name", "$.m.B: expected boolean", "unexpected property 'zz'"):
        assert piece in text
    assert validate({}, schema) == ["$: missing required property 'a'"]
    assert validate(1, {"type": "integer"}) == [] and validate(True, {"type": "integer"})


def test_schema_validation_on_verify_detects_bad_metadata(tmp_library):
    lib = open_library(tmp_library)
    eid = lib.put(make_entry(0))
    path = tmp_library / "entries" / f"{eid}.h5"
    with h5py.File(path, "r+") as fh:
        doc = json.loads(fh.attrs["metadata"])
        doc["kind"] = "banana"
        text = json.dumps(doc, sort_keys=True)
        fh.attrs["metadata"] = text
        import hashlib

        fh.attrs["metadata_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    problems = check_file(path)
    assert any("'banana' is not one of" in p for p in problems)
    report = lib.verify()
    assert not report.ok and report.bad_files == [path]


def _write_old_entry(lib, path: Path) -> str:
    """Rewrite a fresh entry as if an older bipedcli (fake schema 0.9) had written it."""
    eid = lib.put(make_entry(5))
    src = lib.user.entry_path(eid)
    with h5py.File(src, "r+") as fh:
        doc = json.loads(fh.attrs["metadata"])
        doc["schema_version"] = "0.9.0"
        doc["labels"] = doc.pop("tags")  # the fake 0.9 called tags "labels"
        text = json.dumps(doc, sort_keys=True)
        import hashlib

        fh.attrs["metadata"] = text
        fh.attrs["metadata_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        fh.attrs["schema_version"] = "0.9.0"
    return eid


def test_migrations_apply_on_read_in_order(tmp_library, monkeypatch):
    lib = open_library(tmp_library)
    eid = _write_old_entry(lib, tmp_library)
    with pytest.raises(LibraryError, match=r"0\.9\.0 and no migration"):
        lib.get(eid)

    def rename_labels(doc):  # TEST FIXTURE migration, not a real schema version
        doc["tags"] = doc.pop("labels")
        return doc

    monkeypatch.setattr(migrations_mod, "MIGRATIONS", [Migration("0.9->1.0", rename_labels)])
    got = lib.get(eid)
    assert got.tags == ["family:speed"] and got.schema_version == "1.0.0"
    assert lib.verify().ok
    with h5py.File(got.path, "r") as fh:  # file untouched (entries are immutable)
        assert fh.attrs["schema_version"] == "0.9.0"


# -- corruption and verify -----------------------------------------------------------------
def test_flipped_bytes_in_a_dataset_are_detected(tmp_library):
    lib = open_library(tmp_library)
    good = lib.put(make_entry(0))
    bad = lib.put(make_entry(1))
    path = tmp_library / "entries" / f"{bad}.h5"
    with h5py.File(path, "r+") as fh:
        data = fh["arrays/q"][()]
        data[3, 2] += 1e-9
        fh["arrays/q"][...] = data
    report = lib.verify()
    assert report.checked == 2 and report.bad_files == [path]
    assert "dataset 'q' checksum mismatch" in report.problems[0].message
    with pytest.raises(LibraryError, match="checksum mismatch"):
        lib.get(bad)
    assert lib.get(good).id == good


def test_truncated_file_is_skipped_by_list_and_named_by_verify(tmp_library):
    lib = open_library(tmp_library)
    ids = [lib.put(make_entry(i)) for i in range(3)]
    path = tmp_library / "entries" / f"{ids[1]}.h5"
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 3])
    assert sorted(s.id for s in lib.list()) == sorted([ids[0], ids[2]])
    assert lib.bad_files and lib.bad_files[0][0] == path
    report = lib.verify()
    assert report.bad_files == [path] and report.checked == 3


def test_index_cache_is_rebuildable_and_not_trusted_when_stale(tmp_library):
    lib = open_library(tmp_library)
    eid = lib.put(make_entry(0))
    assert [s.id for s in lib.list()] == [eid]
    index = tmp_library / ".index.json"
    assert index.is_file()
    index.write_text("garbage")
    assert [s.id for s in lib.list()] == [eid]
    lib.put(make_entry(0, metrics={"cot": 3.0}), overwrite=True)
    assert lib.list()[0].metrics["cot"] == 3.0  # replaced file -> new stamp -> re-read
    report = lib.gc()
    assert report.entries == 1 and report.bad_files == []


def test_registered_checks_run_and_physics_only_on_request(tmp_library, monkeypatch):
    from bipedcli.store import verify as store_verify

    # only this test's checks: the real ones (e.g. gait re-integration) may be registered
    monkeypatch.setattr(store_verify, "_CHECKS", [])
    lib = open_library(tmp_library)
    lib.put(make_entry(0))
    lib.put(make_entry(1, kind="run", subkind="hzd"))
    seen = []

    def physics(entry):
        seen.append(entry.kind)
        return [] if entry.metrics["cot"] < 0.06 else ["re-integration drifted by 1 m"]

    def always(entry):
        raise RuntimeError("boom")

    register_check("gait", physics, name="test-physics")
    register_check("run", always, name="test-always", physics=False)
    try:
        plain = lib.verify()
        assert seen == [] and len(plain.problems) == 1
        assert "test-always: raised RuntimeError: boom" in plain.problems[0].message
        full = lib.verify(physics=True)
        assert seen == ["gait"] and full.physics_available and full.physics_checked == 1
        assert len(full.problems) == 1
    finally:
        unregister_check("gait", "test-physics")
        unregister_check("run", "test-always")


def test_newer_minor_version_is_read_and_unknown_fields_tolerated(tmp_library):
    import hashlib

    lib = open_library(tmp_library)
    eid = lib.put(make_entry(0))
    path = lib.user.entry_path(eid)
    with h5py.File(path, "r+") as fh:
        doc = json.loads(fh.attrs["metadata"])
        doc["schema_version"] = "1.3.0"
        doc["added_in_1_3"] = {"x": 1}
        text = json.dumps(doc, sort_keys=True)
        fh.attrs["metadata"] = text
        fh.attrs["metadata_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        fh.attrs["schema_version"] = "1.3.0"
    assert lib.get(eid).schema_version == "1.3.0"
    assert lib.verify().ok


def test_metadata_is_validated_against_the_schema_on_write(tmp_library):
    lib = open_library(tmp_library)
    with pytest.raises(LibraryError, match=r"does not match schema 1\.0\.0: \$\.metrics\.nested"):
        lib.put(make_entry(0, metrics={"nested": {"a": 1}}))
    assert lib.list() == []


def test_public_store_api_is_documented():
    import inspect

    import bipedcli.store as store

    assert "get_or_compute" in store.__doc__ and "Example" in store.__doc__
    for name in store.__all__:
        obj = getattr(store, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert inspect.getdoc(obj), name
        if inspect.isclass(obj):
            for meth_name, meth in vars(obj).items():
                if inspect.isfunction(meth) and not meth_name.startswith("_"):
                    assert inspect.getdoc(meth), f"{name}.{meth_name}"


def test_scalar_and_empty_arrays_keep_their_shape(tmp_library):
    lib = open_library(tmp_library)
    entry = Entry(kind="gait", subkind="walk", spec={"scalar": True},
                  arrays={"T": (np.asarray(0.8), "s"), "z": (np.zeros((12, 0)), "1")})
    got = lib.get(lib.put(entry))
    assert got.array("T").shape == ()
    assert float(got.array("T")) == 0.8
    assert got.array("z").shape == (12, 0)
    assert lib.verify().ok


def test_reference_names_resolve_like_ids(tmp_library, run_cli):
    lib = open_library(tmp_library)
    eid = lib.put(make_entry(0, tags=["reference:ch6-ba"]))
    other = lib.put(make_entry(1, tags=["reference:ch6-default"]))
    assert lib.get("ch6-ba").id == eid
    with pytest.raises(InputError, match=r"'ch6-nope'.*names: ch6-ba, ch6-default"):
        lib.get("ch6-nope")
    lib.put(make_entry(2, tags=["reference:ch6-ba"]))
    with pytest.raises(InputError, match="ambiguous"):
        lib.get("ch6-ba")
    res = run_cli("--library", str(tmp_library), "library", "show", "ch6-default")
    assert res.exit_code == 0 and other in res.stdout


def test_read_only_layer_keeps_its_summaries_index_in_the_user_cache(tmp_path, monkeypatch):
    """The shipped layer is never written: its summaries cache goes to the user's cache
    folder, so a second listing reads no entry file's metadata again."""
    from bipedcli.store import layer as layer_mod

    shipped = tmp_path / "shipped"
    open_library(shipped).put(make_entry(1))  # built as a user library, then shipped
    (shipped / ".index.json").unlink(missing_ok=True)  # as in a fresh checkout
    before = sorted(p.name for p in shipped.rglob("*"))
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", str(shipped))
    monkeypatch.setenv("BIPEDCLI_CACHE", str(tmp_path / "cache"))
    reads = []
    real = layer_mod.read_metadata
    monkeypatch.setattr(layer_mod, "read_metadata", lambda p: reads.append(p) or real(p))
    lib = open_library(tmp_path / "user")
    assert [s.layer for s in lib.list()] == ["shipped"] and len(reads) == 1
    assert sorted(p.name for p in shipped.rglob("*")) == before  # nothing written there
    assert len(list((tmp_path / "cache" / "library-index").glob("*.json"))) == 1
    assert [s.layer for s in open_library(tmp_path / "user").list()] == ["shipped"]
    assert len(reads) == 1  # served from the cache
