"""Names for entries (``library tag``) and field filters (``library ls --where``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bipedcli.store import Entry, open_library


@pytest.fixture
def two_entries(tmp_library):
    lib = open_library(tmp_library)
    ids = [lib.put(Entry(kind="run", subkind="ffpd", spec={"seed": s, "terrain": {"kind": k}},
                         metrics={"avg_speed": v}, status=st,
                         arrays={"t": (np.zeros(2), "s")}))
           for s, k, v, st in ((3, "rough", 0.5, "fell"), (4, "flat", 0.61, "ok"))]
    return tmp_library, ids


def test_tag_then_use_the_name_anywhere(run_cli, two_entries) -> None:
    root, ids = two_entries
    res = run_cli("--library", str(root), "library", "tag", ids[0][:8], "rough-3")
    assert res.exit_code == 0, res.output
    shown = run_cli("--library", str(root), "--json", "library", "show", "rough-3")
    assert json.loads(shown.stdout)["id"] == ids[0]
    # the name survives: the file was rewritten with the tag, the id unchanged
    assert open_library(root).get(ids[0]).tags == ["name:rough-3"]


@pytest.mark.parametrize("name, words", [
    ("Bad Name", "is not allowed"), ("beef", "only hex digits"), ("x" * 70, "is not allowed")])
def test_bad_names(run_cli, two_entries, name: str, words: str) -> None:
    root, ids = two_entries
    res = run_cli("--library", str(root), "library", "tag", ids[0][:8], name)
    assert res.exit_code == 2 and words in res.stderr


def test_a_name_names_one_entry(run_cli, two_entries) -> None:
    root, ids = two_entries
    assert run_cli("--library", str(root), "library", "tag", ids[0][:8], "mine").exit_code == 0
    again = run_cli("--library", str(root), "library", "tag", ids[1][:8], "mine")
    assert again.exit_code == 2 and f"already names entry {ids[0][:12]}" in again.stderr
    same = run_cli("--library", str(root), "library", "tag", ids[0][:8], "mine")
    assert same.exit_code == 0  # naming an entry again by its own name changes nothing


def test_ls_where_filters_on_spec_metrics_and_status(run_cli, two_entries) -> None:
    root, ids = two_entries

    def ls(*where: str) -> list[str]:
        res = run_cli("--library", str(root), "--json", "library", "ls",
                      *(a for w in where for a in ("--where", w)))
        assert res.exit_code == 0, res.output
        return [r["id"] for r in json.loads(res.stdout)]

    assert ls("spec.terrain.kind=rough") == [ids[0]]
    assert ls("spec.seed=4") == [ids[1]]
    assert ls("metrics.avg_speed=0.61", "status=ok") == [ids[1]]
    assert ls("spec.seed=4", "status=fell") == []
    bad = run_cli("--library", str(root), "library", "ls", "--where", "nokey")
    assert bad.exit_code == 2 and "expected KEY=VALUE" in bad.stderr
