"""``bipedcli report html``: one self-contained page from the library, checked in headless
Chromium (Debian package ``chromium``; skipped with a message where it is not installed)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")


def _mini_library(shipped: Path, dest: Path, names: tuple[str, ...]) -> Path:
    """A library holding copies of a few shipped entries (by reference name)."""
    from bipedcli.store import open_library

    lib = open_library(shipped)
    (dest / "entries").mkdir(parents=True)
    shutil.copy(shipped / "bipedcli-library.json", dest)
    for name in names:
        eid = lib.get(name).id
        shutil.copy(shipped / "entries" / f"{eid}.h5", dest / "entries")
    return dest


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> dict[str, object]:
    from typer.testing import CliRunner

    from bipedcli.cli.app import app
    from bipedcli.store.paths import shipped_library_path

    shipped = shipped_library_path()
    root = tmp_path_factory.mktemp("html")
    lib = _mini_library(shipped, root / "lib", ("ch6-ba", "slipsl-A"))
    out = root / "report.html"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        res = CliRunner().invoke(app, ["--library", str(lib), "--json", "report", "html", "-o",
                                       str(out), "--dpi", "50"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return {"file": out, "json": json.loads(res.stdout), "lib": lib}


@pytest.mark.slow
def test_page_is_self_contained_with_tables_and_figures(page):
    text = page["file"].read_text()
    assert page["json"]["bytes"] == page["file"].stat().st_size
    # tables: the gaits found, and the claims said to be missing instead of computed
    assert "ch6-ba" in text and "slipsl-A" in text and "not built" in text
    assert "claims have runs that are not in this library" in text
    # each missing claim run is listed with why and the command that computes it
    assert "Claim runs not in this library" in text
    assert "<td class=\"cmd\">bipedcli report claims --chapter 4</td>" in text
    assert "run: ch4-min-sr-ba under ffpd: gains 550-40" in text
    assert "seed 2: ch6-ba under phase: terrain rough, delta 0.05, seed 2" in text
    assert "fall rules &#x27;thesis&#x27;" in text  # the second delta-bar claim's sweep
    # every image is embedded; nothing is fetched from elsewhere
    srcs = re.findall(r"src='([^']*)'", text)
    assert len(srcs) == 2 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r"(href|src)=['\"]?(https?:|//)", text)
    assert not any(p.kind == "run" for p in _entries(page["lib"]))  # nothing simulated


def test_cached_only_library_reads_and_never_computes(tmp_library):
    import numpy as np

    from bipedcli.errors import NotStoredError
    from bipedcli.store import Entry, open_library

    lib = open_library(tmp_library)
    spec = {"a": 1}
    entry = Entry(kind="run", subkind="demo", spec=spec, arrays={"t": (np.zeros(2), "s")})
    calls: list[int] = []

    def compute() -> Entry:
        calls.append(1)
        return entry

    cached = lib.cached_only()
    with pytest.raises(NotStoredError, match="not in the library"):
        cached.get_or_compute("run", "demo", spec, compute)
    assert calls == [] and lib.list() == []
    lib.put(entry)
    got, hit = cached.get_or_compute("run", "demo", spec, compute)
    assert hit and got.id == entry.compute_id() and calls == []


def test_cached_only_claims_show_stored_runs_and_list_the_others(shipped_library,
                                                                  tmp_library, run_cli):
    from bipedcli.report.claims import evaluate, select
    from bipedcli.store import open_library

    before = evaluate(select(4), tmp_library, cached_only=True)
    assert [r["missing"] for r in before] == [{"run": "not in the library"}] * 2
    assert all(r["ours"] is None and r["command"] == "bipedcli report claims --chapter 4"
               for r in before)
    assert before[0]["requests"] == {"run": "ch4-min-sr-ba under ffpd: gains 550-40"}
    res = run_cli("--library", str(tmp_library), "--quiet", "simulate", "ch4-min-sr-ba",
                  "--controller", "ffpd", "--gains", "550-40")
    assert res.exit_code == 0, res.output
    rows = evaluate(select(4), tmp_library, cached_only=True)
    assert rows[0]["ours"].startswith("walks 10 s") and rows[0]["agrees"] is True
    assert "missing" not in rows[0] and rows[0]["cached"]
    assert rows[1]["missing"] == {"run": "not in the library"}
    assert len(open_library(tmp_library).list(kind="run")) == 1  # the lookup stored nothing


def _entries(lib: Path):
    from bipedcli.store import open_library

    return open_library(lib).list()


@pytest.mark.slow
def test_page_loads_in_headless_chromium(page, tmp_path):
    if not CHROMIUM.exists():
        pytest.skip("headless check needs /usr/bin/chromium (apt-get install -y chromium)")
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
           "--disable-background-networking", "--no-first-run",
           f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
           "--dump-dom", page["file"].as_uri()]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    # the page's inline check: every <img> decoded (naturalWidth > 0)
    m = re.search(r'data-images="(\d+)/(\d+)"', res.stdout)
    assert m is not None, "the page's load handler did not run"
    assert m.group(1) == m.group(2) == "2"
    console = [line for line in res.stderr.splitlines() if ":CONSOLE" in line]
    assert console == [], console
