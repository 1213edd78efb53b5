"""The one HTML builder of the report: every section is made of these few pieces, and text is
escaped here and nowhere else.

A piece takes plain text (escaped here) or markup made by another piece (``html=``/``body``,
kept as is).  Attributes are keyword arguments: ``cls`` is ``class``, ``data_csv_row`` is
``data-csv-row``; ``None`` leaves an attribute out.
"""

from __future__ import annotations

import base64
import html as _html
from collections.abc import Iterable
from pathlib import Path


def esc(text) -> str:
    """``text`` (any value, as ``str``) escaped for HTML text and quoted attributes."""
    return _html.escape(str(text))


def attrs(**kw) -> str:
    """`` name="value"`` for each keyword whose value is not None (values escaped)."""
    return "".join(f' {"class" if k == "cls" else k.replace("_", "-")}="{esc(v)}"'
                   for k, v in kw.items() if v is not None)


def el(tag: str, text="", *, html: str | None = None, **kw) -> str:
    """``<tag attrs>text</tag>``; ``html``: markup to place inside instead of ``text``."""
    return f"<{tag}{attrs(**kw)}>{esc(text) if html is None else html}</{tag}>"


def td(text="", *, num: bool = False, html: str | None = None, **kw) -> str:
    """A table cell (``num``: right-aligned figures, class ``num``)."""
    if num:
        kw = {"cls": "num", **kw}
    return el("td", text, html=html, **kw)


def tr(cells: Iterable[str], **kw) -> str:
    """A table row of cells made by :func:`td`."""
    return el("tr", html="".join(cells), **kw)


def table(header: Iterable[str], rows: Iterable[str], *, scroll: bool = True,
          cls: str = "results", **kw) -> str:
    """A results table: ``header`` the column titles (text), ``rows`` made by :func:`tr`; in a
    horizontally scrolling box unless ``scroll`` is False."""
    head = "<thead>" + tr(el("th", h) for h in header) + "</thead>"
    out = el("table", html=head + "<tbody>" + "".join(rows) + "</tbody>", cls=cls, **kw)
    return el("div", html=out, cls="scroll") if scroll else out


def section(sid: str, title: str, body: str, *, head: str = "") -> str:
    """A report section: ``<section id=sid>`` with its ``<h2>`` title, then ``body`` (markup);
    ``head``: markup before the title (a ``<style>`` block)."""
    return el("section", html=head + el("h2", title) + body, id=sid)


def figure(caption: str, src: str, name: str) -> str:
    """An embedded figure with its caption and file name."""
    return ('<figure><img class="figure"' + attrs(alt=caption, src=src) + ">"
            + el("figcaption", html=f"{esc(caption)} (<code>{esc(name)}</code>)") + "</figure>")


#: the badge class of each verdict status (report/html.py's CSS)
BADGE = {"holds": "b-holds", "does not hold": "b-fails", "partly": "b-partly",
         "not tested": "b-untested"}


def verdict_item(v, *, source: str | None = None, extra: str = "", **kw) -> str:
    """A claim's list item: its badge, the claim, its evidence (`` — source`` when given) and
    ``extra`` markup after it."""
    src = v.source if source is None else source
    return el("li", html=(el("span", v.status, cls=f"badge {BADGE.get(v.status, '')}")
                          + esc(v.claim) + "<br>"
                          + el("span", html=esc(v.evidence) + (" — " + esc(src) if src else ""),
                               cls="evidence") + extra), **kw)


def png_uri(path: str | Path) -> str:
    """A PNG file as a ``data:`` URI (the page embeds its figures)."""
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")
