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
    # every image is embedded; nothing is fetched from elsewhere
    srcs = re.findall(r"src='([^']*)'", text)
    assert len(srcs) == 2 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r"(href|src)=['\"]?(https?:|//)", text)
    assert not any(p.kind == "run" for p in _entries(page["lib"]))  # nothing simulated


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
