"""Result tables: terminal formatting and atomic CSV / JSON files.

A table is a list of rows (dicts) and a list of :class:`Column` saying which keys to show, with
what header and number format.  Files are written atomically: to a temporary file in the target
folder, then :func:`os.replace` onto the final name, so a reader never sees half a file and an
interrupted run never leaves a truncated one.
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
