"""Documentation structure: the README stays short and every doc is reachable from the index."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _links(text: str) -> set[str]:
    return {m.group(1).split("#")[0] for m in re.finditer(r"\]\(([^)\s]+)\)", text)}


def test_readme_is_short() -> None:
    size = len((ROOT / "README.md").read_bytes())
    assert size <= 12 * 1024, f"README.md is {size} bytes; the limit is 12 KB"


def test_index_lists_every_doc() -> None:
    listed = _links((DOCS / "index.md").read_text())
    missing = sorted(p.name for p in DOCS.glob("*.md") if p.name != "index.md"
                     and p.name not in listed)
    assert not missing, f"docs/index.md does not list: {', '.join(missing)}"


def test_relative_links_resolve() -> None:
    broken = []
    for page in [ROOT / "README.md", *DOCS.glob("*.md")]:
        for link in _links(page.read_text()):
            if not link or "://" in link or link.startswith("mailto:"):
                continue
            if not (page.parent / link).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {link}")
    assert not broken, "broken relative links: " + "; ".join(sorted(broken))
