"""What a campaign says: failure rates with confidence intervals, worst cases, figures.

Per controller, :func:`summarize` counts the flights that broke a bound, touched an obstacle,
missed a drop target, diverged (or produced a non-finite command), started infeasibly or raised,
and gives each rate a Wilson score interval (:func:`wilson_interval`), which stays inside
[0, 1] and keeps its coverage for rates near 0 or 1 and small counts, where the normal
approximation fails.  The worst cases are the flights with the largest peak ``|e|``/bound ratio,
with the seed to replay each (``blfquad replay``).  :func:`write_figures` draws the violation
rate against the heaviest payload's mass and against the mean wind speed (binned, with Wilson
intervals) and the distributions of the peak ratios.
"""

from __future__ import annotations

import math
from pathlib import Path
from statistics import NormalDist
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from ..analysis.plots import STYLES, new_figure, save_figure
from ..atomic import make_folder
from .flight import AXES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Rates reported, as (row column, label).
RATES = (("bound_violated", "bound violated"), ("collided", "collided"),
         ("drop_missed", "missed drop"), ("failed", "diverged / error"),
         ("infeasible_start", "infeasible start"))


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Parameters
    ----------
    k : int
        Successes (here: flights with the event), ``0 <= k <= n``.
    n : int
        Trials (flights).
    confidence : float
        Two-sided confidence level, in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper limit; ``(0, 1)`` for ``n = 0`` (nothing is known).

    Notes
    -----
    With ``p = k/n`` and ``z`` the standard normal quantile of ``1 - (1 - confidence)/2``::

        centre = (p + z²/(2n)) / (1 + z²/n)
        half   = z / (1 + z²/n) · sqrt(p(1 - p)/n + z²/(4n²))

    (Wilson 1927; Newcombe 1998, method 3).

    Examples
    --------
    >>> lo, hi = wilson_interval(81, 263)
    >>> round(lo, 4), round(hi, 4)
    (0.2553, 0.3662)
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return 0.0, 1.0
    z = NormalDist().inv_cdf(1.0 - (1.0 - confidence) / 2.0)
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    # at k = 0 (k = n) the lower (upper) limit is exactly 0 (1); rounding must not move it inside
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _col(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def summarize(table: pa.Table, controllers=None, worst_cases: int = 5,
              confidence: float = 0.95, replay_source: str | None = None) -> dict:
    """Per-controller rates with Wilson intervals and the worst cases.

    Parameters
    ----------
    table : pyarrow.Table
        Campaign rows (:func:`~blfquad.campaigns.runner.run_campaign`).
    controllers : sequence of str, optional
        Order of the controllers (default: order of appearance).
    worst_cases : int
        Flights listed per controller, largest peak ratio first.
    confidence : float
    replay_source : str, optional
        Results folder or campaign to name in the replay commands.

    Returns
    -------
    dict
        ``{"confidence", "controllers": {name: {"flights", "outcomes": {kind: count},
        <rate>: {"count", "rate", "low", "high"}, "peak_ratio": {"median", "p95", "max"},
        "worst": [row dicts with "replay"]}}}``.
    """
    ctrl = _col(table, "controller").astype(str)
    names = list(controllers) if controllers is not None else list(dict.fromkeys(ctrl.tolist()))
    out: dict[str, Any] = {"confidence": confidence, "flights": int(table.num_rows),
                           "controllers": {}}
    ratio_all = _col(table, "max_peak_ratio").astype(float)
    for name in names:
        sel = ctrl == name
        n = int(sel.sum())
        entry: dict[str, Any] = {"flights": n}
        kinds, counts = np.unique(_col(table, "outcome").astype(str)[sel], return_counts=True)
        entry["outcomes"] = {k: int(c) for k, c in zip(kinds, counts)}
        for colname, _ in RATES:
            k = int(_col(table, colname)[sel].astype(bool).sum())
            lo, hi = wilson_interval(k, n, confidence)
            entry[colname] = dict(count=k, rate=k / n if n else math.nan, low=lo, high=hi)
        anyfail = np.zeros(n, bool)
        for colname in ("bound_violated", "collided", "drop_missed", "failed"):
            anyfail |= _col(table, colname)[sel].astype(bool)
        k = int(anyfail.sum())
        lo, hi = wilson_interval(k, n, confidence)
        entry["any_failure"] = dict(count=k, rate=k / n if n else math.nan, low=lo, high=hi)
        ratios = ratio_all[sel]
        finite = ratios[np.isfinite(ratios)]
        entry["peak_ratio"] = dict(
            median=float(np.median(finite)) if finite.size else math.nan,
            p95=float(np.quantile(finite, 0.95)) if finite.size else math.nan,
            max=float(finite.max()) if finite.size else math.nan)
        idx = np.flatnonzero(sel)
        key = np.where(np.isfinite(ratios), ratios, -np.inf)
        order = idx[np.argsort(-key, kind="stable")][:worst_cases]
        worst = []
        inputs = [c for c in table.column_names if c.startswith("input.")] + [
            "payload_mass_max_kg", "wind_speed_mps"]
        for i in order:
            row = {c: table.column(c)[int(i)].as_py() for c in
                   ["run", "seed", "outcome", "max_peak_ratio", "min_clearance_m", "message",
                    *inputs]}
            if replay_source:
                row["replay"] = (f"blfquad replay {replay_source} --seed {row['seed']} "
                                 f"--controller {name}")
            worst.append(row)
        entry["worst"] = worst
        out["controllers"][name] = entry
    return out


def _pct(r: dict) -> str:
    if r["rate"] != r["rate"]:
        return "n/a"
    return f"{100 * r['rate']:5.1f} % [{100 * r['low']:4.1f}, {100 * r['high']:5.1f}]"


def format_summary(summary: dict) -> str:
    """The summary as terminal text: a rate table, then the worst cases per controller."""
    from ..analysis.tables import Column, format_table

    conf = int(round(100 * summary["confidence"]))
    rows = []
    for name, e in summary["controllers"].items():
        row = dict(controller=name, flights=e["flights"])
        for colname, _ in RATES + (("any_failure", ""),):
            row[colname] = _pct(e[colname])
        row["median"] = e["peak_ratio"]["median"]
        row["p95"] = e["peak_ratio"]["p95"]
        rows.append(row)
    cols = [Column("controller", "controller"), Column("flights", "flights")]
    cols += [Column(c, f"{label} ({conf} % CI)") for c, label in RATES]
    cols += [Column("any_failure", f"any of the first four ({conf} % CI)"),
             Column("median", "median peak/bound", ".3f"), Column("p95", "p95 peak/bound", ".3f")]
    lines = [format_table(rows, cols, title=f"per-controller rates over {summary['flights']} "
                          f"flights, Wilson {conf} % intervals")]
    for name, e in summary["controllers"].items():
        if not e["worst"]:
            continue
        lines.append("")
        lines.append(f"worst {len(e['worst'])} flights of {name} (largest peak |e|/bound):")
        for w in e["worst"]:
            lines.append(f"  run {w['run']:>6}  seed {w['seed']}  peak/bound "
                         f"{w['max_peak_ratio']:.3g}  {w['outcome']}: {w['message']}")
            if "replay" in w:
                lines.append(f"      {w['replay']}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
def plot_rate_against(table: pa.Table, column: str, *, label: str, bins: int = 6,
                      event: str = "bound_violated", controllers=None,
                      confidence: float = 0.95) -> Figure:
    """Rate of ``event`` against the input ``column``, binned, per controller.

    Parameters
    ----------
    table : pyarrow.Table
    column : str
        An input column (e.g. ``"payload_mass_max_kg"``).
    label : str
        x-axis label with unit.
    bins : int
        Equal-width bins over the column's range (empty bins are left out).
    event : str
        Boolean column whose rate is drawn.

    Returns
    -------
    matplotlib.figure.Figure
        Points at the bin centres with Wilson intervals as error bars.
    """
    x = _col(table, column).astype(float)
    y = _col(table, event).astype(bool)
    ctrl = _col(table, "controller").astype(str)
    names = list(controllers or dict.fromkeys(ctrl.tolist()))
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot()
    lo, hi = (float(np.nanmin(x)), float(np.nanmax(x))) if x.size else (0.0, 1.0)
    if hi <= lo:
        hi = lo + 1e-9
    edges = np.linspace(lo, hi, bins + 1)
    width = edges[1] - edges[0]
    for j, name in enumerate(names):
        colour, ls = STYLES[j % len(STYLES)]
        sel = ctrl == name
        idx = np.clip(np.searchsorted(edges, x[sel], side="right") - 1, 0, bins - 1)
        cx, cy, el, eh = [], [], [], []
        for b in range(bins):
            inb = idx == b
            n = int(inb.sum())
            if n == 0:
                continue
            k = int(y[sel][inb].sum())
            w_lo, w_hi = wilson_interval(k, n, confidence)
            # small offsets keep overlapping controllers' bars apart
            cx.append(edges[b] + width * (0.5 + 0.06 * (j - (len(names) - 1) / 2)))
            cy.append(k / n)
            el.append(max(0.0, k / n - w_lo))  # rounding can make these -1e-17
            eh.append(max(0.0, w_hi - k / n))
        ax.errorbar(cx, cy, yerr=[el, eh], color=colour, linestyle=ls, marker="os^Dv*"[j % 6],
                    capsize=3, label=name, linewidth=1.4)
    ax.set_xlabel(label)
    ax.set_ylabel(f"{event.replace('_', ' ')} rate")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"{event.replace('_', ' ')} rate against {label.split(' [')[0]} "
                 f"({int(round(100 * confidence))} % Wilson intervals)", fontsize="medium")
    return fig


def plot_peak_ratios(table: pa.Table, controllers=None) -> Figure:
    """Distributions (empirical CDFs) of the peak ``|e|``/bound ratios, overall and per axis.

    A ratio of 1 (dotted line) is the bound; the x axis is logarithmic because diverging flights
    reach ratios of thousands.
    """
    from matplotlib.ticker import LogLocator, NullFormatter

    ctrl = _col(table, "controller").astype(str)
    names = list(controllers or dict.fromkeys(ctrl.tolist()))
    # margins fixed in inches: the constrained layout measured every label at each save, half
    # of the figure's drawing time
    width, height = 10.0, 5.6
    fig = new_figure(width, height, layout=None)
    fig.subplots_adjust(left=0.75 / width, right=1 - 0.15 / width, bottom=0.7 / height,
                        top=1 - 0.35 / height, wspace=0.3, hspace=0.35)
    axes = fig.subplots(2, 4, squeeze=False).ravel()
    panels = [("max_peak_ratio", "largest of the six")] + [(f"peak_ratio.{a}", a) for a in AXES]
    for ax, (colname, title) in zip(axes, panels):
        vals = _col(table, colname).astype(float)
        for j, name in enumerate(names):
            colour, ls = STYLES[j % len(STYLES)]
            v = np.sort(vals[(ctrl == name) & np.isfinite(vals)])
            v = np.maximum(v, 1e-4)
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=colour,
                        linestyle=ls, label=name, linewidth=1.4)
        ax.axvline(1.0, color="black", linestyle=(0, (2, 2)), linewidth=1.0)
        ax.set_xscale("log")
        # at least 0.1 to 1, so that two decades are labelled (no crowded minor labels), and
        # unlabelled minor ticks at 2 and 5 of each decade
        ax.set_xlim(left=min(ax.get_xlim()[0], 0.1))
        ax.xaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(title, fontsize="medium")
        ax.set_ylim(0, 1.02)
        ax.grid(True, linewidth=0.4, alpha=0.5)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    axes[0].set_ylabel("fraction of flights ≤ x")
    axes[4].set_ylabel("fraction of flights ≤ x")
    axes[0].legend(loc="lower right", fontsize="small")
    fig.supxlabel("peak |e| / bound (1 = the bound)")
    return fig


def write_figures(table: pa.Table, out_dir: str | Path, controllers=None, bins: int = 6,
                  dpi: int = 130) -> list[Path]:
    """The campaign's figures as PNG files in ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    make_folder(out_dir)
    figs = {
        "violation_vs_payload_mass.png": plot_rate_against(
            table, "payload_mass_max_kg", label="heaviest payload carried [kg]", bins=bins,
            controllers=controllers),
        "violation_vs_wind_speed.png": plot_rate_against(
            table, "wind_speed_mps", label="mean wind speed [m/s]", bins=bins,
            controllers=controllers),
        "peak_ratio_distribution.png": plot_peak_ratios(table, controllers),
    }
    return [save_figure(fig, out_dir / name, dpi) for name, fig in figs.items()]
