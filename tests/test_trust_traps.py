"""Quiet traps are gone or say what they do (issue 15, items 6 and the "quiet traps").

* ``simulate`` saturates at the gait's own torque limit by default (recorded in the run);
* ``--stepdown auto`` says so when no stepping-down gait continues the gait;
* options the chosen run type ignores (``--delta`` without ``--terrain rough``, ...) are errors;
* a forced re-solve of a reference gait keeps its reference name, and a user copy of a
  reference id without the tag does not hide the name.
"""

from __future__ import annotations

import json
import textwrap

import pytest
from trust_helpers import cli, make_library, small_entry

from bipedcli.store import Entry, open_library


def _copy_with_torque_limit(shipped_library, root, limit: float) -> str:
    """A user gait: ch6-ba with ``settings.torque_limit = limit`` (a new id, same data)."""
    src = open_library(root).get("ch6-ba")
    spec = json.loads(json.dumps(src.spec))
    spec["settings"]["torque_limit"] = limit
    copy = Entry(kind=src.kind, subkind=src.subkind, spec=spec, status=src.status,
                 metrics=src.metrics, solver=src.solver, tags=[], meta=src.meta,
                 arrays=src.arrays, algorithm_version=src.algorithm_version)
    return open_library(root).put(copy)


@pytest.mark.slow
def test_simulate_uses_the_gaits_torque_limit_and_says_no_stepdown(shipped_library,
                                                                 tmp_library):
    gid = _copy_with_torque_limit(shipped_library, tmp_library, 150.0)
    res = cli("--json", "simulate", gid[:12], "--duration", "0.3", library=tmp_library,
              shipped=True)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["spec"]["torque_limit"] == 150.0
    assert "--stepdown auto: no stored stepping-down gait continues gait" in res.stderr
    explicit = cli("--json", "simulate", gid[:12], "--duration", "0.3", "--torque-limit", "200",
                   library=tmp_library, shipped=True)
    assert json.loads(explicit.stdout)["spec"]["torque_limit"] == 200.0


IGNORED = [
    (["--delta", "0.03"], "--delta 0.03 has no effect without --terrain rough"),
    (["--seed", "5"], "--seed 5 has no effect without --terrain rough"),
    (["--slope-deg", "3"], "--slope-deg 3.0 has no effect without --terrain slope"),
    (["--step-edges", "1.0"], "--step-edges (1.0,) has no effect without --terrain steps"),
    (["--terrain-file", "x.csv"], "--terrain-file 'x.csv' has no effect without --terrain csv"),
    (["--k", "60e3"], "--k 60000.0 has no effect without --ground soft"),
    (["--d", "5"], "--d 5.0 has no effect without --ground soft"),
    (["--controller", "ffpd", "--stepdown", "none"],
     "--stepdown: only with --controller phase; run type 'ffpd'"),
]


@pytest.mark.parametrize(("extra", "message"), IGNORED, ids=[" ".join(e) for e, _ in IGNORED])
def test_options_the_run_ignores_are_errors(shipped_library, run_cli, tmp_library, extra,
                                            message):
    res = run_cli("--library", str(tmp_library), "simulate", "ch6-ba", *extra)
    assert res.exit_code == 2 and f"error: {message}" in res.stderr, res.output
    assert not tmp_library.exists()


def test_global_options_after_the_subcommand(shipped_library, run_cli, tmp_library):
    make_library(tmp_library, n=1)
    res = run_cli("library", "ls", "--json", "--library", str(tmp_library), "--quiet")
    assert res.exit_code == 0 and len(json.loads(res.stdout)) >= 1


REFORCE = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from trust_helpers import small_entry
    from bipedcli.store import open_library

    lib = open_library(Path(sys.argv[1]))
    e = small_entry(0)
    entry, hit = lib.get_or_compute(e.kind, e.subkind, e.spec, lambda: small_entry(0),
                                    force=True)
    print(entry.id, hit, ",".join(entry.tags))
    """
)


def test_forced_resolve_keeps_the_reference_name(tmp_path, monkeypatch):
    import subprocess
    import sys
    from pathlib import Path

    from trust_helpers import env

    shipped, user = tmp_path / "shipped", tmp_path / "user"
    ref = small_entry(0)
    ref.tags.append("reference:mygait")
    eid = open_library(shipped).put(ref)
    here = str(Path(__file__).parent)
    res = subprocess.run([sys.executable, "-c", REFORCE, str(user)], capture_output=True,
                         text=True, timeout=60,
                         env=env(None, BIPEDCLI_SHIPPED_LIBRARY=str(shipped),
                                 PYTHONPATH=here))
    assert res.returncode == 0, res.stderr
    out_id, hit, tags = res.stdout.split()
    assert (out_id, hit) == (eid, "False") and "reference:mygait" in tags.split(",")
    show = cli("--json", "library", "show", "mygait", library=user,
               BIPEDCLI_SHIPPED_LIBRARY=str(shipped))
    assert show.returncode == 0 and json.loads(show.stdout)["layer"] == "user"

    # a user copy of the id made before this fix (no tag) does not hide the name either
    old = tmp_path / "old"
    open_library(old).put(small_entry(0))
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", str(shipped))
    lib = open_library(old)
    assert lib.resolve("mygait") == (eid, lib.user)


def test_a_closed_stdout_pipe_ends_the_output_quietly(tmp_library):
    import subprocess
    import sys

    from trust_helpers import env

    eid = open_library(tmp_library).put(small_entry(0, rows=20_000))  # 2 MB of CSV > a pipe buffer
    proc = subprocess.Popen([sys.executable, "-m", "bipedcli", "library", "export", eid[:8],
                             "--format", "csv"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env(tmp_library))
    assert proc.stdout.readline().startswith(b"t [s],q[0] [rad]")
    proc.stdout.close()  # like `| head -1`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and err == ""
