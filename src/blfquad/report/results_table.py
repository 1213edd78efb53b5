"""A results table (:class:`~blfquad.studies.outputs.Table`) as HTML, beside the thesis's.

For ``compare`` tables the thesis's row of each controller sits above ours and our numbers are
marked against it, only where our flight covered the thesis's horizon (:func:`not_compared`,
the one rule of which rows are compared).  Every number carries its full-precision value and its
place in the results file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .markup import esc as _E


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)


def _ratio_mark(ours: float, theirs: float) -> tuple[str, str]:
    """(css class, annotation) marking our number against the thesis's."""
    if not (math.isfinite(ours) and math.isfinite(theirs)):
        return "", ""
    if theirs == 0.0:
        d = ours - theirs
        return ("close" if abs(d) < 1e-3 else "worse"), f"Δ{d:+.3g}"
    r = ours / theirs
    cls = "worse" if r > 1.25 else "better" if r < 0.8 else "close"
    return cls, f"×{r:.3g}"


def tolerance(horizon: float) -> float:
    """How far two horizons, s, may differ and still be the same one."""
    return 1e-3 * abs(horizon) + 1e-6


def ended_from_summary(rows, horizon: float) -> dict[str, str]:
    """``{controller: "ended at t = … s (outcome)"}`` from a mission's summary rows (``flown_s``,
    ``outcome``) for the flights that stopped before ``horizon`` s; the fallback for error rows
    that do not say how long their flight lasted."""
    out = {}
    for r in rows:
        flown, name = r.get("flown_s"), r.get("controller")
        if name is None or not _is_num(flown):
            continue
        if float(flown) < horizon - tolerance(horizon):
            out[name] = f"ended at t = {float(flown):.2f} s ({r.get('outcome', 'stopped')})"
    return out


def not_compared(row: dict, horizon: float | None = None, thesis: float | None = None,
                 ended: dict | None = None) -> str:
    """Why our ``row`` is not compared with the thesis's (``""`` when it is).

    A row is compared only if its flight covered the whole horizon and that horizon is the one
    the thesis flew.  Reads the row's ``ended`` (text, ``""`` for a whole flight), ``flown_s`` and
    ``horizon_s``; without them, ``ended`` (controller -> text, e.g. from
    :func:`ended_from_summary`) and ``horizon`` (s) stand in.  ``thesis``: the thesis's horizon,
    s (None: unknown, not checked).
    """
    h_raw = row.get("horizon_s", horizon)
    h = float(h_raw) if h_raw is not None and _is_num(h_raw) else None
    text = row.get("ended")
    if text is None and _is_num(row.get("flown_s")) and h is not None:
        flown = float(row["flown_s"])
        text = f"ended at t = {flown:.2f} s" if flown < h - tolerance(h) else ""
    if text is None:
        text = (ended or {}).get(row.get("controller"), "")
    if text:
        return str(text)
    if thesis is not None and h is not None and abs(h - thesis) > tolerance(thesis):
        return (f"over {h:g} s of the thesis's {thesis:g} s" if h < thesis else
                f"over {h:g} s; the thesis flew {thesis:g} s")
    return ""


def table_html(table, out: Path, thesis: float | None = None, horizon: float | None = None,
               ended: dict | None = None) -> str:
    """A results table as HTML; for ``compare`` tables the thesis's row of each controller sits
    above ours and our numbers are marked against it (×ratio; red worse by > 25 %, green better
    by > 20 %, yellow within that) — only where our flight covered the thesis's horizon
    (:func:`not_compared`); other rows show their numbers uncoloured, with the reason beside the
    controller (``data-compared="no"``).

    Parameters
    ----------
    thesis : float, optional
        The horizon the thesis flew, s.
    horizon : float, optional
        Our run's horizon, s, for rows without ``horizon_s``.
    ended : dict, optional
        Controller -> "ended at …" for rows without ``ended``/``flown_s``.
    """
    from ..analysis.tables import format_cell

    rel = Path(table.csv).relative_to(out).as_posix()
    rows = list(enumerate(table.rows))
    refs = {}
    if table.compare:
        refs = {r["controller"]: r for _, r in rows if r.get("source") == "thesis"}
        order = []
        for ctrl in dict.fromkeys(r["controller"] for _, r in rows):
            mine = [(i, r) for i, r in rows if r["controller"] == ctrl]
            order += [(i, r) for i, r in mine if r.get("source") == "thesis"]
            order += [(i, r) for i, r in mine if r.get("source") != "thesis"]
        rows = order
    why = {i: not_compared(r, horizon, thesis, ended) for i, r in rows
           if refs and r.get("source", "ours") != "thesis"}
    note_col = next((c.key for c in table.columns if c.key == "controller"),
                    table.columns[0].key if table.columns else None)
    h = []
    skipped = [(table.rows[i].get("controller", "?"), w) for i, w in why.items() if w]
    if skipped:
        h.append('<p class="uncompared">Not compared with the thesis (no colour, no ×ratio): '
                 + "; ".join(f"{_E(str(c))} {_E(w)}" for c, w in skipped) + ".</p>")
    # a table whose rows are named by (source, controller) keeps both columns in view
    key2 = " key2" if [c.key for c in table.columns[:2]] == ["source", "controller"] else ""
    h.append(f'<div class="scroll"><table class="results{key2}" data-csv="{_E(rel)}" '
             f'data-table="{_E(table.key)}"><thead><tr>')
    h += [f"<th>{_E(c.header)}</th>" for c in table.columns]
    h.append("</tr></thead><tbody>")
    for i, r in rows:
        src = r.get("source", "ours")
        reason = why.get(i, "")
        attrs = f' data-compared="no" data-note="{_E(reason)}"' if reason else ""
        h.append(f'<tr data-csv-row="{i}" class="{_E(str(src))}"{attrs}>')
        ref = refs.get(r.get("controller")) if src != "thesis" and not reason else None
        for c in table.columns:
            v = r.get(c.key)
            if _is_num(v):
                cls, note, title = ("", "", "")
                if ref is not None and _is_num(ref.get(c.key)):
                    cls, note = _ratio_mark(float(v), float(ref[c.key]))
                    title = f' title="thesis {float(ref[c.key]):g}"' if note else ""
                note_html = f'<span class="ratio">{_E(note)}</span>' if note else ""
                h.append(f'<td class="{_E(("num " + cls).strip())}" data-col="{_E(c.key)}" '
                         f'data-value="{float(v)!r}"{title}><span class="v">'
                         f"{_E(format_cell(v, c.fmt))}</span>{note_html}</td>")
            else:
                note = (f'<span class="note">{_E(reason)}</span>' if reason and c.key == note_col
                        else "")
                h.append(f'<td data-col="{_E(c.key)}"><span class="v">{_E(format_cell(v, c.fmt))}'
                         f"</span>{note}</td>")
        h.append("</tr>")
    h.append("</tbody></table></div>")
    return "".join(h)
