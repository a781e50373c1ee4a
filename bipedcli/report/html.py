"""One self-contained HTML report of the library (``bipedcli report html -o report.html``).

The page holds the reference-gait tables (ours beside the thesis's: chapters 2, 4-6), the
closed-loop claims table and the figures of the reference gaits and of the claims' runs,
all read from the library: nothing is optimized or simulated unless ``compute_claims`` is
asked for (the claims are looked up in a cached-only library,
:meth:`bipedcli.store.Library.cached_only`). A claim whose runs are not stored is listed with
each missing run and the command that computes it. Every figure is drawn by the entry's row
of :data:`bipedcli.report.figures.PLOTTERS`, as ``report plot`` draws it.
Images are PNG data URIs and the style sheet is inline, so the file opens
offline and can be mailed as it is.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bipedcli.errors import InputError, LibraryError
from bipedcli.report.plots import PlotOptions
from bipedcli.store import Library

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.8em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: left; vertical-align: top; }
th { background: #f0f0f0; } td.cmd { font-family: monospace; white-space: nowrap; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.yes { color: #17631f; } .no { color: #a31515; font-weight: bold; } .missing { color: #888; }
figure { margin: 1em 0; } figcaption { font-size: 0.8em; color: #444; }
img { max-width: 100%; border: 1px solid #eee; }
.note { font-size: 0.85em; color: #444; background: #f8f8f0; padding: 0.5em; }
"""


#: Inline, offline: after loading, the page records how many of its images decoded
#: (``data-images="loaded/total"`` on <body>), for a headless browser check.
_SELF_CHECK = """<script>
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-images', ok + '/' + imgs.length);
});
</script>"""


def claim_rows(lib: Library, compute: bool = False) -> list[dict[str, Any]]:
    """The claims table, read from the library (:func:`~bipedcli.report.claims.evaluate`
    with ``cached_only``; ``compute``: simulate what is missing): a claim whose runs are not
    all stored has ``missing`` (run label to why) and ``command`` (what computes them)."""
    from bipedcli.analysis.executors import executor_spec
    from bipedcli.report.claims import claims, evaluate

    return evaluate(list(claims()), lib.user.root, executor_spec("serial"),
                    cached_only=not compute)


