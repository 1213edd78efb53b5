"""The thesis's future work, compared (issue #16): ``blfquad reproduce --future-work``.

The thesis closes with three open problems, built in this library as controllers: time-varying
(funnel) bounds (``rsb-funnel``, ``fsblf-funnel``; ``docs/funnel.md``), an adaptive switching
gain for unknown uncertainty bounds (``rsb-adaptive``, ``fsblf-adaptive``; ``docs/adaptive.md``)
and a saturation-aware law (``rsb-aw``, ``fsblf-aw``; ``docs/actuator_limits.md``).  This module
compares them with the thesis's law (``rsb``; on the tray ``fsblf``), SMC and geometric through
the generic comparison of :mod:`blfquad.thesis.baselines` (the same sampled runs for every
controller, one control rate per mission, completion and bound-keeping rates with Wilson
intervals, RMS, saturation time, compute per step), on the packaged campaigns
``campaigns/data/future_*.toml``:

``future_pipe``, ``future_ring``
    the pipe and ring campaigns' randomisation (payload mass and COM, wind, gust, start errors,
    position noise, the same seeds), every funnel law on the stated schedule (exponential
    ``σ0 = 2 → 1`` at 0.5 1/s on the position bounds; the file says why);
``future_pipe_nostart``
    ``future_pipe`` with its start errors held at 0: with the pipe campaign's start errors
    every BLF leaves its attitude bound within 0.4 s (README), which would hide any difference
    between the variants;
``future_tray``
    the chapter-4 tray mission in its own reading (onboard, 600 Hz), with the ``fsblf`` family
    (:data:`TRAY_CONTROLLERS`);
``future_infeasible``
    the pipe campaign with the altitude start error drawn up to 1.5 k_z (lateral and yaw start
    errors held at 0): :func:`feasibility_stats` counts the runs the static ``rsb`` is refused
    as *infeasible start* and, of those, how many ``rsb-funnel`` flies, how far, and inside
    its ``k(t)``.

Since a comparison flies one controller list on every mission, the tray campaign is flown
by its own comparison (:data:`FUTURE_TRAY`) into the sub-folder ``tray`` of the results, and
both are shown in one section (:func:`blfquad.report.sections.future_work_html`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import pyarrow as pa

from ..report.sections import rate_text
from .baselines import (
    ComparisonResult,
    ComparisonSpec,
    column,
    completed_mask,
    load_comparison,
    rate_stats,
    run_comparison,
)

#: The controllers of the waypoint missions (pipe, ring, infeasible start).
CONTROLLERS = ("rsb", "rsb-funnel", "rsb-adaptive", "rsb-aw", "smc", "geometric")
#: The tray mission's controllers: the chapter-4 full-state law's forms.
TRAY_CONTROLLERS = ("fsblf", "fsblf-funnel", "fsblf-adaptive", "fsblf-aw", "smc", "geometric")

TUNING = ("No gain was tuned for this comparison: on pipe and ring every robust law flies the "
          "former best-chance configuration (the nominal model and ε_p = 0.5; that ε_p was read "
          "off the missions' flights before this work, i.e. tuned then, and is kept fixed here), "
          "the variants their own defaults on top of it; on the tray every law flies the "
          "mission file's (the thesis's chapter-4 gains). The funnel schedule (exponential "
          "σ0 = 2 → 1 at 0.5 1/s on the position bounds) was chosen before flying, for the "
          "reasons in campaigns/data/future_pipe.toml.")

#: ``reproduce --future-work``: 50 runs per mission (≈ 1.5 min on 2 shared cores), pipe and ring
#: over their whole missions at the missions' own 500 Hz (the infeasible-start campaign too: how
#: far the funnel flies the starts it makes feasible).
FUTURE_COMPARISON = ComparisonSpec(
    missions=("future_pipe", "future_ring", "future_pipe_nostart", "future_infeasible"),
    controllers=CONTROLLERS,
    runs=50, rate=500, compute_steps=200, chunk_size=25,
    vary={}, tuning=TUNING)
#: The tray campaign of ``--future-work`` (its own law rate, 600 Hz, the whole 76 s mission).
FUTURE_TRAY = ComparisonSpec(missions=("future_tray",), controllers=TRAY_CONTROLLERS, runs=50,
                             rate=600, compute_steps=200, chunk_size=25, vary={}, tuning=TUNING)
#: ``reproduce --future-work --quick`` and the tests: 2 runs of 2 s each.
QUICK_FUTURE = ComparisonSpec(
    missions=("future_pipe", "future_infeasible"), controllers=CONTROLLERS, runs=2, rate=500,
    horizon={"future_pipe": 2.0, "future_infeasible": 2.0}, compute_steps=50, chunk_size=2,
    vary={}, tuning=TUNING)
QUICK_FUTURE_TRAY = ComparisonSpec(missions=("future_tray",), controllers=TRAY_CONTROLLERS,
                                   runs=2, rate=600, horizon={"future_tray": 2.0},
                                   compute_steps=50, chunk_size=2, vary={}, tuning=TUNING)

#: The campaign whose starts reach beyond the steady bounds.
INFEASIBLE = "future_infeasible"


def feasibility_stats(table: pa.Table, horizon: float, rate: int, static: str = "rsb",
                      funnel: str = "rsb-funnel") -> dict:
    """What the funnel makes of the starts the static law is refused (same runs, same seeds).

    Parameters
    ----------
    table : pyarrow.Table
        One campaign's rows (both controllers flew every run).
    horizon : float
        The campaign's horizon, s.
    rate : int
        Its control rate, Hz.
    static, funnel : str
        The static law and its funnel form.

    Returns
    -------
    dict
        ``runs``; ``infeasible`` (rate of runs ``static`` was refused as an infeasible start,
        Wilson 95 %); among those, the rates of runs ``funnel`` ``started`` (not refused),
        ``completed`` and ``kept`` (completed inside its ``k(t)``); the median and range of
        ``funnel``'s flown time (s) and largest ``|e|/k(t)`` on them; the largest
        ``|e_z(0)|/k_z`` of a refused start and, for the feasible starts, the same rates of
        both controllers (``feasible``).
    """
    ctrl = column(table, "controller").astype(str)
    done = completed_mask(table, horizon, rate)
    kept = done & ~column(table, "bound_violated").astype(bool)
    refused = column(table, "infeasible_start").astype(bool)
    runs = column(table, "run").astype(int)
    s, f = ctrl == static, ctrl == funnel
    if not s.any() or not f.any():
        raise ValueError(f"feasibility_stats: the table has no rows of {static!r} or "
                         f"{funnel!r} (controllers: {sorted(set(ctrl))})")
    bad = set(runs[s & refused])
    on = f & np.isin(runs, sorted(bad))
    n_bad = len(bad)
    flown = column(table, "flown_s").astype(float)[on]
    peak = column(table, "max_peak_ratio").astype(float)[on]
    ratio_z = column(table, "peak_ratio.z").astype(float)[s & refused]

    def _range(a: np.ndarray) -> list:
        a = a[np.isfinite(a)]
        return [float(np.min(a)), float(np.median(a)), float(np.max(a))] if a.size else []

    good = set(runs[s]) - bad
    feasible = {}
    for name, sel in ((static, s), (funnel, f)):
        g = sel & np.isin(runs, sorted(good))
        feasible[name] = dict(completed=rate_stats(int((g & done).sum()), int(g.sum())),
                              kept=rate_stats(int((g & kept).sum()), int(g.sum())))
    return dict(static=static, funnel=funnel, runs=int(s.sum()),
                infeasible=rate_stats(n_bad, int(s.sum())),
                started=rate_stats(int((on & ~refused).sum()), n_bad),
                completed=rate_stats(int((on & done).sum()), n_bad),
                kept=rate_stats(int((on & kept).sum()), n_bad),
                flown_s=_range(flown), peak_ratio=_range(peak),
                start_ratio_z=_range(ratio_z), feasible=feasible)


@dataclass
class FutureWork:
    """Both comparisons of ``--future-work`` and the feasibility count."""

    main: ComparisonResult
    tray: ComparisonResult | None
    feasibility: dict | None = None
    made_by: str = ""
    notes: list = field(default_factory=list)
    infeasible: ClassVar[str] = INFEASIBLE  # the mission of the feasibility count

    def summary(self) -> dict:
        return dict(main=self.main.summary(),
                    tray=None if self.tray is None else self.tray.summary(),
                    feasibility=self.feasibility, command=self.made_by)

    def lines(self) -> list[str]:
        out = self.main.lines() + (self.tray.lines() if self.tray is not None else [])
        if self.feasibility:
            out.append(feasibility_text(self.feasibility))
        return out

    def feasibility_text(self) -> str:
        """:func:`feasibility_text` of the count (``""`` without one)."""
        return feasibility_text(self.feasibility) if self.feasibility else ""


def feasibility_text(fs: dict) -> str:
    """One sentence of :func:`feasibility_stats`."""
    fl = fs["flown_s"]
    return (f"{fs['static']} refused {rate_text(fs['infeasible'])} of the starts as infeasible; "
            f"{fs['funnel']} started {fs['started']['count']} of them, completed "
            f"{rate_text(fs['completed'])}, kept its k(t) in {rate_text(fs['kept'])}"
            + (f" (flew {fl[0]:.2f}–{fl[2]:.2f} s, median {fl[1]:.2f} s)" if fl else ""))


def _feasibility_of(result: ComparisonResult) -> dict | None:
    if INFEASIBLE not in result.stats:
        return None
    mission = column(result.table, "mission").astype(str)
    t = result.table.filter(pa.array(mission == INFEASIBLE))
    return feasibility_stats(t, float(result.horizons[INFEASIBLE]),
                             result.spec.rate_of(INFEASIBLE))


def command(quick: bool) -> str:
    """The command that makes the section."""
    return f"blfquad reproduce --only pipe{' --quick' if quick else ''} --future-work"


def run_future_work(out: str | Path, quick: bool = False, *, main: ComparisonSpec | None = None,
                    tray: ComparisonSpec | None = None, executor=None,
                    progress: bool = True) -> FutureWork:
    """Fly (or resume) both comparisons into ``out`` (the tray one into ``out/tray``).

    Parameters
    ----------
    out : str or Path
    quick : bool
        :data:`QUICK_FUTURE` and :data:`QUICK_FUTURE_TRAY` instead of the full ones.
    main, tray : ComparisonSpec, optional
        Comparisons to fly instead (``tray`` may be the same kind of spec over any mission).
    executor : optional
        Campaign executor (default local processes).
    progress : bool
    """
    out = Path(out)
    main = main or (QUICK_FUTURE if quick else FUTURE_COMPARISON)
    tray = tray or (QUICK_FUTURE_TRAY if quick else FUTURE_TRAY)
    m = run_comparison(out, main, executor=executor, progress=progress)
    t = run_comparison(out / "tray", tray, executor=executor, progress=progress)
    return FutureWork(m, t, _feasibility_of(m), command(quick))


def load_future_work(out: str | Path, quick: bool = False) -> FutureWork:
    """The flown comparisons in ``out`` without flying."""
    out = Path(out)
    m = load_comparison(out)
    t = load_comparison(out / "tray") if (out / "tray").is_dir() else None
    return FutureWork(m, t, _feasibility_of(m), command(quick))
