"""Figures of tracking errors against their bounds (matplotlib, no display needed).

Figures are built on :class:`matplotlib.figure.Figure` directly (Agg canvas), never through
``pyplot``, so the library neither needs a display nor changes the user's backend.  Each run is
drawn with its own colour *and* line style so the figure reads in greyscale; bounds are thin
black dotted lines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..atomic import atomic_write
from ..sim.result import SimResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: (colour, line style) per run, in order; distinct in colour and in greyscale.
STYLES = (
    ("#1b9e77", "-"),  # green, solid
    ("#d62728", "--"),  # red, dashed
    ("#1f4e9e", "-."),  # blue, dash-dot
    ("#e6a000", (0, (6, 2, 1, 2, 1, 2))),  # amber, dash-dot-dot
    ("#7b3294", (0, (1, 1.5))),  # purple, dotted
    ("#555555", (0, (10, 3))),  # grey, long dash
)
BOUND_STYLE = dict(color="black", linestyle=(0, (2, 2)), linewidth=1.0)


def style_of(j: int) -> tuple[str, object]:
    """The (colour, line style) of the ``j``-th run: :data:`STYLES` in order, then every colour
    with the next line style, so that no two of the first 36 runs share both."""
    n = len(STYLES)
    return STYLES[j % n][0], STYLES[(j + j // n) % n][1]


#: Height of one legend row above the panels, inches.
LEGEND_ROW = 0.24


def legend_ncol(entries: int) -> int:
    """Columns of a legend of ``entries`` entries: one row for up to four, else three."""
    return max(1, int(entries)) if entries <= 4 else 3


def legend_rows(entries: int) -> int:
    """Rows a legend of ``entries`` entries takes in :func:`legend_ncol` columns."""
    return -(-max(int(entries), 0) // legend_ncol(entries))


def legend_above(fig, axes, rows: int) -> None:
    """The legend of the entries drawn in ``axes`` (deduplicated by label) between the title and
    the first panel, in the ``rows`` × :data:`LEGEND_ROW` inches :func:`stacked_axes` left for
    it (``top_extra``): it covers no data, bound or tick label."""
    handles, labels, seen = [], [], set()
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
    if not handles:
        return
    height = fig.get_figheight()
    fig.legend(handles, labels, loc="upper center", ncol=legend_ncol(len(handles)),
               fontsize="small",
               frameon=False, bbox_to_anchor=(0.5, 1 - 0.42 / height),
               borderaxespad=0.0, handlelength=3.0)


def new_figure(width: float, height: float,
               layout: Literal["constrained", "tight"] | None = "constrained") -> Figure:
    """An empty figure of ``width`` x ``height`` inches on the Agg canvas (no display, the
    user's backend untouched), laid out ``layout``.

    matplotlib is imported here, on the first figure, not with the module: the flights,
    campaign workers and commands that draw nothing do not pay its import (0.3-0.6 s)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def stacked_axes(n: int, panel_height: float, width: float = 8.0, top_extra: float = 0.0):
    """A figure of ``n`` panels stacked over a shared time axis, ``panel_height`` inches each,
    room for a title, y labels and the time label: ``(figure, axes of shape (n,))``;
    ``top_extra`` inches more between the title and the first panel (a legend's rows,
    :func:`legend_above`).

    Margins are fixed in inches: the constrained layout computed them from the drawn labels at
    every save, a third of the drawing time of ``blfquad reproduce``'s figures."""
    height = panel_height * n + 0.6 + top_extra
    fig = new_figure(width, height, layout=None)
    fig.subplots_adjust(left=0.85 / width, right=1 - 0.15 / width, bottom=0.5 / height,
                        top=1 - (0.55 + top_extra) / height,
                        hspace=0.3 / (panel_height - 0.3))
    return fig, fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]


#: zlib's level for our PNG files (Pillow's default is 6).  The same pixels either way; the 33
#: figures of a ``blfquad reproduce`` encoded in 1.31-1.39 s of CPU at 3 against 2.03-2.56 s at
#: 6 (an eighth of a one-process reproduce), into 7.3 MB instead of 6.8 MB (1 was no faster).
PNG_COMPRESS_LEVEL = 3


def save_figure(fig: Figure, path: str | Path, dpi: int = 150, **savefig) -> Path:
    """Write ``fig`` as a PNG file at ``path`` atomically (a reader never finds half a figure,
    an interrupted run leaves the previous one); ``savefig``: more of matplotlib's options
    (``pil_kwargs`` default: zlib level :data:`PNG_COMPRESS_LEVEL`)."""
    savefig.setdefault("pil_kwargs", {"compress_level": PNG_COMPRESS_LEVEL})
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=dpi, format="png",
                                                             **savefig))


def as_items(runs) -> list[tuple[str, SimResult]]:
    if isinstance(runs, SimResult):
        return [(runs.controller, runs)]
    if isinstance(runs, Mapping):
        return list(runs.items())
    items = []
    for r in runs:
        items.append(r if isinstance(r, tuple) else (r.controller, r))
    return items