def _img(draw: Callable[[Path], Any]) -> str:
    """A figure as a PNG data URI (drawn into a temporary file)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "figure.png"
        draw(path)
        data = path.read_bytes()
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _table(headers: list[str], rows: list[list[Any]]) -> str:
    out = io.StringIO()
    out.write("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in headers) + "</tr>")
    for row in rows:
        out.write("<tr>")
        for cell in row:
            if isinstance(cell, tuple):  # (text, css class)
                out.write(f'<td class="{cell[1]}">{html.escape(str(cell[0]))}</td>')
            else:
                out.write(f"<td>{html.escape(str(cell))}</td>")
        out.write("</tr>")
    out.write("</table>")
    return out.getvalue()


def build_html(lib: Library, compute_claims: bool = False, figures: bool = True,
               dpi: int = 70, progress: Callable[[int, int], Any] | None = None) -> str:
    """The report page as one HTML string.

    Parameters
    ----------
    lib : Library
        Where everything is read.
    compute_claims : bool
        Simulate the claims' runs that are not stored (else they are listed as missing).
    figures : bool
        Draw the figures (the tables alone are fast).
    dpi : int
        Figure resolution [dots per inch].
    progress : callable, optional
        ``progress(done, total)`` per figure.

    Returns
    -------
    str
        The page.
    """
    from bipedcli import __version__
    from bipedcli.report.claims import verdict
    from bipedcli.report.figures import plot_entry
    from bipedcli.report.gait_plots import plot_slipsl
    from bipedcli.report.reference import (
        COLUMNS,
        SLIPSL_COLUMNS,
        comparison_rows,
        fmt_value,
        slipsl_rows,
    )

    opts = PlotOptions(dpi=dpi, snapshots=5)
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>bipedcli report</title><style>{_CSS}</style></head><body>",
             "<h1>bipedcli: the thesis's results beside ours</h1>",
             f"<p class='note'>Generated {now} by bipedcli {html.escape(__version__)} from the "
             f"library <code>{html.escape(str(lib.user.root))}</code> and the shipped reference "
             "library; nothing on this page was computed for it"
             f"{' except the claims runs that were missing' if compute_claims else ''}.</p>"]

    rows5 = comparison_rows(lib)
    rows2 = slipsl_rows(lib)
    parts.append("<h2>Reference gaits (Tables 4.1, 5.3, chapter 6): ours / thesis</h2>")
    parts.append(_table(["gait", "status"] + [h for _, h in COLUMNS], [
        [r["name"], r["status"]] + [(f"{fmt_value(r['ours'].get(k))} / "
                                     f"{fmt_value(r['thesis'].get(k))}", "num")
                                    for k, _ in COLUMNS] for r in rows5]))
    parts.append("<h2>SLIP-SL gaits (Fig. 2.7): ours / thesis</h2>")
    parts.append(_table(["gait", "status"] + [h for _, h in SLIPSL_COLUMNS], [
        [r["name"], r["status"]] + [(f"{fmt_value(r['ours'].get(k))} / "
                                     f"{fmt_value(r['thesis'].get(k))}", "num")
                                    for k, _ in SLIPSL_COLUMNS] for r in rows2]))

    claims = claim_rows(lib, compute_claims)
    pending = [r for r in claims if r.get("missing")]
    parts.append("<h2>Closed-loop claims (bipedcli report claims)</h2>")
    if pending:
        parts.append(f"<p class='note'>{len(pending)} of {len(claims)} claims have runs that "
                     "are not in this library, so their result is not shown: each is listed "
                     "below with the command that computes it (all: <code>bipedcli report "
                     "claims</code>, about 1.5 min of CPU); then build the page again, or pass "
                     "<code>--compute-claims</code>.</p>")
    parts.append(_table(["key", "claim", "thesis", "ours", "agrees"], [
        [r["key"], r["claim"], r["thesis"],
         (f"not in this library: {', '.join(r['missing'])}", "missing") if r.get("missing")
         else (r["ours"], ""),
         ("", "") if r.get("missing")
         else (verdict(r["agrees"]), {True: "yes", False: "no"}.get(r["agrees"], ""))]
        for r in claims]))
    if pending:
        parts.append("<h2>Claim runs not in this library</h2>")
        parts.append(_table(["claim", "run", "why", "computed by"], [
            [r["key"], f"{label}: {r['requests'][label]}", (why, "missing"),
             (r["command"], "cmd")]
            for r in pending for label, why in r["missing"].items()]))

    if figures:
        jobs: list[tuple[str, Callable[[Path], Any]]] = []
        slip = [lib.get(r["id"]) for r in rows2 if r["id"] and r["name"][7:] in "ABCD"
                and len(r["name"]) == 8]
        if slip:
            jobs.append(("SLIP-SL trajectories A-D (Fig. 2.7)",
                         lambda p, s=slip: plot_slipsl(s, p, opts)))
        for r in rows5:
            if r["id"]:
                e = lib.get(r["id"])
                jobs.append((f"{r['name']}", lambda p, e=e: plot_entry(e, p, opts, lib)))
                for sd in _stepdowns(lib, e):
                    jobs.append((f"{r['name']}-stepdown",
                                 lambda p, e=sd: plot_entry(e, p, opts, lib)))
        seen: set[str] = set()
        for r in claims:
            for label, rid in r["runs"].items():
                if rid in seen:
                    continue
                seen.add(rid)
                jobs.append((f"claim {r['key']} ({label})",
                             lambda p, e=lib.get(rid): plot_entry(e, p, opts, lib)))
        parts.append("<h2>Figures</h2>")
        for k, (caption, draw) in enumerate(jobs):
            uri = _img(draw)
            parts.append(f"<figure><img alt='{html.escape(caption)}' src='{uri}'>"
                         f"<figcaption>{html.escape(caption)}</figcaption></figure>")
            if progress:
                progress(k + 1, len(jobs))
    parts.append(_SELF_CHECK + "</body></html>")
    return "\n".join(parts)


def _stepdowns(lib: Library, walk: Any) -> list[Any]:
    """The stored stepping-down gaits that continue a walking gait (reference ones first)."""
    found = [lib.get(s.id) for s in lib.list() if s.kind == "gait" and s.subkind == "stepdown"]
    out = [e for e in found if e.spec.get("from") == walk.id]
    return sorted(out, key=lambda e: not any(t.startswith("reference:") for t in e.tags))[:1]


def write_html(lib: Library, path: Path, **kw: Any) -> Path:
    """Write :func:`build_html` to ``path`` (``.html``; its folder must exist)."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"report file {str(path)!r}: expected a .html file")
    if not path.parent.exists():
        raise InputError(f"report file {str(path)!r}: folder {str(path.parent)!r} does not "
                         "exist")
    text = build_html(lib, **kw)
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise LibraryError(f"cannot write report file {str(path)!r}: {exc.strerror}") from None
    return path


__all__ = ["build_html", "claim_rows", "write_html"]
