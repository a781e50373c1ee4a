"""``library gc`` and the sweeps' outcome records (``outcomes/``, a cache of finished runs)."""

from __future__ import annotations

import json
import os
import time

from bipedcli.analysis.outcomes import count_outcomes, read_outcome, record_path, write_outcome
from bipedcli.store import Entry, open_library
from bipedcli.store.paths import OUTCOMES_DIR, STALE_OUTCOME_TMP_S, TMP_PREFIX


def _library(tmp_path):
    root = tmp_path / "lib"
    open_library(root).user.ensure()  # what the first write does
    return root


def _records(root, n: int) -> list[str]:
    ids = []
    for i in range(n):
        e = Entry(kind="run", subkind="phase", spec={"i": i}, status="ok",
                  metrics={"avg_speed": 0.6 + i}, solver={}, meta={})
        e.id = e.compute_id()
        assert write_outcome(root, e) is not None
        ids.append(e.id)
    return ids


def test_gc_keeps_records_and_a_live_temp_but_removes_a_dead_writers_temp(run_cli, tmp_path):
    root = _library(tmp_path)
    ids = _records(root, 3)
    folder = root / OUTCOMES_DIR / ids[0][:2]
    dead, live = folder / f"{TMP_PREFIX}1.dead.json", folder / f"{TMP_PREFIX}2.live.json"
    for p in (dead, live):
        p.write_text("{", encoding="utf-8")
    old = time.time() - STALE_OUTCOME_TMP_S - 60
    os.utime(dead, (old, old))
    res = run_cli("--json", "--library", str(root), "library", "gc")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert str(dead) in out["removed_temp"] and out["removed_outcomes"] == 0
    assert not dead.exists() and live.exists()
    assert count_outcomes(root) == 3 and read_outcome(root, ids[1]).metrics["avg_speed"] == 1.6


def test_gc_outcomes_empties_the_cache_and_says_how_many(run_cli, tmp_path):
    root = _library(tmp_path)
    ids = _records(root, 4)
    res = run_cli("--library", str(root), "library", "gc", "--outcomes")
    assert res.exit_code == 0, res.output
    assert "and 4 outcome record(s)" in res.stdout
    assert count_outcomes(root) == 0 and not record_path(root, ids[0]).exists()
    assert all(read_outcome(root, eid) is None for eid in ids)  # later sweeps recompute
