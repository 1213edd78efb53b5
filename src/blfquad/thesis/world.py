"""``blfquad reproduce --world``: the world a delivery drone meets, beyond the thesis (issue #26).

Not a claim of the thesis (its payloads were rigid and its wind a mean and a step), but the two
things payload delivery meets in practice: a load hanging on a cable (``models/slung.py``) and
atmospheric turbulence (Dryden, MIL-F-8785C, ``models/turbulence.py``).  Two comparisons
(:func:`blfquad.thesis.baselines.run_comparison`, every controller on the same sampled runs):

* the ``slung`` campaign (``campaigns/data/slung.toml``: cable length, load mass, turbulence from
  none to the handbook's "moderate", mean wind, start errors), with the bound-keeping rate per bin
  of turbulence and of cable length (Wilson 95 % intervals) and the load's swing and landing;
* the ``turbulence`` campaign (``campaigns/data/turbulence.toml``: the thesis's pipe mission at
  the four Dryden levels, none to "severe"), with the rate per level.

The slung mission states velocity and Euler-rate bounds beside the position and attitude ones,
so the full-state laws fly it too.  Not flown: the funnel laws (they need a ``[bounds.schedule]``),
the C port ``rsb-c`` (``rsb`` in float32: ``tests/test_c_law.py`` shows they agree) and the
Crazyflie firmware's laws (a 32 g vehicle's gains, not the Pelican's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..analysis.tables import write_json
from .baselines import (
    NO_TUNING,
    ComparisonResult,
    ComparisonSpec,
    column,
    completed_mask,
    rate_stats,
    run_comparison,
)

#: The slung mission and its campaign; the turbulence campaign (the pipe mission).
MISSION = "slung"
TURBULENCE = "turbulence"
#: Every registered controller that flies the mission's static bounds on the Pelican (see the
#: module docstring for those left out).
CONTROLLERS = ("rsb", "rsb-adaptive", "rsb-aw", "blf-nominal", "fsblf", "fsblf-adaptive",
               "fsblf-aw", "fsblf-nominal", "smc", "geometric", "cbf", "mpc")
#: On the pipe mission, which states no velocity or rate bounds: all but the full-state laws.
PIPE_CONTROLLERS = tuple(c for c in CONTROLLERS if not c.startswith("fsblf"))
#: Bins of the report's tables: (input column, label, unit, edges).  The slung campaign's
#: turbulence bins end at the handbook's levels (W20 of 15 kt = 7.7 m/s "light", 30 kt =
#: 15.4 m/s "moderate"); the turbulence campaign's level is an index (0 none ... 3 severe).
BINS = (("input.turbulence.w20", "turbulence W20", "m/s", (0.0, 2.5, 7.7, 15.4), None),
        ("input.cable.length", "cable length", "m", (0.4, 0.6, 0.8, 1.0), None))
LEVEL_BINS = (("input.turbulence.intensity", "Dryden level", "MIL-F-8785C",
               (-0.5, 0.5, 1.5, 2.5, 3.5), ("none", "light", "moderate", "severe")),)
SUMMARY = "world.json"
TUNING = NO_TUNING.replace("the campaigns' designed reading", "the slung campaign's designed "
                           "reading (the load on the cable is in no controller's model)")


@dataclass
class WorldResult(ComparisonResult):
    """The slung-payload comparison with its per-bin rates and the load's swing and landing.

    Attributes
    ----------
    bins : dict
        Bin label -> list of rows ``{"low", "high", "unit", "rates": {controller: rate_stats}}``
        (bound-keeping: completed inside every bound, the comparison's definition).
    load : dict
        Controller -> medians over the completed flights of the largest swing (deg) and of the
        miss distance of the load's landing (m), how many loads landed and how many on target.
    """

    bins: dict = field(default_factory=dict)
    load: dict = field(default_factory=dict)
    #: the turbulence campaign's comparison (its ``bins`` by Dryden level), with the slung one
    turbulence: WorldResult | None = None

    def lines(self) -> list[str]:
        out = super().lines()
        if self.turbulence is not None:
            out += self.turbulence.lines()
        for ctrl, s in self.load.items():
            out.append(f"slung {ctrl}: load swing {s['swing_max_deg']:.3g} deg (median of the "
                       f"largest), landed {s['landed']} of {s['flights']}, "
                       f"{s['on_target']} on target")
        return out


def world_spec(quick: bool) -> ComparisonSpec:
    """The slung comparison ``reproduce --world`` flies: 20 runs of the whole 28 s mission at the
    mission's 500 Hz control rate (``quick``: 2 runs of 6 s, through the pick-up)."""
    if quick:
        return ComparisonSpec(missions=(MISSION,), controllers=CONTROLLERS, runs=2, rate=500,
                              horizon={MISSION: 6.0}, compute_steps=100, chunk_size=2, vary={},
                              tuning=TUNING)
    return ComparisonSpec(missions=(MISSION,), controllers=CONTROLLERS, runs=20, rate=500,
                          vary={}, tuning=TUNING)


def turbulence_spec(quick: bool) -> ComparisonSpec:
    """The turbulence comparison: 20 runs of the whole 64 s pipe mission at 250 Hz, the rate of
    the thesis comparison (``quick``: 2 runs of 6 s)."""
    if quick:
        return ComparisonSpec(missions=(TURBULENCE,), controllers=PIPE_CONTROLLERS, runs=2,
                              rate=250, horizon={TURBULENCE: 6.0}, compute_steps=100,
                              chunk_size=2, vary={}, tuning=NO_TUNING)
    return ComparisonSpec(missions=(TURBULENCE,), controllers=PIPE_CONTROLLERS, runs=20,
                          rate=250, vary={}, tuning=NO_TUNING)


def binned_rates(table: pa.Table, controllers, kept: np.ndarray, col: str, edges,
                 labels=None) -> list[dict]:
    """Bound-keeping per bin of ``col``: the runs with ``edges[i] <= value < edges[i + 1]`` (the
    last bin closed), per controller, as :func:`~blfquad.thesis.baselines.rate_stats`.

    Parameters
    ----------
    table : pyarrow.Table
        The comparison's rows of one mission.
    controllers : sequence of str
    kept : ndarray of bool, shape (rows,)
        Which rows kept every bound.
    col : str
        The input column binned.
    edges : sequence of float
        Increasing bin edges (the column's unit).
    labels : sequence of str, optional
        A name per bin (a categorical column's levels), kept as each row's ``label``.
    """
    x = column(table, col).astype(float)
    ctrl = column(table, "controller").astype(str)
    rows = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        inside = (x >= lo) & ((x <= hi) if i == len(edges) - 2 else (x < hi))
        rows.append(dict(low=float(lo), high=float(hi),
                         label=None if labels is None else str(labels[i]), rates={
            c: rate_stats(int((inside & kept & (ctrl == c)).sum()),
                          int((inside & (ctrl == c)).sum())) for c in controllers}))
    return rows


def load_stats(table: pa.Table, controllers, done: np.ndarray, name: str) -> dict:
    """Per controller: medians over the completed flights of the load ``name``'s largest swing
    (deg) and landing miss (m); among all flights, the loads that landed and those on target."""
    ctrl = column(table, "controller").astype(str)
    swing = column(table, f"swing_max_deg.{name}").astype(float)
    names = table.column_names
    miss = (column(table, f"miss_m.{name}").astype(float) if f"miss_m.{name}" in names
            else np.full(table.num_rows, math.nan))
    hit = (column(table, f"drop_hit.{name}").astype(bool) if f"drop_hit.{name}" in names
           else np.zeros(table.num_rows, bool))

    def median(a):
        a = a[np.isfinite(a)]
        return float(np.median(a)) if a.size else math.nan

    return {c: dict(flights=int((ctrl == c).sum()), swing_max_deg=median(swing[(ctrl == c) & done]),
                    miss_m=median(miss[(ctrl == c) & done]),
                    landed=int((np.isfinite(miss) & (ctrl == c)).sum()),
                    on_target=int((hit & (ctrl == c)).sum())) for c in controllers}


def _binned(out: Path, spec: ComparisonSpec, bins, executor, progress,
            load: str | None = None) -> WorldResult:
    """Fly (or resume) ``spec``'s one campaign into ``out``; its rates per bin of ``bins``
    and, with ``load``, the statistics of that cable payload."""
    base = run_comparison(out, spec, executor=executor, progress=progress)
    (mission,) = spec.missions
    rows = base.table
    done = completed_mask(rows, float(base.horizons[mission]), spec.rate_of(mission))
    kept = done & ~column(rows, "bound_violated").astype(bool)
    per_bin = {f"{label} [{unit}]": binned_rates(rows, spec.controllers, kept, col, edges, names)
               for col, label, unit, edges, names in bins if col in rows.column_names}
    return WorldResult(base.out, spec, rows, base.stats, base.horizons, base.seeds,
                       base.elapsed, base.figure, bins=per_bin,
                       load={} if load is None else load_stats(rows, spec.controllers, done,
                                                              load))


def run_world(out: str | Path, quick: bool, executor=None, progress: bool = True) -> WorldResult:
    """Fly (or resume) the slung-payload comparison into ``out`` and the turbulence one into
    ``out/turbulence``, with their per-bin rates and the load's statistics
    (``out/world.json``)."""
    from ..studies import load_mission

    out = Path(out)
    load = load_mission(MISSION).cable_payloads[0].name  # type: ignore[attr-defined]
    result = _binned(out, world_spec(quick), BINS, executor, progress, load)
    result.turbulence = _binned(out / TURBULENCE, turbulence_spec(quick), LEVEL_BINS, executor,
                                progress)
    t = result.turbulence
    write_json(out / SUMMARY, dict(result.summary(), bins=result.bins, load=result.load,
                                   turbulence=dict(t.summary(), bins=t.bins)))
    return result