def plot_errors(runs, *, names: Sequence[str] | None = None, unit: str = "rad",
                scale: float = 1.0, bounds=None, title: str | None = None,
                components: Sequence[int] | None = None, path: str | Path | None = None,
                dpi: int = 150, styles: Sequence[tuple[str, object]] | None = None,
                clip: float | None = None, linewidth: float | None = None) -> Figure:
    """Tracking error of each run against time, one panel per error component.

    Parameters
    ----------
    runs : SimResult, mapping label -> SimResult, or sequence of SimResult / (label, SimResult)
        The runs to compare (labels default to the controller names).
    names : sequence of str, optional
        Component names for the y labels (default ``e[i]``).
    unit : str
        Unit of the (scaled) error, for the axis label.
    scale : float
        Display factor (e.g. ``np.degrees(1)``).
    bounds : (lower, upper), optional
        Bounds to draw, each broadcast to the components; default the first run's monitored
        bounds.  Infinite bounds are not drawn.
    title : str, optional
    components : sequence of int, optional
        Which components to draw (default all).
    path : str or Path, optional
        Save as PNG (or the suffix's format) there; folders are created.
    dpi : int
    styles : sequence of (colour, line style), optional
        One per run (default :func:`style_of`).
    clip : float, optional
        Show each panel's y axis only to ``clip`` × its largest finite bound; a panel whose
        traces go beyond says so, with each clipped run's range (the traces are not altered).
    linewidth : float, optional
        Line width of every run (default 1.6 for the first, 1.3 for the others).

    The legend sits above the panels (it covers no data); the first run is drawn on top.

    Returns
    -------
    matplotlib.figure.Figure
    """
    items = as_items(runs)
    if not items:
        raise ValueError("plot_errors needs at least one run")
    ne = items[0][1].e.shape[1]
    idx = list(range(ne)) if components is None else [int(i) for i in components]
    names = [f"e[{i}]" for i in range(ne)] if names is None else list(names)
    if len(names) != ne:
        raise ValueError(f"names must have {ne} entries, got {len(names)}")
    if bounds is None:
        lo, hi = items[0][1].error_lower, items[0][1].error_upper
    else:
        lo, hi = (np.broadcast_to(np.asarray(b, float), (ne,)) for b in bounds)
    if styles is not None and len(styles) != len(items):
        raise ValueError(f"styles must have one entry per run ({len(items)}), got {len(styles)}")
    funnels = sum(getattr(r, "bounds_t", None) is not None and r.n > 0 for _, r in items)
    bounded = any(np.isfinite(lo[i]) or np.isfinite(hi[i]) for i in idx)
    rows = legend_rows(len(items) + funnels + int(bounded))
    fig, axes = stacked_axes(len(idx), 2.6, top_extra=rows * LEGEND_ROW)
    for ax, i in zip(axes, idx):
        for j, (label, res) in enumerate(items):
            colour, ls = style_of(j) if styles is None else styles[j]
            lw = linewidth or (1.6 if j == 0 else 1.3)
            ax.plot(res.t, res.e[:, i] * scale, color=colour, linestyle=ls, linewidth=lw,
                    label=label, zorder=2 + len(items) - j)
            tv = getattr(res, "bounds_t", None)
            if tv is not None and res.n:  # a funnel law's own k(t), in its colour
                ax.plot(res.t, tv[1][:, i] * scale, color=colour, linestyle=":", linewidth=1.0,
                        label=f"{label} k(t)")
                ax.plot(res.t, tv[0][:, i] * scale, color=colour, linestyle=":", linewidth=1.0)
        drew = False
        for b in (lo[i], hi[i]):
            if np.isfinite(b):
                ax.axhline(b * scale, label=None if drew else "bound", **BOUND_STYLE)
                drew = True
        ax.axhline(0.0, color="0.75", linewidth=0.6, zorder=0)
        ax.set_ylabel(f"{names[i]} error [{unit}]")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        finite = [abs(b) for b in (lo[i], hi[i]) if np.isfinite(b)]
        if clip is not None and finite:
            _clip_panel(ax, items, i, scale, float(clip) * max(finite) * scale, unit)
    axes[-1].set_xlabel("time [s]")
    legend_above(fig, axes, rows)
    if title:
        fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top")
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def _clip_panel(ax, items, i: int, scale: float, lim: float, unit: str) -> None:
    """Limit ``ax`` to ``±lim`` (display units) and, if a trace goes beyond, name each such
    run's range in the panel's corner."""
    beyond = []
    for label, res in items:
        v = res.e[:, i] * scale
        v = v[np.isfinite(v)]
        if v.size and (v.min() < -lim or v.max() > lim):
            beyond.append(f"{label} {v.min():.0f} to {v.max():.0f}")
    ax.set_ylim(-1.05 * lim, 1.05 * lim)
    if beyond:  # above the panel, where no trace covers it
        ax.set_title(f"axis clipped at ±{lim:.3g} {unit}; range: " + ", ".join(beyond),
                     fontsize="x-small", loc="left", pad=2)
