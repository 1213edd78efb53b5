"""Figures the report needs beyond :mod:`blfquad.analysis.plots` and ``mission_plots``.

Same style: :class:`matplotlib.figure.Figure` on the Agg canvas (no display), controllers in the
colours *and* line styles of :data:`blfquad.analysis.plots.STYLES`, axis labels with units.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..analysis.plots import STYLES, as_items, new_figure, save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def plot_joint_torques(runs, *, title: str | None = None, path: str | Path | None = None,
                       dpi: int = 150) -> Figure:
    """Joint torques (N·m) commanded by each run of an Euler–Lagrange study, one panel per joint.

    Parameters
    ----------
    runs : SimResult, mapping label -> SimResult, or sequence of SimResult / (label, SimResult)
    title : str, optional
    path : str or Path, optional
        Save there (PNG by suffix); folders are created.
    dpi : int

    Returns
    -------
    matplotlib.figure.Figure
    """
    items = as_items(runs)
    if not items:
        raise ValueError("plot_joint_torques needs at least one run")
    nu = items[0][1].u.shape[1]
    fig = new_figure(8.0, 2.6 * nu + 0.6)
    axes = fig.subplots(nu, 1, sharex=True, squeeze=False)[:, 0]
    for j, (label, res) in enumerate(items):
        colour, ls = STYLES[j % len(STYLES)]
        for i, ax in enumerate(axes):
            ax.plot(res.t, res.u[:, i], color=colour, linestyle=ls, linewidth=1.2, label=label)
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"torque τ{i + 1} [N m]")
        ax.grid(True, linewidth=0.4, alpha=0.5)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(loc="upper right", fontsize="small")
    if title:
        fig.suptitle(title)
    if path is not None:
        save_figure(fig, path, dpi)
    return fig
