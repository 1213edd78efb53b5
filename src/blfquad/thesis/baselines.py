"""A campaign comparison of controllers (``blfquad reproduce --baselines``).

:func:`run_comparison` flies, per mission, one Monte Carlo campaign (the packaged campaign of
that name: its payload mass/COM, wind, gust, start-error and sensor-noise distributions, its
seed and its designed reading) with *every* controller of the comparison on the *same*
sampled runs (run ``i`` has the same seed, hence the same conditions, for each controller) and
at *one* control rate (``rates.control`` fixed for every run); each flight's row also holds the
compute per control step, measured in the flying process by stepping the controller again on
the first recorded samples of its own flight (:func:`blfquad.campaigns.flight.compute_row`,
recorded at the control rate so that the samples are consecutive control steps).
:func:`comparison_stats` turns the rows into the table, :func:`write_comparison_figure` draws
the bound-keeping rate (Wilson 95 % interval) against the compute per step (log axis), and
:func:`blfquad.report.sections.baselines_html` renders the report's section.  Nothing in here
is specific to a controller: the same three calls compare any list of registered quadrotor
controllers (e.g. new BLF variants).

What counts (each flight)
    *completed*: flew the whole horizon (``flown_s`` reaches it) and ended neither crashed, nor
    diverged, nor with a non-finite command, nor in an error.  A run that ended early is never
    a completed one, and its errors are never compared with a full run's: RMS, peak and
    saturation are medians over the *completed* flights only.
    *kept the bounds*: completed, and never outside a bound (position and attitude, at the
    control rate; the robust BLFs stop at the first violation, the other laws fly on).
    The rates are shares of all flights with Wilson 95 % intervals
    (:func:`blfquad.campaigns.summary.wilson_interval`).

Folder ``out``: ``<mission>/`` (each campaign's resumable results), ``comparison.parquet`` (all
rows, column ``mission`` first), ``comparison.json`` (the spec and the statistics) and
``comparison.png``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import pyarrow as pa

from ..analysis.plots import save_figure
from ..analysis.tables import write_json
from ..atomic import make_folder
from ..campaigns.runner import read_saved, run_campaign, write_parquet
from ..campaigns.spec import Campaign, load_campaign
from ..campaigns.summary import wilson_interval
from ..report.sections import rate_text
from ..sim.result import OutcomeKind

TABLE = "comparison.parquet"
SUMMARY = "comparison.json"
FIGURE = "comparison.png"


#: The tuning statement of the packaged comparisons.
NO_TUNING = ("No gain of any controller was tuned for this comparison: the BLF and SMC fly the "
             "campaigns' designed reading (docs/design.md: chosen before flight from the vehicle, "
             "the rates and the stated ranges), cbf and mpc their defaults with the same nominal "
             "model.")

#: The faults of the hardening work drawn in every run of a comparison (campaign parameters,
#: ``campaigns.parameters.PARAMETERS``): one rotor, drawn among the four, keeps 60-100 % of its
#: thrust from a time drawn in 10-50 s on (1 = healthy).  Motion-capture dropouts are left out:
#: on the pipe and ring missions a dropout holds the whole measurement, body rates included, and
#: alone brings the BLFs' bound-keeping down to 13-17 % (the README's fault table), which would
#: hide every other difference.
FAULTS = {
    "fault.rotor_efficiency": {"dist": "uniform", "low": 0.6, "high": 1.0},
    "fault.rotor_time": {"dist": "uniform", "low": 10.0, "high": 50.0},
    "fault.rotor_index": {"dist": "choice", "values": [0.0, 1.0, 2.0, 3.0]},
}


def faults_within(horizon: float) -> dict:
    """:data:`FAULTS` for flights cut to ``horizon`` (s): the fault time drawn in 20-80 % of it,
    as 10-50 s is of the pipe's 64 s (a fault time the horizon cannot reach is refused)."""
    return {**FAULTS, "fault.rotor_time": {"dist": "uniform", "low": 0.2 * horizon,
                                           "high": 0.8 * horizon}}


