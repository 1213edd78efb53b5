"""Result tables: terminal formatting and atomic CSV / JSON files.

A table is a list of rows (dicts) and a list of :class:`Column` saying which keys to show, with
what header and number format.  :func:`format_table` lays a table out at its natural width;
:func:`render_table` fits it into a terminal of a given width (headers wrap, text cells wrap,
columns of low priority are left out and named — the files keep every column) and
:func:`wrap_text` wraps a long line with a hanging indent.  Files are written atomically: to a
temporary file in the target folder, then :func:`os.replace` onto the final name, so a reader
never sees half a file and an interrupted run never leaves a truncated one.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..atomic import atomic_write_text


@dataclass(frozen=True)
class Column:
    """One table column.

    Parameters
    ----------
    key : str
        Row key.
    header : str
        Heading (include the unit, e.g. ``"RMS [rad]"``).
    fmt : str
        ``format`` spec for numbers (e.g. ``".4f"``); other values are shown with ``str``.
    """

    key: str
    header: str
    fmt: str = ".4g"


def format_cell(value: Any, fmt: str) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if isinstance(value, float) and math.isnan(value):
            return "-"
        return format(value, fmt)
    return "" if value is None else str(value)


def format_table(rows: Sequence[dict], columns: Sequence[Column], title: str | None = None) -> str:
    """Fixed-width text table for the terminal (numbers right-aligned, text left-aligned).

    Examples
    --------
    >>> print(format_table([{"c": "blf", "rms": 0.01234}], [Column("c", "ctrl"),
    ...                    Column("rms", "RMS [rad]", ".3f")]))
    ctrl  RMS [rad]
    ----  ---------
    blf       0.012
    """
    cells = [[format_cell(r.get(c.key), c.fmt) for c in columns] for r in rows]
    numeric = [bool(rows) and all(isinstance(r.get(c.key), (int, float))
                                  and not isinstance(r.get(c.key), bool) for r in rows)
               for c in columns]
    widths = [max([len(c.header)] + [len(row[j]) for row in cells]) for j, c in enumerate(columns)]

    def line(vals):
        parts = [v.rjust(w) if num else v.ljust(w) for v, w, num in zip(vals, widths, numeric)]
        return "  ".join(parts).rstrip()

    out = []
    if title:
        out.append(title)
    out.append(line([c.header for c in columns]))
    out.append("  ".join("-" * w for w in widths))
    out.extend(line(row) for row in cells)
    return "\n".join(out)


def terminal_width(default: int = 80) -> int:
    """Columns of the terminal (``COLUMNS`` first, then the terminal itself, else ``default``)."""
    import shutil

    return max(20, shutil.get_terminal_size((default, 24)).columns)


def _console(width: int, colour: bool):
    from rich.console import Console

    return Console(file=io.StringIO(), width=width, force_terminal=colour,
                   color_system="standard" if colour else None, no_color=not colour,
                   highlight=False, emoji=False, markup=False, soft_wrap=False,
                   legacy_windows=False)


def _render(console) -> str:
    text = console.file.getvalue()
    return "\n".join(line.rstrip() for line in text.rstrip("\n").split("\n"))


def wrap_text(text: str, width: int, indent: int = 2, hang: int = 4, style: str | None = None,
              lead: str = "", lead_style: str | None = None, colour: bool = False) -> str:
    """``lead`` + ``text`` wrapped at ``width`` columns: the first line indented by ``indent``
    spaces, the following ones by ``indent + hang``; words longer than a line are folded.

    Examples
    --------
    >>> print(wrap_text("one two three four five six", 16, indent=0, hang=2))
    one two three
      four five six
    """
    from rich.padding import Padding
    from rich.text import Text

    body = Text()
    if lead:
        body.append(lead, style=lead_style)
    body.append(text, style=style)
    inner = max(8, width - indent - hang)
    con = _console(inner + hang, colour)
    # hanging indent: wrap at the inner width, then indent every line after the first
    lines = body.wrap(con, inner, overflow="fold")
    out = _console(width, colour)
    for i, line in enumerate(lines):
        out.print(Padding(line, (0, 0, 0, indent + (hang if i else 0))), crop=True)
    return _render(out)


def _natural(rows: Sequence[dict], col: Column) -> tuple[int, int, bool]:
    """(narrowest width a column can take, its natural width, numeric?) in characters."""
    cells = [format_cell(r.get(col.key), col.fmt) for r in rows]
    numeric = bool(rows) and all(isinstance(r.get(col.key), (int, float))
                                 and not isinstance(r.get(col.key), bool) for r in rows)
    words = [len(w) for w in col.header.split()] or [0]
    if numeric:
        least = max([max(words)] + [len(c) for c in cells])
    else:
        longest = max([max(words)] + [max([len(w) for w in c.split()] or [0]) for c in cells])
        natural = max([len(col.header)] + [len(c) for c in cells])
        # text narrower than 12 columns reads badly: rather leave the column out
        least = min(natural, max(min(longest, 24), 12))
    natural = max([len(col.header)] + [len(c) for c in cells])
    return least, natural, numeric


def fit_columns(rows: Sequence[dict], columns: Sequence[Column], width: int,
                priority: Sequence[str] = (), gap: int = 2) -> tuple[list[Column], list[Column]]:
    """Which columns fit in ``width`` characters: (kept, in table order; left out).

    Columns are taken in priority order — the keys of ``priority`` first, then the others left
    to right — while their narrowest layout (headers and text wrapped at spaces, numbers whole)
    still fits; the first column is always kept.

    Examples
    --------
    >>> cols = [Column("a", "alpha"), Column("b", "beta"), Column("c", "gamma")]
    >>> kept, dropped = fit_columns([{"a": 1, "b": 2, "c": 3}], cols, 12, priority=["c"])
    >>> [c.key for c in kept], [c.key for c in dropped]
    (['a', 'c'], ['b'])
    """
    order = [c for k in priority for c in columns if c.key == k]
    order += [c for c in columns if c not in order]
    if columns:
        order.remove(columns[0])
        order.insert(0, columns[0])
    used, kept = 0, list[Column]()
    for c in order:
        least = _natural(rows, c)[0]
        need = least + (gap if kept else 0)
        if kept and used + need > width:
            continue
        kept.append(c)
        used += need
    return [c for c in columns if c in kept], [c for c in columns if c not in kept]


def _wrap_cell(text: str, width: int) -> list[str]:
    import textwrap

    if len(text) <= width:
        return [text]
    return textwrap.wrap(text, width, break_long_words=True, break_on_hyphens=False) or [""]


def _styled(line: str, style: str | None, colour: bool) -> str:
    if not (colour and style):
        return line
    from rich.text import Text

    con = _console(len(line) + 1, True)
    con.print(Text(line, style=style), end="")
    return con.file.getvalue()


def render_table(rows: Sequence[dict], columns: Sequence[Column], width: int,
                 title: str | None = None, priority: Sequence[str] = (),
                 where: str | None = None, colour: bool = False,
                 row_style: Any = None) -> str:
    """A table laid out for a terminal ``width`` characters wide (no line longer).

    Headers and text cells wrap at spaces; columns that do not fit even so are left out in
    reverse ``priority`` (see :func:`fit_columns`) and named under the table, with ``where``
    (e.g. the CSV file that keeps them).  Spare width goes to the kept columns in priority
    order, up to their natural width.  ``row_style(row) -> str | None`` may colour rows (rich
    style names, e.g. ``"red"``; only with ``colour``).

    Examples
    --------
    >>> rows = [{"c": "blf", "rms": 0.01234, "peak": 0.1, "note": "ended early at 3 s"}]
    >>> cols = [Column("c", "ctrl"), Column("rms", "RMS [rad]", ".3f"),
    ...         Column("peak", "peak [rad]", ".3f"), Column("note", "note")]
    >>> print(render_table(rows, cols, 26, where="x.csv"))
                          peak
    ctrl  RMS [rad]      [rad]
    ----  ---------  ---------
    blf       0.012      0.100
    (not shown here: note —
      see x.csv)
    >>> print(render_table(rows, cols, 34))
              RMS   peak
    ctrl    [rad]  [rad]  note
    ----  -------  -----  ------------
    blf     0.012  0.100  ended early
                          at 3 s
    """
    gap = 2
    kept, dropped = fit_columns(rows, columns, width, priority, gap)
    info = {c.key: _natural(rows, c) for c in kept}
    widths = {c.key: info[c.key][0] for c in kept}
    spare = width - sum(widths.values()) - gap * (len(kept) - 1)
    order = [c for k in priority for c in kept if c.key == k]
    order = [kept[0]] + [c for c in order if c is not kept[0]] + [c for c in kept
                                                                  if c not in order]
    for c in order:
        if spare <= 0:
            break
        grow = min(spare, info[c.key][1] - widths[c.key])
        widths[c.key] += grow
        spare -= grow

    def block(cells: list[list[str]], bottom: bool) -> list[str]:
        height = max(len(x) for x in cells)
        lines = []
        for i in range(height):
            vals = []
            for c, x in zip(kept, cells):
                pad = height - len(x) if bottom else 0
                v = x[i - pad] if 0 <= i - pad < len(x) else ""
                w = widths[c.key]
                vals.append(v.rjust(w) if info[c.key][2] else v.ljust(w))
            lines.append((" " * gap).join(vals).rstrip())
        return lines

    out = []
    if title:
        out.append(wrap_text(title, width, indent=0, hang=2, colour=colour,
                             style="bold" if colour else None))
    out += block([_wrap_cell(c.header, widths[c.key]) for c in kept], bottom=True)
    out.append((" " * gap).join("-" * widths[c.key] for c in kept))
    for r in rows:
        style = row_style(r) if (colour and row_style is not None) else None
        cells = [_wrap_cell(format_cell(r.get(c.key), c.fmt), widths[c.key]) for c in kept]
        out += [_styled(line, style, colour) for line in block(cells, bottom=False)]
    if dropped:
        names = ", ".join(c.header for c in dropped)
        out.append(wrap_text(f"(not shown here: {names}" + (f" — see {where})" if where
                                                             else ")"),
                             width, indent=0, hang=2, colour=colour,
                             style="dim" if colour else None))
    return "\n".join(out)


def atomic_write_file(path: Path, text: str) -> Path:
    return atomic_write_text(path, text)


def write_csv(path: str | Path, rows: Sequence[dict],
              columns: Sequence[Column] | None = None) -> Path:
    """Write rows as CSV (headers: the column keys), atomically; returns the path.

    Numbers are written with full precision (``repr``), not the display format.
    """
    keys = [c.key for c in columns] if columns is not None else (list(rows[0]) if rows else [])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if r.get(k) is None else r.get(k) for k in keys])
    return atomic_write_file(Path(path), buf.getvalue())


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return _jsonable(obj.tolist())
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically (NaN -> null, ±inf -> "inf"/"-inf")."""
    text = json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n"
    return atomic_write_file(Path(path), text)