@dataclass(frozen=True)
class ComparisonSpec:
    """What a comparison flies.

    Attributes
    ----------
    missions : tuple of str
        Packaged campaigns (``"pipe"``, ``"ring"``): their scenario and randomisation.
    controllers : tuple of str
        Registered quadrotor controllers, each flown on every run.
    runs : int
        Sampled conditions per mission.
    rate : int
        Control rate, Hz, the same for every controller and run (must divide the missions'
        physics rate); also the record rate (the compute replay's samples are control steps).
    horizon : dict
        Mission -> horizon, s (a mission not named flies its whole duration).
    compute_steps : int
        Control steps of each flight stepped again for the compute columns.
    chunk_size : int
        Runs per campaign task (the unit of parallelism and of resumption).
    vary : dict
        Parameter -> distribution table, merged over the campaign's ``[vary]`` (default
        :data:`FAULTS`: the hardening work's rotor fault in every run).
    tuning : str
        What was tuned for the comparison, how, on which runs (shown in the report).
    rates : dict
        Mission -> control rate, Hz, replacing ``rate`` for that mission (e.g. a tray
        campaign, whose law rate is its own ``law.rate`` parameter and whose physics rate
        1200 Hz the waypoint missions' rate may not divide).  A tray campaign's rate is never
        overridden: its campaign file fixes it.
    """

    missions: tuple = ("pipe", "ring")
    controllers: tuple = ("rsb", "cbf", "mpc", "smc", "geometric")
    runs: int = 10
    rate: int = 250
    horizon: dict = field(default_factory=dict)
    compute_steps: int = 1000
    chunk_size: int = 5
    vary: dict = field(default_factory=lambda: dict(FAULTS))
    tuning: str = NO_TUNING
    rates: dict = field(default_factory=dict)

    def rate_of(self, mission: str) -> int:
        """The control (and record) rate of ``mission``'s flights, Hz."""
        return int(self.rates.get(mission, self.rate))

    def __post_init__(self):
        from ..controllers.registry import QUADROTOR_CONTROLLERS

        if not self.missions or not self.controllers:
            raise ValueError(f"ComparisonSpec: missions and controllers must not be empty, got "
                             f"missions = {self.missions!r}, controllers = {self.controllers!r}")
        unknown = [c for c in self.controllers if c not in QUADROTOR_CONTROLLERS]
        if unknown:
            raise ValueError(f"ComparisonSpec.controllers: unknown {unknown} (known: "
                             f"{sorted(QUADROTOR_CONTROLLERS)})")
        for name in ("runs", "rate", "compute_steps", "chunk_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"ComparisonSpec.{name} must be an integer >= 1, got {v!r}")
        for m, r in self.rates.items():
            if not isinstance(r, int) or r < 1:
                raise ValueError(f"ComparisonSpec.rates[{m!r}] must be an integer >= 1 Hz, "
                                 f"got {r!r}")
        for m, h in self.horizon.items():
            if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
                raise ValueError(f"ComparisonSpec.horizon[{m!r}] must be a positive number of "
                                 f"seconds, got {h!r}")

    def as_dict(self) -> dict:
        return dict(missions=list(self.missions), controllers=list(self.controllers),
                    runs=self.runs, rate=self.rate, horizon=dict(self.horizon),
                    compute_steps=self.compute_steps, chunk_size=self.chunk_size,
                    vary={k: dict(v) for k, v in self.vary.items()}, tuning=self.tuning,
                    rates=dict(self.rates))

    @classmethod
    def from_dict(cls, d: dict) -> ComparisonSpec:
        return cls(missions=tuple(d["missions"]), controllers=tuple(d["controllers"]),
                   runs=int(d["runs"]), rate=int(d["rate"]),
                   horizon={k: float(v) for k, v in d["horizon"].items()},
                   compute_steps=int(d["compute_steps"]), chunk_size=int(d["chunk_size"]),
                   vary={k: dict(v) for k, v in d.get("vary", {}).items()},
                   tuning=str(d.get("tuning", NO_TUNING)),
                   rates={k: int(v) for k, v in d.get("rates", {}).items()})


#: ``reproduce --baselines``: BLF (rsb), CBF-QP, MPC, SMC and geometric on the whole pipe and
#: ring missions, 10 runs each at 250 Hz (the MPC's ~0.5 ms per step is most of the cost).  At
#: 100 Hz the RSB leaves its attitude bound within a second of every pipe run, even without
#: start errors; at 250 Hz it flies 8 of 12 without them, as at 500 Hz (README).
FULL_COMPARISON = ComparisonSpec()
#: ``reproduce --baselines --quick`` and the tests: 2 runs, 2 s of each mission (the rotor fault
#: inside them).
QUICK_COMPARISON = ComparisonSpec(runs=2, horizon={"pipe": 2.0, "ring": 2.0}, compute_steps=100,
                                  chunk_size=2, vary=faults_within(2.0))
#: ``reproduce --baselines``, chapter 4: the chapter-4 law (fsblf) with the same baselines on the
#: tray campaign of the future-work comparison (``campaigns/data/future_tray.toml``: mocap noise
#: 0-1 mm and the mission's seed; a tray campaign varies no payload, wind, start error or rotor
#: fault), at the mission file's own law rate, 600 Hz (onboard architecture), 10 runs of 76 s.
TRAY_COMPARISON = ComparisonSpec(missions=("future_tray",),
                                 controllers=("fsblf", "cbf", "mpc", "smc", "geometric"),
                                 rates={"future_tray": 600}, vary={})
QUICK_TRAY_COMPARISON = ComparisonSpec(missions=("future_tray",),
                                       controllers=TRAY_COMPARISON.controllers, runs=2,
                                       horizon={"future_tray": 2.0}, compute_steps=100,
                                       chunk_size=2, rates={"future_tray": 600}, vary={})


def comparison_campaign(mission: str, spec: ComparisonSpec) -> Campaign:
    """The campaign of ``mission`` as the comparison flies it (every controller, one rate)."""
    overrides = {"duration": float(spec.horizon[mission])} if mission in spec.horizon else None
    rate = spec.rate_of(mission)
    changes = {"name": f"{mission}-comparison", "runs": spec.runs,
               "controllers": list(spec.controllers), "record_rate": rate,
               "compute_steps": spec.compute_steps, "chunk_size": spec.chunk_size}
    campaign = load_campaign(mission, changes=changes, vary=dict(spec.vary), overrides=overrides)
    if campaign.mission.kind == "tray":  # its law rate is its campaign's law.rate (fixed there)
        return campaign
    return load_campaign(
        mission, changes=changes,
        vary={**spec.vary, "rates.control": {"dist": "fixed", "value": float(rate)}},
        overrides=overrides)


@dataclass
class ComparisonResult:
    """A flown (or reloaded) comparison: the rows and the statistics per mission."""

    out: Path
    spec: ComparisonSpec
    table: pa.Table
    stats: dict = field(default_factory=dict)
    horizons: dict = field(default_factory=dict)
    seeds: dict = field(default_factory=dict)
    elapsed: float = 0.0
    figure: Path | None = None
    table_name: ClassVar[str] = TABLE  # the files' names, for the report's section
    figure_name: ClassVar[str] = FIGURE

    def summary(self) -> dict:
        return dict(spec=self.spec.as_dict(), horizons=self.horizons, seeds=self.seeds,
                    elapsed_s=self.elapsed, stats=self.stats)

    def made_by(self) -> str:
        """The command line that flies this comparison (:func:`command`)."""
        return command(self.spec, self.out)

    def lines(self) -> list[str]:
        """One line per mission and controller, for the terminal."""
        out = []
        for mission, per in self.stats.items():
            for ctrl, s in per.items():
                out.append(f"{mission} {ctrl}: kept bounds {rate_text(s['kept'])}, completed "
                           f"{rate_text(s['completed'])}, compute {s['compute_median_us']:.3g}"
                           f" µs/step (p99 {s['compute_p99_us']:.3g})")
        return out


def column(table: pa.Table, name: str) -> np.ndarray:
    """Column ``name`` of ``table`` as a NumPy array (strings as objects)."""
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def rate_stats(k: int, n: int) -> dict:
    """``k`` of ``n`` flights as a rate with its Wilson 95 % interval (``count``, ``flights``,
    ``rate``, ``low``, ``high``)."""
    lo, hi = wilson_interval(k, n)
    return dict(count=int(k), flights=int(n), rate=k / n if n else math.nan, low=lo, high=hi)


def _median(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else math.nan


def completed_mask(table: pa.Table, horizon: float, rate: int) -> np.ndarray:
    """Flights that flew the whole ``horizon`` (s) and whose outcome does not end a flight
    (``OutcomeKind.of(outcome).ends_flight``: crashed, diverged, a non-finite command, an
    infeasible start, an error; the module docstring's *completed*); shape (rows,)."""
    flown = column(table, "flown_s").astype(float)
    outcome = column(table, "outcome").astype(str)
    reached = np.isfinite(flown) & (flown >= horizon - 1.0 / rate)
    ended = {v: OutcomeKind.of(v).ends_flight for v in set(outcome.tolist())}
    return reached & ~np.array([ended[v] for v in outcome.tolist()], dtype=bool)


def comparison_stats(table: pa.Table, controllers, horizon: float, rate: int) -> dict:
    """Per controller: completion and bound-keeping rates (Wilson 95 %), medians over the
    completed flights of the RMS position error (m, norm of the per-axis RMS), the largest
    ``|e|``/bound and the saturated time (s), collisions, and the compute per step (µs: the
    median over flights of each flight's median and 99th percentile).

    Parameters
    ----------
    table : pyarrow.Table
        One mission's campaign rows, with the compute columns.
    controllers : sequence of str
    horizon : float
        The mission's horizon, s.
    rate : int
        Control rate, Hz.
    """
    ctrl = column(table, "controller").astype(str)
    done = completed_mask(table, horizon, rate)
    kept = done & ~column(table, "bound_violated").astype(bool)
    rms = np.sqrt(sum(column(table, f"rms.{a}").astype(float) ** 2 for a in "xyz"))
    sat = (column(table, "saturation_fraction").astype(float)
           * column(table, "flown_s").astype(float))
    out = {}
    for name in controllers:
        sel = ctrl == name
        n = int(sel.sum())
        c = sel & done
        out[name] = dict(
            flights=n, completed=rate_stats(int(c.sum()), n),
            kept=rate_stats(int((sel & kept).sum()), n),
            collided=int((sel & column(table, "collided").astype(bool)).sum()),
            rms_position_m=_median(rms[c]),
            peak_ratio=_median(column(table, "max_peak_ratio").astype(float)[c]),
            saturation_s=_median(sat[c]),
            compute_median_us=_median(column(table, "compute_median_us").astype(float)[sel]),
            compute_p99_us=_median(column(table, "compute_p99_us").astype(float)[sel]),
            compute_steps=int(column(table, "compute_steps")[sel].sum()),
            outcomes={str(k): int(v) for k, v in
                      zip(*np.unique(column(table, "outcome").astype(str)[sel],
                                     return_counts=True))})
    return out


def run_comparison(out: str | Path, spec: ComparisonSpec = FULL_COMPARISON, *, executor=None,
                   progress: bool = True, figure: bool = True) -> ComparisonResult:
    """Fly (or resume) the comparison into ``out``; write the rows, statistics and figure.

    Parameters
    ----------
    out : str or Path
        Results folder (see the module docstring).
    spec : ComparisonSpec
    executor : optional
        Campaign executor (default local processes on every core).
    progress : bool
    figure : bool
        Draw ``comparison.png``.

    Raises
    ------
    CampaignError
        If a mission's campaign did not finish (what was flown is kept; rerun to resume).
    """
    t0 = time.perf_counter()
    out = Path(out)
    make_folder(out)
    tables, stats, horizons, seeds = [], {}, {}, {}
    for mission in spec.missions:
        campaign = comparison_campaign(mission, spec)
        rep = run_campaign(campaign, out / mission, executor=executor, progress=progress)
        t = rep.finished(f"comparison {mission}")
        horizons[mission] = float(campaign.mission.spec.duration)
        seeds[mission] = int(campaign.spec.seed)
        stats[mission] = comparison_stats(t, spec.controllers, horizons[mission],
                                          spec.rate_of(mission))
        tables.append(t.add_column(0, "mission", pa.array([mission] * t.num_rows, pa.string())))
    table = pa.concat_tables(tables, promote_options="default")
    write_parquet(out / TABLE, table)
    result = ComparisonResult(out, spec, table, stats, horizons, seeds)
    result.elapsed = time.perf_counter() - t0
    if figure:
        result.figure = write_comparison_figure(result)
    write_json(out / SUMMARY, result.summary())
    return result


def load_comparison(out: str | Path) -> ComparisonResult:
    """The comparison in ``out`` without flying (statistics recomputed from the rows)."""
    out = Path(out)
    saved, spec, table = read_saved(out, SUMMARY, TABLE, "comparison", ComparisonSpec)
    mission = column(table, "mission").astype(str)
    stats = {m: comparison_stats(table.filter(pa.array(mission == m)), spec.controllers,
                                 float(saved["horizons"][m]), spec.rate_of(m))
             for m in spec.missions}
    fig = out / FIGURE
    return ComparisonResult(out, spec, table, stats, saved["horizons"], saved["seeds"],
                            float(saved.get("elapsed_s", 0.0)), fig if fig.exists() else None)


def write_comparison_figure(result: ComparisonResult, dpi: int = 130) -> Path:
    """Bound-keeping rate (Wilson 95 % interval, vertical bar) against compute per step (median
    marker, line to the p99; log axis), one panel per mission; returns the PNG's path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..analysis.plots import STYLES

    missions = list(result.stats)
    fig = Figure(figsize=(4.2 * len(missions) + 0.8, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(missions), squeeze=False, sharey=True)[0]
    markers = "osD^vP*Xh"
    for ax, mission in zip(axes, missions):
        for j, (ctrl, s) in enumerate(result.stats[mission].items()):
            colour = STYLES[j % len(STYLES)][0]
            x, p99 = s["compute_median_us"], s["compute_p99_us"]
            k = s["kept"]
            if not (math.isfinite(x) and k["flights"]):
                continue
            y = 100 * k["rate"]
            ax.plot([x, p99], [y, y], color=colour, linewidth=1.0, alpha=0.6)
            # Wilson limits can sit a rounding error inside the rate itself (k = 0 or n)
            err = [[max(0.0, y - 100 * k["low"])], [max(0.0, 100 * k["high"] - y)]]
            ax.errorbar([x], [y], yerr=err,
                        color=colour, marker=markers[j % len(markers)], markersize=7,
                        capsize=4, linestyle="none", label=ctrl)
        ax.set_xscale("log")
        ax.set_ylim(-5, 105)
        ax.set_xlabel("compute per control step [µs] (marker: median, line to p99)")
        ax.set_title(f"{mission}: {result.spec.runs} runs, {result.spec.rate_of(mission)} Hz, "
                     f"{result.horizons.get(mission, math.nan):g} s", fontsize=10)
        ax.grid(True, which="both", linewidth=0.4, alpha=0.5)
    axes[0].set_ylabel("kept every bound [% of runs, 95 % Wilson]")
    axes[-1].legend(fontsize=8, loc="best")

    return save_figure(fig, Path(result.out) / FIGURE, dpi)


def command(spec: ComparisonSpec, out: str | Path = "results/baselines") -> str:
    """The command line that flies ``spec`` (into ``out`` when it is not a packaged one)."""
    if spec == QUICK_COMPARISON:
        return "blfquad reproduce --only pipe --quick --baselines"
    if spec == FULL_COMPARISON:
        return "blfquad reproduce --only pipe --baselines"
    d = spec.as_dict()
    if d["tuning"] == NO_TUNING:
        del d["tuning"]
    args = ", ".join(f"{k}={tuple(v) if isinstance(v, list) else v!r}" for k, v in d.items())
    return ('python -c "from blfquad.thesis.baselines import ComparisonSpec, run_comparison; '
            f"run_comparison('{out}', ComparisonSpec({args}))\"")
